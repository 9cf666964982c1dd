"""How an error names an option: the ``spbench`` command's flags, or the library API's keywords.

One error class, two audiences.  ``spbench score P --out DIR`` run twice must say "pass --force";
``sp.score_files(P, out=DIR)`` run twice (a notebook cell run again) must say "pass overwrite=True".
A message names an option through :func:`option` (``option("force")``), which answers in the wording
of the front door the user came through:

- the command line enters :func:`speaking` ``("cli")`` for the whole command (``spbench.cli``);
- each function of the library API (:mod:`spbench.api`, ``spbench.*``) enters ``speaking("python")``
  (:func:`python_wording`);
- the outermost one wins, so the command's calls into the API keep the flags; a building block
  called directly (``spbench.run.evaluate``, ``spbench.leaderboard.build.build_site``: keyword ``force``,
  not the API's ``overwrite``) keeps the flags' wording, as before.

The choice lives in a :class:`contextvars.ContextVar`: per thread and per asyncio task, so a
notebook's API call and a command run in another thread do not see each other's.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Literal, ParamSpec, TypeVar

__all__ = ["OPTIONS", "Audience", "audience", "option", "python_wording", "speaking"]

Audience = Literal["cli", "python"]

#: option -> (the command line's words, the library API's words).
OPTIONS: dict[str, tuple[str, str]] = {
    "force": ("--force", "overwrite=True"),
    "out": ("--out", "out"),
    "timeout": ("--timeout", "RunConfig(timeout=...)"),
    "load_timeout": ("--load-timeout", "RunConfig(load_timeout=...)"),
    "fit_timeout": ("--fit-timeout", "RunConfig(fit_timeout=...)"),
    "no_fit": ("--no-fit", "RunConfig(fit=False)"),
    "batch_size": ("--batch-size", "RunConfig(batch_size=...)"),
    "latency": ("--latency", "latency"),
    "latency_profile": ("--latency PROFILE.yaml", "latency=PROFILE.yaml"),
    "latency_paper": ("--latency paper", 'latency="paper"'),
    "cloud": ("--cloud CLOUD_PREDICTIONS", "cloud (the cloud model's predictions)"),
    "truth": ("--truth FILE", "truth=FILE"),
    "dataset": ("--dataset NAME --split SPLIT", "dataset=NAME, split=SPLIT"),
    "dataset_example": ("--dataset graspsynth-v1 --split seed0", 'dataset="graspsynth-v1", split="seed0"'),
    "exclude_invalid": ("--exclude-invalid", "LeaderboardConfig(exclude_invalid=True)"),
}

_AUDIENCE: ContextVar[Audience | None] = ContextVar("spbench_audience", default=None)

P = ParamSpec("P")
R = TypeVar("R")


def audience() -> Audience:
    """Whose words messages use now: ``"python"`` inside an API call, else ``"cli"``."""
    return _AUDIENCE.get() or "cli"


def option(name: str) -> str:
    """The words for option ``name`` (a key of :data:`OPTIONS`) in the current :func:`audience`."""
    flag, keyword = OPTIONS[name]
    return keyword if audience() == "python" else flag


@contextmanager
def speaking(who: Audience) -> Iterator[None]:
    """Messages raised inside use ``who``'s words, unless an outer front door already chose."""
    if who not in ("cli", "python"):
        raise ValueError(f"speaking({who!r}): expected 'cli' or 'python'")
    if _AUDIENCE.get() is not None:
        yield
        return
    token = _AUDIENCE.set(who)
    try:
        yield
    finally:
        _AUDIENCE.reset(token)


def python_wording(fn: Callable[P, R]) -> Callable[P, R]:
    """Decorate a library API function: its errors name keywords (``overwrite=True``), not flags."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with speaking("python"):
            return fn(*args, **kwargs)

    return wrapper
