"""The installed layout of spbench as a folder of links, for tools that find packages by folder name.

The repository keeps the design's folders (``benchmark/``, ``baselines/``, ``leaderboard/``) and installs
them under the one import name ``spbench`` (``pyproject.toml``; ``tools/editable/_spbench_editable.py``).
Python follows that mapping; mypy and griffe (the docs' API pages) look for a folder named ``spbench``.
:func:`build_view` makes ``.view/spbench/`` (ignored by git): a link for each entry of ``benchmark/``, and
``baselines`` and ``leaderboard`` links inside it, so ``.view/spbench/scoring/metrics.py`` *is*
``benchmark/scoring/metrics.py``.

``python tools/package_view.py --mypy [ARGS]`` builds the view and type-checks it (``[tool.mypy]`` in
``pyproject.toml``; messages name the repository's paths).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VIEW = ROOT / ".view"
#: Folder of the repository → its path under ``spbench``.
LAYOUT = {"benchmark": "", "baselines": "baselines", "leaderboard": "leaderboard"}


def build_view(view: Path = VIEW) -> Path:
    """(Re)make ``view/spbench`` and return it."""
    package = view / "spbench"
    if package.exists() or package.is_symlink():
        shutil.rmtree(package)
    package.mkdir(parents=True)
    for entry in sorted((ROOT / "benchmark").iterdir()):
        if entry.name != "__pycache__":
            (package / entry.name).symlink_to(entry)
    for folder, inside in LAYOUT.items():
        if inside:
            (package / inside).symlink_to(ROOT / folder)
    return package


def repository_path(text: str, view: Path = VIEW) -> str:
    """``text`` with paths under the view written as the repository's (``.view/spbench/baselines/x.py``
    → ``baselines/x.py``)."""
    prefix = os.path.relpath(view / "spbench", Path.cwd()) + os.sep
    for folder, inside in sorted(LAYOUT.items(), key=lambda kv: -len(kv[1])):
        text = text.replace(prefix + (inside + os.sep if inside else ""), folder + os.sep)
    return text


def main(argv: list[str]) -> int:
    package = build_view()
    if argv[:1] != ["--mypy"]:
        print(package)
        return 0
    from mypy import api

    out, err, status = api.run([*argv[1:], os.path.relpath(package, Path.cwd())])
    sys.stdout.write(repository_path(out))
    sys.stderr.write(repository_path(err))
    return status


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
