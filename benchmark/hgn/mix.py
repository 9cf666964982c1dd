"""The real-world mix (docs/protocol.md §7, paper §6.7).

All seen-validation samples plus unseen-test samples in a given proportion
(paper: 80 / 20, i.e. 2000 validation and 500 test images), the test samples
drawn without replacement with a fixed seed.  The composition is part of the
report (:meth:`MixComposition.to_dict`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spbench.errors import InvalidInputError

__all__ = ["MixComposition", "real_world_mix"]


@dataclass(frozen=True)
class MixComposition:
    """Rows of the mix (``indices`` into the input rows, seen-validation first)
    and how it was made.  ``achieved_seen_share`` differs from the requested
    share only when there were too few unseen-test samples (then all are used)."""

    indices: NDArray[np.int64] = field(repr=False)
    n_seen_validation: int
    n_unseen_test: int
    n_unseen_available: int
    requested_seen_share: float
    achieved_seen_share: float
    seed: int
    n_seen_object_types: int | None = None
    n_unseen_object_types: int | None = None
    note: str = ""

    @property
    def n(self) -> int:
        return int(self.indices.size)

    def to_dict(self) -> dict[str, int | float | str | None]:
        """JSON-ready composition (without the row indices)."""
        return {
            "n_samples": self.n,
            "n_seen_validation": self.n_seen_validation,
            "n_unseen_test": self.n_unseen_test,
            "n_unseen_available": self.n_unseen_available,
            "requested_seen_share": self.requested_seen_share,
            "achieved_seen_share": self.achieved_seen_share,
            "seed": self.seed,
            "n_seen_object_types": self.n_seen_object_types,
            "n_unseen_object_types": self.n_unseen_object_types,
            "note": self.note,
        }


def real_world_mix(
    split: ArrayLike,
    *,
    seen_share: float = 0.8,
    seed: int = 0,
    object_type: ArrayLike | None = None,
    validation: str = "val",
    test: str = "test",
) -> MixComposition:
    """Build the mix from a per-row ``split`` array (``"val"`` / ``"test"``; other
    values are ignored).  ``seen_share`` is the share of seen-validation samples
    in the mix (0.8 for 80 / 20): all of them are used and
    round(n_val · (1 − s) / s) unseen-test samples are drawn."""
    s = np.asarray(split).astype(str)
    if not 0.0 < seen_share <= 1.0:
        raise InvalidInputError(f"real-world mix: seen_share must lie in (0, 1], found {seen_share}")
    val_idx = np.flatnonzero(s == validation)
    test_idx = np.flatnonzero(s == test)
    if val_idx.size == 0:
        raise InvalidInputError(
            f"real-world mix: no rows with split {validation!r}; the mix needs seen validation samples"
        )
    want = int(round(val_idx.size * (1.0 - seen_share) / seen_share))
    note = ""
    if want > test_idx.size:
        note = (
            f"only {test_idx.size} unseen-test samples for the {want} that a {seen_share:.0%} seen share "
            "needs: all were used"
        )
        want = test_idx.size
    rng = np.random.default_rng(seed)
    drawn = np.sort(rng.choice(test_idx, size=want, replace=False)) if want else np.array([], dtype=np.int64)
    idx = np.concatenate([val_idx, drawn]).astype(np.int64)
    n_seen_types = n_unseen_types = None
    if object_type is not None:
        ot = np.asarray(object_type).astype(str)
        if ot.shape != s.shape:
            raise InvalidInputError("real-world mix: object_type must have one entry per row")
        n_seen_types = int(np.unique(ot[val_idx]).size)
        n_unseen_types = int(np.unique(ot[drawn]).size)
    return MixComposition(
        indices=idx,
        n_seen_validation=int(val_idx.size),
        n_unseen_test=int(drawn.size),
        n_unseen_available=int(test_idx.size),
        requested_seen_share=float(seen_share),
        achieved_seen_share=float(val_idx.size / idx.size),
        seed=int(seed),
        n_seen_object_types=n_seen_types,
        n_unseen_object_types=n_unseen_types,
        note=note,
    )
