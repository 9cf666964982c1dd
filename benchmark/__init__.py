"""spbench: the open benchmark for semantic projection in prosthetic grasp estimation.

The library API (``import benchmark as sp``; :mod:`benchmark.api`):
``sp.score_files``, ``sp.evaluate``, ``sp.analyse_hgn``, ``sp.build_leaderboard``,
``sp.compare_files``, the pandas readers ``sp.load_run`` and ``sp.load_leaderboard``,
their configs (``sp.ScoreConfig``, ``sp.RunConfig``, ``sp.HgnConfig``,
``sp.LeaderboardConfig``: every default in :mod:`benchmark.config`) and results.
``import benchmark`` itself stays cheap and never imports torch: the API names
are loaded on first use.

Submodules, in the order the data flows:

- ``benchmark.vocabulary``   grasp vocabularies (``load_vocabulary("v1")``)
- ``benchmark.datasets``, ``benchmark.data``  GraspSynth and real-data adapters
- ``benchmark.splits``       frozen splits
- ``benchmark.plugin``, ``benchmark.registry``, ``benchmark.run``  model plugins and running them
- ``benchmark.predictions``, ``benchmark.truth``  the predictions and ground-truth tables (PROTOCOL §3)
- ``benchmark.validation``   the probability and label checks every module uses
- ``benchmark.metrics``, ``benchmark.calibration``, ``benchmark.stats``  the numbers of PROTOCOL §4, §8
- ``benchmark.scoring``      one model's scores (scores.json)
- ``benchmark.hgn`` (routing, uui, thresholds, latency, mix, analysis) and ``benchmark.reports.hgn``
  (figures, markdown)  the HGN routing analysis (PROTOCOL §5-§7)
- ``benchmark.submission``, ``benchmark.leaderboard``  submissions and ranking (``leaderboard/`` renders the site)
- ``benchmark.cli``          the ``spbench`` command, a thin shell over :mod:`benchmark.api`
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: The one version source: pyproject.toml reads it (``[tool.hatch.version]``).
__version__ = "0.1.0"

#: The distribution this package belongs to: :mod:`spbench` checks it, so another distribution's
#: top-level ``benchmark`` package (the name is generic) is reported instead of half working.
__distribution__ = "spbench"

#: Version of the scores.json contract written by ``spbench score``: the ``<n>`` of its
#: ``"format": "spbench-scores/<n>"`` (``benchmark.scores_document.SCORES_FORMAT``); before that key
#: existed, scores.json said ``"schema_version": 1``, which is still read.
SCORES_SCHEMA_VERSION = 1

__all__ = [
    "SCORES_SCHEMA_VERSION",
    "__version__",
    # benchmark.api, loaded on first use
    "Comparison",
    "HgnConfig",
    "HgnResult",
    "LeaderboardConfig",
    "Run",
    "RunConfig",
    "RunFolder",
    "ScoreConfig",
    "ScoreResult",
    "analyse_hgn",
    "build_leaderboard",
    "compare_files",
    "evaluate",
    "load_leaderboard",
    "load_run",
    "score_files",
    "score_run",
]

#: The names of :mod:`benchmark.api` re-exported here.
_API = frozenset(__all__) - {"SCORES_SCHEMA_VERSION", "__version__"}

if TYPE_CHECKING:
    from benchmark.api import (
        Comparison,
        HgnConfig,
        HgnResult,
        LeaderboardConfig,
        Run,
        RunConfig,
        RunFolder,
        ScoreConfig,
        ScoreResult,
        analyse_hgn,
        build_leaderboard,
        compare_files,
        evaluate,
        load_leaderboard,
        load_run,
        score_files,
        score_run,
    )


def __getattr__(name: str) -> Any:
    # PEP 562: `import benchmark` stays light (no pandas, matplotlib or the runner) until an API name is used
    if name in _API:
        return getattr(importlib.import_module("benchmark.api"), name)
    raise AttributeError(f"module 'benchmark' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
