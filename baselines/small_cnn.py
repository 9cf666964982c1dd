"""small-cnn: a few convolution layers trained from scratch on the seen train split.

No pretraining at all: what a small edge network learns from GraspSynth
alone.  Input: the focus-centred crop (as in :mod:`spbench.baselines.backbone`)
resized to ``image_size``.  Training: Adam, cross-entropy, horizontal flips
(a mirrored object keeps its grasp type), the epoch with the best
validation accuracy is kept.  Deterministic in ``seed`` on a given machine
and thread count.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, cast

import numpy as np

from spbench.baselines.common import (
    as_image_list,
    check_fit_inputs,
    declared_vocabulary,
    fit_context,
    focus_crop,
    refuse_without_gaze,
    to_float32_probs,
    uniform_probs,
)
from spbench.errors import PluginError
from spbench.plugin import Batch, GraspModel, LabelledSamples, ModelMetadata, ModelOutput

if TYPE_CHECKING:  # torch is imported where a model trains or predicts (the models extra)
    import torch
    from torch import nn


def _build(n_classes: int, width: int) -> nn.Sequential:
    from torch import nn

    def block(c_in: int, c_out: int) -> list[nn.Module]:
        return [
            nn.Conv2d(c_in, c_out, 3, padding=1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
        ]

    w = int(width)
    return nn.Sequential(
        *block(3, w),
        *block(w, 2 * w),
        *block(2 * w, 4 * w),
        *block(4 * w, 4 * w),
        nn.AdaptiveAvgPool2d(1),
        nn.Flatten(),
        nn.Dropout(0.2),
        nn.Linear(4 * w, n_classes),
    )


class SmallCNN(GraspModel):
    """Four conv-BN-ReLU-pool blocks (``width``, 2x, 4x, 4x channels) and a linear head.

    Options: ``image_size`` (px), ``crop_share``, ``width``, ``epochs``, ``lr``,
    ``batch_size``, ``weight_decay``, ``seed``, ``threads``.  Features: the pooled
    (4 x width) activations before the head.
    """

    NAME = "small-cnn"
    #: what each option means (``spbench models list --details``)
    OPTIONS = {
        "image_size": "network input side in pixels",
        "crop_share": "None: 0.5; the focus crop's side as a share of the shorter image side; refused without "
        "gaze (the whole image is used)",
        "width": "channels of the first block (then 2x, 4x, 4x)",
        "epochs": "training epochs",
        "lr": "learning rate (Adam)",
        "batch_size": "training batch size",
        "weight_decay": "weight decay",
        "seed": "seed of torch's random numbers",
        "threads": "torch.set_num_threads; None: leave the runner's setting",
        "vocabulary": "None: learn the run's vocabulary in fit; or a vocabulary name or file",
    }
    #: Metadata of the default configuration (``spbench models list --details`` reads it without
    #: constructing the model); each instance sets its own.
    metadata = ModelMetadata(
        name=NAME,
        version="1.0.0",
        parameters=61533,
        backbone="4-block CNN",
        pretraining="none",
        roles=("edge",),
        input_resolution=None,
        uses_focus_point=True,
        latency_source="measured",
        vocabulary="learned",
        description="4-block CNN (61533 parameters) trained from scratch on focus crops",
    )

    def __init__(
        self,
        image_size: int = 64,
        crop_share: float | None = None,
        width: int = 16,
        epochs: int = 15,
        lr: float = 2e-3,
        batch_size: int = 64,
        weight_decay: float = 1e-4,
        seed: int = 0,
        threads: int | None = None,
        vocabulary: str | None = None,
    ):
        try:
            import torch
        except ImportError:
            raise PluginError("small-cnn needs torch; install it with `pip install -e '.[models]'`") from None
        if threads is not None:
            torch.set_num_threads(int(threads))
        self.vocabulary, self.n_classes = declared_vocabulary(vocabulary)
        self.whole_image = False
        # crop_share None: not given (0.5); a given share is refused on samples without gaze (fit)
        self.given = {} if crop_share is None else {"crop_share": float(crop_share)}
        self.image_size, self.crop_share = int(image_size), 0.5 if crop_share is None else float(crop_share)
        self.epochs, self.lr, self.batch_size = int(epochs), float(lr), int(batch_size)
        self.weight_decay, self.seed = float(weight_decay), int(seed)
        torch.manual_seed(self.seed)
        self.net = _build(self.n_classes, width).eval()
        self.fitted = False
        n_params = int(sum(p.numel() for p in self.net.parameters()))
        self.metadata = ModelMetadata(
            name=self.NAME,
            version="1.0.0",
            parameters=n_params,
            backbone="4-block CNN",
            pretraining="none",
            roles=("edge",),
            input_resolution=None,
            uses_focus_point=True,
            latency_source="measured",
            vocabulary=self.vocabulary,
            description=f"4-block CNN ({n_params} parameters) trained from scratch on focus crops",
        )

    def _inputs(self, images: np.ndarray | Sequence[np.ndarray], focus: np.ndarray) -> torch.Tensor:
        """(B, 3, S, S) float32 tensor of focus crops (whole images without gaze), scaled to [-1, 1]."""
        from spbench.baselines.backbone import to_tensor

        imgs = as_image_list(images)
        if self.whole_image:
            crops = imgs
        else:
            at = np.asarray(focus, dtype=np.float64)
            crops = [focus_crop(img, at[i], self.crop_share) for i, img in enumerate(imgs)]
        tensor: torch.Tensor = to_tensor(crops, self.image_size)
        return tensor

    def _load(self, samples: LabelledSamples) -> tuple[torch.Tensor, torch.Tensor]:
        import torch

        xs, ys = [], []
        for batch, labels in samples.batches(256):
            xs.append(self._inputs(batch.images, batch.focus))
            ys.append(torch.as_tensor(np.asarray(labels), dtype=torch.long))
        return torch.cat(xs), torch.cat(ys)

    def fit(self, train: LabelledSamples, val: LabelledSamples) -> None:
        """Train for ``epochs`` on ``train``; keep the weights of the best ``val`` accuracy (the last
        epoch if ``val`` is empty)."""
        import torch
        import torch.nn.functional as F

        check_fit_inputs(train, model=self.NAME)
        self.n_classes, self.whole_image = fit_context(train, self.vocabulary, self.n_classes)
        refuse_without_gaze(self.whole_image, self.given, model=self.NAME)
        torch.manual_seed(self.seed)
        first = cast("nn.Conv2d", self.net[0])  # _build's first layer; Sequential indexing gives a Module
        self.net = _build(self.n_classes, first.out_channels)
        x, y = self._load(train)
        xv, yv = self._load(val) if len(val) else (None, None)
        gen = torch.Generator().manual_seed(self.seed)
        opt = torch.optim.AdamW(self.net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
        steps = self.epochs * max(1, -(-len(x) // self.batch_size))
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=self.lr, total_steps=steps)
        best, best_state = -1.0, None
        self.history_ = []
        for epoch in range(self.epochs):
            self.net.train()
            order = torch.randperm(len(x), generator=gen)
            for start in range(0, len(x), self.batch_size):
                idx = order[start : start + self.batch_size]
                xb = x[idx]
                flip = torch.rand(len(idx), generator=gen) < 0.5
                xb = torch.where(flip[:, None, None, None], xb.flip(-1), xb)
                loss = F.cross_entropy(self.net(xb), y[idx])
                opt.zero_grad()
                loss.backward()  # type: ignore[no-untyped-call]  # torch leaves Tensor.backward unannotated
                opt.step()
                sched.step()
            acc = self._accuracy(xv, yv) if xv is not None and yv is not None else float(epoch)
            self.history_.append(acc)
            if acc > best:  # strict: the earliest best epoch wins ties
                best = acc
                best_state = {k: v.detach().clone() for k, v in self.net.state_dict().items()}
        assert best_state is not None  # the first epoch's accuracy (or its number) beats -1
        self.net.load_state_dict(best_state)
        self.net.eval()
        self.fitted = True

    def _accuracy(self, x: torch.Tensor, y: torch.Tensor) -> float:
        import torch

        self.net.eval()
        with torch.inference_mode():
            pred = torch.cat([self.net(x[s : s + 256]).argmax(1) for s in range(0, len(x), 256)])
        return float((pred == y).double().mean())

    def predict(self, batch: Batch) -> ModelOutput:
        import torch

        with torch.inference_mode():
            h = self.net[:-2](self._inputs(batch.images, batch.focus))  # pooled features (dropout, head cut)
            logits = self.net[-1](h)
            probs = torch.softmax(logits.double(), dim=1).numpy()
        if not self.fitted:
            probs = uniform_probs(len(batch), self.n_classes)
        return ModelOutput(probs=to_float32_probs(probs), features=h.numpy().astype(np.float32))
