"""colour-histogram: the appearance shortcut, as a model.

Per-channel colour histograms of a square window around the focus point,
standardised, then a multinomial logistic regression (scikit-learn) trained on
the seen train split.  GraspSynth fixes each object type's appearance, so
colour identifies a *seen* type (and with it its grasp type) and says nothing
about an unseen one: this model should be strong on the seen validation split
and fall towards chance on unseen types.  No torch.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from spbench.baselines.common import (
    check_fit_inputs,
    classifier_probs,
    declared_vocabulary,
    fit_context,
    focus_histograms,
    refuse_without_gaze,
    to_float32_probs,
    uniform_probs,
)
from spbench.errors import PluginError
from spbench.plugin import Batch, GraspModel, LabelledSamples, ModelMetadata, ModelOutput

RESOLUTION = (64, 64)


#: The side of the focus window, as a share of the shorter image side, unless ``window`` is given.
WINDOW = 0.25
#: The views the model can take: the focus window, or (a dataset without gaze) the whole image.
VIEWS = {
    None: "the focus window (the whole image for a dataset without gaze)",
    False: "the focus window",
    True: "the whole image",
}


def training_budget(bins: int, C: float, whole_image: bool | None = None) -> str:
    """``ModelMetadata.training_budget`` of a configuration (the default's fit took 3-8 s on 2 shared cores);
    ``whole_image`` is the view fit used (None: not fitted yet, both named)."""
    return (
        f"fitted: standardised logistic regression (C {C:g}) on {bins}-bin RGB histograms of "
        f"{VIEWS[whole_image]} of the seen train split; seconds on 2 CPU cores"
    )


def declaration(bins: int, C: float, n_classes: int, vocabulary: str, whole_image: bool | None = None) -> ModelMetadata:
    """The model's metadata; ``whole_image`` is the view ``fit`` chose (None before ``fit``: both named),
    so the backbone and description say what the model really looked at."""
    return ModelMetadata(
        name="colour-histogram",
        version="1.0.0",
        parameters=(3 * bins + 1) * n_classes,
        backbone=f"colour histograms of {VIEWS[whole_image]} (no network)",
        pretraining="none",
        training_budget=training_budget(bins, C, whole_image),
        roles=("edge",),
        input_resolution=RESOLUTION,
        uses_focus_point=whole_image is not True,
        latency_source="measured",
        vocabulary=vocabulary,
        description=f"{bins}-bin RGB histograms of {VIEWS[whole_image]} + logistic regression "
        "(the appearance shortcut)",
    )


class ColourHistogramModel(GraspModel):
    """Focus-window colour histograms -> logistic regression.

    ``bins`` per channel, window side ``window`` x the shorter image side,
    inverse regularisation ``C``; ``seed`` fixes the solver's randomness.
    Features returned: the (3 * bins) histogram vector.  Before ``fit`` it
    answers uniform probabilities.
    """

    #: Metadata of the default configuration (``spbench models list --details`` reads it without
    #: constructing the model); each instance sets its own.
    metadata = declaration(16, 1.0, 13, "learned")
    #: what each option means (``spbench models list --details``)
    OPTIONS = {
        "bins": "histogram bins per RGB channel (2..256)",
        "window": f"None: {WINDOW}; the focus window's side as a share of the shorter image side; refused "
        "without gaze (the whole image is used)",
        "C": "inverse L2 strength of the logistic regression",
        "seed": "seed of the logistic regression",
        "vocabulary": "None: learn the run's vocabulary in fit; or a vocabulary name or file",
    }

    def __init__(
        self, bins: int = 16, window: float | None = None, C: float = 1.0, seed: int = 0, vocabulary: str | None = None
    ):
        # window None: not given (0.25); a given window is refused on samples without gaze (fit)
        self.given = {} if window is None else {"window": float(window)}
        window = WINDOW if window is None else window
        if not 2 <= int(bins) <= 256 or not 0.0 < float(window) <= 1.0 or not float(C) > 0:
            raise PluginError(
                f"colour-histogram: bins={bins} (expected 2..256), window={window} "
                f"(expected a share in (0, 1]), C={C} (expected > 0)"
            )
        self.bins, self.window, self.C, self.seed = int(bins), float(window), float(C), int(seed)
        self.vocabulary, self.n_classes = declared_vocabulary(vocabulary)
        self.whole_image = False
        self.classifier = None
        self.metadata = declaration(self.bins, self.C, self.n_classes, self.vocabulary)

    def features(self, images: np.ndarray | Sequence[np.ndarray], focus: np.ndarray) -> np.ndarray:
        """(B, 3 * bins) float64 histograms of the focus windows (of the whole image for a
        dataset without gaze: the images are square at RESOLUTION, so share 1 at the centre)."""
        if self.whole_image:
            return focus_histograms(images, np.full((len(focus), 2), 0.5), bins=self.bins, share=1.0)
        return focus_histograms(images, focus, bins=self.bins, share=self.window)

    def fit(self, train: LabelledSamples, val: LabelledSamples) -> None:
        """Fit on ``train`` only (``val`` is not needed: no model selection)."""
        # lazy: `spbench models list` imports this module for its metadata; scikit-learn only to fit
        from sklearn.linear_model import LogisticRegression
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        check_fit_inputs(train, model="colour-histogram")
        self.n_classes, self.whole_image = fit_context(train, self.vocabulary, self.n_classes)
        refuse_without_gaze(self.whole_image, self.given, model="colour-histogram")
        self.metadata = declaration(self.bins, self.C, self.n_classes, self.vocabulary, self.whole_image)
        xs, ys = [], []
        for batch, labels in train.batches(256):
            xs.append(self.features(batch.images, batch.focus))
            ys.append(labels)
        x, y = np.concatenate(xs), np.concatenate(ys)
        self.classifier = make_pipeline(
            StandardScaler(), LogisticRegression(C=self.C, max_iter=3000, random_state=self.seed)
        ).fit(x, y)
        self.n_train_ = len(y)

    def predict(self, batch: Batch) -> ModelOutput:
        x = self.features(batch.images, batch.focus)
        if self.classifier is None:
            return ModelOutput(probs=uniform_probs(len(batch), self.n_classes), features=x.astype(np.float32))
        probs = classifier_probs(self.classifier, x, self.n_classes)
        return ModelOutput(probs=to_float32_probs(probs), features=x.astype(np.float32))
