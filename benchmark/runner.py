"""Compatibility module: ``benchmark.runner`` was split into the package :mod:`benchmark.run` (issue 12).

It re-exports the public names it had, from their new homes: the runner itself from
:mod:`benchmark.run` (plan, model process, chunks, validation, provenance, evaluate, merge),
``load_images`` / ``load_depths`` from :mod:`benchmark.image_cache`, ``check_spec`` from
:mod:`benchmark.registry` and ``PluginTimeoutError`` / ``PluginCrashError`` from
:mod:`benchmark.errors`.  Nothing in spbench imports it; new code should import from those
modules.  A monkeypatch of a name here patches only this alias, not the code that uses it.
"""

from __future__ import annotations

from benchmark import run as _run
from benchmark.image_cache import load_depths, load_images
from benchmark.registry import check_spec
from benchmark.run import *  # noqa: F403 (the public names of benchmark.run, listed in its __all__)

__all__ = [*_run.__all__, "check_spec", "load_depths", "load_images"]
