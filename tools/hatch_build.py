"""Hatchling build hook: an editable install maps ``spbench`` onto this checkout's folders.

hatchling cannot make an editable install when ``sources`` renames a folder (``benchmark`` →
``spbench``).  For ``pip install -e .`` this hook adds one line, ``import _spbench_editable``, in a
``.pth`` file; ``dev-mode-dirs`` puts ``tools/editable/`` (which holds only that module) on ``sys.path``,
and the module installs the finder of :mod:`_spbench_editable`.  A regular wheel is not touched.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface


class EditableFinderHook(BuildHookInterface):  # type: ignore[type-arg]
    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if self.target_name != "wheel" or version != "editable":
            return
        folder = tempfile.mkdtemp(prefix="spbench-editable-")
        pth = os.path.join(folder, "_spbench_editable.pth")
        with open(pth, "w", encoding="utf-8") as f:
            f.write("import _spbench_editable\n")
        build_data["force_include_editable"][pth] = "_spbench_editable.pth"
