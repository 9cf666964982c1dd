"""The colour-histogram featuriser shared by the dataset's shortcut audit and the colour-histogram baseline.

Its own module, with numpy only, because the model process imports it through ``spbench.baselines.common``: the
audit (:mod:`spbench.data.shortcuts`) brings pandas, scikit-learn and the split code, which a model
process never needs (its start-up is paid by every evaluation).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BINS", "channel_histograms"]

#: Bins per colour channel of the featuriser's default.
BINS = 16


def channel_histograms(region: np.ndarray, bins: int = BINS) -> np.ndarray:
    """Per-channel colour histograms of an (..., 3) RGB uint8 region: a (3 * bins,) float64
    vector, red then green then blue, each channel's summing to 1 over the region's pixels
    (all zeros for an empty region).  Bin of a value v: ``v * bins // 256``.

    The one colour-histogram featuriser: the shortcut audit
    (:func:`spbench.data.shortcuts.colour_histograms`)
    and the colour-histogram baseline (``spbench.baselines.common.focus_histograms``) both call it;
    they differ only in which region they pass.
    """
    pixels = np.asarray(region).reshape(-1, 3)
    if len(pixels) == 0:  # a window outside the image: no colour information
        return np.zeros(3 * bins, dtype=np.float64)
    codes = (pixels.astype(np.int64) * bins) // 256 + np.arange(3) * bins
    return np.bincount(codes.ravel(), minlength=3 * bins) / len(pixels)
