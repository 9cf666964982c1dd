"""Atomic file writing and output-directory handling (the I/O shell).

Every result file goes through these helpers: data is written to a temporary
file in the target directory, flushed, then renamed over the target, so a
crash never leaves a half-written JSON, CSV or Parquet behind.
"""

from __future__ import annotations

import contextvars
import hashlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from spbench import wording
from spbench.errors import InvalidInputError, OutputExistsError

if TYPE_CHECKING:
    import pandas as pd  # only for the annotation: pandas is imported by whoever passes a frame


def current_umask() -> int:
    """The process's umask (read from /proc on Linux, so that it is never changed, even briefly)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # elsewhere: the classic read-and-restore
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode an ordinary ``open(path, "w")`` would give a new file (0o666 less the umask).

    ``mkstemp`` makes its files 0600 whatever the umask; result files are
    chmod-ed to this before they are renamed into place, so that a web server
    running as another user can read a built site.
    """
    return 0o666 & ~current_umask()


def dir_mode() -> int:
    """The mode ``mkdir`` would give a new folder (0o777 less the umask); ``mkdtemp`` gives 0700."""
    return 0o777 & ~current_umask()


#: The :class:`OutputRecord` that atomic writes report to (see :func:`recording`).
_RECORD: contextvars.ContextVar[OutputRecord | None] = contextvars.ContextVar("spbench_output_record", default=None)


class OutputRecord:
    """The files one command wrote below ``root``: relative path -> SHA-256 of the bytes written.

    Filled by every atomic write made inside :func:`recording`; an output
    folder's own record (``scores.json``'s ``files``) is how a later ``--force``
    knows what it may remove: by name and by content, never by modification
    time, so a file a person put or edited in the folder is never taken for
    an output.
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).resolve()
        self.files: dict[str, str] = {}

    def add(self, path: str | Path, digest: str) -> None:
        path = Path(path).resolve()
        if self.root in path.parents:
            self.files[path.relative_to(self.root).as_posix()] = digest


@contextmanager
def recording(root: str | Path) -> Iterator[OutputRecord]:
    """Record, by name and hash, every file written atomically below ``root`` within the block."""
    record = OutputRecord(root)
    token = _RECORD.set(record)
    try:
        yield record
    finally:
        _RECORD.reset(token)


@contextmanager
def atomic_path(target: str | Path, suffix: str | None = None, *, fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` on success.

    On any exception the temporary file is removed and ``target`` is untouched.
    The file gets the umask's mode (:func:`file_mode`) and, inside
    :func:`recording`, is recorded with its SHA-256.  ``fsync=False`` skips the
    flush to disk (still atomic for a process that is killed, not after a power
    loss): for small files rewritten often, such as a run's list of its files.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix or target.suffix + ".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        record = _RECORD.get()
        digest = hashlib.sha256() if record is not None else None
        with open(tmp_path, "rb+") as fh:
            if digest is not None:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    digest.update(block)
            if fsync:
                os.fsync(fh.fileno())
        os.chmod(tmp_path, file_mode())
        os.replace(tmp_path, target)
        if record is not None and digest is not None:
            record.add(target, digest.hexdigest())
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def make_temp_dir(parent: str | Path, prefix: str) -> Path:
    """A new empty folder in ``parent`` with the umask's mode (``mkdtemp`` would give 0700)."""
    path = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    os.chmod(path, dir_mode())
    return path


def write_text_atomic(target: str | Path, text: str, *, fsync: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``target`` atomically (``fsync``: see :func:`atomic_path`)."""
    with atomic_path(target, fsync=fsync) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(target)


def write_bytes_atomic(target: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
    return Path(target)


def _json_default(obj: object) -> object:
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot serialise {type(obj).__name__} to JSON")


def to_jsonable(obj: object) -> Any:
    """Recursively convert numpy scalars/arrays and replace NaN/Inf by None (the result is JSON-shaped:
    dicts, lists, str, int, float, bool and None, typed ``Any`` so callers index it freely).

    JSON has no NaN; an undefined ratio is stored as ``null`` and shown as
    "n/a" by the reports.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json_atomic(target: str | Path, data: object, *, indent: int = 2, fsync: bool = True) -> Path:
    """Write ``data`` as JSON (NaN → null) to ``target`` atomically (``fsync``: see :func:`atomic_path`)."""
    text = json.dumps(to_jsonable(data), indent=indent, default=_json_default, allow_nan=False)
    return write_text_atomic(target, text + "\n", fsync=fsync)


def write_table_atomic(target: str | Path, frame: pd.DataFrame) -> Path:
    """Write a pandas DataFrame as CSV or Parquet (by suffix) atomically."""
    target = Path(target)
    with atomic_path(target) as tmp:
        if target.suffix.lower() == ".parquet":
            frame.to_parquet(tmp, index=False)
        else:
            frame.to_csv(tmp, index=False)
    return target


def write_with(target: str | Path, writer: Callable[[Path], None]) -> Path:
    """Call ``writer(tmp_path)`` and atomically move the result onto ``target``
    (for figures and other formats written by third-party code)."""
    target = Path(target)
    with atomic_path(target) as tmp:
        writer(tmp)
    return target


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_mapping_file(path: str | Path, *, error: type[Exception], kind: str) -> Any:
    """Parse a small JSON or YAML file (by suffix); ``error`` is raised, naming the
    file and ``kind``, when it is missing or does not parse.  The parsed document is returned as is
    (``Any``: JSON or YAML of any shape; the caller checks it is the mapping it expects)."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {kind} file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: {kind} file is not UTF-8 text (byte {exc.start}: {exc.reason}); save it as UTF-8"
        ) from None
    except OSError as exc:
        raise error(f"{path}: cannot read {kind} file ({exc.strerror or exc})") from None
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            return yaml.safe_load(text)
        return json.loads(text)
    except Exception as exc:  # noqa: BLE001 -- parse errors of either format
        raise error(f"{path}: cannot parse {kind} ({exc})") from None


def check_writable_dir(path: str | Path, *, option: str | None = None, keep: bool = True) -> Path:
    """Prove a file can be written in folder ``path`` (created if needed); one-line error otherwise.

    Called before any work, so that a read-only or impossible output folder is
    reported at once, not after minutes of scoring.  With ``keep=False`` the
    folders it had to create are removed again (the check leaves no trace).  ``option``: how the
    messages name the folder (default: ``--out``, or ``out`` inside the library API: :mod:`spbench.wording`).
    """
    path = Path(path)
    option = wording.option("out") if option is None else option
    missing = []
    for parent in (path, *path.parents):
        if parent.exists() and not parent.is_dir():
            raise InvalidInputError(f"{option} {path}: {parent} is a file, not a folder; choose another {option}")
        if parent.exists():
            break
        missing.append(parent)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".spbench-write-check.", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise InvalidInputError(
            f"{option} {path}: cannot write there ({reason}); choose a folder you can write to"
        ) from None
    finally:
        if not keep:
            for folder in missing:  # deepest first
                try:
                    folder.rmdir()
                except OSError:
                    break
    return path


def prepare_output_dir(path: str | Path, *, force: bool = False, ignore: tuple[str, ...] = ()) -> Path:
    """Create ``path``; refuse a non-empty existing directory unless ``force``.

    A user's earlier results are never overwritten silently.  The folder is
    checked to be writable (:func:`check_writable_dir`) before it is returned.
    Entries named in ``ignore`` (a run's own lock file) do not make it non-empty.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputExistsError(f"{path}: exists and is not a directory; choose another {wording.option('out')}")
    if path.is_dir() and any(p.name not in ignore for p in path.iterdir()) and not force:
        raise OutputExistsError(
            f"{path}: output directory exists and is not empty; pass {wording.option('force')} to overwrite "
            f"its result files, or choose another {wording.option('out')}"
        )
    return check_writable_dir(path)


def swap_directory(new: Path, target: Path) -> None:
    """Move the finished folder ``new`` onto ``target`` (two renames on one file system).

    An existing ``target`` is renamed aside first and deleted only after
    ``new`` is in place; if the second rename fails, the old folder is put back.
    """
    new, target = Path(new), Path(target)
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
        old.rmdir()
        os.replace(target, old)
    try:
        os.replace(new, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
