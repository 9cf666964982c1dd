"""grasp-yolo and grasp-yolo-plus: ultralytics YOLOv8 trained to *detect* grasp types (paper §5.1.2).

The detector's classes are the run's grasp types: every box of a seen object
type in a training image is labelled with its object's grasp type (the runner
hands them over as ``train.extra["yolo_labels"]``, seen types only, see
:func:`spbench.run.train_yolo_labels`).  At prediction the gaze picks the
box (:func:`select_target`): the box that contains the focus point (the
smallest one when boxes are nested), else the nearest box.  Its per-class
scores, normalised to sum to 1, are the probabilities.  Without any box the
answer is the training class prior and the sample is flagged ``no_box``.

Per-class scores come from the raw head output: in eval mode a YOLOv8
``DetectionModel`` returns ``(y, feats)`` with ``y`` of shape (B, 4 + K, A)
(xywh in input pixels, then K sigmoid class scores per anchor);
``ultralytics.utils.nms.non_max_suppression(y, ..., return_idxs=True)`` returns
the kept boxes and their anchor indices, which index the K scores.  (The
``Results`` objects of ``YOLO.predict`` keep only the best class and its
confidence.)

``grasp-yolo-plus`` ("Grasp-YOLO+") draws the paper's green focus star
(:func:`spbench.data.focus.draw_focus`) on every image the detector sees, in
training and prediction; ``grasp-yolo`` draws nothing.

Nothing reaches the network: ``YOLO_OFFLINE=1`` (no telemetry, hub or update
checks), the model is built from the package's yaml config (``yolov8n.yaml``)
or a local ``.pt`` (``-o weights=PATH``), plots are off, and the two checks of
the trainer that download (the Arial font, the AMP check's ``yolo26n.pt``) are
replaced for the duration of ``fit`` (:func:`_offline_trainer`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spbench.baselines.common import (
    as_image_list,
    check_fit_inputs,
    declared_vocabulary,
    fit_context,
    notice,
    quiet,
    to_float32_probs,
    uniform_probs,
)
from spbench.errors import InvalidInputError, PluginError
from spbench.plugin import Batch, GraspModel, LabelledSamples, ModelMetadata, ModelOutput

if TYPE_CHECKING:
    from torch import nn
    from ultralytics.models import YOLO
    from ultralytics.nn.tasks import DetectionModel

#: ultralytics' own letterbox grey.
PAD_VALUE = 114
#: The architecture built when no weights are given (a yaml shipped inside ultralytics: nothing is downloaded).
DEFAULT_CONFIG = "yolov8n.yaml"


#: ``-o budget=...``: ``cpu`` trains in minutes on 2 cores; ``paper`` is §6.1's budget (400 epochs,
#: batch 64, images at their native resolution), for a GPU.
#: ``mosaic`` (ultralytics' 4-image mosaic, closed for the last 10 epochs) only pays off over long runs;
#: ``warmup_epochs`` is shortened so that a short run is not mostly warm-up.
class Budget(TypedDict):
    """One training budget of the trainer (its defaults; options override epochs, batch and imgsz)."""

    epochs: int
    batch: int
    imgsz: int | None
    mosaic: float
    warmup_epochs: float


BUDGETS: dict[str, Budget] = {
    "cpu": {"epochs": 14, "batch": 16, "imgsz": 128, "mosaic": 0.0, "warmup_epochs": 1.0},
    "paper": {"epochs": 400, "batch": 64, "imgsz": None, "mosaic": 1.0, "warmup_epochs": 3.0},
}
#: Wall minutes of one ``spbench evaluate`` run of the cpu budget per split seed on 2 CPU cores, measured in
#: the paper suite's cold run (docs/performance.md, "The paper suite from a cold cache").
CPU_COST = "~3"
#: Bumped when training or prediction changes, so cached checkpoints of an older recipe are not reused.
RECIPE_VERSION = "1"


# --------------------------------------------------------------------------- pure helpers
def select_target(boxes: np.ndarray, point: Sequence[float] | np.ndarray) -> int:
    """Index of the box the gaze selects among (M, 4) ``x0, y0, x1, y1`` boxes, or -1 when M = 0.

    Boxes that contain ``point`` (x, y; edges included) win; among several the
    smallest by area (nested boxes: the inner one is the more specific object,
    e.g. a cup standing in front of a box; the outer box also covers the
    background around the inner one).  Without any, the box nearest to the
    point (Euclidean distance to the rectangle).  Ties go to the lower index
    (boxes come sorted by confidence, highest first).
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if len(boxes) == 0:
        return -1
    px, py = float(point[0]), float(point[1])
    dx = np.maximum.reduce([boxes[:, 0] - px, np.zeros(len(boxes)), px - boxes[:, 2]])
    dy = np.maximum.reduce([boxes[:, 1] - py, np.zeros(len(boxes)), py - boxes[:, 3]])
    inside = (dx == 0) & (dy == 0)
    if inside.any():
        area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
        return int(np.argmin(np.where(inside, area, np.inf)))
    return int(np.argmin(np.hypot(dx, dy)))


def normalised_scores(scores: ArrayLike) -> np.ndarray | None:
    """(K,) float64 per-class scores divided by their sum (negative ones clipped to 0), or None
    when they sum to 0 (nothing to normalise)."""
    s = np.clip(np.asarray(scores, dtype=np.float64), 0.0, None)
    total = s.sum()
    return s / total if total > 0 else None


def class_prior(labels: ArrayLike, n_classes: int) -> np.ndarray:
    """(K,) float64 training class frequencies with add-one smoothing: ``(count + 1) / (N + K)``, so
    a grasp type absent from training keeps a small, non-zero probability."""
    counts = np.bincount(np.asarray(labels, dtype=np.int64), minlength=n_classes)[:n_classes]
    prior: NDArray[np.float64] = (counts + 1.0) / (counts.sum() + n_classes)  # (numpy's stubs: Any)
    return prior


def letterbox(image: np.ndarray, size: int) -> tuple[np.ndarray, float, tuple[int, int]]:
    """``image`` resized so its longer side is ``size`` px and padded with grey to (size, size, 3),
    centred, as ultralytics' ``LetterBox``; returns it, the scale and the (left, top) padding."""
    import cv2  # ultralytics dependency

    h, w = image.shape[:2]
    scale = size / max(h, w)
    nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
    resized = image if (nw, nh) == (w, h) else cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR)
    left, top = (size - nw) // 2, (size - nh) // 2
    out = np.full((size, size, 3), PAD_VALUE, dtype=np.uint8)
    out[top : top + nh, left : left + nw] = resized
    return out, scale, (left, top)


def checkpoint_root() -> Path:
    """``$SPBENCH_CACHE/checkpoints``, default ``~/.cache/spbench/checkpoints``."""
    base = os.environ.get("SPBENCH_CACHE") or Path.home() / ".cache" / "spbench"
    return Path(base) / "checkpoints"


def checkpoint_key(parts: Mapping[str, object]) -> str:
    """The first 16 hex digits of the SHA-256 of ``parts`` as canonical JSON."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _file_stamp(path: str) -> list[str | int]:
    """(path, size, mtime_ns) of a training image: a regenerated dataset invalidates the checkpoint."""
    st = os.stat(path)
    return [str(path), st.st_size, st.st_mtime_ns]


# --------------------------------------------------------------------------- ultralytics, offline
def _ultralytics() -> ModuleType:
    """Import ultralytics with everything that could reach the network switched off."""
    os.environ["YOLO_OFFLINE"] = "1"  # ONLINE = False: no telemetry (events), hub, update or font checks
    os.environ.setdefault("YOLO_VERBOSE", "False")  # our progress bar replaces its per-batch output
    os.environ.setdefault("YOLO_CONFIG_DIR", str(checkpoint_root().parent / "ultralytics"))
    try:
        import ultralytics
        from ultralytics import settings
    except ImportError:
        raise PluginError("grasp-yolo needs ultralytics; install it with `pip install ultralytics`") from None
    off = {
        k: False
        for k in ("sync", "hub", "raytune", "tensorboard", "wandb", "mlflow", "comet", "clearml", "dvc", "neptune")
        if k in settings
    }
    if any(settings.get(k) for k in off):
        settings.update(off)  # type: ignore[no-untyped-call]  # ultralytics' SettingsManager.update is unannotated
    return ultralytics


@contextlib.contextmanager
def _offline_trainer(amp_ok: bool) -> Iterator[None]:
    """Replace the trainer's two downloading checks while training: the dataset check's font
    download (no plots are drawn) and the AMP check, which fetches ``yolo26n.pt`` to compare
    FP32 with FP16 (``amp_ok`` is the answer given instead: True on CUDA, False on the CPU)."""
    import ultralytics.data.utils as data_utils
    import ultralytics.engine.trainer as trainer_mod

    # the modules import these names without re-exporting them; the trainer reads the module attributes
    saved = data_utils.check_font, trainer_mod.check_amp  # type: ignore[attr-defined]
    data_utils.check_font = lambda *args, **kwargs: None  # type: ignore[attr-defined]
    trainer_mod.check_amp = lambda model: amp_ok  # type: ignore[attr-defined]
    try:
        yield
    finally:
        data_utils.check_font, trainer_mod.check_amp = saved  # type: ignore[attr-defined]


def _trained_from_scratch(path: Path) -> bool:
    """Whether ``path`` is a checkpoint this plugin trained without starting weights (sidecar JSON)."""
    side = path.with_suffix(".json")
    try:
        info = json.loads(side.read_text())
    except (OSError, ValueError):
        return False
    return info.get("model", "").startswith("grasp-yolo") and info.get("options", {}).get("weights") is None


def _resolve_device(device: str) -> str:
    import torch

    if device in ("auto", "cuda") or device.startswith("cuda"):
        if torch.cuda.is_available():
            return device if device.startswith("cuda:") else "cuda:0"
        if device != "auto":
            raise PluginError(f"grasp-yolo: device {device!r} but torch sees no CUDA GPU; use -o device=cpu")
        return "cpu"
    return "cpu"


def _lr(value: float) -> str:
    """1e-3, not 0.001."""
    mantissa, exponent = f"{float(value):e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def training_budget(
    budget: str, epochs: int, batch: int, imgsz: int | None, lr0: float, weights: str | None = None
) -> str:
    """``ModelMetadata.training_budget`` of a configuration (ultralytics' trainer, Adam with cosine decay, the
    best validation epoch kept); the cpu budget's cost is :data:`CPU_COST`."""
    plan = BUDGETS[budget]
    start = "fine-tuned from the given weights: " if weights is not None else ""
    text = (
        f"{start}{epochs} epochs, batch {batch}, Adam lr0 {_lr(lr0)} with cosine decay, "
        f"{f'{imgsz} px' if imgsz else 'native px'}, mosaic {'on' if plan['mosaic'] else 'off'}"
    )
    if budget == "paper":
        return text + "; paper budget, meant for a GPU"
    if (epochs, batch, imgsz, lr0) == (plan["epochs"], plan["batch"], plan["imgsz"], 1e-3):
        return text + f"; cpu budget: {CPU_COST} min per split seed on 2 CPU cores"
    return text


# --------------------------------------------------------------------------- the model
class GraspYolo(GraspModel):
    """YOLOv8 detector with grasp types as classes; the gaze picks the box.

    Options: ``config`` (ultralytics model yaml, default ``yolov8n.yaml``), ``weights`` (a local
    ultralytics ``.pt``: fine-tuned by ``fit``, or used as it is with ``--no-fit`` when its class
    names are the run's grasp ids), ``budget`` (``cpu`` or ``paper``, see :data:`BUDGETS`),
    ``epochs``, ``batch``, ``imgsz`` (override the budget), ``lr0``, ``conf`` (detection threshold),
    ``iou`` (NMS), ``max_det``, ``seed``, ``device`` (cpu, cuda, auto), ``threads``, ``cache``
    (reuse / store the trained checkpoint under ``$SPBENCH_CACHE/checkpoints``), ``vocabulary``.
    """

    NAME = "grasp-yolo"
    FOCUS_STAR = False
    #: what each option means (``spbench models list --details``)
    OPTIONS = {
        "config": "ultralytics model yaml",
        "weights": "a local ultralytics .pt: fine-tuned by fit, or used as it is with --no-fit when its class "
        "names are the run's grasp ids; None: trained from scratch",
        "budget": "'cpu' (minutes on 2 cores) or 'paper' (the paper's 400 epochs, a GPU): the defaults of "
        "epochs, batch and imgsz",
        "epochs": "training epochs; None: the budget's",
        "batch": "training batch size; None: the budget's",
        "imgsz": "training and inference image side in pixels; None: the budget's",
        "lr0": "initial learning rate",
        "conf": "detection confidence threshold",
        "iou": "IoU threshold of non-maximum suppression",
        "max_det": "most detections per image",
        "seed": "seed of the trainer",
        "device": "cpu, cuda or auto",
        "threads": "torch.set_num_threads; None: leave the runner's setting",
        "cache": "reuse / store the trained checkpoint under $SPBENCH_CACHE/checkpoints",
        "vocabulary": "None: learn the run's vocabulary in fit; or a vocabulary name or file",
    }
    DESCRIPTION = "YOLOv8n detector, grasp types as classes; the gaze selects the box (Grasp-YOLO, §5.1.2)"
    metadata = ModelMetadata(
        name=NAME,
        version="1.0.0",
        parameters=3013367,
        total_parameters=3013383,
        backbone="ultralytics yolov8n",
        pretraining="none",
        training_budget=training_budget("cpu", 14, 16, 128, 1e-3),
        roles=("edge",),
        input_resolution=None,
        uses_focus_point=True,
        latency_source="measured",
        vocabulary="learned",
        device="auto",
        description=DESCRIPTION,
    )

    def __init__(
        self,
        config: str = DEFAULT_CONFIG,
        weights: str | None = None,
        budget: str = "cpu",
        epochs: int | None = None,
        batch: int | None = None,
        imgsz: int | None = None,
        lr0: float = 1e-3,
        conf: float = 0.01,
        iou: float = 0.7,
        max_det: int = 100,
        seed: int = 0,
        device: str = "cpu",
        threads: int | None = None,
        cache: bool = True,
        vocabulary: str | None = None,
    ) -> None:
        _ultralytics()
        import torch

        if threads is not None:
            torch.set_num_threads(int(threads))
        if budget not in BUDGETS:
            raise InvalidInputError(f"grasp-yolo: budget {budget!r}; expected one of {', '.join(BUDGETS)}")
        plan = BUDGETS[budget]
        self.budget = budget
        self.epochs = int(epochs if epochs is not None else plan["epochs"])
        self.batch = int(batch if batch is not None else plan["batch"])
        size = imgsz or plan["imgsz"]
        self.imgsz = None if size is None else int(size)
        self.imgsz_given = imgsz is not None
        self.lr0, self.conf, self.iou, self.max_det = float(lr0), float(conf), float(iou), int(max_det)
        self.seed, self.cache = int(seed), bool(cache) and str(cache).lower() not in ("0", "false", "no")
        self.device = _resolve_device(str(device))
        self.config, self.weights = str(config), None if weights in (None, "") else str(weights)
        # a checkpoint this plugin trained from scratch (its sidecar says so) keeps pretraining "none"
        self.weights_trained_here = self.weights is not None and _trained_from_scratch(Path(self.weights))
        self.vocabulary, self.n_classes = declared_vocabulary(vocabulary)
        self.class_names: tuple[str, ...] | None = None
        if vocabulary is not None:
            from spbench.vocabulary import load_vocabulary

            self.class_names = load_vocabulary(vocabulary).ids
        self.prior = np.full(self.n_classes, 1.0 / self.n_classes)
        self.fitted = False
        self.checkpoint: Path | None = None
        self.history_: list[dict[str, Any]] = []
        if self.weights is not None:
            if not Path(self.weights).is_file():
                raise InvalidInputError(
                    f"{self.name}: weights {self.weights} is not a file; pass a local "
                    "ultralytics .pt (nothing is downloaded)"
                )
            self.yolo = self._load_yolo(self.weights)
            names = tuple(self.net.names[k] for k in sorted(self.net.names))
            # A checkpoint trained for the grasp types predicts as it is (spbench evaluate --no-fit);
            # one for v1's grasp types declares v1, so that the runner accepts it without fit.
            from spbench.vocabulary import load_vocabulary

            if self.class_names is None and names == load_vocabulary("v1").ids:
                self.vocabulary, self.class_names = "v1", names
            if self.class_names is not None and names == tuple(self.class_names):
                self._adopt(Path(self.weights), names)
        else:
            from ultralytics.models import YOLO

            notice(
                f"{self.NAME}: no weights given (-o weights=PATH.pt); building {self.config} from random initialisation"
            )
            self.yolo = self._build(YOLO)
        self._set_metadata()

    def _build(self, yolo_cls: type[YOLO]) -> YOLO:
        """A randomly initialised detector of ``config`` with the run's K classes (seeded)."""
        import torch
        from ultralytics.nn.tasks import DetectionModel

        torch.manual_seed(self.seed)
        yolo = yolo_cls(self.config, task="detect")
        # ultralytics' DetectionModel.__init__ is unannotated, and Model.model is typed str | None
        yolo.model = DetectionModel(self.config, nc=self.n_classes, verbose=False).eval()  # type: ignore[no-untyped-call,assignment]
        from spbench.vocabulary import load_vocabulary

        names = self.class_names or load_vocabulary("v1").ids  # no vocabulary option: K is v1's until fit
        yolo.model.names = dict(enumerate(names))  # type: ignore[union-attr]  # (Model.model: str | None, as above)
        return yolo

    # ---------------------------------------------------------------- state
    @property
    def name(self) -> str:
        return self.NAME

    @property
    def net(self) -> DetectionModel:
        """The ultralytics ``DetectionModel`` (a torch module)."""
        # ultralytics types Model.model as str | None (its first assignments); a built or loaded YOLO holds the module
        return self.yolo.model  # type: ignore[return-value]

    def _set_metadata(self) -> None:
        """Metadata of this instance: trainable = all parameters but the DFL convolution's fixed
        weights (ultralytics freezes them); pretraining ``none`` unless a foreign checkpoint was given."""
        total = int(sum(p.numel() for p in self.net.parameters()))
        frozen = int(sum(p.numel() for name, p in self.net.named_parameters() if ".dfl" in name))
        arch = Path(self.config).stem if self.weights is None else Path(self.weights).name
        own = self.weights is None or self.weights_trained_here
        self.metadata = ModelMetadata(
            name=self.NAME,
            version="1.0.0",
            parameters=total - frozen,
            total_parameters=total,
            backbone=f"ultralytics {arch}" if self.weights is None else f"ultralytics YOLO ({arch})",
            pretraining="none" if own else f"unknown (local weights {arch})",
            training_budget=training_budget(
                self.budget, self.epochs, self.batch, self.imgsz, self.lr0, None if own else self.weights
            ),
            roles=("edge",),
            input_resolution=None,
            uses_focus_point=True,
            latency_source="measured",
            vocabulary=self.vocabulary,
            device="auto",
            description=self.DESCRIPTION,
        )

    def _load_yolo(self, path: str | Path) -> YOLO:
        from ultralytics.models import YOLO

        yolo = YOLO(str(path), task="detect")
        yolo.model.float().eval().to(self.device)  # type: ignore[union-attr]  # a loaded YOLO holds its nn.Module
        return yolo

    def _adopt(self, path: Path, names: tuple[str, ...]) -> None:
        """Predict with the checkpoint at ``path`` (class names ``names``); read its sidecar JSON
        (class prior, training history, input size) when there is one.  Unless ``-o imgsz=`` was
        given, the detector sees images at the size it was trained at (the sidecar's, else the
        ultralytics checkpoint's ``train_args``)."""
        self.class_names, self.n_classes, self.checkpoint = names, len(names), path
        side = path.with_suffix(".json")
        info = json.loads(side.read_text()) if side.is_file() else {}
        prior = info.get("prior")
        self.prior = np.asarray(prior, dtype=np.float64) if prior else np.full(len(names), 1.0 / len(names))
        self.history_ = info.get("history", [])
        trained_at = info.get("imgsz") or (getattr(self.yolo, "ckpt", None) or {}).get("train_args", {}).get("imgsz")
        if not self.imgsz_given and isinstance(trained_at, int):
            self.imgsz = trained_at
        self.fitted = True

    # ---------------------------------------------------------------- inputs
    def _view(self, images: np.ndarray | Sequence[np.ndarray], focus: ArrayLike) -> list[np.ndarray]:
        """The images the detector sees: with the green star at the gaze for the plus variant."""
        imgs = as_image_list(images)
        if not self.FOCUS_STAR:
            return imgs
        from spbench.data.focus import draw_focus

        focus = np.asarray(focus, dtype=np.float64)
        return [draw_focus(np.ascontiguousarray(img, dtype=np.uint8), focus[i]) for i, img in enumerate(imgs)]

    def _size(self, shape: Sequence[int]) -> int:
        """Detector input side: ``imgsz``, else the image's longer side rounded up to the stride (32)."""
        side = self.imgsz or max(shape[:2])
        return int(-(-side // 32) * 32)

    # ---------------------------------------------------------------- prediction
    def predict_arrays(
        self, images: np.ndarray | Sequence[np.ndarray], focus: ArrayLike, net: nn.Module | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N, K) float32 probabilities and the (N,) bool ``no_box`` mask for RGB ``images`` and
        normalised ``focus`` (x, y); ``net`` defaults to the model's detector."""
        probs, no_box, _ = self._detect(images, focus, net)
        return probs, no_box

    def _detect(
        self, images: np.ndarray | Sequence[np.ndarray], focus: ArrayLike, net: nn.Module | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`predict_arrays` plus the selected boxes' raw (N, K) float32 class scores (0 without a box)."""
        import torch

        try:
            from ultralytics.utils.nms import non_max_suppression
        except ImportError:  # older ultralytics releases kept it in ops
            from ultralytics.utils.ops import non_max_suppression  # type: ignore[attr-defined,no-redef]

        net = self.net if net is None else net
        imgs = self._view(images, focus)
        focus = np.asarray(focus, dtype=np.float64)
        n = len(imgs)
        probs = np.tile(self.prior, (n, 1))
        no_box = np.ones(n, dtype=bool)
        raw_scores = np.zeros((n, self.n_classes), dtype=np.float32)
        if n == 0:
            return to_float32_probs(probs.reshape(0, self.n_classes)), no_box, raw_scores
        size = self._size(imgs[0].shape)
        boxed = [letterbox(img, size) for img in imgs]
        x = torch.from_numpy(np.stack([b[0] for b in boxed])).permute(0, 3, 1, 2).float().div_(255.0)
        device = next(net.parameters()).device
        was_training = net.training
        net.eval()
        try:
            with torch.inference_mode():
                raw = net(x.to(device, dtype=next(net.parameters()).dtype))
                y = (raw[0] if isinstance(raw, (tuple, list)) else raw).float()
                kept, idxs = non_max_suppression(
                    y,
                    conf_thres=self.conf,
                    iou_thres=self.iou,
                    nc=self.n_classes,
                    max_det=self.max_det,
                    agnostic=True,
                    return_idxs=True,
                )
        finally:
            net.train(was_training)
        for i, (det, idx) in enumerate(zip(kept, idxs)):
            if len(det) == 0:
                continue
            h, w = imgs[i].shape[:2]
            _, scale, (left, top) = boxed[i]
            point = (focus[i, 0] * w * scale + left, focus[i, 1] * h * scale + top)
            k = select_target(det[:, :4].cpu().numpy(), point)
            scores = y[i, 4 : 4 + self.n_classes, idx.view(-1).long()[k]].cpu().numpy()
            p = normalised_scores(scores)
            if p is not None:
                probs[i], no_box[i], raw_scores[i] = p, False, scores
        return to_float32_probs(probs), no_box, raw_scores

    def predict(self, batch: Batch) -> ModelOutput:
        """Probabilities, the ``no_box`` flag (the prior was answered) and, as features, the selected
        box's raw per-class scores (zeros without a box)."""
        if not self.fitted:  # no detector trained or loaded: chance, and no box was looked for
            n = len(batch)
            return ModelOutput(
                probs=uniform_probs(n, self.n_classes),
                features=np.zeros((n, self.n_classes), np.float32),
                flags={"no_box": np.ones(n, dtype=bool)},
            )
        probs, no_box, raw_scores = self._detect(batch.images, batch.focus)
        return ModelOutput(probs=probs, features=raw_scores, flags={"no_box": no_box})

    # ---------------------------------------------------------------- training
    def _options(self) -> dict[str, object]:
        return {
            "config": self.config,
            "weights": _file_stamp(self.weights) if self.weights else None,
            "budget": self.budget,
            **BUDGETS[self.budget],
            "epochs": self.epochs,
            "batch": self.batch,
            "imgsz": self.imgsz,
            "lr0": self.lr0,
            "seed": self.seed,
            # prediction settings pick the best validation epoch, so they shape the checkpoint too
            "conf": self.conf,
            "iou": self.iou,
            "max_det": self.max_det,
        }

    def _key(self, train: LabelledSamples, labels: Sequence[Sequence[str]]) -> str:
        import ultralytics

        return checkpoint_key(
            {
                "model": self.NAME,
                "version": self.metadata.version,
                "recipe": RECIPE_VERSION,
                "ultralytics": ultralytics.__version__,
                "options": self._options(),
                "classes": self.class_names,
                "train": {
                    "ids": list(train.sample_ids),
                    "labels": np.asarray(train.labels).tolist(),
                    "focus": np.round(np.asarray(train.focus, dtype=np.float64), 6).tolist(),
                    "images": [_file_stamp(p) for p in train.image_paths],
                    "boxes": labels,
                },
            }
        )

    def fit(self, train: LabelledSamples, val: LabelledSamples) -> None:
        """Train the detector on ``train``'s images and seen-type boxes (``train.extra["yolo_labels"]``),
        keep the epoch with the best ``val`` grasp accuracy (the last without ``val``), and store the
        checkpoint in the cache (reused by the same run: same options, data and seed)."""
        check_fit_inputs(train, model=self.NAME)
        extra = train.extra or {}
        labels = extra.get("yolo_labels")
        if labels is None:
            raise PluginError(
                f"{self.NAME}: fit got no boxes (train.extra['yolo_labels']); a detector trains on "
                "per-object boxes, which the runner takes from the samples' 'objects' column "
                "(GraspSynth has it); use a classifier baseline for data without boxes"
            )
        if len(labels) != len(train):
            raise PluginError(f"{self.NAME}: {len(labels)} box lists for {len(train)} training samples")
        self.n_classes, _ = fit_context(train, self.vocabulary, self.n_classes)
        vocab = extra.get("vocabulary") or {}
        names = tuple(g["id"] for g in vocab.get("grasp_types", [])) or self.class_names
        if names is None or len(names) != self.n_classes:
            from spbench.vocabulary import load_vocabulary

            names = load_vocabulary("v1").ids
        self.class_names = tuple(names)
        key = self._key(train, labels)
        root = checkpoint_root() / self.NAME
        ckpt = root / f"{key}.pt"
        if self.cache and ckpt.is_file() and ckpt.with_suffix(".json").is_file():
            notice(f"{self.NAME}: reusing the trained checkpoint {ckpt}")
            self.yolo = self._load_yolo(ckpt)
            self._adopt(ckpt, self.class_names)
            self._set_metadata()
            return
        work = root / f"{key}.work" if self.cache else None
        with contextlib.ExitStack() as stack:
            if work is None:
                import tempfile

                work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="spbench-yolo-")))
            elif not (work / "progress.json").is_file():  # nothing to resume: start clean
                shutil.rmtree(work, ignore_errors=True)
                work.mkdir(parents=True, exist_ok=True)
            size = self._train(train, val, labels, work)
            if not self.cache:
                ckpt = work / "final.pt"
            self._save(ckpt, train, size)
            self.yolo = self._load_yolo(ckpt)  # predict from the file: reloading it gives identical output
            self._adopt(ckpt, self.class_names)
            if self.cache:
                shutil.rmtree(work, ignore_errors=True)
            else:  # the temporary folder goes away: keep the weights in memory only
                self.checkpoint = None
        self._set_metadata()

    def _write_dataset(self, train: LabelledSamples, labels: Sequence[Sequence[str]], work: Path) -> Path:
        """A YOLO dataset under ``work/data`` (images as the detector sees them, one label file per
        image; ``val`` is a copy of the first 8 training images, only for ultralytics' own final
        check) and its ``data.yaml``."""
        import yaml
        from PIL import Image

        from spbench.io import write_text_atomic

        data = work / "data"
        for split in ("train", "val"):
            (data / "images" / split).mkdir(parents=True, exist_ok=True)
            (data / "labels" / split).mkdir(parents=True, exist_ok=True)
        for i, path in enumerate(train.image_paths):
            stem = f"{i:06d}"
            dst = data / "images" / "train" / f"{stem}.png"
            if self.FOCUS_STAR:
                rgb = np.asarray(Image.open(path).convert("RGB"))
                Image.fromarray(self._view([rgb], train.focus[i : i + 1])[0]).save(dst)
            else:
                shutil.copyfile(path, dst)
            lines = list(labels[i])
            write_text_atomic(data / "labels" / "train" / f"{stem}.txt", "\n".join(lines) + ("\n" if lines else ""))
            if i < 8:
                shutil.copyfile(dst, data / "images" / "val" / f"{stem}.png")
                shutil.copyfile(data / "labels" / "train" / f"{stem}.txt", data / "labels" / "val" / f"{stem}.txt")
        spec = {
            "path": str(data.resolve()),
            "train": "images/train",
            "val": "images/val",
            "nc": self.n_classes,
            "names": dict(enumerate(self.class_names)),  # type: ignore[arg-type]  # fit sets them first
        }
        write_text_atomic(data / "data.yaml", yaml.safe_dump(spec, sort_keys=False))
        return data / "data.yaml"

    def _train(self, train: LabelledSamples, val: LabelledSamples, labels: Sequence[Sequence[str]], work: Path) -> int:
        """Run ultralytics' trainer in ``work``; returns the detector input side used.

        After every epoch the validation history and the best epoch's weights are written to
        ``work`` (``progress.json``, ``best_state.pt``) next to ultralytics' ``last.pt``, so a
        killed run resumes from its last finished epoch (``resume=True``; the continued run is
        not bit-identical to an uninterrupted one: the data order's random state restarts).
        """
        import torch
        from PIL import Image
        from tqdm import tqdm
        from ultralytics.models import YOLO

        from spbench.io import atomic_path, write_json_atomic

        with Image.open(train.image_paths[0]) as first:
            size = self._size((first.height, first.width))
        progress_path, best_path = work / "progress.json", work / "best_state.pt"
        last = work / "train" / "weights" / "last.pt"
        progress = json.loads(progress_path.read_text()) if progress_path.is_file() else {"history": []}
        history: list[dict[str, Any]] = progress["history"]
        best: dict[str, Any] = {
            "acc": max([r.get("val_accuracy", -1.0) for r in history], default=-1.0),
            "state": torch.load(best_path, weights_only=True) if best_path.is_file() else None,
        }
        resume = 0 < len(history) < self.epochs and last.is_file()
        finished = len(history) >= self.epochs and last.is_file()
        if resume or finished:
            notice(f"{self.NAME}: resuming training in {work} after epoch {len(history)} of {self.epochs}")
        else:
            history.clear()
            data_yaml = self._write_dataset(train, labels, work)
        val_images = None
        if len(val):
            from spbench.data.image_cache import load_images

            val_images = (load_images(val.image_paths, None), np.asarray(val.focus), np.asarray(val.labels))
        bar = tqdm(
            total=self.epochs, initial=len(history), desc=f"{self.NAME} fit", unit="epoch", disable=quiet(), leave=False
        )

        clock = {"wall": time.perf_counter(), "cpu": time.process_time()}  # per-epoch seconds in the history

        # trainer: ultralytics' BaseTrainer; its attributes (epoch, tloss, ema) are typed None until training sets them
        def on_fit_epoch_end(trainer: Any) -> None:
            epoch = int(trainer.epoch) + 1
            if epoch > self.epochs or (history and history[-1]["epoch"] >= epoch):
                return  # the trainer's final evaluation calls this once more
            tloss = trainer.tloss
            if isinstance(tloss, dict):  # ultralytics >= 8.4: mean losses by name
                losses = {str(k).split("/")[-1]: float(v) for k, v in tloss.items()}
            else:
                losses = dict(zip(("box_loss", "cls_loss", "dfl_loss"), map(float, tloss if tloss is not None else [])))
            row = {"epoch": epoch, **losses}
            if val_images is not None:
                net = trainer.ema.ema if trainer.ema is not None else trainer.model
                probs, no_box = self.predict_arrays(val_images[0], val_images[1], net=net)
                row["val_accuracy"] = float(np.mean(probs.argmax(1) == val_images[2]))
                row["val_no_box_share"] = float(no_box.mean())
            row["seconds"] = time.perf_counter() - clock["wall"]  # this epoch's training and validation
            row["cpu_seconds"] = time.process_time() - clock["cpu"]
            clock.update(wall=time.perf_counter(), cpu=time.process_time())
            if row.get("val_accuracy", float(epoch)) > best["acc"]:  # strict: the earliest best epoch wins ties
                best["acc"] = row.get("val_accuracy", float(epoch))
                best["state"] = (
                    {k: v.detach().float().cpu().clone() for k, v in net.state_dict().items()}
                    if val_images is not None
                    else None
                )
                if best["state"] is not None:
                    with atomic_path(best_path, suffix=".pt") as tmp:
                        torch.save(best["state"], tmp)
            history.append(row)
            write_json_atomic(progress_path, {"history": history})
            bar.update(1)
            bar.set_postfix({k: f"{v:.3f}" for k, v in row.items() if k not in ("epoch", "seconds", "cpu_seconds")})

        cuda = self.device.startswith("cuda")
        try:
            if not finished:
                torch.manual_seed(self.seed)
                if resume:
                    yolo = YOLO(str(last), task="detect")
                else:
                    yolo = YOLO(self.weights, task="detect") if self.weights else YOLO(self.config)
                yolo.add_callback("on_fit_epoch_end", on_fit_epoch_end)
                args = (
                    {}
                    if resume
                    else dict(
                        data=str(data_yaml),
                        epochs=self.epochs,
                        batch=self.batch,
                        imgsz=size,
                        seed=self.seed,
                        deterministic=True,
                        amp=cuda,
                        plots=False,
                        val=False,
                        optimizer="Adam",
                        lr0=self.lr0,
                        cos_lr=True,
                        mosaic=BUDGETS[self.budget]["mosaic"],
                        close_mosaic=10,
                        warmup_epochs=BUDGETS[self.budget]["warmup_epochs"],
                        project=str(work),
                        name="train",
                        exist_ok=True,
                        save_period=-1,
                    )
                )
                with _offline_trainer(amp_ok=cuda):
                    yolo.train(
                        resume=resume,
                        device=self.device.split(":", 1)[1] if cuda else "cpu",
                        workers=4 if cuda else 0,
                        verbose=False,
                        **args,
                    )
                last = Path(yolo.trainer.last)  # type: ignore[attr-defined]  # train() made the trainer
        finally:
            bar.close()
        self.yolo = YOLO(str(last), task="detect")
        if best["state"] is not None:
            self.net.float().load_state_dict(best["state"])  # self.net is self.yolo.model, typed
        self.history_ = list(history)
        self.prior = class_prior(train.labels, self.n_classes)
        return size

    def _save(self, ckpt: Path, train: LabelledSamples, size: int) -> None:
        """The ultralytics checkpoint (``YOLO.save``: loadable by ``YOLO(path)`` and ``-o weights=``)
        and its sidecar JSON (class prior, history, options), both written atomically."""
        from spbench.io import atomic_path, write_json_atomic

        ckpt.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(ckpt, suffix=".pt") as tmp:
            self.yolo.save(str(tmp))
        write_json_atomic(
            ckpt.with_suffix(".json"),
            {
                "model": self.NAME,
                "classes": list(self.class_names),  # type: ignore[arg-type]  # fit sets them first
                "prior": self.prior.tolist(),
                "imgsz": size,
                "options": self._options(),
                "n_train": len(train),
                "history": self.history_,
            },
        )
        if self.history_:
            import pandas as pd

            from spbench.io import write_table_atomic

            write_table_atomic(ckpt.with_suffix(".csv"), pd.DataFrame(self.history_))
            _plot_history(self.history_, ckpt.with_suffix(".png"), title=f"{self.NAME} training")


class GraspYoloPlus(GraspYolo):
    """grasp-yolo with the paper's green focus star drawn on every image the detector sees (Grasp-YOLO+)."""

    NAME = "grasp-yolo-plus"
    FOCUS_STAR = True
    DESCRIPTION = "Grasp-YOLO+: YOLOv8n detector on images with the green focus star drawn in; the gaze selects the box"
    metadata = GraspYolo.metadata.model_copy(update={"name": NAME, "description": DESCRIPTION})


def _plot_history(history: list[dict[str, Any]], target: Path, *, title: str) -> None:
    """The training curve as a PNG: losses per epoch (left axis) and validation accuracy (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spbench.io import write_with

    epochs = [row["epoch"] for row in history]
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    for key in ("box_loss", "cls_loss", "dfl_loss"):
        if all(key in row for row in history):
            ax.plot(epochs, [row[key] for row in history], label=key.replace("_", " "))
    ax.set_xlabel("epoch")
    ax.set_ylabel("training loss")
    if all("val_accuracy" in row for row in history):
        acc = ax.twinx()
        acc.plot(
            epochs, [row["val_accuracy"] for row in history], color="black", marker="o", label="validation accuracy"
        )
        acc.set_ylabel("validation grasp accuracy")
        acc.set_ylim(0, 1)
        acc.legend(loc="upper right", fontsize=8)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    write_with(target, lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)


__all__ = ["GraspYolo", "GraspYoloPlus", "class_prior", "letterbox", "normalised_scores", "select_target"]
