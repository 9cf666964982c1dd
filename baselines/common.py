"""Shared helpers of the bundled baselines: pure functions over numpy arrays.

Nothing here imports torch: the uniform and colour-histogram baselines run on
the core install.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from spbench.data.histograms import channel_histograms
from spbench.errors import InvalidInputError, PluginError
from spbench.plugin import LEARNED_VOCABULARY, LabelledSamples
from spbench.vocabulary import load_vocabulary

#: Grey used to pad crops that reach past the image border (0 after mean = std = 0.5 normalising).
PAD_VALUE = 128


def as_image_list(images: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
    """A batch's images as a list of (H, W, 3) uint8 arrays (a 4-D array or a list of 3-D ones)."""
    if isinstance(images, np.ndarray) and images.ndim == 4:
        return list(images)
    out = [np.asarray(img) for img in images]
    for i, img in enumerate(out):
        if img.ndim != 3 or img.shape[2] != 3:
            raise InvalidInputError(f"image {i} of the batch has shape {img.shape}; expected (H, W, 3) RGB")
    return out


def focus_window(shape: tuple[int, int], gaze_xy: Sequence[float], share: float) -> tuple[int, int, int]:
    """Top-left corner (row, col) and side in pixels of the square window of side
    ``share`` x the shorter image side centred on the normalised gaze (x, y)."""
    h, w = shape
    side = max(2, round(share * min(h, w)))
    cx = int(np.floor(float(gaze_xy[0]) * w))
    cy = int(np.floor(float(gaze_xy[1]) * h))
    return cy - side // 2, cx - side // 2, side


def focus_crop(image: np.ndarray, gaze_xy: Sequence[float], share: float, pad_value: int = PAD_VALUE) -> np.ndarray:
    """The (side, side, 3) window around the gaze (:func:`focus_window`); pixels past the
    border are ``pad_value`` so that the crop's scale never depends on where the gaze is."""
    h, w = image.shape[:2]
    top, left, side = focus_window((h, w), gaze_xy, share)
    out = np.full((side, side, image.shape[2]), pad_value, dtype=image.dtype)
    r0, c0 = max(0, top), max(0, left)
    r1, c1 = min(h, top + side), min(w, left + side)
    if r0 < r1 and c0 < c1:
        out[r0 - top : r1 - top, c0 - left : c1 - left] = image[r0:r1, c0:c1]
    return out


def focus_histograms(
    images: np.ndarray | Sequence[np.ndarray], focus: np.ndarray, *, bins: int = 16, share: float = 0.25
) -> np.ndarray:
    """Per-channel colour histograms of the window around each gaze: (B, 3 * bins) float64.

    Each channel's histogram sums to 1 over the window's pixels inside the image
    (padding is not counted).  Bin of a value v: ``v * bins // 256``.  The featuriser is
    :func:`spbench.data.histograms.channel_histograms`, the shortcut audit's.
    """
    imgs = as_image_list(images)
    focus = np.asarray(focus, dtype=np.float64)
    out = np.zeros((len(imgs), 3 * bins), dtype=np.float64)
    for i, img in enumerate(imgs):
        h, w = img.shape[:2]
        top, left, side = focus_window((h, w), focus[i], share)
        # an empty window (gaze outside the image) gives zeros: no colour information
        out[i] = channel_histograms(img[max(0, top) : min(h, top + side), max(0, left) : min(w, left + side)], bins)
    return out


def classifier_probs(classifier: Any, x: np.ndarray, n_classes: int) -> np.ndarray:  # scikit-learn: untyped
    """(N, n_classes) float64 probabilities of a fitted scikit-learn classifier whose
    ``classes_`` are class indices; classes it never saw get probability 0."""
    raw = classifier.predict_proba(x)
    probs = np.zeros((len(x), n_classes), dtype=np.float64)
    probs[:, np.asarray(classifier.classes_, dtype=np.int64)] = raw
    return probs


def to_float32_probs(probs: np.ndarray) -> np.ndarray:
    """float32 probabilities whose rows sum to 1 after the cast (the float64 sum is exact enough:
    only the cast is corrected, by renormalising in float64 before casting)."""
    p = np.clip(np.asarray(probs, dtype=np.float64), 0.0, None)
    p /= p.sum(axis=1, keepdims=True)
    return p.astype(np.float32)


def uniform_probs(n: int, n_classes: int) -> np.ndarray:
    """(n, n_classes) float32 rows of 1 / n_classes (what an unfitted model answers)."""
    return np.full((n, n_classes), 1.0 / n_classes, dtype=np.float32)


def check_fit_inputs(train: LabelledSamples, *, model: str) -> None:
    """Refuse an empty training set with a message naming the model."""
    if len(train) == 0:
        raise PluginError(f"{model}: fit received no training samples; the split's train side is empty")


def declared_vocabulary(vocabulary: str | None) -> tuple[str, int]:
    """``(metadata vocabulary, K before fit)`` of a trainable baseline: without a ``vocabulary``
    option it learns the run's in ``fit`` (declared ``learned``; K of v1 until then), else the
    given one is fixed (a name or file, compared by content by the runner)."""
    if vocabulary is None:
        return LEARNED_VOCABULARY, load_vocabulary("v1").n_classes
    return str(vocabulary), load_vocabulary(vocabulary).n_classes


def fit_context(train: LabelledSamples, declared: str, n_classes: int) -> tuple[int, bool]:
    """What ``fit`` learns from the runner (``train.extra``): the number of classes (the run's
    vocabulary when the model declares ``learned``, else ``n_classes``) and whether the samples
    have no gaze (``focus: none``: crop the whole image, not a window around the centre)."""
    extra = getattr(train, "extra", None) or {}
    if declared == LEARNED_VOCABULARY and extra.get("vocabulary"):
        n_classes = len(extra["vocabulary"]["grasp_types"])
    labels = np.asarray(train.labels)
    if len(labels) and int(labels.max()) >= n_classes:
        raise InvalidInputError(
            f"fit received label {int(labels.max())} but the model has {n_classes} classes; "
            "pass the run's vocabulary (-o vocabulary=FILE) or let the model learn it"
        )
    return n_classes, extra.get("focus") == "none"


def refuse_without_gaze(whole: bool, given: dict[str, Any], *, model: str) -> None:
    """On samples without gaze (``whole``, from :func:`fit_context`), refuse the options the user
    gave (``given``: name -> value, only those given) that apply only around a focus point: they would
    be silently replaced by the whole image while run.json records them (issue 25, point 2)."""
    if whole and given:
        shown = " -o ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in given.items())
        raise PluginError(
            f"{model}: -o {shown} cannot apply: the samples have no gaze (focus: none), so there is no "
            "focus point to crop around; drop the option (without gaze the model uses the whole image)"
        )


def quiet() -> bool:
    """Whether the run asked for no progress output (``spbench evaluate --quiet`` sets
    ``SPBENCH_QUIET=1`` for the model process)."""
    return os.environ.get("SPBENCH_QUIET", "") not in ("", "0")


def notice(message: str) -> None:
    """One line on stderr before a long step the user would otherwise not see (unless quiet)."""
    if not quiet():
        print(message, file=sys.stderr, flush=True)
