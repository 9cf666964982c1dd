"""Post-hoc calibrators, fitted on the seen validation split (docs/protocol.md §4).

Three calibrators with the scikit-learn shape::

    cal = TemperatureScaling().fit(probs_val, labels_val)
    calibrated = cal.transform(probs_test)

- :class:`TemperatureScaling` (TS, Guo et al. 2017): one temperature ``T``;
  ``softmax(log p / T)``.
- :class:`DirichletCalibration` (DC, Kull et al. 2019): ``softmax(W log p + b)``
  with ODIR regularisation (off-diagonal weights and biases penalised
  separately), ``λ`` and ``μ`` picked by stratified k-fold cross-validation.
- :class:`DensityAwareCalibration` (DAC, Tomani et al. 2023): a sample-wise
  temperature from k-nearest-neighbour distances of the model's features to
  the fitting set's features, combined with a base calibrator.  Needs the
  model's ``features``; without them it raises
  :class:`CalibrationNeedsFeaturesError` (reports show "n/a").

Inputs: ``probs`` is ``(N, K)`` with non-negative finite rows summing to
1 ± 1e-4, ``labels`` is ``(N,)`` integer class indices in ``[0, K)``,
``features`` is ``(N, D)`` finite.  Everything is computed in float64 and
returned as float64 probabilities (the caller stores float32).  Zero
probabilities are clipped to ``1e-12`` before taking logs.

Each fitted calibrator round-trips through JSON (``"format":
"spbench-calibrator/1"``): ``cal.save(path)`` (atomic, via :mod:`spbench.io`)
and :func:`load_calibrator` (any of the three);
``to_dict()`` / :func:`calibrator_from_dict` are the in-memory forms.
:data:`CALIBRATORS` maps the protocol names ``temperature``, ``dirichlet``,
``density_aware`` to the classes.

The package's modules, by concern: :mod:`~spbench.scoring.calibration.base` (the
protocol, the registry, save / load), :mod:`~spbench.scoring.calibration.numerics`,
:mod:`~spbench.scoring.calibration.temperature`, :mod:`~spbench.scoring.calibration.dirichlet`,
:mod:`~spbench.scoring.calibration.selection` (the (λ, μ) cross-validation's folds
and tie rule) and :mod:`~spbench.scoring.calibration.density_aware`.  The package
exports the calibrators and the registry; a tuning constant (``CV_MAX_SAMPLES``,
``TS_NEWTON_MIN_ROWS``, ``TRANSFORM_BLOCK``, ...) is read from, and patched in, its own submodule.
"""

from __future__ import annotations

# Each module registers its calibrator as it is imported: the three imports below, kept in
# this order (``isort: split``), give CALIBRATORS its order (temperature, dirichlet, density_aware).
from spbench.scoring.calibration.temperature import TemperatureScaling

# isort: split
from spbench.scoring.calibration.dirichlet import DirichletCalibration

# isort: split
from spbench.scoring.calibration.density_aware import DensityAwareCalibration

# isort: split
from spbench.scoring.calibration.base import (
    CALIBRATOR_FORMAT,
    CALIBRATOR_SCHEMA,
    CALIBRATORS,
    CalibrationNeedsFeaturesError,
    Calibrator,
    NotFittedError,
    calibrator_from_dict,
    load_calibrator,
)

__all__ = [
    "CALIBRATORS",
    "CALIBRATOR_FORMAT",
    "CALIBRATOR_SCHEMA",
    "CalibrationNeedsFeaturesError",
    "Calibrator",
    "DensityAwareCalibration",
    "DirichletCalibration",
    "NotFittedError",
    "TemperatureScaling",
    "calibrator_from_dict",
    "load_calibrator",
]
