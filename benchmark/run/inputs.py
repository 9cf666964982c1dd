"""The model's input files under names that say nothing (``OUT/.model-inputs``, :class:`OpaqueInputs`)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from contextlib import suppress
from pathlib import Path
from typing import Any

import numpy as np

from spbench.errors import OutputExistsError
from spbench.run.files import INPUTS_DIR, RunFiles


class OpaqueInputs:
    """Input files for the model process under names that say nothing: ``OUT/.model-inputs/q3f9a…png``.

    Real image paths name the object (``…/aerosol_can/gs1-aerosol_can-0002.png``),
    so the model never gets them: each file it may open is a fresh *copy* (bytes
    copied: never a hard link, whose inode would lead back to the source, nor the
    shared image cache's file, which a model could overwrite) under the name of the
    opaque id it is given.  ``visible`` is where the model sees this folder
    (``/inputs`` in the sandbox; the folder itself otherwise).
    Every name is listed in the run's ``files`` before the file is made, so
    :meth:`clear` (when the run ends, or when the next run starts after a
    killed one) removes this run's files only: a file a person put in the
    folder stays, and one in the way of a name the model needs is refused.
    """

    def __init__(self, out: Path, files: RunFiles | None = None, visible: str | Path | None = None) -> None:
        self.root = Path(out) / INPUTS_DIR
        self.visible = Path(visible) if visible is not None else self.root
        self.files = files if files is not None else RunFiles(out)
        self.copied = 0
        self._claimed: set[str] = set()

    def _check_root(self) -> None:
        if os.path.lexists(self.root) and (self.root.is_symlink() or not self.root.is_dir()):
            raise OutputExistsError(f"{self.root}: not a folder spbench made (a link or a file); move it away")

    def prepare(self) -> Path:
        """Make the (empty) folder, so that the sandbox can show it before the first file is in it."""
        self._check_root()
        self.root.mkdir(parents=True, exist_ok=True)
        return self.root

    def _claim(self, names: Sequence[str]) -> None:
        """List the file names ``names`` (of this folder) before they are made; refuse a file in the way."""
        new = [n for n in dict.fromkeys(names) if n not in self._claimed]
        if not new:
            return
        self._check_root()
        blocked = [n for n in new if os.path.lexists(self.root / n)]
        if blocked:
            raise OutputExistsError(
                f"{self.root / blocked[0]}: spbench did not write this file, and the model's input file of "
                f"that name goes there; move it out of {self.root}"
            )
        self.files.add(f"{INPUTS_DIR}/{n}" for n in new)
        self._claimed.update(new)

    def path(self, source: str, name: str) -> str:
        return self.paths([source], [name])[0]

    def paths(self, sources: Sequence[str], names: Sequence[str]) -> list[str]:
        """The paths the model opens for ``sources`` (``names`` + their suffixes), copied where not yet made."""
        files = [f"{name}{''.join(Path(source).suffixes[-1:]).lower()}" for source, name in zip(sources, names)]
        self._claim(files)
        targets = []
        for source, file in zip(sources, files):
            target = self.root / file
            if not target.exists():
                self.root.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(source, target)
                self.copied += 1
            targets.append(str(self.visible / file))
        return targets

    def copy_rows(self, images: np.ndarray, order: np.ndarray, file: str = "images.npy") -> str:
        """A fresh ``.npy`` of ``images[order]`` (row p = image of run position p) as ``file``; the path the
        model opens.  Written in blocks, so the whole array is never held twice in memory."""
        self._claim([file])
        target = self.root / file
        self.root.mkdir(parents=True, exist_ok=True)
        target.unlink(missing_ok=True)  # listed: this run's own
        copy = np.lib.format.open_memmap(target, mode="w+", dtype=images.dtype, shape=(len(order), *images.shape[1:]))
        step = max(1, (64 << 20) // max(1, int(np.prod(images.shape[1:])) * images.itemsize))
        for start in range(0, len(order), step):
            copy[start : start + step] = images[order[start : start + step]]
        copy.flush()
        del copy
        return str(self.visible / file)

    def info(self) -> dict[str, Any]:
        return {"image_paths": "opaque copies", "files_linked": 0, "files_copied": self.copied}

    def clear(self) -> None:
        """Remove the listed input files (this run's, or those of a run that was killed) and the folder if that
        empties it; whatever else is in it stays."""
        self.files.remove([n for n in self.files.files if n.startswith(f"{INPUTS_DIR}/")])
        self._claimed.clear()
        with suppress(OSError):
            self.root.rmdir()  # only if empty
