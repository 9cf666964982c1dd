"""HGN pairs on the leaderboard: every edge entry × every cloud entry on the same frozen splits.

A pair is an (edge, cloud, calibrator) routing system (docs/protocol.md §5–7). Its
numbers are computed from the two entries' *published* predictions and the
frozen split, so anyone can recompute them: ``spbench leaderboard pairs``
writes ``SUBMISSIONS/.hgn-pairs/<edge>+<cloud>/pair.json`` (the main job does
it too), recording the SHA-256 of every predictions file it used; the site
build refuses a pair whose entries' predictions have changed since.

Per seed and calibrator it keeps the headline of the HGN analysis
(:func:`spbench.hgn.result.compute_hgn`) on the unseen test split and the
80/20 mix, without the hard deadline (as the paper reports; the deadline
variant is in each entry's own report): selected θ (chosen on seen
validation) and oracle θ with their accuracy, accuracy at the latency budget,
mean and p95 latency, speed-up over cloud-only, UUI (minimum over θ and at the
selected θ) and the mix accuracy at the selected θ, each with its interval.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spbench.config import HgnConfig
from spbench.errors import InvalidSubmissionError
from spbench.hgn.analysis import prepare_hgn, run_hgn
from spbench.hgn.result import HgnResult
from spbench.io import write_json_atomic
from spbench.leaderboard.values import pick_lowest
from spbench.scoring.score import ScoreResult, score
from spbench.submission.checks import SeedScores, Submission, seed_vocabulary
from spbench.submission.verify import config_of
from spbench.tables.predictions import PREDICTIONS_FILE, read_predictions
from spbench.tables.truth import load_truth, read_truth
from spbench.vocabulary import load_vocabulary

PAIRS_DIR = ".hgn-pairs"
PAIR_FILE = "pair.json"
PAIR_FORMAT = "spbench-hgn-pair/1"
#: The latency profile of the leaderboard's pairs: the paper's declared devices (comparable across entries;
#: measured latencies come from different machines).
DEFAULT_LATENCY = "paper"


@dataclass(frozen=True)
class Pair:
    """A loaded, checked pair: names, per-seed headlines (calibrator -> metrics) and where it lives."""

    edge: str
    cloud: str
    seeds: dict[str, dict[str, Any]]
    latency: dict[str, Any]
    path: Path
    split_hashes: tuple[str, ...] = field(default_factory=tuple)
    #: entries whose submission.yaml declares this pair (from the submissions, not from pair.json)
    declared_by: tuple[str, ...] = ()
    #: the calibrators they name (None: every one)
    declared_calibrators: tuple[str | None, ...] = ()

    @property
    def name(self) -> str:
        return f"{self.edge}+{self.cloud}"


def _pairable(sub: Submission) -> bool:
    return bool(sub.seeds) and all(s.predictions_included and (s.frozen_split or s.truth_file) for s in sub.seeds)


def _hashes(sub: Submission) -> tuple[str, ...]:
    """The splits of an entry's seeds; for a custom split also the truth it was scored on (published with it)."""
    return tuple(
        s.split_hash if s.frozen_split else f"{s.split_hash}/{s.scores.get('truth_hash')}"
        for s in sorted(sub.seeds, key=lambda s: s.index)
    )


def declared_pairs(submissions: Sequence[Submission]) -> dict[str, dict[str, Any]]:
    """pair name -> {"edge", "cloud", "declared_by": [entry names], "calibrators": [names or None]} of
    the pairs the submissions declare (``hgn_pairs:`` in submission.yaml).  A declaration naming an
    entry that is not among ``submissions``, or one on other splits or without published
    predictions, is an InvalidSubmissionError (nothing could be computed for it)."""
    by_name = {s.name: s for s in submissions}
    out: dict[str, dict[str, Any]] = {}
    problems = []
    for sub in submissions:
        for item in getattr(sub.meta, "hgn_pairs", ()) or ():
            edge, cloud = (sub.name, item.cloud) if item.cloud is not None else (item.edge, sub.name)
            other = cloud if item.cloud is not None else edge
            where = f"{sub.path}/submission.yaml: hgn_pairs"
            if other == sub.name:
                problems.append(f"{where}: pairs the entry with itself")
                continue
            if other not in by_name:
                problems.append(f"{where}: names {other!r}, which is not a submission here")
                continue
            pair_subs = (by_name[edge], by_name[cloud])
            if not all(_pairable(p) for p in pair_subs):
                problems.append(f"{where}: {edge}+{cloud} needs published predictions on frozen splits in both")
                continue
            if _hashes(pair_subs[0]) != _hashes(pair_subs[1]):
                problems.append(f"{where}: {edge} and {cloud} were scored on other splits")
                continue
            record = out.setdefault(
                f"{edge}+{cloud}", {"edge": edge, "cloud": cloud, "declared_by": [], "calibrators": []}
            )
            record["declared_by"].append(sub.name)
            record["calibrators"].append(item.calibrator)
    if problems:
        raise InvalidSubmissionError(problems)
    return out


def candidate_pairs(submissions: Sequence[Submission]) -> list[tuple[Submission, Submission]]:
    """(edge, cloud) submissions with the same frozen split hashes and published predictions: every
    edge entry x every cloud entry, and the pairs the entries declare (:func:`declared_pairs`)."""
    edges = [s for s in submissions if "edge" in s.meta.model.roles and _pairable(s)]
    clouds = [s for s in submissions if "cloud" in s.meta.model.roles and _pairable(s)]
    pairs = [(e, c) for e in edges for c in clouds if e.name != c.name and _hashes(e) == _hashes(c)]
    by_name = {s.name: s for s in submissions}
    known = {(e.name, c.name) for e, c in pairs}
    for record in declared_pairs(submissions).values():
        if (record["edge"], record["cloud"]) not in known:
            pairs.append((by_name[record["edge"]], by_name[record["cloud"]]))
    return pairs


def _unpairable_reason(sub: Submission) -> str | None:
    """Why ``sub`` cannot be one end of a pair, or None."""
    if not sub.seeds:
        return f"{sub.name} has no seeds"
    custom = [s.name for s in sub.seeds if not s.frozen_split and s.truth_file is None]
    if custom:
        return (
            f"{sub.name} is on a custom split ({', '.join(custom)}) without its truth: a pair is computed from "
            "the published truth (submit with --custom-split --publish-truth)"
        )
    missing = [s.name for s in sub.seeds if not s.predictions_included]
    if missing:
        return f"{sub.name} does not include its predictions ({', '.join(missing)})"
    return None


def unformed_pairs(submissions: Sequence[Submission]) -> list[str]:
    """One line per edge entry × cloud entry that :func:`candidate_pairs` does not pair, saying why; a line
    too when no entry declares the edge or the cloud role.  Empty when every such pair is formed."""
    edges = [s for s in submissions if "edge" in s.meta.model.roles]
    clouds = [s for s in submissions if "cloud" in s.meta.model.roles]
    lines = [
        f"no entry declares the role {role!r} (model.roles in submission.yaml), so no pair has {article} {role} side"
        for role, article, found in (("edge", "an", edges), ("cloud", "a", clouds))
        if not found
    ]
    for edge in edges:
        for cloud in clouds:
            if edge.name == cloud.name:
                continue
            why = _unpairable_reason(edge) or _unpairable_reason(cloud)
            if why is None and _hashes(edge) != _hashes(cloud):
                why = (
                    f"they were scored on other splits ({edge.name}: {', '.join(h[:12] + '…' for h in _hashes(edge))};"
                    f" {cloud.name}: {', '.join(h[:12] + '…' for h in _hashes(cloud))})"
                )
            if why is not None:
                lines.append(f"no HGN pair {edge.name}+{cloud.name}: {why}")
    return lines


def _interval(item: Mapping[str, Any], key: str) -> dict[str, Any] | None:
    value = item.get(key)
    return {k: value.get(k) for k in ("estimate", "low", "high")} if isinstance(value, dict) else None


#: The mean-latency budgets (ms) of the site's "best accuracy within B ms" columns.
LATENCY_BUDGETS_MS = (50, 150)


def _sweep_numbers(sweeps: Mapping[tuple[str, str, str], Any], cal: str, selected_threshold: object) -> dict[str, Any]:
    """From one calibrator's θ sweeps: the best unseen-test accuracy any θ reaches within each budget of
    :data:`LATENCY_BUDGETS_MS` (mean latency, no deadline; a choice in hindsight, like the Pareto front),
    and the seen-validation UUI at the selected θ (what the site's calibrator choice reads)."""
    out: dict[str, Any] = {}
    test = sweeps.get((cal, "test", "no_deadline"))
    if test is not None and len(test):
        lat = np.asarray(test["mean_latency_ms"], dtype=np.float64)
        acc = np.asarray(test["accuracy"], dtype=np.float64)
        for budget in LATENCY_BUDGETS_MS:
            ok = np.isfinite(lat) & np.isfinite(acc) & (lat <= budget)
            out[f"best_within_{budget}ms"] = float(acc[ok].max()) if ok.any() else None
    val = sweeps.get((cal, "val", "no_deadline"))
    if val is not None and len(val) and isinstance(selected_threshold, (int, float)):
        at = val[np.isclose(np.asarray(val["threshold"], dtype=np.float64), float(selected_threshold))]
        uui = float(at["uui"].iloc[0]) if len(at) else float("nan")
        out["uui_val_selected"] = uui if np.isfinite(uui) else None
    return out


def headline(summary: Mapping[str, Any], sweeps: Mapping[tuple[str, str, str], Any] | None = None) -> dict[str, Any]:
    """calibrator -> the pair's leaderboard numbers, from one seed's HGN summary.  ``sweeps``: the
    analysis's θ sweeps (:attr:`~spbench.hgn.result.HgnResult.sweeps`), where the caller has them, add
    the best accuracy within each latency budget and the validation UUI at the selected θ
    (:func:`_sweep_numbers`)."""
    out = {}
    pareto = (summary.get("pareto") or {}).get("test/no_deadline") or {}
    best = pareto.get("best_under_budget") or {}
    for cal, by_data in (summary.get("calibrators") or {}).items():
        test = (by_data.get("test") or {}).get("no_deadline") or {}
        mix = (by_data.get("mix") or {}).get("no_deadline") or {}
        sel, ora = test.get("selected") or {}, test.get("oracle") or {}
        curve = test.get("uui_curve") or {}
        out[cal] = {
            "selected_threshold": sel.get("threshold"),
            "oracle_threshold": ora.get("threshold"),
            "selected_accuracy": _interval(sel, "accuracy_interval"),
            "oracle_accuracy": _interval(ora, "accuracy_interval"),
            "mean_latency_ms": sel.get("mean_latency_ms"),
            "p95_latency_ms": sel.get("p95_latency_ms"),
            "speedup_vs_cloud": sel.get("speedup_vs_cloud"),
            "offload_rate": sel.get("offload_rate"),
            "uui_min": curve.get("minimum"),
            "uui_selected": _interval(sel, "uui_interval"),
            "mix_accuracy": _interval(mix.get("selected") or {}, "accuracy_interval"),
            "accuracy_at_budget": best.get("accuracy") if cal == best.get("calibrator") else None,
        }
        if sweeps is not None:
            out[cal].update(_sweep_numbers(sweeps, cal, sel.get("threshold")))
    out["_pair"] = {
        "latency_budget_ms": pareto.get("latency_budget_ms"),
        "best_under_budget": best,
        "edge_only": pareto.get("edge_only"),
        "cloud_only": pareto.get("cloud_only"),
    }
    return out


def analyse_seed(
    edge_sub: Submission,
    edge_seed: SeedScores,
    cloud_sub: Submission,
    cloud_seed: SeedScores,
    *,
    latency: str = DEFAULT_LATENCY,
    scored: ScoreResult | None = None,
) -> tuple[HgnResult, list[str]]:
    """The whole HGN analysis of one seed of a pair (a :class:`~spbench.hgn.result.HgnResult`) and the
    calibrators it covers.  ``scored``: the edge seed's :class:`~spbench.scoring.score.ScoreResult` when the
    caller has it (validation re-scored it from the same predictions, truth and options), else computed."""
    split = edge_seed.split
    if edge_seed.frozen_split is None and edge_seed.truth_file is not None:  # a custom split's published truth
        custom_vocab = seed_vocabulary(edge_seed.scores, edge_seed.records)
        assert custom_vocab is not None  # validation refused a published truth it could not read
        vocab = custom_vocab
        truth = read_truth(edge_seed.truth_file, vocab)
    else:
        vocab = load_vocabulary(edge_seed.scores["vocabulary"]["name"])
        truth, _ = load_truth(None, split["dataset"], split["split"], split["size"], vocab)
    cloud = read_predictions(cloud_sub.path / cloud_seed.name / PREDICTIONS_FILE, vocab)
    config = config_of(edge_seed.scores)
    if scored is None:
        edge = read_predictions(edge_sub.path / edge_seed.name / PREDICTIONS_FILE, vocab)
        scored = score(edge, truth, vocab, config)
    result = scored
    hgn = HgnConfig(n_resamples=config.n_resamples, seed=config.seed, bootstrap_unit=config.bootstrap_unit)
    cloud, model = prepare_hgn(
        result, cloud, latency=latency, config=hgn, source=cloud_sub.name, known_ids=truth.sample_ids
    )
    return run_hgn(None, result, cloud, model, vocab, config=hgn), list(result.probs)


def analyse_pair(
    edge_sub: Submission,
    cloud_sub: Submission,
    *,
    latency: str = DEFAULT_LATENCY,
    scored: Mapping[str, ScoreResult | None] | None = None,
    declared: Mapping[str, Any] | None = None,
) -> tuple[Pair, tuple[HgnResult, list[str]] | None]:
    """Every seed of the pair ``edge_sub`` + ``cloud_sub`` analysed from the published predictions and the
    frozen splits: (a :class:`Pair` whose numbers are all recomputed here, the first seed's
    (HgnResult, calibrators) for its figures).  ``scored``: seed name -> that edge seed's re-scored
    :class:`~spbench.scoring.score.ScoreResult` where the caller has it; ``declared``: the
    :func:`declared_pairs` record of this pair, if any."""
    seeds: dict[str, dict[str, Any]] = {}
    latency_info: dict[str, Any] = {}
    first = None
    cloud_seeds = {s.name: s for s in cloud_sub.seeds}
    for seed in sorted(edge_sub.seeds, key=lambda s: s.index):
        res, cals = analyse_seed(
            edge_sub, seed, cloud_sub, cloud_seeds[seed.name], latency=latency, scored=(scored or {}).get(seed.name)
        )
        seeds[seed.name] = {"split_hash": seed.split_hash, **headline(res.summary, res.sweeps)}
        latency_info = res.summary["latency"]
        if first is None:
            first = (res, cals)
    declared = declared or {}
    pair = Pair(
        edge=edge_sub.name,
        cloud=cloud_sub.name,
        seeds=seeds,
        latency=latency_info,
        path=Path(edge_sub.path).parent / PAIRS_DIR / f"{edge_sub.name}+{cloud_sub.name}",
        split_hashes=tuple(seeds[k]["split_hash"] for k in sorted(seeds)),
        declared_by=tuple(declared.get("declared_by", ())),
        declared_calibrators=tuple(declared.get("calibrators", ())),
    )
    return pair, first


def compute_pairs(
    submissions: Sequence[Submission],
    root: str | Path,
    *,
    latency: str = DEFAULT_LATENCY,
    echo: Callable[[str], object] = print,
) -> list[Path]:
    """Compute every candidate pair of ``submissions`` into ``root/.hgn-pairs`` (replacing what is there)."""
    root = Path(root) / PAIRS_DIR
    written = []
    for line in unformed_pairs(submissions):
        echo(line)
    for edge, cloud in candidate_pairs(submissions):
        echo(f"HGN pair {edge.name} + {cloud.name}: {', '.join(s.name for s in edge.seeds)}")
        pair, _ = analyse_pair(edge, cloud, latency=latency)
        seeds, latency_info = pair.seeds, pair.latency
        cloud_seeds = {s.name: s for s in cloud.seeds}
        hashes: dict[str, dict[str, str | None]] = {
            "edge": {s.name: s.predictions_sha256 for s in edge.seeds},
            "cloud": {s.name: cloud_seeds[s.name].predictions_sha256 for s in edge.seeds},
        }
        target = root / f"{edge.name}+{cloud.name}" / PAIR_FILE
        write_json_atomic(
            target,
            {
                "format": PAIR_FORMAT,
                "edge": edge.name,
                "cloud": cloud.name,
                "latency_profile": latency,
                "latency": latency_info,
                "predictions_sha256": hashes,
                "seeds": seeds,
            },
        )
        written.append(target)
    return written


def load_pairs(root: str | Path, submissions: Sequence[Submission]) -> list[Pair]:
    """The pairs under ``root/.hgn-pairs`` whose entries are among ``submissions`` with unchanged predictions.

    A pair made from other predictions than the entries now hold, or naming an
    entry that is not there, is an error (recompute with ``spbench leaderboard pairs``).
    """
    folder = Path(root) / PAIRS_DIR
    declared = declared_pairs(submissions)
    if not folder.is_dir() and not declared:
        return []
    by_name = {s.name: s for s in submissions}
    pairs, problems = [], []
    found = {p.parent.name for p in folder.glob(f"*/{PAIR_FILE}")} if folder.is_dir() else set()
    problems += [
        f"{folder}: no {name}/{PAIR_FILE} for the pair {', '.join(d['declared_by'])} declares; "
        "compute it with `spbench leaderboard pairs`"
        for name, d in sorted(declared.items())
        if name not in found
    ]
    for path in sorted(folder.glob(f"*/{PAIR_FILE}")):
        if path.is_symlink():
            problems.append(f"{path}: is a symlink; pair files are plain files")
            continue
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            problems.append(f"{path}: not valid JSON ({exc})")
            continue
        if not isinstance(data, dict) or data.get("format") != PAIR_FORMAT:
            problems.append(f"{path}: not a {PAIR_FORMAT} file")
            continue
        stale = []
        for role in ("edge", "cloud"):
            name = data.get(role)
            sub = by_name.get(name) if isinstance(name, str) else None
            if sub is None:
                stale.append(f"{role} entry {data.get(role)!r} is not a submission here")
                continue
            now = {s.name: s.predictions_sha256 for s in sub.seeds}
            if now != (data.get("predictions_sha256") or {}).get(role):
                stale.append(f"the {role} entry {sub.name!r} has other predictions than the pair was computed from")
        if stale:
            problems += [f"{path}: {s}; recompute with `spbench leaderboard pairs`" for s in stale]
            continue
        seeds = data.get("seeds") or {}
        pairs.append(
            Pair(
                edge=data["edge"],
                cloud=data["cloud"],
                seeds=seeds,
                latency=data.get("latency") or {},
                path=path.parent,
                split_hashes=tuple(seeds[k].get("split_hash") for k in sorted(seeds)),
                declared_by=tuple((declared.get(path.parent.name) or {}).get("declared_by", ())),
                declared_calibrators=tuple((declared.get(path.parent.name) or {}).get("calibrators", ())),
            )
        )
    if problems:
        raise InvalidSubmissionError(problems)
    return pairs


def _mean(values: Sequence[object]) -> float:
    vals = [float(v) for v in values if isinstance(v, (int, float)) and np.isfinite(v)]
    return float(np.mean(vals)) if len(vals) == len(list(values)) and vals else float("nan")


#: Offload rates at the selected θ beyond which a pair is degenerate: it is cloud-only (≥ the first) or
#: edge-only (≤ the second) in disguise, not a trade-off.
DEGENERATE_OFFLOAD = (0.95, 0.05)


def degenerate_kind(offload_rate: object) -> str:
    """ "cloud-only" or "edge-only" for a degenerate offload rate (:data:`DEGENERATE_OFFLOAD`), else ""."""
    if not isinstance(offload_rate, (int, float)) or not np.isfinite(offload_rate):
        return ""
    if offload_rate >= DEGENERATE_OFFLOAD[0]:
        return "cloud-only"
    if offload_rate <= DEGENERATE_OFFLOAD[1]:
        return "edge-only"
    return ""


def _choose_calibrators(rows: list[dict[str, Any]]) -> None:
    """Mark each pair's chosen calibrator (``chosen``): the lowest UUI at the selected θ on *seen validation*
    (the data θ itself is chosen on; mean over seeds), else, for a pair without the validation numbers
    (an older pair.json), on unseen test; ties within the fitted tolerance go to the simpler calibrator
    (:func:`spbench.leaderboard.values.pick_lowest`)."""
    by_pair: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_pair.setdefault(row["pair"], []).append(row)
    for items in by_pair.values():
        values = {r["calibrator"]: r.get("uui_val_selected", float("nan")) for r in items}
        if not any(np.isfinite(v) for v in values.values()):
            values = {r["calibrator"]: r["uui_selected"]["estimate"] for r in items}
        best = pick_lowest(values)
        for r in items:
            r["chosen"] = r["calibrator"] == best


def _mark_pareto(rows: list[dict[str, Any]]) -> None:
    """``pareto``: a chosen row on the accuracy-latency front of all pairs' chosen rows (selected-θ accuracy
    on unseen types against mean latency; no other chosen row as accurate and as fast, and better in one)."""
    points = [
        (r, r["selected_accuracy"]["estimate"], r["mean_latency_ms"])
        for r in rows
        if r.get("chosen") and np.isfinite(r["selected_accuracy"]["estimate"]) and np.isfinite(r["mean_latency_ms"])
    ]
    for r in rows:
        r["pareto"] = False
    for r, acc, ms in points:
        r["pareto"] = not any(a >= acc and m <= ms and (a > acc or m < ms) for other, a, m in points if other is not r)


def pair_rows(pairs: list[Pair]) -> list[dict[str, Any]]:
    """One row per (pair, calibrator): every metric as the mean over the pair's seeds (intervals: mean bounds).
    Each row also says whether it is its pair's ``chosen`` calibrator (:func:`_choose_calibrators`), on the
    pairs' Pareto front (``pareto``, :func:`_mark_pareto`), ``degenerate`` (:func:`degenerate_kind`), and the
    best accuracy within each latency budget (``best_within_50ms``, ``best_within_150ms``; NaN where the
    pair was loaded without its θ sweeps)."""
    rows = []
    for pair in pairs:
        seeds = list(pair.seeds.values())
        if not seeds:
            continue
        calibrators = [c for c in seeds[0] if not c.startswith("_") and c != "split_hash"]
        for cal in calibrators:
            items = [s[cal] for s in seeds]
            chosen = pair.declared_by and (None in pair.declared_calibrators or cal in pair.declared_calibrators)
            row = {
                "pair": pair.name,
                "edge": pair.edge,
                "cloud": pair.cloud,
                "calibrator": cal,
                "declared_by": " ".join(pair.declared_by) if chosen else "",
                "n_seeds": len(items),
                "split_hashes": pair.split_hashes,
            }
            for key in (
                "selected_threshold",
                "oracle_threshold",
                "mean_latency_ms",
                "p95_latency_ms",
                "speedup_vs_cloud",
                "offload_rate",
                "uui_min",
                "uui_val_selected",
                *(f"best_within_{b}ms" for b in LATENCY_BUDGETS_MS),
            ):
                row[key] = _mean([i.get(key) for i in items])
            for key in ("selected_accuracy", "oracle_accuracy", "uui_selected", "mix_accuracy"):
                parts = [i.get(key) or {} for i in items]
                row[key] = {k: _mean([p.get(k) for p in parts]) for k in ("estimate", "low", "high")}
            row["degenerate"] = degenerate_kind(row["offload_rate"])
            rows.append(row)
    _choose_calibrators(rows)
    _mark_pareto(rows)
    return rows


def pair_ends(pairs: list[Pair]) -> dict[str, Any]:
    """pair name -> {"edge_only": (ms, accuracy), "cloud_only": (ms, accuracy)}: means over the pair's seeds."""
    out = {}
    for pair in pairs:
        info = [s.get("_pair") or {} for s in pair.seeds.values()]
        ends = {}
        for end in ("edge_only", "cloud_only"):
            points = [i.get(end) or {} for i in info]
            ms = _mean([p.get("mean_latency_ms") for p in points])
            acc = _mean([p.get("accuracy") for p in points])
            if np.isfinite(ms) and np.isfinite(acc):
                ends[end] = (ms, acc)
        out[pair.name] = ends
    return out
