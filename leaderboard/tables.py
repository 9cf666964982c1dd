"""Leaderboard tables from validated submissions (pure: no I/O).

Rules (docs/protocol.md §2, §8):

- **Never mix splits.**  A *main* table holds the entries scored on exactly
  the same set of split hashes (same dataset, size, dataset version,
  vocabulary and seeds); a *per-seed* table holds the entries scored on one
  split hash.  Two submissions on different sizes land in different tables.
- **Per seed and over seeds.**  A per-seed table shows the seed's numbers and
  95 % bootstrap intervals; a main table shows the mean over seeds ± the
  sample standard deviation (ddof=1, n/a for one seed) and, as its interval,
  the mean of the per-seed interval bounds (with one seed: that seed's
  interval).  Averaging the bounds ignores that seeds are independent, so it
  is wider than an interval of the mean would be: a conservative choice that
  shows more ties, never fewer.
- **Paired ranks** (docs/protocol.md §8, v1.1).  Where every entry of a table has
  published predictions on frozen splits, entry A ranks above B only when the
  paired bootstrap interval of A − B (same resampled object types for both,
  per split seed, then averaged over the seeds; :mod:`spbench.leaderboard.paired`) lies
  above 0: rank = 1 + the number of entries that beat it so
  (:func:`paired_ranks`); each entry also shows its paired difference to the
  table's leader.  Otherwise the table falls back to the rule below, labelled.
- **Ties, not a strict order.**  On semantic-projection accuracy, an entry's
  rank is 1 + the number of entries whose interval lies entirely above its
  own (``low_j > high_i``).  Entries whose intervals overlap are not
  distinguished, so they share a rank; an entry is ranked below another only
  when the two intervals are disjoint.  Rows are listed by rank, then by the
  estimate.  This is the rule of :func:`rank_with_ties`; it needs no chaining
  (ranks do not depend on which entries lie in between).
- **Chance** (1/K) is part of every table, and an entry whose SP interval
  reaches down to chance — the higher of 1/K and the train split's majority
  class on unseen types (:func:`chance_lines`) — is flagged as not above chance.
- Entries whose model reads depth (not part of the protocol's image + focus
  point input) are marked.

Accuracies and ECE are fractions here; the site shows them in percent.

The rules are stated here once for the three modules that apply them: :mod:`spbench.leaderboard.values`
(where each number lives in scores.json, a seed's and the seeds' values), :mod:`spbench.leaderboard.ranking` (the
ranking rules) and this module (entries, tables, leaderboard.json), which applies the other two.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from spbench.leaderboard.paired import sp_replicates
from spbench.leaderboard.ranking import (
    RANK_CUSTOM,
    RANK_INTERVALS,
    RANK_METRIC,
    RANK_PAIRED,
    RANK_UNPAIRED,
    RANKING_RULE,
    leader_differences,
    paired_ranks,
    rank_with_ties,
)
from spbench.leaderboard.values import (
    Value,
    _get,
    _num,
    best_calibrator,
    mean_values,
    seed_values,
)
from spbench.submission.checks import SeedScores, Submission
from spbench.submission.ledger import BUNDLED_ENTRIES, read_ledger
from spbench.submission.verify import reproduction_status

#: The public names (the numbers are spbench.leaderboard.values', the ranking rules spbench.leaderboard.ranking's).
__all__ = [
    "Entry",
    "Table",
    "pretraining_kind",
    "build_tables",
    "seed_table",
    "table_records",
    "leaderboard_document",
]


#: What separates tables: (dataset, size, dataset version, vocabulary name, its grasp types).
_Context = tuple[Any, ...]
#: One table member: a submission and the seeds it shows there.
_Member = tuple[Submission, Sequence[SeedScores]]


@dataclass(frozen=True)
class Entry:
    """One row of a table: a submission's metadata and its numbers on the table's seeds."""

    name: str
    version: str
    roles: tuple[str, ...]
    parameters: int
    uses_focus_point: bool
    uses_depth: bool
    latency_source: str
    seeds: tuple[str, ...]
    values: dict[str, Value] = field(default_factory=dict)  # metric key -> Value
    #: the calibrator with the lowest mean unseen ECE (an oracle choice: picked on unseen data)
    best_calibrator: str | None = None
    best_calibrator_ece_unseen: Value | None = None
    #: median batch-1 latency (ms) from latency.json, mean over seeds; NaN when not measured
    latency_median_ms: float = float("nan")
    rank: int | None = None
    above_chance: bool | None = None
    #: every seed's scores were recomputed from its predictions and the frozen split
    rescored: bool = False
    #: all parameters (frozen backbone included); None when the submission does not say (then = parameters)
    total_parameters: int | None = None
    backbone: str | None = None
    #: what the backbone was pretrained on ('none': trained from scratch); None when not declared
    pretraining: str | None = None
    #: "reproduced" (the maintainer ran the plugin again and got these predictions) or "self-reported"
    reproduction: str = "self-reported"
    #: scored on a dataset without gaze (scores.json ``focus: none``): the focus was the image centre
    no_gaze: bool = False
    #: paired bootstrap difference of SP accuracy to the table's leader (None without paired ranks)
    leader_difference: Value | None = None
    #: where the latency was measured: CPU (or GPU) model and threads, from latency.json
    latency_hardware: str = ""
    #: a baseline bundled with spbench (:data:`spbench.submission.ledger.BUNDLED_ENTRIES`, never ``authors``)
    bundled: bool = False

    @property
    def gap(self) -> Value:
        return self.values["gap"]


@dataclass(frozen=True)
class Table:
    """Entries that may be compared: one dataset, size, version, vocabulary and set of splits."""

    id: str
    kind: str  # "main" (mean over the seeds) or "seed" (one split)
    title: str
    dataset: str | None
    size: str | None
    dataset_version: str | None
    vocabulary: str
    n_classes: int
    seeds: tuple[str, ...]
    split_hashes: tuple[str, ...]
    frozen_splits: tuple[str | None, ...]
    custom: bool
    chance: float
    entries: tuple[Entry, ...]
    rank_rule: str = RANK_INTERVALS
    #: the train split's majority class's accuracy on unseen types (mean over the seeds), if recorded
    majority: float | None = None
    #: the label-noise ceiling on unseen types (1 − the test split's off-majority share; mean over the seeds)
    noise_ceiling: float | None = None

    @property
    def chance_line(self) -> float:
        """The higher of the two chance lines, 1/K and the train-majority class: what "≈ chance" means."""
        return max(self.chance, self.majority) if self.majority is not None else self.chance


# ------------------------------------------------------------------ ranking


def _latency_hardware(seeds: Sequence[SeedScores]) -> str:
    """ "CPU model, N thread(s)" from the seeds' latency.json (the first that names it), else ""."""
    for seed in seeds:
        record = seed.records.get("latency.json") or {}
        device = record.get("device")
        if isinstance(device, dict):  # {"type": "cuda", "name": "NVIDIA H100 …"} or {"type": "cpu", "name": …}
            device = device.get("name") or device.get("device")
        device = device or _get(record, ("cpu", "model"))
        if device:
            threads = record.get("threads") or _get(record, ("thread_pinning", "threads"))
            return f"{device}, {threads} thread{'s' if threads != 1 else ''}" if threads else str(device)
    return ""


def _latency_median(seeds: Sequence[SeedScores]) -> float:
    values = [_num(_get(s.records.get("latency.json") or {}, ("median_ms",))) for s in seeds]
    values = [v for v in values if math.isfinite(v)]
    return float(np.mean(values)) if values else float("nan")


def pretraining_kind(pretraining: str | None) -> str:
    """'scratch', 'pretrained' or 'unknown' (the site's filter): 'none' declares training from scratch."""
    if pretraining is None or not pretraining.strip():
        return "unknown"
    return "scratch" if pretraining.strip().lower() in ("none", "scratch", "from scratch") else "pretrained"


def _entry(submission: Submission, seeds: Sequence[SeedScores], ledger: dict[str, Any] | None = None) -> Entry:
    meta = submission.meta
    values = mean_values([seed_values(s.scores) for s in seeds])
    best, best_value = best_calibrator(values)
    return Entry(
        name=meta.name,
        version=meta.version,
        roles=tuple(meta.model.roles),
        parameters=meta.model.parameters,
        uses_focus_point=meta.model.uses_focus_point,
        uses_depth=meta.model.uses_depth,
        latency_source=meta.model.latency_source,
        seeds=tuple(s.name for s in seeds),
        values=values,
        best_calibrator=best,
        best_calibrator_ece_unseen=best_value,
        latency_median_ms=_latency_median(seeds),
        latency_hardware=_latency_hardware(seeds),
        rescored=all(s.rescored for s in seeds),
        bundled=meta.name in BUNDLED_ENTRIES,
        reproduction=reproduction_status(submission.path, seeds, ledger),
        total_parameters=meta.model.total_parameters,
        backbone=meta.model.backbone,
        pretraining=meta.model.pretraining,
        no_gaze=any(s.scores.get("focus") == "none" for s in seeds),
    )


def _seeds_mean(seeds: Sequence[SeedScores], path: tuple[str, ...]) -> float | None:
    values = [_num(_get(s.scores, path)) for s in seeds]
    return float(np.mean(values)) if values and all(math.isfinite(v) for v in values) else None


def chance_lines(seeds: Sequence[SeedScores]) -> tuple[float, float | None, float | None]:
    """(1/K, train-majority accuracy on unseen types, label-noise ceiling on unseen types) of a table's seeds
    (means over the seeds; None where a seed does not record it)."""
    return (
        _num(seeds[0].scores.get("chance")),
        _seeds_mean(seeds, ("chance_lines", "majority_class", "accuracy", "unseen")),
        _seeds_mean(seeds, ("label_noise", "test", "ceiling")),
    )


def _ranked(entries: list[Entry], chance: float, replicates: np.ndarray | None = None) -> tuple[Entry, ...]:
    sp = [e.values[RANK_METRIC] for e in entries]
    ranks: list[int] | list[int | None]
    leaders: list[Value] | list[None]
    if replicates is not None:
        ranks, _ = paired_ranks(replicates)
        leaders = leader_differences(replicates, [v.estimate for v in sp])
    else:
        ranks = rank_with_ties([v.low for v in sp], [v.high for v in sp])
        leaders = [None] * len(entries)
    out = []
    for entry, value, rank, lead in zip(entries, sp, ranks, leaders):
        above = None if not value.has_interval else bool(value.low > chance)
        out.append(replace(entry, rank=rank, above_chance=above, leader_difference=lead))

    def order(e: Entry) -> tuple[bool, int, float, str]:
        est = e.values[RANK_METRIC].estimate
        return (e.rank is None, e.rank or 0, -(est if math.isfinite(est) else -math.inf), e.name)

    return tuple(sorted(out, key=order))


# ------------------------------------------------------------------ tables


def _slug(*parts: object) -> str:
    text = "-".join(str(p) for p in parts if p not in (None, ""))
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in text).strip("-").lower()


def _context(seed: SeedScores) -> _Context:
    split = seed.split
    vocab = seed.scores["vocabulary"]
    return (
        split.get("dataset"),
        split.get("size"),
        split.get("dataset_version"),
        vocab["name"],
        tuple(vocab["grasp_types"]),
    )


def _title(context: _Context, seeds: Sequence[str], hashes: tuple[str, ...], custom: bool, kind: str) -> str:
    dataset, size, _version, vocab, _ = context
    where = " · ".join(str(p) for p in (dataset, size) if p) or "custom ground truth"
    if custom:
        where += " · custom split" + ("s" if len(hashes) > 1 else "")
    if kind == "main" and len(seeds) > 1:
        what = f"mean over {len(seeds)} split seeds"
    else:
        what = f"split {seeds[0]}"
    vocab_part = f" · vocabulary {vocab}" if vocab != "v1" else ""
    return f"{where} · {what}{vocab_part}"


def build_tables(
    submissions: Sequence[Submission],
    *,
    paired: Callable[[Sequence[_Member]], np.ndarray | None] | None = sp_replicates,
    ledger: dict[str, Any] | None = None,
) -> list[Table]:
    """Main tables (one per identical set of splits) then per-seed tables (one per split hash).

    The one ranking path: the site (:func:`spbench.leaderboard.build.build_site`), leaderboard.json and
    ``build_tables(load_submissions(...))`` in Python all rank here, with the same default.
    ``submissions`` are :class:`spbench.submission.checks.Submission` objects (or
    anything with ``.meta`` and ``.seeds``).  A per-seed table that would
    repeat a one-seed main table exactly is left out.  ``paired``: a function
    of a table's ``[(submission, seeds), ...]`` returning its ``(R, E)``
    paired SP replicates or None; default :func:`spbench.leaderboard.paired.sp_replicates`, the
    site's paired bootstrap (docs/protocol.md §8).  Where it returns None (an entry without published
    predictions, or on a custom split) ranks use disjoint intervals, labelled :data:`RANK_INTERVALS`;
    ``paired=None`` asks for disjoint intervals everywhere (:data:`RANK_UNPAIRED`).  ``ledger``: the
    reproduction ledger's entries or path (:mod:`spbench.submission.ledger`; default its default file).
    """
    if not isinstance(ledger, dict):
        ledger = read_ledger(ledger)
    main_groups: dict[tuple[_Context, tuple[str, ...]], list[_Member]] = {}
    seed_groups: dict[tuple[_Context, tuple[str, ...]], list[_Member]] = {}
    for sub in submissions:
        seeds = sorted(sub.seeds, key=lambda s: s.index)
        if not seeds:
            continue
        context = _context(seeds[0])
        key = (context, tuple(s.split_hash for s in seeds))
        main_groups.setdefault(key, []).append((sub, seeds))
        for seed in seeds:
            seed_groups.setdefault((context, (seed.split_hash,)), []).append((sub, [seed]))

    def make(kind: str, key: tuple[_Context, tuple[str, ...]], members: list[_Member]) -> Table:
        context, hashes = key
        seeds = members[0][1]
        chance, majority, ceiling = chance_lines(seeds)
        custom = any(s.custom_split for s in seeds)
        replicates = paired(members) if paired is not None else None
        line = max(chance, majority) if majority is not None else chance
        entries = _ranked([_entry(sub, ss, ledger) for sub, ss in members], line, replicates)
        seed_names = tuple(s.name for s in seeds)
        table_id = _slug(
            kind,
            context[0] or "custom",
            context[1],
            context[3],
            *seed_names,
            hashes[0][:8] if custom or kind == "seed" else None,
        )
        return Table(
            id=table_id,
            kind=kind,
            title=_title(context, seed_names, hashes, custom, kind),
            dataset=context[0],
            size=context[1],
            dataset_version=context[2],
            vocabulary=context[3],
            n_classes=len(context[4]),
            seeds=seed_names,
            split_hashes=tuple(hashes),
            frozen_splits=tuple(s.frozen_split for s in seeds),
            custom=custom,
            chance=chance,
            majority=majority,
            noise_ceiling=ceiling,
            entries=entries,
            rank_rule=RANK_PAIRED
            if replicates is not None
            else (RANK_UNPAIRED if paired is None else (RANK_CUSTOM if custom else RANK_INTERVALS)),
        )

    def order(item: tuple[tuple[_Context, tuple[str, ...]], list[_Member]]) -> tuple[Any, ...]:
        (context, hashes), members = item
        return (-len(members), -len(hashes), tuple(str(c) for c in context[:4]), hashes)

    def seed_order(item: tuple[tuple[_Context, tuple[str, ...]], list[_Member]]) -> tuple[Any, ...]:
        (context, _hashes), members = item
        return (tuple(str(c) for c in context[:4]), members[0][1][0].index, _hashes)

    mains = [make("main", k, m) for k, m in sorted(main_groups.items(), key=order)]
    single = {(t.split_hashes, tuple(e.name for e in t.entries)) for t in mains if len(t.split_hashes) == 1}
    per_seed = []
    for k, m in sorted(seed_groups.items(), key=seed_order):
        table = make("seed", k, m)
        if (table.split_hashes, tuple(e.name for e in table.entries)) not in single:
            per_seed.append(table)
    return _unique_ids(mains + per_seed)


def _unique_ids(tables: list[Table]) -> list[Table]:
    """Suffix repeated table ids with -2, -3, ... (they are HTML anchors and CSV keys)."""
    seen: dict[str, int] = {}
    out = []
    for t in tables:
        seen[t.id] = seen.get(t.id, 0) + 1
        out.append(t if seen[t.id] == 1 else replace(t, id=f"{t.id}-{seen[t.id]}"))
    return out


def seed_table(submission: Submission) -> list[dict[str, Any]]:
    """Per-seed rows of one submission (for its page): seed, split, hash and every Value."""
    rows = []
    for seed in sorted(submission.seeds, key=lambda s: s.index):
        split = seed.split
        rows.append(
            {
                "seed": seed.name,
                "split": seed.frozen_split or "custom",
                "split_hash": seed.split_hash,
                "dataset": split.get("dataset"),
                "size": split.get("size"),
                "n": seed.scores.get("n", {}),
                "bootstrap": seed.scores.get("bootstrap", {}),
                "toolkit_version": seed.scores.get("toolkit_version"),
                "values": seed_values(seed.scores),
            }
        )
    return rows


# ------------------------------------------------------------------ flat exports


def _clean(x: object) -> object:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def table_records(tables: Sequence[Table]) -> list[dict[str, Any]]:
    """One flat row per (table, entry): what leaderboard.csv holds (fractions, NaN as empty)."""
    rows = []
    for t in tables:
        for e in t.entries:
            row = {
                "table": t.id,
                "kind": t.kind,
                "dataset": t.dataset,
                "size": t.size,
                "dataset_version": t.dataset_version,
                "vocabulary": t.vocabulary,
                "seeds": " ".join(t.seeds),
                "split_hashes": " ".join(t.split_hashes),
                "custom_split": t.custom,
                "chance": t.chance,
                "rank": e.rank,
                "name": e.name,
                "version": e.version,
                "roles": " ".join(e.roles),
                "parameters": e.parameters,
                "total_parameters": e.total_parameters,
                "backbone": e.backbone,
                "pretraining": e.pretraining,
                "uses_focus_point": e.uses_focus_point,
                "uses_depth": e.uses_depth,
                "latency_source": e.latency_source,
                "declared_latency_median_ms": _clean(e.latency_median_ms),
                "focus": "no gaze" if e.no_gaze else "gaze",
                "n_seeds": len(e.seeds),
                "above_chance": e.above_chance,
                "rescored": e.rescored,
                "reproduction": e.reproduction,
            }
            for key in (
                "semantic_projection_accuracy",
                "conventional_accuracy",
                "gap",
                "ece_seen_raw",
                "ece_unseen_raw",
                "ece_unseen_temperature",
            ):
                v = e.values.get(key)
                row[key] = _clean(v.estimate) if v else None
                row[f"{key}_std"] = _clean(v.std) if v else None
                if key in ("semantic_projection_accuracy", "conventional_accuracy"):
                    row[f"{key}_low"] = _clean(v.low) if v else None
                    row[f"{key}_high"] = _clean(v.high) if v else None
            lead = e.leader_difference
            row["rank_rule"] = t.rank_rule
            row["difference_to_leader"] = _clean(lead.estimate) if lead else None
            row["difference_to_leader_low"] = _clean(lead.low) if lead else None
            row["difference_to_leader_high"] = _clean(lead.high) if lead else None
            row["best_calibrator"] = e.best_calibrator
            row["best_calibrator_ece_unseen"] = (
                _clean(e.best_calibrator_ece_unseen.estimate) if e.best_calibrator_ece_unseen else None
            )
            rows.append(row)
    return rows


def leaderboard_document(
    tables: Sequence[Table], submissions: Sequence[Submission], *, toolkit_version: str
) -> dict[str, Any]:
    """The content of leaderboard.json: every table with its entries, and every submission's metadata."""

    def entry_dict(e: Entry) -> dict[str, Any]:
        return {
            "rank": e.rank,
            "name": e.name,
            "version": e.version,
            "roles": list(e.roles),
            "parameters": e.parameters,
            "total_parameters": e.total_parameters,
            "backbone": e.backbone,
            "pretraining": e.pretraining,
            "uses_focus_point": e.uses_focus_point,
            "uses_depth": e.uses_depth,
            "latency_source": e.latency_source,
            "declared_latency_median_ms": e.latency_median_ms,
            "seeds": list(e.seeds),
            "above_chance": e.above_chance,
            "best_calibrator": e.best_calibrator,
            "best_calibrator_ece_unseen": e.best_calibrator_ece_unseen.to_dict()
            if e.best_calibrator_ece_unseen
            else None,
            "difference_to_leader": e.leader_difference.to_dict() if e.leader_difference else None,
            "rescored": e.rescored,
            "reproduction": e.reproduction,
            "no_gaze": e.no_gaze,
            "values": {k: v.to_dict() for k, v in e.values.items()},
        }

    return {
        "format": "spbench-leaderboard/2",  # /2: a submission's metadata nests its model: block (submission/2)
        "toolkit_version": toolkit_version,
        # the newest submission's date, never today's: the same submissions give the same bytes
        "built_on": max((s.meta.date for s in submissions), default=_dt.date.min).isoformat() if submissions else None,
        "ranking_rule": RANKING_RULE,
        "rank_metric": RANK_METRIC,
        "tables": [
            {
                "id": t.id,
                "kind": t.kind,
                "title": t.title,
                "dataset": t.dataset,
                "size": t.size,
                "dataset_version": t.dataset_version,
                "vocabulary": t.vocabulary,
                "n_classes": t.n_classes,
                "seeds": list(t.seeds),
                "split_hashes": list(t.split_hashes),
                "frozen_splits": list(t.frozen_splits),
                "custom_split": t.custom,
                "chance": t.chance,
                "majority_class": t.majority,
                "chance_line": t.chance_line,
                "noise_ceiling": t.noise_ceiling,
                "rank_rule": t.rank_rule,
                "entries": [entry_dict(e) for e in t.entries],
            }
            for t in tables
        ],
        "submissions": {s.name: s.meta.model_dump(mode="json") for s in submissions},
    }
