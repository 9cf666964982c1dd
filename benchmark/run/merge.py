"""Joining shard runs (``evaluate --shard i/n``) into one run: :func:`merge_shards`."""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from spbench.errors import InvalidInputError, describe_ids
from spbench.io import prepare_output_dir, write_json_atomic, write_table_atomic
from spbench.run.files import RunFiles
from spbench.run.plan import _read_json, _short
from spbench.tables.predictions import PREDICTIONS_FILE, Predictions, read_predictions, write_predictions
from spbench.vocabulary import Vocabulary, load_vocabulary

if TYPE_CHECKING:
    pass


def _merged_flags(parts: Sequence[Predictions]) -> dict[str, NDArray[Any]] | None:
    """The shards' flags joined in shard order; None unless every shard carries the same flag names."""
    names = {tuple(sorted(p.flags)) if p.flags else () for p in parts}
    if len(names) != 1 or names == {()}:
        return None
    # every part has flags here (one non-empty set of names)
    return {k: np.concatenate([p.flags[k] for p in parts if p.flags is not None]) for k in next(iter(names))}


def merge_shards(
    shard_dirs: Sequence[str | Path], out: str | Path, *, vocabulary: Vocabulary | None = None, force: bool = False
) -> Path:
    """Join the predictions of shard runs into ``out/predictions.parquet``.

    Checks that the shards come from one plan (same model, split hash, samples),
    that every shard 0..n-1 is present once and that every sample appears
    exactly once.  Returns the merged predictions path.
    """
    import pandas as pd  # lazy: not in the model process (~0.5 s)

    dirs = [Path(d) for d in shard_dirs]
    if not dirs:
        raise InvalidInputError("merge: no shard directories given")
    plans, runs, problems = [], [], []
    for d in dirs:
        plan, run = _read_json(d / "plan.json"), _read_json(d / "run.json")
        if not plan:
            problems.append(f"{d}: no plan.json; not an `spbench evaluate --shard` output")
        elif plan.get("shard") is None:
            problems.append(f"{d}: not a shard run (evaluated without --shard)")
        elif not (d / PREDICTIONS_FILE).is_file() or not run:
            problems.append(
                f"{d}: shard {plan['shard'][0]}/{plan['shard'][1]} is unfinished; rerun its "
                "evaluate command to resume it"
            )
        plans.append(plan)
        runs.append(run)
    if problems:
        raise InvalidInputError(problems)
    for key in (
        "spec",
        "model_kwargs",
        "vocabulary",
        "splits",
        "split_hash",
        "all_sample_ids_hash",
        "seed",
        "batch_size",
    ):
        values = {json.dumps(p.get(key), sort_keys=True) for p in plans}
        if len(values) > 1:
            problems.append(
                f"merge: shards disagree on {key!r}: "
                + ", ".join(f"{d} has {_short(p.get(key))}" for d, p in zip(dirs, plans))
            )
    counts = {p["shard"][1] for p in plans}
    if len(counts) > 1:
        problems.append(f"merge: shards were cut into different counts {sorted(counts)}")
    if problems:
        raise InvalidInputError(problems)
    n = counts.pop()
    indices = [p["shard"][0] for p in plans]
    dup = sorted({i for i in indices if indices.count(i) > 1})
    missing = sorted(set(range(n)) - set(indices))
    if dup:
        problems.append(f"merge: shard(s) {dup} given more than once")
    if missing:
        problems.append(f"merge: shard(s) {missing} of {n} missing; evaluate them with --shard i/{n}")
    if problems:
        raise InvalidInputError(problems)

    vocab = vocabulary or load_vocabulary(plans[0]["vocabulary"])
    order = np.argsort(indices)
    parts = [read_predictions(dirs[i] / PREDICTIONS_FILE, vocab) for i in order]
    ids = np.concatenate([p.sample_ids for p in parts])
    expected = [str(s) for s in plans[0]["all_sample_ids"]]
    uniq, counts_ = np.unique(ids, return_counts=True)
    doubled = uniq[counts_ > 1]
    absent = sorted(set(expected) - set(ids.tolist()))
    unknown = sorted(set(ids.tolist()) - set(expected))
    if len(doubled):
        problems.append(f"merge: samples {describe_ids(doubled)} appear in more than one shard")
    if absent:
        problems.append(f"merge: samples {describe_ids(absent)} are in no shard")
    if unknown:
        problems.append(f"merge: samples {describe_ids(unknown)} are not in the evaluated splits")
    if problems:
        raise InvalidInputError(problems)
    # Back in the unsharded work order, so the merged table equals an unsharded run's.
    position = {s: k for k, s in enumerate(ids.tolist())}
    index = np.array([position[s] for s in expected])
    merged = Predictions(
        sample_ids=ids[index],
        probs=np.concatenate([p.probs for p in parts])[index],
        latency_ms=np.concatenate([p.latency_ms for p in parts])[index]
        if all(p.latency_ms is not None for p in parts)
        else None,
        features=np.concatenate([p.features for p in parts])[index]
        if all(p.features is not None for p in parts)
        else None,
        flags={k: v[index] for k, v in flags.items()} if (flags := _merged_flags(parts)) else None,
    )
    out = prepare_output_dir(out, force=force)
    truths = [d / "truth.csv" for d in (dirs[i] for i in order) if (d / "truth.csv").is_file()]
    first = dirs[order[0]]
    written = [PREDICTIONS_FILE, "run.json"]
    written += ["truth.csv"] if len(truths) == len(dirs) else []
    written += ["latency.json"] if (first / "latency.json").is_file() else []
    RunFiles(out).add(written)  # listed before they are written (OUT/.spbench-files.json)
    path = write_predictions(out / PREDICTIONS_FILE, merged, vocab)
    if len(truths) == len(dirs):
        truth = pd.concat([pd.read_csv(t, dtype={"sample_id": str}) for t in truths], ignore_index=True)
        write_table_atomic(out / "truth.csv", truth.set_index("sample_id").loc[expected].reset_index())
    if (first / "latency.json").is_file():
        shutil.copyfile(first / "latency.json", out / "latency.json")
    run = dict(runs[order[0]])
    run.update(
        {
            "shard": None,
            "n_samples": len(expected),
            "merged_from": [
                {"dir": str(dirs[i]), "shard": plans[i]["shard"], "wall_time_s": runs[i].get("total_wall_time_s")}
                for i in order
            ],
            "wall_time_s": float(sum(r.get("total_wall_time_s") or 0.0 for r in runs)),
            "predict_time_s": float(sum(r.get("predict_time_s") or 0.0 for r in runs)),
            "n_samples_per_split": {
                s: int(sum((r.get("n_samples_per_split") or {}).get(s, 0) for r in runs)) for s in plans[0]["splits"]
            },
        }
    )
    write_json_atomic(out / "run.json", run)
    return path
