"""Paired comparison of two models scored on the same samples (docs/protocol.md §8).

Both models' per-sample correctness is resampled with the *same* draws
(object types by default), so the interval of the difference accounts for
the two being evaluated on identical images.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spbench.errors import InvalidPredictionsError
from spbench.scoring import metrics, stats
from spbench.tables.predictions import Predictions
from spbench.tables.truth import GroundTruth, align

#: The scores.json accuracy field of each scored split.
ACCURACY_OF_SPLIT = {"val": "conventional_accuracy", "test": "semantic_projection_accuracy"}


def compare(
    a: Predictions,
    b: Predictions,
    truth: GroundTruth,
    *,
    n_resamples: int = stats.DEFAULT_N_RESAMPLES,
    seed: int = 0,
    bootstrap_unit: str = "object",
    names: tuple[str, str] = ("A", "B"),
) -> dict[str, Any]:
    """Accuracy of A and B and the paired interval of A − B on the seen and unseen sides."""
    pa, ta = align(a, truth, source=names[0])
    pb, tb = align(b, truth, source=names[1])
    if not np.array_equal(ta.sample_ids, tb.sample_ids):  # align orders both by the truth table
        raise InvalidPredictionsError("the two prediction files do not cover the same samples")
    out = {"bootstrap": {"unit": bootstrap_unit, "n_resamples": n_resamples, "seed": seed}, "models": list(names)}
    for split, key in ACCURACY_OF_SPLIT.items():
        m = ta.mask(split)
        if not m.any():
            continue
        clusters = ta.object_type[m] if bootstrap_unit == "object" else None
        plan = stats.make_plan(int(m.sum()), clusters=clusters, n_resamples=n_resamples, seed=seed)
        ca = (metrics.predict(pa.probs[m]) == ta.labels[m]).astype(np.float64)
        cb = (metrics.predict(pb.probs[m]) == ta.labels[m]).astype(np.float64)
        out[key] = {
            names[0]: stats.bootstrap_mean(ca, plan=plan).to_dict(),
            names[1]: stats.bootstrap_mean(cb, plan=plan).to_dict(),
            "difference": stats.paired_bootstrap_difference("mean", ca, cb, plan=plan).to_dict(),
        }
    return out
