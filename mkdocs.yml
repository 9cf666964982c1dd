# The documentation site: `python -m mkdocs build --strict` (extra `spbench[docs]`).
# Built-in theme and search only: the site builds and is read offline (no fonts or scripts fetched).
site_name: spbench
site_description: The open benchmark for semantic projection in prosthetic grasp estimation.
docs_dir: docs
site_dir: site-docs
strict: true
use_directory_urls: false
theme:
  name: readthedocs
  locale: en
  navigation_depth: 3
  prev_next_buttons_location: both
  highlightjs: false  # highlight.js comes from a CDN; Pygments highlights at build time instead
extra_css:
  - css/pygments.css

hooks:
  - tools/mkdocs_hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.view]  # the installed layout, as links (tools/package_view.py)
          options:
            extensions:
              - tools/griffe_rst.py:RstToMarkdown
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            heading_level: 1
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            separate_signature: true
            show_signature_annotations: false
            merge_init_into_class: true

markdown_extensions:
  - toc:
      permalink: true
  - admonition
  - tables
  - pymdownx.highlight:
      use_pygments: true
  - pymdownx.superfences
  - attr_list

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Architecture: architecture.md
  - Protocol: protocol.md
  - Dataset: dataset.md
  - Splits: splits.md
  - Scoring: scoring.md
  - Plugins: plugins.md
  - Baselines: baselines.md
  - Real data: real-data.md
  - Leaderboard: leaderboard.md
  - Scaling: scaling.md
  - Performance: performance.md
  - Licences: licences.md
  - API reference:
      - Overview: reference/index.md
      - API summary: api.md
      - spbench.api: reference/api.md
      - spbench.scoring.score: reference/scoring.md
      - spbench.scoring.metrics: reference/metrics.md
      - spbench.scoring.calibration: reference/calibration.md
      - spbench.hgn: reference/hgn.md
      - spbench.plugin: reference/plugin.md
      - spbench.tables.predictions: reference/predictions.md
      - spbench.submission: reference/submission.md
      - spbench.scoring.tolerance: reference/tolerance.md
      - spbench.submission.ledger: reference/ledger.md
