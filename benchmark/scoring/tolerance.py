"""How a re-scored ``scores.json`` is compared with the submitted one: a tolerance per field.

Re-scoring runs the same code on the same predictions and frozen split, but not on the same
machine: another CPU's BLAS kernels, thread count or libm round differently, and a number
that comes out of a fitted calibrator or an optimiser moves in its last digits.  Editing a
file moves a number by far more.  So every field of scores.json belongs to one of three
kinds (docs/leaderboard.md has the table and the reasons):

``exact``
    Strings, booleans, whole numbers (counts, sample numbers, seeds, resample counts), hashes
    and the accuracies of the predictions themselves (ratios of counts: conventional and SP
    accuracy, per-class recall, chance lines, label-noise and flag shares).  Nothing but
    counting goes into them, so any difference is an edit.
``reduction``
    Floating-point reductions over the predictions with no fit: the raw calibration metrics
    (ECE, MCE, Brier, NLL) and the bootstrap interval bounds.  Their order of operations and
    the vector code of ``log`` / ``exp`` may differ by CPU: ``|a - b| <= 1e-12 + 1e-9·|b|``.
``fitted``
    Everything a fitted calibrator or an optimiser produces: a calibrator's parameters and
    every metric of the calibrated probabilities, and the HGN block.  The fits are polished to
    a stationary point (so they agree to ~1e-11 across OpenBLAS kernels), and the tolerance
    ``|a - b| <= 1e-6 + 1e-6·|b|`` leaves a wide margin above that while staying a thousand
    times below the smallest printed step of the site (0.1 percentage point, 0.001).

A difference within tolerance cannot move anything shown: the site prints and ranks the
re-scored numbers, never the submitted ones.  The tolerance only decides whether the submitted
file is consistent with its predictions.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from spbench.io import to_jsonable

#: Top-level scores.json fields that say where and with what a file was made, not what it measures.
IGNORED_FIELDS = ("toolkit_version", "predictions", "files")


@dataclass(frozen=True)
class Tolerance:
    """Two numbers agree when ``|a - b| <= atol + rtol * |b|`` (``b`` the re-scored one)."""

    kind: str
    atol: float
    rtol: float
    reason: str

    def allows(self, submitted: float, recomputed: float) -> bool:
        if not (math.isfinite(submitted) and math.isfinite(recomputed)):
            return (math.isnan(submitted) and math.isnan(recomputed)) or submitted == recomputed
        return abs(submitted - recomputed) <= self.atol + self.rtol * abs(recomputed)

    def describe(self) -> str:
        if self.atol == 0 and self.rtol == 0:
            return f"{self.kind}: must be equal"
        return f"{self.kind}: |a - b| <= {self.atol:g} + {self.rtol:g}·|b|"


EXACT = Tolerance("exact", 0.0, 0.0, "counts, ids, hashes, options and accuracies of the predictions (count ratios)")
REDUCTION = Tolerance(
    "reduction", 1e-12, 1e-9, "floating-point reductions with no fit (order of sums, vector log/exp differ by CPU)"
)
FITTED = Tolerance(
    "fitted",
    1e-6,
    1e-6,
    "fitted calibrators and optimisers (BLAS kernels move where a fit ends, ~1e-11 after polishing)",
)
TOLERANCES = (EXACT, REDUCTION, FITTED)

#: (pattern over a leaf path, tolerance), first match wins.  Paths are ``a.b[0].c`` as
#: :func:`leaves` writes them.  A float that no pattern names is compared as a ``reduction``.
FIELD_RULES: tuple[tuple[re.Pattern[str], Tolerance], ...] = tuple(
    (re.compile(pattern), tolerance)
    for pattern, tolerance in (
        (r"^calibration\.raw\.sides\.[^.]+\.accuracy$", EXACT),
        (r"^calibration\.raw\.", REDUCTION),
        (r"^calibration\.", FITTED),  # every fitted calibrator: params and calibrated metrics
        (r"^hgn(\.|$)", FITTED),  # routing over calibrated confidences, latency draws
        (r"^(conventional|semantic_projection)_accuracy\.estimate$", EXACT),
        (r"^(conventional|semantic_projection)_accuracy\.", REDUCTION),  # bootstrap quantiles
        (r"^(n|chance|chance_lines|label_noise|per_class_recall|model_flags|bootstrap|n_bins)(\.|\[|$)", EXACT),
    )
)


def tolerance_for(path: str, value: object = None) -> Tolerance:
    """The :class:`Tolerance` of the scores.json field at ``path`` (whole numbers are always exact)."""
    if not isinstance(value, float):  # text, booleans and whole numbers
        return EXACT
    for pattern, tolerance in FIELD_RULES:
        if pattern.search(path):
            return tolerance
    return REDUCTION


def leaves(value: object, path: str = "") -> Iterator[tuple[str, object]]:
    """``(path, leaf)`` of a JSON-like value: ``{"a": {"b": [1]}}`` gives ``("a.b[0]", 1)``."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            yield from leaves(item, f"{path}.{key}" if path else str(key))
    elif isinstance(value, list):
        for k, item in enumerate(value):
            yield from leaves(item, f"{path}[{k}]")
    else:
        yield path, value


def _number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass(frozen=True)
class FieldDifference:
    """One field where the submitted scores.json and the re-scored one differ."""

    path: str
    submitted: object
    recomputed: object
    tolerance: Tolerance
    #: True: a numerical difference within the field's tolerance (not a problem)
    within: bool
    missing: bool = False  # the field is absent from the submitted file
    extra: bool = False  # the submitted file has a field scoring does not produce

    @property
    def size(self) -> float:
        """|submitted - re-scored| for two numbers, else NaN."""
        if _number(self.submitted) and _number(self.recomputed):
            return abs(float(self.submitted) - float(self.recomputed))  # type: ignore[arg-type]
        return math.nan

    def describe(self) -> str:
        if self.missing:
            return f"{self.path}: missing (re-scoring gives {self.recomputed!r})"
        if self.extra:
            return f"{self.path}: submitted {self.submitted!r}, not produced by scoring"
        if self.within:
            return f"{self.path}: numerical difference {self.size:.2g} within tolerance ({self.tolerance.describe()})"
        by = f": differs by {self.size:.3g}" if math.isfinite(self.size) else ""
        return (
            f"{self.path}: submitted {self.submitted!r}, re-scoring gives {self.recomputed!r}{by} "
            f"({self.tolerance.describe()}): the file was edited, or made from other predictions"
        )


def compare_scores(submitted: Mapping[str, object], recomputed: Mapping[str, object]) -> list[FieldDifference]:
    """Every field where ``submitted`` differs from ``recomputed`` (both scores.json documents), each
    judged by its tolerance (:func:`tolerance_for`); missing and extra fields are problems."""

    def flat(doc: Mapping[str, object]) -> dict[str, object]:
        return {k: v for k, v in leaves(to_jsonable(doc)) if re.split(r"[.\[]", k, maxsplit=1)[0] not in IGNORED_FIELDS}

    mine, truth = flat(submitted), flat(recomputed)
    out = []
    for key in sorted(set(mine) | set(truth)):
        if key not in truth:
            out.append(FieldDifference(key, mine[key], None, EXACT, within=False, extra=True))
            continue
        if key not in mine:
            out.append(FieldDifference(key, None, truth[key], EXACT, within=False, missing=True))
            continue
        a, b = mine[key], truth[key]
        if _number(a) and _number(b):
            fa, fb = float(a), float(b)  # type: ignore[arg-type]
            # two whole numbers are counts (exact); a float on either side takes the field's rule
            tolerance = tolerance_for(key, fb if isinstance(a, float) or isinstance(b, float) else int(fb))
            if fa == fb or (math.isnan(fa) and math.isnan(fb)):
                continue
            out.append(FieldDifference(key, a, b, tolerance, within=tolerance.allows(fa, fb)))
        elif type(a) is not type(b) or a != b:
            out.append(FieldDifference(key, a, b, EXACT, within=False))
    return out


def problems(differences: list[FieldDifference], *, limit: int = 8) -> list[str]:
    """The differences beyond tolerance, one line each (at most ``limit``, then a count)."""
    lines = [d.describe() for d in differences if not d.within]
    if len(lines) > limit:
        lines = [*lines[:limit], f"... and {len(lines) - limit} more fields"]
    return lines


def within_note(differences: list[FieldDifference]) -> str | None:
    """One line on the differences within tolerance ("3 numbers differ within tolerance, largest
    4.3e-09 at …"), or None when every number re-scored to the bit."""
    near = [d for d in differences if d.within]
    if not near:
        return None
    worst = max(near, key=lambda d: d.size)
    n = len(near)
    return (
        f"{n} number{'s' if n != 1 else ''} differ{'s' if n == 1 else ''} numerically within tolerance "
        f"(largest {worst.size:.2g} at {worst.path}, {worst.tolerance.kind})"
    )
