"""The model's input files under names that say nothing (``OUT/.model-inputs``, :class:`OpaqueInputs`)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

#: Where the model process finds its input files, under names that say nothing (see :class:`OpaqueInputs`).
INPUTS_DIR = ".model-inputs"


class OpaqueInputs:
    """Input files for the model process under names that say nothing: ``OUT/.model-inputs/q000012.png``.

    Real image paths name the object (``…/aerosol_can/gs1-aerosol_can-0002.png``),
    so the model never gets them: each file it may open is hard-linked (or,
    across file systems, copied) to the name of the opaque id it is given.  The
    folder is removed when the run ends.
    """

    def __init__(self, out: Path) -> None:
        self.root = Path(out) / INPUTS_DIR
        self.linked = self.copied = 0

    def path(self, source: str, name: str) -> str:
        suffix = "".join(Path(source).suffixes[-1:]).lower()
        target = self.root / f"{name}{suffix}"
        if not target.exists():
            self.root.mkdir(parents=True, exist_ok=True)
            try:
                os.link(source, target)
                self.linked += 1
            except OSError:
                shutil.copyfile(source, target)
                self.copied += 1
        return str(target)

    def paths(self, sources: Sequence[str], names: Sequence[str]) -> list[str]:
        return [self.path(s, n) for s, n in zip(sources, names)]

    def info(self) -> dict:
        return {
            "image_paths": "opaque links" if not self.copied else "opaque copies",
            "files_linked": self.linked,
            "files_copied": self.copied,
        }

    def clear(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)
