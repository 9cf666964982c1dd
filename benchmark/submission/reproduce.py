"""Reproduce a submission: run its plugin again on its frozen splits and compare with its predictions.

``spbench leaderboard reproduce NAME`` (a maintainer's check, minutes per seed) records the outcome in
the maintainer's ledger (:mod:`spbench.submission.ledger`, outside every submission folder), keyed by the entry's
content hash; :func:`spbench.submission.verify.reproduction_status` reads it for the site. This sits
above :mod:`spbench.submission.checks` and :mod:`spbench.submission.verify` (it loads a submission, then
uses the runner), so neither of them imports it.

Only a run whose model process was sandboxed can grant the reproduced tier: each run's ``run.json``
says under ``sandbox.kind`` what held the model (a missing key or ``"none"``: unsandboxed), and an
unsandboxed reproduction is recorded as not reproduced, with the reason.

With ``sealed`` (``--sealed``) each seed is also run on its sealed draw (:mod:`spbench.submission.sealed`):
the frozen split's unseen types rendered afresh from the maintainer's seal (:mod:`spbench.submission.seal`),
plus any private object types; the record then holds the sealed SP beside the frozen SP and their paired
difference, and the site flags an entry whose frozen score exceeds its sealed score by more than that interval.
"""

from __future__ import annotations

import datetime as _dt
import json
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from spbench.data import datasets
from spbench.errors import InvalidInputError, InvalidPredictionsError, InvalidSubmissionError, PluginError
from spbench.io import file_sha256
from spbench.run import environment_info, evaluate
from spbench.run import sandbox as run_sandbox
from spbench.run.registry import _split_spec, is_file_spec
from spbench.scoring import metrics
from spbench.splits import Split
from spbench.submission.checks import SeedScores, load_submission
from spbench.submission.ledger import record_reproduction
from spbench.submission.seal import Seal, load_seal
from spbench.submission.sealed import (
    FAILED,
    PrivateTypes,
    SealedDraw,
    combine_seeds,
    load_private_types,
    paired_gap,
    render_sealed,
    sealed_samples,
)
from spbench.submission.verify import REPRODUCE_ATOL
from spbench.tables.predictions import PREDICTIONS_FILE, read_predictions
from spbench.version import __version__
from spbench.vocabulary import Vocabulary, load_vocabulary


def _plugin_spec(spec: str, folder: Path) -> str:
    """A run's model spec, with a plugin file looked up in the submission's ``plugin/`` folder."""
    if not is_file_spec(spec):
        return spec
    split = _split_spec(spec)
    assert split is not None  # a file spec is "path.py:Attr"
    left, attr = split
    local = folder / "plugin" / Path(left).name
    if not local.is_file():
        raise InvalidSubmissionError(
            f"{folder}: the run used the plugin file {left}; put it in {folder / 'plugin'}/ to reproduce it"
        )
    return f"{local}:{attr}"


def sandbox_of(run_json: Path) -> dict[str, Any]:
    """What held a run's model process, from its ``run.json``: ``{"kind": ..., ...}``; a missing or malformed
    ``sandbox`` key is ``{"kind": "none"}`` (unsandboxed)."""
    try:
        run = json.loads(Path(run_json).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        run = {}
    box = run.get("sandbox") if isinstance(run, dict) else None
    if not isinstance(box, dict) or not isinstance(box.get("kind"), str) or not box["kind"]:
        return {"kind": "none", "reason": "its run.json records no sandbox"}
    return dict(box)


def is_sandboxed(box: dict[str, Any]) -> bool:
    """True when a run's :func:`sandbox_of` records the sandbox (:func:`spbench.run.sandbox.sandboxed`)."""
    return run_sandbox.sandboxed({"sandbox": box})


def unsandboxed_reason(boxes: dict[str, dict[str, Any]]) -> str:
    """Why an unsandboxed reproduction grants no tier: one line naming the seeds and what their run.json says."""
    why = sorted(
        {run_sandbox.unsandboxed_reason({"sandbox": box}) or "" for box in boxes.values() if not is_sandboxed(box)}
    )
    bad = [name for name, box in boxes.items() if not is_sandboxed(box)]
    return (
        f"not sandboxed ({', '.join(bad)}: {'; '.join(why)}): the reproduced tier needs the sandbox (docs/plugins.md)"
    )


_SEAL_NEEDS_SANDBOX = (
    "--sealed needs the model process in the sandbox, and this machine runs it unsandboxed ({why}): an "
    "unsandboxed plugin could read your seal and send it away. Run the sealed reproduction where bubblewrap "
    "works (docs/plugins.md); nothing of the sealed draw was rendered"
)


def _evaluate_run(
    spec: str,
    samples: pd.DataFrame,
    out: Path,
    run: dict[str, Any],
    vocab: Vocabulary,
    *,
    splits: Sequence[str],
    progress: bool,
    **extra: Any,
) -> None:
    evaluate(
        spec,
        samples,
        out,
        vocabulary=vocab,
        splits=splits,
        batch_size=int(run.get("batch_size", 32)),
        model_kwargs=dict(run.get("model_kwargs") or {}),
        seed=int((run.get("seeds") or {}).get("seed", 0)),
        fit=bool(run.get("fit", True)),
        latency_samples=0,
        progress=progress,
        **extra,
    )


def _correct(predictions: Path, ids: Sequence[str], labels: np.ndarray, vocab: Vocabulary) -> np.ndarray:
    """1.0 where the predictions file's argmax for ``ids`` equals ``labels``, else 0.0."""
    preds = read_predictions(predictions, vocab)
    position = {sid: i for i, sid in enumerate(preds.sample_ids.tolist())}
    missing = [s for s in ids if s not in position]
    if missing:
        raise InvalidSubmissionError(f"{predictions}: no prediction for {len(missing)} test samples ({missing[0]}, …)")
    rows = np.fromiter((position[s] for s in ids), dtype=np.int64, count=len(ids))
    correct: np.ndarray = (metrics.predict(preds.probs[rows]) == labels).astype(np.float64)
    return correct


def _frozen_split(seed: SeedScores) -> Split:
    split = seed.split
    return datasets.resolve_split(split["dataset"], split["split"], size=split["size"])


def _sealed_draws(seal: Seal, private: PrivateTypes, seeds: Iterable[SeedScores], tmp: Path) -> dict[str, SealedDraw]:
    """Seed name -> its sealed draw; each (dataset, size)'s union of unseen types rendered once."""
    groups: dict[tuple[str, str], list[SeedScores]] = {}
    for seed in seeds:
        groups.setdefault((seed.split["dataset"], seed.split["size"]), []).append(seed)
    draws: dict[str, SealedDraw] = {}
    for k, ((_dataset, size), members) in enumerate(groups.items()):
        splits = [_frozen_split(seed) for seed in members]
        draw = render_sealed(seal, splits, size, tmp / f"sealed-draw-{k}", private=private)
        draws |= {seed.name: draw.for_split(split) for seed, split in zip(members, splits)}
    return draws


def _sealed_seed(
    folder: Path,
    seed: SeedScores,
    draw: SealedDraw,
    spec: str,
    run: dict[str, Any],
    frozen: pd.DataFrame,
    vocab: Vocabulary,
    tmp: Path,
    progress: bool,
) -> dict[str, Any]:
    """One seed on its sealed draw: the gap between its frozen and sealed SP (:func:`paired_gap`) and what held it."""
    split = seed.split
    out = tmp / f"{seed.name}-sealed"
    _evaluate_run(
        spec,
        sealed_samples(frozen, draw),
        out,
        run,
        vocab,
        splits=("test",),
        progress=progress,
        image_cache_root=tmp / "sealed-image-cache",  # never the shared cache
    )
    test = draw.samples
    sealed_correct = _correct(
        out / PREDICTIONS_FILE, test["sample_id"].tolist(), vocab.encode(test["grasp_type"]), vocab
    )
    truth = datasets.truth_table(split["dataset"], split["split"], size=split["size"])
    truth = truth[truth["split"] == "test"]
    frozen_correct = _correct(
        folder / seed.name / PREDICTIONS_FILE, truth["sample_id"].tolist(), vocab.encode(truth["grasp_type"]), vocab
    )
    gap = paired_gap(frozen_correct, truth["object_type"], sealed_correct, test["object_type"])
    return {**gap, "sandbox": sandbox_of(out / "run.json")["kind"], "per_type": draw.per_type}


def reproduce_submission(
    folder: str | Path,
    *,
    work: str | Path | None = None,
    progress: bool = True,
    echo: Callable[[str], object] = print,
    ledger: str | Path | None = None,
    sealed: bool = False,
    seal: str | Path | None = None,
    private_catalogue: str | Path | None = None,
    unsafe_unsandboxed_seal: bool = False,
) -> dict[str, Any]:
    """Run a submission's plugin again on its frozen splits and compare with the submitted predictions.

    Needs each seed's ``run.json`` (spec, options, seed, batch size, splits).
    Adds a record to the ledger (``ledger``, default :data:`spbench.submission.ledger.DEFAULT_LEDGER`;
    atomically, under the entry's content hash) and returns it: per seed the
    largest absolute difference in probability and whether it is within
    :data:`REPRODUCE_ATOL`, the predictions' SHA-256 that was checked, what held
    the model process (``sandbox``), and where and with what it ran.  A seed is
    reproduced only when its predictions match *and* it ran sandboxed; otherwise
    the record says why under ``reason``.

    ``sealed``: also run each seed on its sealed draw (the seal at ``seal``, default
    :func:`spbench.submission.seal.default_seal_path`; private object types from the catalogue file
    ``private_catalogue``) and record the sealed SP, the frozen SP and their paired difference under
    ``sealed`` (:func:`spbench.submission.sealed.combine_seeds`).  A sealed run needs the sandbox: an
    unsandboxed plugin could read the seal file (and, with the network, send it away), so without it
    nothing runs (InvalidInputError), and a seed whose reproduction ran unsandboxed stops the sealed part.
    ``unsafe_unsandboxed_seal`` lifts that, for tests on a machine without the sandbox and a throwaway seal only.
    """
    folder = Path(folder)
    submission = load_submission(folder)
    vocab = load_vocabulary(submission.meta.vocabulary)
    # read before anything runs: a missing seal or a broken private catalogue fails at once
    the_seal = load_seal(seal) if sealed else None
    private = load_private_types(private_catalogue) if sealed else None
    if sealed and not unsafe_unsandboxed_seal:
        status = run_sandbox.sandbox_status()
        if not is_sandboxed(status):
            raise InvalidInputError(_SEAL_NEEDS_SANDBOX.format(why=status.get("reason", "no sandbox")))
    seeds: dict[str, dict[str, Any]] = {}
    boxes: dict[str, dict[str, Any]] = {}
    gaps: dict[str, dict[str, Any]] = {}
    failures: dict[str, str] = {}
    draws: dict[str, SealedDraw] | None = None
    with tempfile.TemporaryDirectory(prefix="spbench-reproduce-", dir=work) as tmp:
        for seed in submission.seeds:
            run = seed.records.get("run.json")
            if not run or not run.get("spec"):
                raise InvalidSubmissionError(
                    f"{folder / seed.name}: no run.json with the model spec; only an "
                    "entry made from `spbench evaluate` runs can be reproduced"
                )
            if not seed.predictions_included or seed.frozen_split is None:
                raise InvalidSubmissionError(
                    f"{folder / seed.name}: a frozen-split seed with its predictions is needed to reproduce it"
                )
            split = seed.split
            spec = _plugin_spec(str(run["spec"]), folder)
            echo(f"reproducing {submission.name} {seed.name}: {spec} on {split.get('split_name')}")
            samples = datasets.load_samples(split["dataset"], split["split"], size=split["size"])
            out = Path(tmp) / seed.name
            _evaluate_run(
                spec,
                samples,
                out,
                run,
                vocab,
                splits=tuple(run.get("splits") or ("val", "test")),
                progress=progress,
                split_hash=seed.split_hash,
            )
            boxes[seed.name] = sandbox_of(out / "run.json")
            mine = pd.read_parquet(folder / seed.name / PREDICTIONS_FILE)
            again = pd.read_parquet(out / PREDICTIONS_FILE)
            same_ids = mine["sample_id"].astype(str).tolist() == again["sample_id"].astype(str).tolist()
            diff = float("inf")
            if same_ids:
                a = mine[list(vocab.ids)].to_numpy(np.float64)
                b = again[list(vocab.ids)].to_numpy(np.float64)
                diff = float(np.max(np.abs(a - b))) if len(a) else 0.0
            matches = bool(same_ids and diff <= REPRODUCE_ATOL)
            sandboxed = is_sandboxed(boxes[seed.name])
            seeds[seed.name] = {
                "predictions_sha256": file_sha256(folder / seed.name / PREDICTIONS_FILE),
                "same_sample_ids": same_ids,
                "max_abs_difference": diff,
                "sandbox": boxes[seed.name]["kind"],
                "reproduced": matches and sandboxed,
            }
            verdict = "same predictions" if matches else "DIFFERS"
            echo(f"  max |difference| {diff:.3g}: {verdict}{'' if sandboxed else ' (NOT sandboxed)'}")
            if the_seal is not None and private is not None:
                if not sandboxed and not unsafe_unsandboxed_seal:
                    raise InvalidInputError(_SEAL_NEEDS_SANDBOX.format(why=boxes[seed.name].get("reason")))
                if draws is None:
                    echo(f"  rendering the sealed test scenes (seal {the_seal.seal_id})")
                    draws = _sealed_draws(the_seal, private, submission.seeds, Path(tmp))
                try:
                    g = _sealed_seed(folder, seed, draws[seed.name], spec, run, samples, vocab, Path(tmp), progress)
                except (PluginError, InvalidPredictionsError) as exc:  # it ran on the frozen scenes, not on these
                    failures[seed.name] = " ".join(str(exc).split())[:500]
                    echo(f"  the plugin failed on the sealed draw of {seed.name}: {failures[seed.name]}")
                    continue
                gaps[seed.name] = g
                echo(
                    f"  SP frozen {g['frozen_sp']['estimate']:.3f}, sealed {g['sealed_sp']['estimate']:.3f}; "
                    f"frozen − sealed {g['difference']['estimate']:+.3f} "
                    f"[{g['difference']['low']:+.3f}, {g['difference']['high']:+.3f}]"
                )
    sandboxed = all(is_sandboxed(box) for box in boxes.values())
    record: dict[str, Any] = {
        "format": "spbench-reproduction/1",
        "name": submission.name,
        "reproduced": all(s["reproduced"] for s in seeds.values()),
        "sandboxed": sandboxed,
        "tolerance": REPRODUCE_ATOL,
        "date": _dt.date.today().isoformat(),
        "toolkit_version": __version__,
        "machine": {k: environment_info()[k] for k in ("python", "platform", "cpu")},
        "seeds": seeds,
    }
    if not sandboxed:
        record["reason"] = unsandboxed_reason(boxes)
        echo(f"  {submission.name}: {record['reason']}")
    if the_seal is not None and private is not None:
        record["sealed"] = {
            "seal_id": the_seal.seal_id,
            "per_type": next((g["per_type"] for g in gaps.values()), None),
            "private_object_types": list(private.names),
            "private_catalogue_sha256": private.sha256,
            **(combine_seeds(list(gaps.values())) if gaps and not failures else {}),
            "seeds": {
                name: {k: v for k, v in g.items() if k not in ("replicates", "type_sums")} for name, g in gaps.items()
            },
        }
        if failures:
            record["sealed"] |= {"failed": failures, "flag": FAILED}
            record["reproduced"] = False
            failed = "; ".join(f"{name}: {message}" for name, message in failures.items())
            record["reason"] = "; ".join([*([record["reason"]] if "reason" in record else []), f"{FAILED} ({failed})"])
        if record["sealed"].get("flag"):
            echo(f"  {submission.name}: {record['sealed']['flag']} (sealed tier)")
    # an infinite difference (other ids) is stored as null
    path, key = record_reproduction(folder, record, None if ledger is None else Path(ledger))
    return {**record, "ledger": str(path), "content_sha256": key}
