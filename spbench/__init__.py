"""spbench under its own name: ``import spbench as sp`` is the library API of :mod:`benchmark`.

The distribution installs the source folders ``benchmark``, ``baselines`` and
``leaderboard`` as top-level packages (plugin specs such as
``baselines.colour_histogram:ColourHistogram`` are recorded in every committed
run.json and submission, so those names stay).  They are generic names that
other distributions use too; this package is the one distinctive name.  It
re-exports :data:`benchmark.__all__` and checks that the ``benchmark`` it finds
is spbench's, so a clash with another ``benchmark`` package is an error that
says what to do, not a confusing ``AttributeError`` later.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import benchmark as _core

#: Set in :mod:`benchmark` itself; another distribution's ``benchmark`` package lacks it.
_MARKER = "__distribution__"

if getattr(_core, _MARKER, None) != "spbench":
    raise ImportError(
        f"the 'benchmark' package imported from {getattr(_core, '__file__', '?')} is not spbench's: another "
        "distribution installed a top-level 'benchmark' package over it (or before it on sys.path). "
        "Uninstall that distribution (pip show -f <name>) or use a separate virtual environment, then reinstall "
        "spbench: python -m pip install --force-reinstall --no-deps spbench"
    )

__version__ = _core.__version__
__all__ = [
    "SCORES_SCHEMA_VERSION",
    "__version__",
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
]  # benchmark.__all__, spelled out for the linters (a test keeps the two equal)

if TYPE_CHECKING:
    from benchmark import (
        SCORES_SCHEMA_VERSION,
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
    # PEP 562, like benchmark itself: the API modules load on first use, so `import spbench` stays light
    if name in _core.__all__:
        return getattr(_core, name)
    raise AttributeError(f"module 'spbench' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
