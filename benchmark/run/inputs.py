"""The model's input files under names that say nothing (``OUT/.model-inputs``, :class:`OpaqueInputs`)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from spbench.errors import OutputExistsError
from spbench.run.files import INPUTS_DIR, RunFiles


class OpaqueInputs:
    """Input files for the model process under names that say nothing: ``OUT/.model-inputs/q000012.png``.

    Real image paths name the object (``…/aerosol_can/gs1-aerosol_can-0002.png``),
    so the model never gets them: each file it may open is hard-linked (or,
    across file systems, copied) to the name of the opaque id it is given.
    Every name is listed in the run's ``files`` before the file is made, so
    :meth:`clear` (when the run ends, or when the next run starts after a
    killed one) removes this run's files only: a file a person put in the
    folder stays, and one in the way of a name the model needs is refused.
    """

    def __init__(self, out: Path, files: RunFiles | None = None) -> None:
        self.root = Path(out) / INPUTS_DIR
        self.files = files if files is not None else RunFiles(out)
        self.linked = self.copied = 0
        self._claimed: set[str] = set()

    def _claim(self, names: Sequence[str]) -> None:
        """List the file names ``names`` (of this folder) before they are made; refuse a file in the way."""
        new = [n for n in dict.fromkeys(names) if n not in self._claimed]
        if not new:
            return
        if os.path.lexists(self.root) and (self.root.is_symlink() or not self.root.is_dir()):
            raise OutputExistsError(f"{self.root}: not a folder spbench made (a link or a file); move it away")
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
        """The opaque paths of ``sources`` (``names`` + their suffixes), linked or copied where not yet made."""
        files = [f"{name}{''.join(Path(source).suffixes[-1:]).lower()}" for source, name in zip(sources, names)]
        self._claim(files)
        targets = []
        for source, file in zip(sources, files):
            target = self.root / file
            if not target.exists():
                self.root.mkdir(parents=True, exist_ok=True)
                try:
                    os.link(source, target)
                    self.linked += 1
                except OSError:
                    shutil.copyfile(source, target)
                    self.copied += 1
            targets.append(str(target))
        return targets

    def link(self, source: str | Path, file: str) -> Path:
        """Hard-link ``source`` as ``file`` in this folder (OSError where it cannot: another file system)."""
        self._claim([file])
        target = self.root / file
        self.root.mkdir(parents=True, exist_ok=True)
        target.unlink(missing_ok=True)  # listed: this run's own
        os.link(source, target)
        return target

    def info(self) -> dict:
        return {
            "image_paths": "opaque links" if not self.copied else "opaque copies",
            "files_linked": self.linked,
            "files_copied": self.copied,
        }

    def clear(self) -> None:
        """Remove the listed input files (this run's, or those of a run that was killed) and the folder if that
        empties it; whatever else is in it stays."""
        self.files.remove([n for n in self.files.files if n.startswith(f"{INPUTS_DIR}/")])
        self._claimed.clear()
