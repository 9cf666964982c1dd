"""mkdocs hook: the API pages read the package from ``.view/spbench`` (``tools/package_view.py``)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from package_view import build_view  # noqa: E402 (a sibling file, not an installed module)


def on_startup(**_: Any) -> None:
    build_view()
