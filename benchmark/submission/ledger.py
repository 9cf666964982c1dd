"""The maintainer's ledger of reproductions: the only source of the "reproduced" tier.

``spbench leaderboard reproduce NAME`` runs an entry's plugin again on its frozen splits and
records the outcome here, in one JSON file that lives with the leaderboard (by default
``leaderboard/reproductions.json`` of the repository, beside the site builder), never in a
submission folder.  Each record is keyed by the entry's *content hash*
(:func:`content_hash`): the SHA-256 over what reproduction checked (each seed's predictions
and run record, and the plugin files the entry ships).  An entry whose content changed since
is "self-reported" again; a ``reproduced.json`` inside a submission folder is ignored.

A record says whether the reproduction ran sandboxed (``"sandboxed"``); one that did not, or that does not
say (made before the sandbox existed), grants no tier.  A record made with ``--sealed`` holds the sealed
tier's numbers under ``"sealed"`` (:func:`sealed_result`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from spbench.errors import InvalidSubmissionError
from spbench.io import file_sha256, write_json_atomic

#: The leaderboard entries this toolkit ships (``submissions/<name>/``, made by the maintainers from the
#: bundled plugins of ``baselines/``): the only ones the site labels "bundled baseline", with a link to
#: their code.  An entry's ``authors`` cannot claim it.  A test checks the list against submissions/.
BUNDLED_ENTRIES = frozenset(
    {
        "uniform",
        "colour-histogram",
        "efficientnet-lite0-probe",
        "attribute-bottleneck",
        "label-semantics",
        "grasp-yolo",
        "grasp-yolo-plus",
        "grasp-vit",
        "grasp-vit-plus",
        "grasp-clip",
        "grasp-clip-plus",
        "grasp-effnet",
        "grasp-effnet-plus",
    }
)


def _leaderboard_folder() -> str:
    spec = importlib.util.find_spec("spbench.leaderboard")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("spbench.leaderboard is not installed: reinstall spbench (python -m pip install -e .)")
    return list(spec.submodule_search_locations)[0]


LEDGER_FORMAT = "spbench-reproductions/1"
LEDGER_FILE = "reproductions.json"
#: The repository's ledger: leaderboard/reproductions.json beside the site builder (the folder of
#: ``spbench.leaderboard``, found without importing it: the leaderboard is a later stage).
DEFAULT_LEDGER = Path(_leaderboard_folder()) / LEDGER_FILE
#: Seed files whose bytes reproduction depends on (scores.json is re-scored from the predictions anyway).
_HASHED_SEED_FILES = ("predictions.parquet", "run.json")
#: A ledger larger than this is not read (one record is about 1 kB).
MAX_LEDGER_BYTES = 16 * 1024 * 1024


def content_hash(folder: Path) -> str:
    """SHA-256 over a submission's name, each ``seedN/`` predictions and run record, and every file under
    ``plugin/`` (relative path and bytes' SHA-256): what a reproduction checked."""
    folder = Path(folder)
    parts: list[list[str]] = [["name", folder.name]]
    seeds = folder.iterdir() if folder.is_dir() else ()
    for seed in sorted(p for p in seeds if p.is_dir() and p.name.startswith("seed")):
        for name in _HASHED_SEED_FILES:
            path = seed / name
            if path.is_file() and not path.is_symlink():
                parts.append([f"{seed.name}/{name}", file_sha256(path)])
    plugin = folder / "plugin"
    if plugin.is_dir():
        for path in sorted(p for p in plugin.rglob("*") if p.is_file() and not p.is_symlink()):
            parts.append([path.relative_to(folder).as_posix(), file_sha256(path)])
    return hashlib.sha256(json.dumps(parts).encode()).hexdigest()


def read_ledger(path: Path | None = None) -> dict[str, Any]:
    """The ledger's records (content hash -> record); empty when there is no ledger file."""
    path = DEFAULT_LEDGER if path is None else Path(path)
    if not path.is_file():
        return {}
    if path.is_symlink() or path.stat().st_size > MAX_LEDGER_BYTES:
        raise InvalidSubmissionError(f"{path}: not a plain ledger file of at most {MAX_LEDGER_BYTES} bytes")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InvalidSubmissionError(f"{path}: the reproduction ledger is not valid JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != LEDGER_FORMAT or not isinstance(data.get("entries"), dict):
        raise InvalidSubmissionError(f"{path}: not a {LEDGER_FORMAT} ledger (a 'format' and an 'entries' object)")
    return dict(data["entries"])


def record_reproduction(folder: Path, record: dict[str, Any], path: Path | None = None) -> tuple[Path, str]:
    """Add ``record`` (what :func:`spbench.submission.reproduce.reproduce_submission` found) to the ledger under the
    submission's content hash, atomically; returns (ledger path, content hash)."""
    path = DEFAULT_LEDGER if path is None else Path(path)
    entries = read_ledger(path)
    key = content_hash(folder)
    old = entries.get(key)
    if "sealed" not in record and isinstance(old, dict) and isinstance(old.get("sealed"), dict):
        record = {**record, "sealed": old["sealed"]}  # a reproduction without --sealed keeps the sealed result
    entries[key] = {**record, "content_sha256": key}
    ordered = dict(sorted(entries.items(), key=lambda kv: (str(kv[1].get("name")), str(kv[1].get("date")), kv[0])))
    write_json_atomic(path, {"format": LEDGER_FORMAT, "entries": ordered})
    return path, key


def record_for(folder: Path, seeds: list[Any], ledger: Path | dict[str, Any] | None = None) -> dict[str, Any] | None:
    """The ledger's record for this content whose seeds are exactly these seeds' current predictions."""
    entries = ledger if isinstance(ledger, dict) else read_ledger(ledger)
    record = entries.get(content_hash(folder)) if seeds and entries else None
    if not isinstance(record, dict):
        return None
    checked = record.get("seeds") or {}
    for seed in seeds:
        entry = checked.get(seed.name) or {}
        if entry.get("predictions_sha256") != seed.predictions_sha256:
            return None
    return record


def status(folder: Path, seeds: Iterable[Any], ledger: Path | dict[str, Any] | None = None) -> str:
    """ "reproduced" when the ledger holds a passing record of a sandboxed run (``"sandboxed": true``) for this
    content, naming exactly these seeds with their current predictions, else "self-reported"."""
    seeds = list(seeds)
    record = record_for(folder, seeds, ledger)
    if record is None or record.get("reproduced") is not True or record.get("sandboxed") is not True:
        return "self-reported"
    checked = record.get("seeds") or {}
    if not all((checked.get(seed.name) or {}).get("reproduced") for seed in seeds):
        return "self-reported"
    return "reproduced"


def sealed_result(
    folder: Path, seeds: Iterable[Any], ledger: Path | dict[str, Any] | None = None
) -> dict[str, Any] | None:
    """The sealed tier's numbers of this content's record (``record["sealed"]``: ``frozen_sp``, ``sealed_sp``,
    ``difference``, ``flag``, per seed under ``seeds``), with the record's ``sandboxed`` and ``reproduced``;
    None when the ledger has no sealed record for exactly these seeds' current predictions."""
    seeds = list(seeds)
    entries = ledger if isinstance(ledger, dict) else read_ledger(ledger)
    record = record_for(folder, seeds, entries)
    sealed = record.get("sealed") if record is not None else None
    if record is None or not isinstance(sealed, dict):
        return None
    return {
        **sealed,
        "sandboxed": record.get("sandboxed") is True,
        "reproduced": status(folder, seeds, entries) == "reproduced",
    }
