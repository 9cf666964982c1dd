"""The persistent pair cache: each HGN pair's numbers and figures as data, tied to its inputs and checked on read.

A leaderboard build recomputes every HGN pair from the two entries' published predictions (the HGN
analysis with its bootstrap: most of a second per pair) and draws its figures; the cache keeps what
came out, so that a rebuild analyses only the pairs whose inputs changed.  Like the re-score cache
(:mod:`spbench.submission.rescore_cache`), it may only ever save time:

- one JSON file per pair (``$SPBENCH_CACHE/pairs/<sha256 of the pair's name>.json``): numbers,
  strings and the figures' SVG text, nothing that a parser could run (no pickle);
- the file records the key it was written for (cache format, a digest of the code that computes and
  draws a pair, the two entries' names, per seed both predictions files' SHA-256 and split hashes and
  the edge seed's scoring options, the latency profile); a file for another key is a miss (then
  written again);
- it carries a SHA-256 over its own content; a file that does not parse, is larger than
  :data:`MAX_CACHE_BYTES`, does not match its digest or holds something other than a pair's fields
  is a miss with a warning naming it, and the pair is computed again;
- the entries' ``path``, ``declared_by`` and ``declared_calibrators`` are never cached: the caller
  takes them from the current submissions.

``SPBENCH_RESCORE_CACHE=0`` turns this cache off with the re-score cache.
"""

from __future__ import annotations

import hashlib
import json
import re
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from spbench.io import write_text_atomic
from spbench.leaderboard.pairs import DEFAULT_LATENCY, PAIRS_DIR, Pair
from spbench.submission import rescore_cache
from spbench.submission.checks import Submission
from spbench.submission.verify import _rescore_key
from spbench.tables.predictions import PREDICTIONS_FILE

#: Format of the cache's files (bump when a Pair's fields or the figures' layout change).
CACHE_FORMAT = "spbench-pair-cache/1"
#: A cache file larger than this is not read (a pair of 3 seeds and 7 figures is about 200 kB).
MAX_CACHE_BYTES = 64 * 1024 * 1024
#: A figure's stem becomes a file name of the site: letters, digits and underscores only.
_STEM = re.compile(r"[A-Za-z0-9_]{1,100}")

Figures = list[tuple[str, str]]


def cache_dir() -> Path | None:
    """``$SPBENCH_CACHE/pairs`` (beside the re-score cache's ``rescore``), or None when the re-score
    cache is off (``SPBENCH_RESCORE_CACHE=0``: every pair computed from scratch)."""
    folder = rescore_cache.cache_dir()
    return None if folder is None else folder.parent / "pairs"


def cache_file(edge: str, cloud: str) -> Path | None:
    """The one file of the pair ``edge`` + ``cloud`` (whatever its key), or None with the cache off."""
    folder = cache_dir()
    if folder is None:
        return None
    return folder / f"{hashlib.sha256(json.dumps([CACHE_FORMAT, edge, cloud]).encode()).hexdigest()}.json"


def pair_key(
    edge_sub: Submission,
    cloud_sub: Submission,
    *,
    code: str,
    sha256: Callable[[Path], str],
    latency: str = DEFAULT_LATENCY,
) -> dict[str, Any]:
    """What the pair ``edge_sub`` + ``cloud_sub`` is computed from (JSON-able): ``code`` a digest of the
    code that analyses and draws it, ``sha256(path)`` the SHA-256 of a predictions file (as read now)."""
    cloud_seeds = {s.name: s for s in cloud_sub.seeds}
    seeds = []
    for seed in sorted(edge_sub.seeds, key=lambda s: s.index):
        other = cloud_seeds[seed.name]
        seeds.append(
            {
                "seed": seed.name,
                "edge_predictions_sha256": sha256(Path(edge_sub.path) / seed.name / PREDICTIONS_FILE),
                "cloud_predictions_sha256": sha256(Path(cloud_sub.path) / other.name / PREDICTIONS_FILE),
                "edge_split_hash": seed.split_hash,
                "cloud_split_hash": other.split_hash,
                # the scoring options the edge seed is re-scored with (as the re-score cache's key)
                "options": _rescore_key("", seed.scores, str((seed.scores.get("vocabulary") or {}).get("name")))[1:],
            }
        )
        if seed.truth_file is not None:  # a custom split's published truth (frozen splits: their split hash)
            seeds[-1]["truth_sha256"] = sha256(seed.truth_file)
    key = {
        "format": CACHE_FORMAT,
        "code": code,
        "latency_profile": latency,
        "edge": edge_sub.name,
        "cloud": cloud_sub.name,
        "seeds": seeds,
    }
    plain: dict[str, Any] = json.loads(json.dumps(_plain(key)))  # as a file holds it (lists, not tuples)
    return plain


def _plain(obj: Any) -> Any:
    """``obj`` with numpy scalars and tuples as JSON's own types (NaN kept: a number must survive as it is)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


def content(pair: Pair, figures: Figures) -> dict[str, Any]:
    """The cached part of a computed pair, as JSON reads it back (what a cold build uses too, so a cold
    and a warm build draw their pages from the same values)."""
    data = {
        "edge": pair.edge,
        "cloud": pair.cloud,
        "seeds": pair.seeds,
        "latency": pair.latency,
        "split_hashes": list(pair.split_hashes),
        "figures": [[stem, svg] for stem, svg in figures],
    }
    plain: dict[str, Any] = json.loads(json.dumps(_plain(data), allow_nan=True))
    return plain


def _digest(key: dict[str, Any], data: Any) -> str:
    return hashlib.sha256(json.dumps([key, data], sort_keys=True, allow_nan=True).encode()).hexdigest()


def write(path: Path | None, key: dict[str, Any], data: dict[str, Any]) -> None:
    """Store ``data`` (from :func:`content`) for ``key`` under ``path`` (atomically; a read-only or full
    cache only costs time)."""
    if path is None:
        return
    document = {"format": CACHE_FORMAT, "key": key, "content": data, "sha256": _digest(key, data)}
    try:
        path.parent.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        path.parent.mkdir(exist_ok=True, mode=0o700)  # this user's only
        write_text_atomic(path, json.dumps(document, allow_nan=True, separators=(",", ":")), fsync=False)
    except OSError:
        pass


def _miss(path: Path, why: str) -> None:
    warnings.warn(f"{path}: pair cache entry ignored ({why}); computing the pair again", RuntimeWarning, stacklevel=3)


def _problem(key: dict[str, Any], data: Any) -> str | None:
    """Why ``data`` is not the content of the pair ``key`` describes, or None."""
    if not isinstance(data, dict) or set(data) != {"edge", "cloud", "seeds", "latency", "split_hashes", "figures"}:
        return "not a pair's fields"
    if data["edge"] != key["edge"] or data["cloud"] != key["cloud"]:
        return "written for another pair"
    seeds, hashes = data["seeds"], {s["seed"]: s["edge_split_hash"] for s in key["seeds"]}
    if not isinstance(seeds, dict) or set(seeds) != set(hashes):
        return "not the pair's seeds"
    if any(not isinstance(v, dict) or v.get("split_hash") != hashes[k] for k, v in seeds.items()):
        return "a seed's split hash is not the entry's"
    if data["split_hashes"] != [seeds[k]["split_hash"] for k in sorted(seeds)]:
        return "its split hashes are not its seeds'"
    if not isinstance(data["latency"], dict):
        return "its latency is not a mapping"
    figures = data["figures"]
    if not isinstance(figures, list) or not all(
        isinstance(f, list)
        and len(f) == 2
        and isinstance(f[0], str)
        and _STEM.fullmatch(f[0])
        and isinstance(f[1], str)
        and f[1].startswith("<svg")
        for f in figures
    ):
        return "its figures are not (name, SVG text)"
    return None


def read(path: Path | None, key: dict[str, Any]) -> dict[str, Any] | None:
    """The cached content of the pair ``key`` describes, or None: no file, a file written for another key
    (stale: the pair is computed and written again), or a file that fails a check (then with a warning)."""
    if path is None or not path.is_file():
        return None
    try:
        if path.stat().st_size > MAX_CACHE_BYTES:
            _miss(path, "larger than any pair")
            return None
        with path.open("rb") as fh:
            raw = fh.read(MAX_CACHE_BYTES + 1)
        if len(raw) > MAX_CACHE_BYTES:
            _miss(path, "larger than any pair")
            return None
        document = json.loads(raw.decode("utf-8"))
    except (OSError, ValueError, UnicodeDecodeError, RecursionError) as exc:
        _miss(path, f"unreadable: {exc}")
        return None
    if not isinstance(document, dict) or not str(document.get("format", "")).startswith("spbench-pair-cache/"):
        _miss(path, "not a file of the pair cache")
        return None
    if document.get("format") != CACHE_FORMAT or document.get("key") != key:
        return None  # stale: other predictions, options, splits or code (or another format); written again
    data = document.get("content")
    if document.get("sha256") != _digest(key, data):
        _miss(path, "its content does not match its digest")
        return None
    why = _problem(key, data)
    if why is not None:
        _miss(path, why)
        return None
    return data


def pair_of(data: dict[str, Any], edge_sub: Submission, declared: dict[str, Any] | None = None) -> tuple[Pair, Figures]:
    """(Pair, figures) from cached ``data``, with the parts that come from the current submissions: the
    pair's folder beside ``edge_sub`` (as :func:`spbench.leaderboard.pairs.analyse_pair` names it) and the
    :func:`spbench.leaderboard.pairs.declared_pairs` record ``declared``."""
    declared = declared or {}
    pair = Pair(
        edge=data["edge"],
        cloud=data["cloud"],
        seeds=data["seeds"],
        latency=data["latency"],
        path=Path(edge_sub.path).parent / PAIRS_DIR / f"{data['edge']}+{data['cloud']}",
        split_hashes=tuple(data["split_hashes"]),
        declared_by=tuple(declared.get("declared_by", ())),
        declared_calibrators=tuple(declared.get("calibrators", ())),
    )
    return pair, [(stem, svg) for stem, svg in data["figures"]]
