"""The shortcut audit's featuriser (spbench.data.shortcuts) and the colour-histogram
baseline share one colour-histogram function: the same arrays at both call sites."""

from __future__ import annotations

import numpy as np
import pytest

from spbench.baselines.colour_histogram import ColourHistogramModel
from spbench.baselines.common import focus_histograms
from spbench.data.shortcuts import channel_histograms, colour_histograms


def _old_audit_histograms(rgb, gaze_xy, bins=16, window=0.25):
    """The audit's featuriser as it was before it called channel_histograms (a plain loop)."""
    h, w = rgb.shape[:2]
    cx, cy = int(gaze_xy[0] * w), int(gaze_xy[1] * h)
    half = max(2, int(window * min(h, w) / 2))
    crop = rgb[max(0, cy - half) : cy + half, max(0, cx - half) : cx + half]
    feats = []
    for region in (rgb, crop):
        for c in range(3):
            counts = np.bincount((region[..., c].ravel().astype(np.int64) * bins) // 256, minlength=bins)
            feats.append(counts / max(1, counts.sum()))
    return np.concatenate(feats).astype(np.float64)


def test_channel_histograms_hand_worked():
    region = np.array([[[0, 255, 128], [127, 255, 129]]], dtype=np.uint8)  # 2 pixels
    got = channel_histograms(region, bins=2)
    np.testing.assert_array_equal(got, [1.0, 0.0, 0.0, 1.0, 0.0, 1.0])
    np.testing.assert_array_equal(channel_histograms(np.zeros((0, 5, 3), np.uint8), bins=4), np.zeros(12))


@pytest.mark.parametrize("shape", [(64, 64), (37, 50), (20, 24)])
def test_audit_histograms_are_bit_identical_to_the_old_loop(rng, shape):
    for _ in range(5):
        rgb = rng.integers(0, 256, size=(*shape, 3), dtype=np.uint8)
        gaze = tuple(rng.uniform(0, 1, size=2))
        for bins, window in ((16, 0.25), (8, 0.4)):
            np.testing.assert_array_equal(
                colour_histograms(rgb, gaze, bins, window), _old_audit_histograms(rgb, gaze, bins, window)
            )
    edge = rng.integers(0, 256, size=(*shape, 3), dtype=np.uint8)
    np.testing.assert_array_equal(colour_histograms(edge, (1.0, 1.0)), _old_audit_histograms(edge, (1.0, 1.0)))


def test_both_call_sites_give_identical_arrays(rng):
    # the baseline's inputs: 64x64 images; its window of share 0.25 is the audit's window 0.25
    images = rng.integers(0, 256, size=(8, 64, 64, 3), dtype=np.uint8)
    focus = rng.uniform(0, 1, size=(8, 2))
    model = ColourHistogramModel()
    crop = model.features(images, focus)
    model.whole_image = True  # a dataset without gaze: the whole image
    whole = model.features(images, focus)
    for i in range(len(images)):
        audit = colour_histograms(images[i], tuple(focus[i]))
        np.testing.assert_array_equal(crop[i], audit[48:])
        np.testing.assert_array_equal(whole[i], audit[:48])
        np.testing.assert_array_equal(crop[i], focus_histograms(images[i : i + 1], focus[i : i + 1])[0])
