"""The model plugin interface (PROTOCOL §3).

A grasp model is any object with

- ``metadata``: a :class:`ModelMetadata` (or a dict that validates as one);
- ``predict(batch: Batch) -> ModelOutput``: per-sample probabilities (N, K)
  in the vocabulary's order, optionally features (N, D) and latency_ms (N,);
- optionally ``fit(train: LabelledSamples, val: LabelledSamples)`` for models
  the runner should train before predicting.

Subclassing :class:`GraspModel` is the easy way; duck typing works too and is
checked by :func:`check_model`.  A :class:`Batch` holds images and focus
points only: a model never sees labels or object names at prediction time,
and its sample ids are opaque (``q000012``), not the dataset's ids (which
may name the object, e.g. ``gs1-apple-0003``).
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from spbench.data.image_cache import load_images
from spbench.errors import InvalidVocabularyError, PluginError
from spbench.vocabulary import Vocabulary, describe_vocabulary, load_vocabulary, same_vocabulary

Role = Literal["edge", "cloud"]

#: Name of the latency source meaning "measured by the runner on this machine".
MEASURED = "measured"

#: ``ModelMetadata.vocabulary`` of a model that learns the run's vocabulary in ``fit``
#: (from ``train.extra["vocabulary"]`` and the labels it receives).
LEARNED_VOCABULARY = "learned"

_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")


def check_entry_name(value: str) -> str:
    """The one naming rule of models and leaderboard entries (a pydantic validator body)."""
    if not _NAME_PATTERN.match(value):
        raise ValueError("must start with a letter or digit and hold only letters, digits, '_', '.', '-'")
    return value


class ModelDeclaration(BaseModel):
    """What a model declares about its size, backbone, training budget, HGN roles and inputs: the part of its
    metadata that a leaderboard entry shows.  Defined once here: :class:`ModelMetadata` (a
    plugin's whole metadata) extends it and ``spbench.submission.load.SubmissionMeta.model``
    (the ``model:`` block of submission.yaml) holds it.  Unknown fields are errors.

    ``latency_source`` is ``"measured"`` (the runner times the model here) or the name of a
    declared device profile (e.g. ``"jetson-orin-nx-16gb"``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    parameters: int = Field(ge=0, description="number of trainable parameters")
    total_parameters: int | None = Field(
        default=None, ge=0, description="all parameters, frozen backbone included (None: the same as parameters)"
    )
    backbone: str | None = Field(default=None, description="the feature extractor, e.g. 'timm tf_efficientnet_lite0'")
    pretraining: str | None = Field(
        default=None, description="data the backbone was pretrained on, e.g. 'ImageNet-1k'; 'none' = from scratch"
    )
    training_budget: str | None = Field(
        default=None,
        max_length=400,
        description="what training cost, in one line: epochs, batch size, optimiser and learning rate, image "
        "size, where it ran, e.g. '400 epochs, batch 64, AdamW 1e-3, 224 px, ~30 min on one GPU'; "
        "'none (no training)' for a model without fit, 'fitted: ...' for a probe on frozen features",
    )
    roles: tuple[Role, ...] = Field(description="roles it can play in HGN: edge, cloud or both")
    uses_focus_point: bool = Field(default=True, description="whether predict() reads Batch.focus")
    uses_depth: bool = Field(default=False, description="whether predict() needs Batch.depth")
    latency_source: str = Field(default=MEASURED, description="'measured', or the name of a declared device profile")

    @field_validator("roles")
    @classmethod
    def _check_roles(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if not value:
            raise ValueError("needs at least one of 'edge', 'cloud'")
        if len(set(value)) != len(value):
            raise ValueError(f"repeats a role: {list(value)}")
        return tuple(sorted(value))

    @field_validator("training_budget")
    @classmethod
    def _check_training_budget(cls, value: str | None) -> str | None:
        if value is not None and (not value.strip() or "\n" in value):
            raise ValueError("must be one non-empty line (e.g. 'none (no training)' for a model without fit)")
        return value

    @field_validator("latency_source")
    @classmethod
    def _check_latency_source(cls, value: str) -> str:
        if not value.strip():
            raise ValueError("must be 'measured' or a device profile name")
        return value


class ModelMetadata(ModelDeclaration):
    """What a model declares about itself: :class:`ModelDeclaration` (size, backbone, training budget, roles,
    inputs, latency source) plus its name, version, resolution, vocabulary and device.
    Unknown fields are errors (a typo is not silently dropped).

    ``input_resolution`` is (height, width) in pixels: when set, the runner
    resizes every image to it, so ``Batch.images`` is one (B, H, W, 3) array.
    (Field order: the declaration's fields come first, so ``model.json`` lists them first.)
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(description="short unique name, e.g. 'grasp-clip'")
    version: str = Field(default="0.1.0", description="the model's own version")
    input_resolution: tuple[int, int] | None = Field(
        default=None, description="(height, width) in pixels the runner resizes images to; None = native"
    )
    vocabulary: str = Field(
        default="v1",
        description="grasp vocabulary of the probability columns (a name or "
        "file), or 'learned': the model learns the run's vocabulary in fit()",
    )
    device: Literal["cpu", "cuda", "auto"] = Field(
        default="cpu",
        description="where predict() runs: cpu; cuda or auto (a GPU where one is visible, else "
        "the CPU); passed to a constructor taking `device`, and named in latency.json (spbench.system.devices)",
    )
    description: str = Field(default="", description="one line for listings")

    @field_validator("name")
    @classmethod
    def _check_name(cls, value: str) -> str:
        return check_entry_name(value)

    @field_validator("input_resolution")
    @classmethod
    def _check_resolution(cls, value: tuple[int, int] | None) -> tuple[int, int] | None:
        if value is not None and min(value) < 1:
            raise ValueError(f"must be positive (height, width); found {value}")
        return value


def metadata_problems(raw: Any, *, source: str) -> tuple[ModelMetadata | None, list[str]]:
    """Validate ``raw`` as :class:`ModelMetadata`; return it and one message per bad field."""
    if isinstance(raw, ModelMetadata):
        return raw, []
    if not isinstance(raw, dict):
        return None, [f"{source}: metadata is a {type(raw).__name__}; expected ModelMetadata(...) or a dict"]
    try:
        return ModelMetadata(**raw), []
    except ValidationError as err:
        problems = []
        for e in err.errors():
            where = ".".join(str(p) for p in e["loc"]) or "metadata"
            msg = "unknown field (typo?)" if e["type"] == "extra_forbidden" else e["msg"]
            problems.append(f"{source}: metadata field {where!r}: {msg}")
        return None, problems


@dataclass(frozen=True)
class Batch:
    """The input of one ``predict`` call: B samples, nothing but pixels and gaze.

    ``images``: (B, H, W, 3) uint8 array when all images share a size (always
    when the model declares ``input_resolution``), else a list of (H, W, 3)
    uint8 arrays.  ``focus``: (B, 2) float32 normalised gaze (x, y) in [0, 1]²,
    x to the right, y downwards.  ``depth``: (B, H, W) float32 metres or a list,
    only for models declaring ``uses_depth``.  ``sample_ids``: opaque ids, unique
    within a run (the runner gives ``q`` + the sample's position in the run's work
    order, e.g. ``q000012``, and maps them back to the real ids itself); they say
    nothing about the sample and only serve to name rows in ``ModelOutput.sample_ids``.
    """

    images: np.ndarray | Sequence[np.ndarray]
    focus: np.ndarray
    sample_ids: tuple[str, ...]
    depth: np.ndarray | Sequence[np.ndarray] | None = None

    def __post_init__(self) -> None:
        n = len(self.sample_ids)
        if len(self.images) != n or np.shape(self.focus) != (n, 2):
            raise ValueError(
                f"Batch of {n} sample ids has {len(self.images)} images and focus of shape "
                f"{np.shape(self.focus)}; expected {n} images and ({n}, 2)"
            )

    def __len__(self) -> int:
        return len(self.sample_ids)


@dataclass(frozen=True)
class ModelOutput:
    """What ``predict`` returns for a batch of N samples.

    ``probs``: (N, K) probabilities in vocabulary order, rows summing to 1.
    ``features``: optional (N, D) floats (needed for density-aware calibration).
    ``latency_ms``: optional (N,) per-sample times, if the model times itself.
    ``sample_ids``: optional ids of the rows, for a model that reorders them;
    they must be exactly the batch's (opaque) ids, in any order (the runner puts
    rows back in batch order and maps the ids back to the real ones).
    ``flags``: optional dict of flag name -> (N,) booleans, what the model says
    about its own answers (``{"no_box": mask}``: the detector found no box and
    fell back); written as ``flag_<name>`` columns of the predictions table and
    counted in ``run.json``, never scored.  Names: lower-case letters, digits
    and ``_``; every batch of a run returns the same names.
    Arrays may be numpy arrays, lists or torch tensors.
    """

    probs: Any
    features: Any = None
    latency_ms: Any = None
    sample_ids: Any = None
    flags: Any = None


@dataclass(frozen=True)
class LabelledSamples:
    """Training or validation data handed to ``fit``: images are loaded lazily.

    ``image_paths`` are absolute paths to RGB images, ``focus`` (N, 2) float32,
    ``labels`` (N,) int64 class indices in vocabulary order, ``grasp_types``
    and ``object_types`` the names (allowed while training, never at prediction).

    The runner's ``train`` carries the real sample ids and object types (seen
    training data).  Its ``val`` (for model selection) carries labels and grasp
    types but opaque ids (``v000000``, ..., not those of the predicted batches)
    and empty object types.
    """

    sample_ids: tuple[str, ...]
    image_paths: tuple[str, ...]
    focus: np.ndarray
    labels: np.ndarray
    grasp_types: tuple[str, ...]
    object_types: tuple[str, ...]
    input_resolution: tuple[int, int] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.sample_ids)

    def batches(self, batch_size: int = 32) -> Iterator[tuple[Batch, np.ndarray]]:
        """Yield ``(Batch, labels)`` pairs in order, loading images on the way."""
        for start in range(0, len(self), batch_size):
            stop = min(start + batch_size, len(self))
            images = load_images(self.image_paths[start:stop], self.input_resolution)
            yield (
                Batch(images=images, focus=self.focus[start:stop], sample_ids=self.sample_ids[start:stop]),
                self.labels[start:stop],
            )


class GraspModel:
    """Base class for grasp models: set ``metadata`` and implement ``predict``.

    ``fit`` is optional; override it for models the runner should train on
    the seen train split (with the validation split for early stopping).
    ``OPTIONS`` is optional too: the meaning of each constructor option (``-o NAME=VALUE``), one line
    each, which ``spbench models list --details`` shows beside the type and default of the signature
    (:func:`model_options`).
    """

    metadata: ModelMetadata
    #: constructor option name -> what it means (one line); optional
    OPTIONS: ClassVar[Mapping[str, str]] = {}

    def predict(self, batch: Batch) -> ModelOutput:
        """Return per-sample probabilities for ``batch`` (see :class:`ModelOutput`)."""
        raise NotImplementedError(f"{type(self).__name__}.predict is not implemented")

    def fit(self, train: LabelledSamples, val: LabelledSamples) -> None:
        """Train on ``train``; ``val`` is for model selection only.  Default: no training."""


@dataclass(frozen=True)
class ModelOption:
    """One constructor option of a model plugin (``-o NAME=VALUE``): its type and default as the
    constructor's signature declares them, and its meaning from the plugin's ``OPTIONS``."""

    name: str
    #: the annotation as written (``"str | None"``), else the default's type, else ``"any"``
    type: str
    #: ``repr`` of the default, or None for a required option
    default: str | None
    #: one line from ``OPTIONS`` ("" where the plugin does not say)
    help: str = ""


def _constructor_parameters(cls: type) -> list[Any]:
    """The named parameters of ``cls``'s constructor; where it takes ``**kwargs``, those of the
    next constructor up the MRO too (the usual ``super().__init__(..., **kwargs)``), without repeats."""
    found: list[Any] = []
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        if klass is object:
            break
        try:
            parameters = list(inspect.signature(init).parameters.values())[1:]  # without self
        except (TypeError, ValueError):
            break
        names = {p.name for p in found}
        found += [p for p in parameters if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) and p.name not in names]
        if not any(p.kind == p.VAR_KEYWORD for p in parameters):
            break
    return found


def model_options(target: Any) -> tuple[ModelOption, ...]:
    """The options of the plugin class (or instance) ``target``: every named parameter of its
    constructor, in order (where it takes ``**kwargs``, those of the base class's constructor it
    forwards them to as well), with the meaning its ``OPTIONS`` mapping gives; a name in ``OPTIONS``
    that no constructor names is listed last, its type and default unknown."""
    cls = target if isinstance(target, type) else type(target)
    declared = getattr(cls, "OPTIONS", None) or {}
    found = []
    for p in _constructor_parameters(cls):
        if p.annotation is not p.empty:
            annotation = p.annotation
            kind = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))
        elif p.default is not p.empty and p.default is not None:
            kind = type(p.default).__name__
        else:
            kind = "any"
        default = None if p.default is p.empty else repr(p.default)
        found.append(ModelOption(p.name, str(kind), default, str(declared.get(p.name, ""))))
    named = {o.name for o in found}
    found += [ModelOption(str(n), "?", "?", str(h)) for n, h in declared.items() if n not in named]
    return tuple(found)


def vocabulary_problem(declared: str | None, vocabulary: Vocabulary, *, model: str, fits: bool) -> str | None:
    """Why a model's declared vocabulary cannot serve a run over ``vocabulary``, or None.

    Names and files are compared by content (ids and Feix numbers in order), never
    a path against a name.  ``learned`` is fine when ``fit`` is called (``fits``).
    """
    declared = declared or "v1"
    if declared == LEARNED_VOCABULARY:
        if fits:
            return None
        return (
            f"model {model!r} learns its vocabulary in fit(), but this run does not call fit (--no-fit, or the "
            "model is not trainable); drop --no-fit"
        )
    try:
        own = load_vocabulary(declared)
    except InvalidVocabularyError:
        own = None
    if own is not None and same_vocabulary(own, vocabulary):
        return None
    if own is None and declared == vocabulary.name:
        return None  # a file the model names but this folder lacks: trust the same name
    shown = describe_vocabulary(own) if own is not None else repr(declared)
    return (
        f"model {model!r} has a fixed output over vocabulary {shown}; this run uses "
        f"{describe_vocabulary(vocabulary)}. Map the dataset onto the model's vocabulary (a mapping file with "
        f"'vocabulary: {declared}'); or, if the model takes a vocabulary option (uniform does), pass "
        "-o vocabulary=<the run's vocabulary file>; or use a model that learns the run's vocabulary in fit "
        "(the bundled trainable baselines do; see docs/real-data.md)"
    )


def is_trainable(model: Any) -> bool:
    """Whether ``model`` wants ``fit`` called (it overrides the no-op default)."""
    fit = getattr(type(model), "fit", None)
    return callable(fit) and fit is not GraspModel.fit


def check_model(obj: Any, *, source: str = "model") -> ModelMetadata:
    """Check that ``obj`` implements the interface; return its validated metadata.

    Raises :class:`PluginError` with one line per problem.
    """
    problems = []
    if not hasattr(obj, "metadata"):
        problems.append(f"{source}: {type(obj).__name__} has no 'metadata'; set metadata = ModelMetadata(...)")
        metadata = None
    else:
        metadata, meta_problems = metadata_problems(obj.metadata, source=source)
        problems += meta_problems
    predict = getattr(obj, "predict", None)
    if not callable(predict):
        problems.append(
            f"{source}: {type(obj).__name__} has no callable predict(batch); "
            "implement predict(self, batch) -> ModelOutput"
        )
    elif getattr(type(obj), "predict", None) is GraspModel.predict:
        problems.append(f"{source}: {type(obj).__name__} does not override GraspModel.predict")
    fit = getattr(obj, "fit", None)
    if fit is not None and not callable(fit):
        problems.append(f"{source}: 'fit' of {type(obj).__name__} is not callable")
    if problems:
        raise PluginError(problems)
    assert metadata is not None  # no problems: it validated
    return metadata
