"""Reproduce a submission: run its plugin again on its frozen splits and compare with its predictions.

``spbench leaderboard reproduce NAME`` (a maintainer's check, minutes per seed) records the outcome in
the maintainer's ledger (:mod:`spbench.submission.ledger`, outside every submission folder), keyed by the entry's
content hash; :func:`spbench.submission.verify.reproduction_status` reads it for the site. This sits
above :mod:`spbench.submission.load` and :mod:`spbench.submission.verify` (it loads a submission, then uses the runner),
so neither of them imports it.
"""

from __future__ import annotations

import datetime as _dt
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from spbench.data import datasets
from spbench.errors import InvalidSubmissionError
from spbench.io import file_sha256
from spbench.run import environment_info, evaluate
from spbench.run.registry import _split_spec, is_file_spec
from spbench.submission.ledger import record_reproduction
from spbench.submission.load import load_submission
from spbench.submission.verify import REPRODUCE_ATOL
from spbench.tables.predictions import PREDICTIONS_FILE
from spbench.version import __version__
from spbench.vocabulary import load_vocabulary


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


def reproduce_submission(
    folder: str | Path,
    *,
    work: str | Path | None = None,
    progress: bool = True,
    echo=print,
    ledger: str | Path | None = None,
) -> dict:
    """Run a submission's plugin again on its frozen splits and compare with the submitted predictions.

    Needs each seed's ``run.json`` (spec, options, seed, batch size, splits).
    Adds a record to the ledger (``ledger``, default :data:`spbench.submission.ledger.DEFAULT_LEDGER`;
    atomically, under the entry's content hash) and returns it: per seed the
    largest absolute difference in probability and whether it is within
    :data:`REPRODUCE_ATOL`, the predictions' SHA-256 that was checked, and where
    and with what it ran.
    """
    folder = Path(folder)
    submission = load_submission(folder)
    vocab = load_vocabulary(submission.meta.vocabulary)
    seeds: dict = {}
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
            evaluate(
                spec,
                samples,
                out,
                vocabulary=vocab,
                splits=tuple(run.get("splits") or ("val", "test")),
                batch_size=int(run.get("batch_size", 32)),
                model_kwargs=dict(run.get("model_kwargs") or {}),
                seed=int((run.get("seeds") or {}).get("seed", 0)),
                fit=bool(run.get("fit", True)),
                latency_samples=0,
                split_hash=seed.split_hash,
                progress=progress,
            )
            mine = pd.read_parquet(folder / seed.name / PREDICTIONS_FILE)
            again = pd.read_parquet(out / PREDICTIONS_FILE)
            same_ids = mine["sample_id"].astype(str).tolist() == again["sample_id"].astype(str).tolist()
            diff = float("inf")
            if same_ids:
                a = mine[list(vocab.ids)].to_numpy(np.float64)
                b = again[list(vocab.ids)].to_numpy(np.float64)
                diff = float(np.max(np.abs(a - b))) if len(a) else 0.0
            seeds[seed.name] = {
                "predictions_sha256": file_sha256(folder / seed.name / PREDICTIONS_FILE),
                "same_sample_ids": same_ids,
                "max_abs_difference": diff,
                "reproduced": bool(same_ids and diff <= REPRODUCE_ATOL),
            }
            echo(f"  max |difference| {diff:.3g}: {'reproduced' if seeds[seed.name]['reproduced'] else 'DIFFERS'}")
    record = {
        "format": "spbench-reproduction/1",
        "name": submission.name,
        "reproduced": all(s["reproduced"] for s in seeds.values()),
        "tolerance": REPRODUCE_ATOL,
        "date": _dt.date.today().isoformat(),
        "toolkit_version": __version__,
        "machine": {k: environment_info()[k] for k in ("python", "platform", "cpu")},
        "seeds": seeds,
    }
    # an infinite difference (other ids) is stored as null
    path, key = record_reproduction(folder, record, None if ledger is None else Path(ledger))
    return {**record, "ledger": str(path), "content_sha256": key}
