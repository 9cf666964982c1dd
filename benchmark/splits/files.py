"""Frozen split files on disk: where they live (:func:`default_splits_dir`,
:func:`resolve_split_path`), the hash manifest (``MANIFEST.json``), and writing,
verifying and loading a split (:func:`save_split`, :func:`verify_split_file`,
:func:`load_split`, :func:`verify_manifest`).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path

from spbench.errors import InvalidInputError, SplitMismatchError
from spbench.io import atomic_path, file_sha256, write_text_atomic
from spbench.splits.model import Split, split_bytes, split_from_dict

MANIFEST_FORMAT = "spbench-split-manifest/1"
MANIFEST_NAME = "MANIFEST.json"


def default_splits_dir() -> Path:
    """The repository's ``splits/`` folder (override with ``$SPBENCH_SPLITS_DIR``).

    A checkout or editable install reads the repository's folder; an installed
    wheel carries a copy as ``spbench/_frozen_splits``.
    """
    env = os.environ.get("SPBENCH_SPLITS_DIR")
    if env:
        return Path(env)
    package = Path(__file__).resolve().parents[1]  # the package: benchmark/ in a checkout, spbench/ installed
    repo = package.parent / "splits"
    if repo.is_dir():
        return repo
    return package / "_frozen_splits"


def find_manifest(path: str | Path) -> Path | None:
    """The nearest ``MANIFEST.json`` in ``path``'s folder or one of its parents."""
    path = Path(path).resolve()
    for folder in [path.parent, *path.parent.parents]:
        candidate = folder / MANIFEST_NAME
        if candidate.is_file():
            return candidate
    return None


def read_manifest(manifest_path: str | Path) -> dict[str, str]:
    """Relative path (POSIX) → SHA-256 for every file a manifest lists."""
    manifest_path = Path(manifest_path)
    try:
        data = json.loads(manifest_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise SplitMismatchError(f"{manifest_path}: cannot read split manifest ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT or not isinstance(data.get("files"), dict):
        raise SplitMismatchError(
            f'{manifest_path}: not a split manifest (expected "format": {MANIFEST_FORMAT!r} and a "files" mapping)'
        )
    return {str(k): str(v) for k, v in data["files"].items()}


def write_manifest(manifest_path: str | Path, files: Mapping[str, str]) -> Path:
    """Write a manifest (sorted, canonical) atomically."""
    data = {"format": MANIFEST_FORMAT, "files": dict(sorted(files.items()))}
    text = json.dumps(data, sort_keys=True, indent=1, separators=(",", ": ")) + "\n"
    return write_text_atomic(manifest_path, text)


def _relative_key(path: Path, manifest_path: Path) -> str:
    return path.resolve().relative_to(manifest_path.resolve().parent).as_posix()


def save_split(split: Split, path: str | Path, *, manifest: str | Path | None = None) -> tuple[Path, str]:
    """Write ``split`` canonically to ``path`` and record its hash in a manifest.

    The manifest is ``manifest`` if given, else the nearest existing
    ``MANIFEST.json`` above ``path``, else a new one beside ``path``.  Returns
    ``(path, sha256)``.  The split is written first; should writing the
    manifest fail, loading reports the missing entry rather than a wrong one.
    """
    path = Path(path)
    manifest_path = Path(manifest) if manifest else (find_manifest(path) or path.parent / MANIFEST_NAME)
    payload = split_bytes(split)
    digest = hashlib.sha256(payload).hexdigest()
    files = read_manifest(manifest_path) if manifest_path.is_file() else {}
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        key = _relative_key(path, manifest_path)
    except ValueError:
        raise InvalidInputError(
            f"{path}: lies outside the folder of manifest {manifest_path}; save it below that folder"
        ) from None
    with atomic_path(path) as tmp:
        tmp.write_bytes(payload)
    files[key] = digest
    write_manifest(manifest_path, files)
    return path, digest


def resolve_split_path(path_or_name: str | Path, *, splits_dir: str | Path | None = None) -> Path:
    """A split file path, or a name relative to the splits folder
    (``graspsynth-v1/small/seed0`` → ``splits/graspsynth-v1/small/seed0.json``)."""
    candidate = Path(path_or_name)
    if candidate.is_file():
        return candidate
    root = Path(splits_dir) if splits_dir else default_splits_dir()
    for option in (root / candidate, root / f"{path_or_name}.json"):
        if option.is_file():
            return option
    raise SplitMismatchError(
        f"split {str(path_or_name)!r}: no such file, nor {root / f'{path_or_name}.json'}; "
        "run `spbench splits show` on a file, or list the folder"
    )


def verify_split_file(path: str | Path, *, manifest: str | Path | None = None) -> str:
    """Check one split file against its manifest; return its SHA-256.

    Raises SplitMismatchError naming the file when there is no manifest, the
    manifest has no entry for it, or the hashes differ.
    """
    path = Path(path)
    manifest_path = Path(manifest) if manifest else find_manifest(path)
    if manifest_path is None or not manifest_path.is_file():
        raise SplitMismatchError(
            f"{path}: no {MANIFEST_NAME} found beside it or in a parent folder; a frozen split must be "
            "recorded in a manifest (write it with `spbench splits make`)"
        )
    files = read_manifest(manifest_path)
    try:
        key = _relative_key(path, manifest_path)
    except ValueError:
        key = path.name
    if key not in files:
        raise SplitMismatchError(
            f"{path}: not listed in {manifest_path}; only splits recorded in the manifest can be loaded "
            "(write it with `spbench splits make`)"
        )
    digest = file_sha256(path)
    if digest != files[key]:
        raise SplitMismatchError(
            f"{path}: SHA-256 {digest[:12]}… does not match {files[key][:12]}… recorded in "
            f"{manifest_path}; the file was changed after it was frozen. Restore it (git checkout) "
            "or make a new split under a new name"
        )
    return digest


def load_split(
    path_or_name: str | Path,
    *,
    splits_dir: str | Path | None = None,
    manifest: str | Path | None = None,
) -> Split:
    """Load a frozen split after verifying its hash against the manifest.

    A mismatch or a missing manifest entry is a SplitMismatchError naming the file.
    """
    path = resolve_split_path(path_or_name, splits_dir=splits_dir)
    verify_split_file(path, manifest=manifest)
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SplitMismatchError(f"{path}: not valid JSON ({exc})") from None
    split = split_from_dict(data, source=str(path))
    if split_bytes(split) != path.read_bytes():
        raise SplitMismatchError(
            f"{path}: not in canonical form (its hash would differ from the split it describes); "
            "rewrite it with `spbench splits make`"
        )
    return split


def verify_manifest(splits_dir: str | Path | None = None) -> tuple[dict[str, str], list[str]]:
    """Verify every file under a splits folder against its ``MANIFEST.json``.

    Returns ``(ok, problems)``: ``ok`` maps relative paths to their verified
    hashes; ``problems`` has one line per missing file, changed file, or
    ``*.json`` split file that the manifest does not list.
    """
    root = Path(splits_dir) if splits_dir else default_splits_dir()
    manifest_path = root / MANIFEST_NAME
    if not manifest_path.is_file():
        return {}, [f"{root}: no {MANIFEST_NAME}; nothing can be verified"]
    files = read_manifest(manifest_path)
    ok: dict[str, str] = {}
    problems: list[str] = []
    for key, expected in sorted(files.items()):
        target = root / key
        if not target.is_file():
            problems.append(f"{target}: listed in {manifest_path} but missing")
            continue
        digest = file_sha256(target)
        if digest != expected:
            problems.append(
                f"{target}: SHA-256 {digest[:12]}… does not match {expected[:12]}… recorded in {manifest_path}"
            )
        else:
            ok[key] = digest
    for target in sorted(root.rglob("*.json")):
        key = target.relative_to(root).as_posix()
        if target.name != MANIFEST_NAME and key not in files:
            problems.append(f"{target}: split file not listed in {manifest_path}")
    return ok, problems
