"""What spbench wrote in a run folder (``OUT/.spbench-files.json``) and the ``--force`` that removes only that.

A run names every file before it creates it (:class:`RunFiles`): its
well-known files when the folder is prepared, each chunk file before it is
renamed into place (the temporary file it is written to, once per process),
each input file of the model before it is linked.  So a run that is stopped
or killed at any point leaves no file of its own unlisted, and a name listed
for a file that was never made costs nothing.  :func:`clear_run` (``--force``)
removes the listed files, and the folders that this leaves empty, and nothing
else: a file a person put in ``OUT``, ``OUT/chunks`` or ``OUT/.model-inputs``
stays, and :attr:`Cleared.note` says so in one line.  Nothing is ever
removed through a symbolic link: a listed name that is now a link loses the
link only, and a listed file below a folder that is now a link is not touched.

A folder an older spbench wrote has no list: then only its well-known names
(:func:`well_known_files`) are taken for spbench's.
"""

from __future__ import annotations

import json
import os
import re
import stat
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from spbench.io import write_json_atomic
from spbench.tables.predictions import PREDICTIONS_FILE

#: The list of the files spbench wrote in a run folder.
FILES_LIST = ".spbench-files.json"
#: Its ``format`` field.
FILES_FORMAT = "spbench-run-files/1"
#: Where a run's chunk files are.
CHUNK_DIR = "chunks"
#: Where the model process finds its input files, under names that say nothing (see ``OpaqueInputs``).
INPUTS_DIR = ".model-inputs"
#: The lock a run holds on its output directory for its whole lifetime (fcntl, see ``lock_output``).
LOCK_FILE = ".spbench.lock"
#: Files a run writes in its output directory.
#: The run's secret (the order and the ids the model sees are drawn from it; never in the model's view).
SECRET_FILE = ".spbench-secret"
RUN_FILES = ("plan.json", "model.json", PREDICTIONS_FILE, "truth.csv", "latency.json", "run.json", SECRET_FILE)

#: The names an older spbench (no list) gave its files in ``chunks/`` and ``.model-inputs/``.
_WELL_KNOWN = {
    CHUNK_DIR: re.compile(r"chunk-\d+(-\d+)?\.arrow|\.chunk-[\w.-]+\.tmp"),
    INPUTS_DIR: re.compile(r"[qvt][0-9a-f]{6,}(-depth)?(\.\w+)?|images\.npy"),
}
#: How many names the one-line note shows.
_NAMES_SHOWN = 5


def _safe(name: str) -> bool:
    """A relative path below the folder: no absolute path, no ``..``, not the list or the lock."""
    path = PurePosixPath(name)
    return (
        bool(name)
        and not path.is_absolute()
        and "\\" not in name
        and all(part not in ("", ".", "..") for part in name.split("/"))
        and name not in (FILES_LIST, LOCK_FILE)
    )


class RunFiles:
    """The files spbench wrote (or is about to write) in the run folder ``out``: relative POSIX paths.

    Kept in ``OUT/.spbench-files.json`` as ``{"format": "spbench-run-files/1",
    "files": [sorted paths]}``, rewritten atomically each time a name is
    added (without fsync, as the chunk files: a killed process never leaves a
    half-written list; after a power loss a damaged list reads as none).
    ``found`` says whether the folder had a readable list.  One run holds the
    folder's lock, so one object per run is the only writer.
    """

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self.path = self.out / FILES_LIST
        self.found, self.files = self._read()

    def _read(self) -> tuple[bool, set[str]]:
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False, set()
        if not isinstance(data, dict) or data.get("format") != FILES_FORMAT or not isinstance(data.get("files"), list):
            return False, set()
        return True, {name for name in data["files"] if isinstance(name, str) and _safe(name)}

    def name(self, path: str | Path) -> str:
        """The path ``path`` of a file in the folder (``out / ...``) as the list names it."""
        path = Path(path)
        try:
            return path.relative_to(self.out).as_posix()
        except ValueError:
            return path.resolve().relative_to(self.out.resolve()).as_posix()

    def add(self, names: Iterable[str]) -> None:
        """List ``names`` (relative to the folder, such as ``chunks/chunk-00000.arrow``) before the files are made."""
        new = {name for name in names if _safe(name)} - self.files
        if new:
            self.files |= new
            self._write()

    def add_paths(self, paths: Iterable[str | Path]) -> None:
        """List the files ``paths`` (``out / ...``) before they are made."""
        self.add(self.name(path) for path in paths)

    def remove(self, names: Iterable[str]) -> list[str]:
        """Delete the listed files ``names`` (never through a link) and the folders this empties; unlist them."""
        names = sorted(set(names) & self.files)
        removed = [n for n in names if _remove(self.out, n)]
        _remove_emptied(self.out, removed)
        if names:
            self.files -= set(names)
            self._write()
        return removed

    def prune(self) -> None:
        """Unlist the names of files that do not exist (a temporary file since renamed, a file never made)."""
        gone = {n for n in self.files if not os.path.lexists(self.out / n)}
        if gone:
            self.files -= gone
            self._write()

    def _write(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.path, {"format": FILES_FORMAT, "files": sorted(self.files)}, fsync=False)
        self.found = True


def _remove(out: Path, name: str) -> bool:
    """Unlink ``out/name`` if it is a file or a link, reached through real folders only."""
    parts = name.split("/")
    folder = out
    for part in parts[:-1]:
        folder = folder / part
        try:
            if not stat.S_ISDIR(os.lstat(folder).st_mode):
                return False  # a link (or a file) where spbench made a folder: never followed
        except OSError:
            return False
    target = folder / parts[-1]
    try:
        if stat.S_ISDIR(os.lstat(target).st_mode):
            return False  # a folder where spbench wrote a file: not its own
        os.unlink(target)  # a link is removed as a link
    except OSError:
        return False
    return True


def _remove_emptied(out: Path, removed: Iterable[str]) -> None:
    """Remove the folders (below ``out``) that held a removed file and are empty now, deepest first."""
    folders = {PurePosixPath(n).parents[k] for n in removed for k in range(len(PurePosixPath(n).parts) - 1)}
    for folder in sorted(folders, key=lambda f: len(f.parts), reverse=True):
        try:
            os.rmdir(out / folder)  # only an empty, real folder (rmdir never follows a link)
        except OSError:
            pass


def well_known_files(out: str | Path) -> list[str]:
    """The files of ``out`` that bear the names spbench gives its own (for a folder without a list).

    Regular files only (spbench never makes a link): :data:`RUN_FILES` at the
    top, chunk files and their temporary files in ``chunks/``, the model's
    opaque input files in ``.model-inputs/``.
    """
    out = Path(out)
    found = [n for n in RUN_FILES if _is_file(out / n)]
    for folder, pattern in _WELL_KNOWN.items():
        if not _is_dir(out / folder):
            continue
        with os.scandir(out / folder) as entries:
            found += [
                f"{folder}/{e.name}" for e in entries if pattern.fullmatch(e.name) and e.is_file(follow_symlinks=False)
            ]
    return sorted(found)


def _is_file(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _is_dir(path: Path) -> bool:
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def leftovers(out: str | Path) -> list[str]:
    """What is in the places a run writes, other than its lock and its list: files and links at the top
    of ``out`` and everything below ``chunks/`` and ``.model-inputs/`` (other folders are not looked at)."""
    out = Path(out)
    found: list[str] = []

    def walk(folder: Path, prefix: str) -> None:
        with os.scandir(folder) as entries:
            for entry in entries:
                if entry.is_dir(follow_symlinks=False):
                    walk(Path(entry.path), f"{prefix}{entry.name}/")
                else:
                    found.append(prefix + entry.name)

    if not _is_dir(out):
        return found
    with os.scandir(out) as entries:
        for entry in entries:
            if entry.name in (FILES_LIST, LOCK_FILE):
                continue
            if not entry.is_dir(follow_symlinks=False):
                found.append(entry.name)
            elif entry.name in (CHUNK_DIR, INPUTS_DIR):
                walk(Path(entry.path), f"{entry.name}/")
    return sorted(found)


@dataclass(frozen=True)
class Cleared:
    """What :func:`clear_run` removed and kept; ``older``: the folder had no list but spbench's well-known
    files (an older spbench wrote it), so only those were taken for spbench's."""

    removed: tuple[str, ...]
    kept: tuple[str, ...]
    older: bool = False

    @property
    def note(self) -> str | None:
        """The one line to tell the user (None: nothing to say)."""
        shown = ", ".join(self.kept[:_NAMES_SHOWN])
        if len(self.kept) > _NAMES_SHOWN:
            shown += f" and {len(self.kept) - _NAMES_SHOWN} more"
        count = f"{len(self.kept)} file{'s' if len(self.kept) != 1 else ''}"
        if not self.older:
            return f"kept {count} spbench did not write: {shown}" if self.kept else None
        older = f"no list of the files spbench wrote ({FILES_LIST}; an older spbench made this folder)"
        if not self.kept:
            return f"{older}: removed only its well-known files"
        return f"{older}: removed only its well-known files and kept {count}: {shown}"


def clear_run(out: str | Path, files: RunFiles) -> Cleared:
    """``--force``: remove what spbench wrote in ``out`` (the listed files, else the well-known ones), keep the rest.

    Folders left empty by that go too; the list is empty afterwards.  The lock,
    and everything that is not listed, are never touched.
    """
    out = Path(out)
    names = sorted(files.files) if files.found else well_known_files(out)
    older = not files.found and bool(names)
    removed = [name for name in names if _remove(out, name)]
    _remove_emptied(out, removed)
    files.files = set()
    files._write()
    return Cleared(removed=tuple(removed), kept=tuple(leftovers(out)), older=older)
