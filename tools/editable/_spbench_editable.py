"""The import hook of an editable install: ``spbench`` is this checkout's source folders.

The repository keeps the design's top-level folders, and an installed wheel lays them out under the
one import name ``spbench`` (``[tool.hatch.build.targets.wheel.sources]`` in ``pyproject.toml``):

=====================  ===============
import name            folder
=====================  ===============
``spbench``            ``benchmark/``
``spbench.baselines``  ``baselines/``
``spbench.leaderboard``  ``leaderboard/``
=====================  ===============

An editable install (``pip install -e .``) does the same with this finder, which a ``.pth`` file in
site-packages imports at start-up (``tools/hatch_build.py`` writes it).  It maps those three names and
nothing else, so the checkout's folder names (``benchmark``, ``baselines``, ``leaderboard``) never become
import names, and another distribution that uses them is not shadowed.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: Import name → source folder of this checkout.
PACKAGES = {
    "spbench": ROOT / "benchmark",
    "spbench.baselines": ROOT / "baselines",
    "spbench.leaderboard": ROOT / "leaderboard",
}


class SpbenchFinder:
    """A meta path finder for :data:`PACKAGES` (their submodules are found through their ``__path__``)."""

    @classmethod
    def find_spec(
        cls, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        folder = PACKAGES.get(fullname)
        if folder is None:
            return None
        return importlib.util.spec_from_file_location(
            fullname, folder / "__init__.py", submodule_search_locations=[str(folder)]
        )


def install() -> None:
    """Put the finder last on ``sys.meta_path`` (once): a ``spbench`` found on ``sys.path`` first (an unpacked
    wheel on ``PYTHONPATH``) wins, as with any installed package."""
    if not any(f is SpbenchFinder for f in sys.meta_path):
        sys.meta_path.append(SpbenchFinder)


install()
