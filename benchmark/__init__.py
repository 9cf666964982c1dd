"""spbench: the open benchmark for semantic projection in prosthetic grasp estimation.

The library API (``import spbench as sp``; :mod:`spbench.api`), one function per command:
``sp.score_files``, ``sp.evaluate``, ``sp.merge_runs``, ``sp.analyse_hgn``, ``sp.compare_files``,
``sp.aggregate``, ``sp.make_submission``, ``sp.validate_submissions``, ``sp.compute_hgn_pairs``,
``sp.build_leaderboard``, the pandas readers ``sp.load_run`` and ``sp.load_leaderboard``,
their configs (``sp.ScoreConfig``, ``sp.RunConfig``, ``sp.DataConfig``, ``sp.HgnConfig``,
``sp.LeaderboardConfig``: every default in :mod:`spbench.config`) and results.
``spbench.__all__``, the plugin interface (:mod:`spbench.plugin`), the metrics
(:mod:`spbench.scoring.metrics`), the calibrators (:mod:`spbench.scoring.calibration`) and the
file formats are the public surface (``docs/api.md``); every other module is internal.
``import spbench`` itself stays cheap and never imports torch: the API names
are loaded on first use.

Stages, one folder each, in the order the data flows (``docs/architecture.md``):

- ``spbench.system``      worker pools, process spawning, memory, devices, timing
- ``spbench.splits``      frozen object-aware splits
- ``spbench.data``        GraspSynth, real-data adapters, the image cache
- ``spbench.tables``      the predictions and ground-truth tables
- ``spbench.plugin``, ``spbench.run``, ``spbench.baselines``  the model interface, running models, bundled models
- ``spbench.scoring``     metrics, calibrators, intervals, one model's scores.json
- ``spbench.hgn``         the HGN routing analysis of an edge and a cloud model
- ``spbench.submission``  leaderboard entries: checks, re-scoring, reproduction
- ``spbench.leaderboard`` tables, ranking, HGN pairs and the static site
- ``spbench.api``, ``spbench.jobs``, ``spbench.cli``  the library API, the jobs on it, the command line

Shared at the root: ``version``, ``errors``, ``io``, ``config``, ``validation``, ``vocabulary``, ``wording``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from spbench.version import SCORES_SCHEMA_VERSION, __version__

__all__ = [
    "SCORES_SCHEMA_VERSION",
    "__version__",
    # spbench.api, loaded on first use
    "Aggregate",
    "Comparison",
    "DataConfig",
    "HgnConfig",
    "HgnResult",
    "LeaderboardConfig",
    "MergedRun",
    "Run",
    "RunConfig",
    "RunFolder",
    "ScoreConfig",
    "ScoreResult",
    "Validation",
    "aggregate",
    "analyse_hgn",
    "build_leaderboard",
    "compare_files",
    "compute_hgn_pairs",
    "evaluate",
    "load_leaderboard",
    "load_run",
    "make_submission",
    "merge_runs",
    "score_files",
    "score_run",
    "score_run_folder",
    "validate_submissions",
]

#: The names of :mod:`spbench.api` re-exported here.
_API = frozenset(__all__) - {"SCORES_SCHEMA_VERSION", "__version__"}

if TYPE_CHECKING:
    from spbench.api import (
        Aggregate,
        Comparison,
        DataConfig,
        HgnConfig,
        HgnResult,
        LeaderboardConfig,
        MergedRun,
        Run,
        RunConfig,
        RunFolder,
        ScoreConfig,
        ScoreResult,
        Validation,
        aggregate,
        analyse_hgn,
        build_leaderboard,
        compare_files,
        compute_hgn_pairs,
        evaluate,
        load_leaderboard,
        load_run,
        make_submission,
        merge_runs,
        score_files,
        score_run,
        score_run_folder,
        validate_submissions,
    )


def __getattr__(name: str) -> Any:
    # PEP 562: `import spbench` stays light (no pandas, matplotlib or the runner) until an API name is used
    if name in _API:
        return getattr(importlib.import_module("spbench.api"), name)
    raise AttributeError(f"module 'spbench' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
