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

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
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
      - benchmark.api: reference/api.md
      - benchmark.scoring: reference/scoring.md
      - benchmark.metrics: reference/metrics.md
      - benchmark.calibration: reference/calibration.md
      - benchmark.hgn: reference/hgn.md
      - benchmark.plugin: reference/plugin.md
      - benchmark.predictions: reference/predictions.md
      - benchmark.submission: reference/submission.md
      - benchmark.tolerance: reference/tolerance.md
      - benchmark.ledger: reference/ledger.md
