"""attribute-bottleneck: a semantic-projection stand-in for the paper's cloud VLM.

The paper's cloud model (Grasp-LLaVA) reaches unseen object types by
reasoning over object size and shape.  This baseline makes that route
explicit and small enough for a CPU:

1. the frozen backbone of :mod:`spbench.baselines.efficientnet_probe` embeds a
   focus-centred crop;
2. attribute heads, trained on the auxiliary attribute corpus
   (:mod:`spbench.data.attributes`: shape family, has-handle and bounding-box
   extents in cm of many procedural object types plus the benchmark's own
   types, **no grasp labels**; allowed pretraining data, like a VLM's), predict
   shape-family probabilities, the handle probability and the three log extents;
3. a logistic regression maps the predicted attributes (and their
   family x size interactions; optionally the embedding too) to grasp types,
   trained on the seen train split only.

Grasp labels enter only in step 3 and only from the train split the runner
passes to ``fit``.  It declares the cloud role: it is the slower, more general
model of an HGN pair.
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from spbench.baselines.backbone import (
    BACKBONE_OPTIONS,
    DEFAULT_ARCH,
    PACKAGE,
    FrozenEmbedder,
    InputConfig,
    embed_files,
    pretraining_of,
)
from spbench.baselines.common import (
    check_fit_inputs,
    classifier_probs,
    declared_vocabulary,
    fit_context,
    notice,
    quiet,
    to_float32_probs,
    uniform_probs,
)
from spbench.errors import PluginError
from spbench.plugin import Batch, GraspModel, LabelledSamples, ModelMetadata, ModelOutput

if TYPE_CHECKING:
    import pandas as pd

SIZE_COLUMNS = ("size_max_cm", "size_mid_cm", "size_min_cm")
GRASP_INPUTS = ("attributes", "attributes+embedding")


def corpus_dir(n_types: int, per_type: int, resolution: int, seed: int, include_benchmark_types: bool) -> Path:
    """Cache folder of one attribute corpus: ``$SPBENCH_CACHE/attributes/<version>-n..-p..-r..-s..-b..``."""
    from spbench.data.attributes import CORPUS_VERSION
    from spbench.data.graspsynth import cache_root

    return (
        cache_root()
        / "attributes"
        / (f"{CORPUS_VERSION}-n{n_types}-p{per_type}-r{resolution}-s{seed}-b{int(bool(include_benchmark_types))}")
    )


def ensure_corpus(
    n_types: int = 150,
    per_type: int = 8,
    resolution: int = 128,
    seed: int = 0,
    include_benchmark_types: bool = True,
    *,
    workers: int | None = None,
    progress: bool = True,
) -> Path:
    """The cached corpus folder, rendered first if missing (deterministic in its parameters)."""
    from spbench.data.attributes import generate_attribute_corpus

    out = corpus_dir(n_types, per_type, resolution, seed, include_benchmark_types)
    if (out / "metadata.parquet").is_file() and (out / "corpus.json").is_file():
        return out
    if workers is None and multiprocessing.current_process().daemon:
        workers = 1  # the runner's model process is daemonic and may not start a pool
    return generate_attribute_corpus(
        out,
        n_types=n_types,
        per_type=per_type,
        resolution=resolution,
        seed=seed,
        include_benchmark_types=include_benchmark_types,
        workers=workers,
        progress=progress,
        force=out.exists(),
    )


def load_corpus(folder: str | Path) -> pd.DataFrame:
    """The corpus table with absolute image paths; refuses a table that carries grasp labels."""
    import pandas as pd

    folder = Path(folder)
    path = folder / "metadata.parquet"
    if not path.is_file():
        raise PluginError(
            f"{path}: no attribute corpus here; render one with `spbench data attributes --out "
            f"{folder}` or leave corpus unset to use the cached default"
        )
    frame = pd.read_parquet(path)
    missing = [
        c for c in ("image", "gaze_x", "gaze_y", "shape_family", "has_handle", *SIZE_COLUMNS) if c not in frame.columns
    ]
    if missing:
        raise PluginError(f"{path}: attribute corpus lacks columns {missing}")
    if any("grasp" in c for c in frame.columns):
        raise PluginError(
            f"{path}: an attribute corpus must not carry grasp labels (columns "
            f"{[c for c in frame.columns if 'grasp' in c]})"
        )
    frame = frame.copy()
    frame["image"] = [str(folder / p) for p in frame["image"]]
    return frame


class AttributeHeads:
    """Embedding -> attributes: family probabilities (F), handle probability, 3 log extents (cm).

    ``transform`` gives those plus family x log-extent products: (N, F + 1 + 3 + 3F) float64.
    Strong regularisation by default: on GraspSynth small (seed0, crop view) the
    grid C in {0.01, 0.05, 0.3} x alpha in {10 .. 10 000} gave the best family
    accuracy and log-extent error at C = 0.01, alpha = 3000 (docs/baselines.md).
    """

    def __init__(self, C: float = 0.01, alpha: float = 3000.0, seed: int = 0):
        self.C, self.alpha, self.seed = float(C), float(alpha), int(seed)

    def fit(self, z: np.ndarray, families: ArrayLike, has_handle: ArrayLike, sizes_cm: np.ndarray) -> AttributeHeads:
        from sklearn.linear_model import LogisticRegression, Ridge
        from sklearn.preprocessing import StandardScaler

        self.scaler = StandardScaler().fit(z)
        x = self.scaler.transform(z)
        self.family = LogisticRegression(C=self.C, max_iter=2000, random_state=self.seed).fit(x, np.asarray(families))
        handle = np.asarray(has_handle, dtype=np.int64)
        self.handle = (
            LogisticRegression(C=self.C, max_iter=2000, random_state=self.seed).fit(x, handle)
            if len(np.unique(handle)) > 1
            else float(handle[0])
            if len(handle)
            else 0.0
        )
        self.size = Ridge(alpha=self.alpha).fit(x, np.log(np.asarray(sizes_cm, dtype=np.float64)))
        self.families_ = tuple(str(f) for f in self.family.classes_)
        return self

    def predict_attributes(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Family probabilities (N, F), handle probability (N,), log extents (N, 3)."""
        x = self.scaler.transform(z)
        handle = (
            self.handle.predict_proba(x)[:, 1]
            if hasattr(self.handle, "predict_proba")
            else np.full(len(x), self.handle)
        )
        return {"family": self.family.predict_proba(x), "handle": handle, "log_size": self.size.predict(x)}

    def transform(self, z: np.ndarray) -> np.ndarray:
        a = self.predict_attributes(z)
        inter = (a["family"][:, :, None] * a["log_size"][:, None, :]).reshape(len(z), -1)
        return np.column_stack([a["family"], a["handle"], a["log_size"], inter])


def training_budget(
    corpus_params: tuple[int, int, int, int, bool] | None,
    C_attr: float,
    alpha_size: float,
    C_grasp: float,
    view: str,
    image_size: int,
) -> str:
    """``ModelMetadata.training_budget`` of a configuration: ``corpus_params`` (types, per type, resolution, seed,
    benchmark types included) of the rendered corpus, None for a corpus folder given as ``corpus=``.  The
    default's fit took 32-362 s on 2 shared cores (the first one rendered the corpus)."""
    if corpus_params is None:
        corpus = "the given attribute corpus"
    else:
        types, per_type, _, _, include = corpus_params
        kinds = f"{types} procedural{' + the benchmark' if include else ''} types"
        corpus = f"the attribute corpus ({kinds}, {per_type} renders each)"
    default = (view, image_size) == ("crop", 224) and corpus_params == (150, 8, 128, 0, True)
    return (
        f"fitted: attribute heads (logistic C {C_attr:g}, ridge alpha {alpha_size:g}) on {corpus}, no grasp "
        f"labels, then logistic regression (C {C_grasp:g}) on the seen train split; frozen {image_size}-px "
        f"{view}-view embeddings{'; 0.5-6 min on 2 CPU cores' if default else ''}"
    )


class AttributeBottleneck(GraspModel):
    """Frozen backbone -> attribute heads (trained on the attribute corpus) -> grasp type.

    Options besides the backbone's (``weights``, ``arch``, ``view``, ``crop_share``,
    ``image_size``, ``threads``, ``batch_size``, ``feature_cache``; see
    :class:`spbench.baselines.efficientnet_probe.EfficientNetProbe`): ``corpus`` (a folder
    written by ``spbench data attributes``; default: rendered once into the
    cache with ``corpus_types`` procedural types, ``corpus_per_type`` images
    each, ``corpus_resolution`` px, ``corpus_seed``, plus the benchmark's types
    unless ``include_benchmark_types=false``), ``grasp_input`` (``attributes`` or
    ``attributes+embedding``), ``C_attr``, ``alpha_size`` and ``C_grasp``
    (regularisation of the attribute and grasp heads), ``seed``.
    """

    NAME = "attribute-bottleneck"
    #: what each option means (``spbench models list --details``)
    OPTIONS = {
        **BACKBONE_OPTIONS,
        "corpus": "a folder written by `spbench data attributes`; None: rendered once into the cache",
        "corpus_types": "procedural object types of the rendered corpus",
        "corpus_per_type": "images per corpus type",
        "corpus_resolution": "corpus image side in pixels",
        "corpus_seed": "seed of the rendered corpus",
        "include_benchmark_types": "also render the benchmark's own object types into the corpus",
        "grasp_input": "what the grasp head reads: 'attributes' or 'attributes+embedding'",
        "C_attr": "inverse L2 strength of the attribute heads",
        "alpha_size": "ridge strength of the size head",
        "C_grasp": "inverse L2 strength of the grasp head",
    }
    #: Metadata of the default configuration (``spbench models list --details`` reads it without
    #: constructing the model); each instance sets its own.
    metadata = ModelMetadata(
        name=NAME,
        version="1.0.0",
        parameters=15853,
        roles=("cloud",),
        input_resolution=None,
        total_parameters=3_371_008 + 15853,
        backbone="timm tf_efficientnet_lite0 (frozen)",
        pretraining=f"ImageNet-1k ({PACKAGE})",
        training_budget=training_budget((150, 8, 128, 0, True), 0.01, 3000.0, 1.0, "crop", 224),
        uses_focus_point=True,
        latency_source="measured",
        vocabulary="learned",
        description="frozen tf_efficientnet_lite0 -> shape/size attribute heads (attribute corpus, no grasp "
        "labels) -> logistic regression to grasp types; parameters counts the trained heads",
    )

    def __init__(
        self,
        weights: str | None = None,
        arch: str = DEFAULT_ARCH,
        view: str | None = None,
        crop_share: float | None = None,
        image_size: int = 224,
        corpus: str | None = None,
        corpus_types: int = 150,
        corpus_per_type: int = 8,
        corpus_resolution: int = 128,
        corpus_seed: int = 0,
        include_benchmark_types: bool = True,
        grasp_input: str = "attributes",
        C_attr: float = 0.01,
        alpha_size: float = 3000.0,
        C_grasp: float = 1.0,
        seed: int = 0,
        threads: int | None = None,
        batch_size: int = 32,
        feature_cache: bool | str = True,
        vocabulary: str | None = None,
    ):
        if grasp_input not in GRASP_INPUTS:
            raise PluginError(f"{self.NAME}: grasp_input {grasp_input!r}; expected one of {', '.join(GRASP_INPUTS)}")
        self.vocabulary, self.n_classes = declared_vocabulary(vocabulary)
        self.corpus = corpus
        self.corpus_params = (
            int(corpus_types),
            int(corpus_per_type),
            int(corpus_resolution),
            int(corpus_seed),
            bool(include_benchmark_types),
        )
        self.grasp_input, self.seed, self.feature_cache = grasp_input, int(seed), feature_cache
        self.C_attr, self.alpha_size, self.C_grasp = float(C_attr), float(alpha_size), float(C_grasp)
        inputs = InputConfig.from_options(view, crop_share, int(image_size))  # None: not given
        view = inputs.view
        self.embedder = FrozenEmbedder(
            arch,
            weights,
            inputs,
            seed=self.seed,
            threads=threads,
            batch_size=batch_size,
        )
        self.heads: AttributeHeads | None = None
        self.classifier = None
        self.metadata = ModelMetadata(
            name=self.NAME,
            version="1.0.0",
            parameters=self._n_trainable(),
            roles=("cloud",),
            total_parameters=self.embedder.n_parameters + self._n_trainable(),
            backbone=f"timm {arch} (frozen)",
            pretraining=pretraining_of(self.embedder.info),
            training_budget=training_budget(
                None if corpus is not None else self.corpus_params,
                self.C_attr,
                self.alpha_size,
                self.C_grasp,
                view,
                int(image_size),
            ),
            input_resolution=None,
            uses_focus_point=True,
            latency_source="measured",
            vocabulary=self.vocabulary,
            description=f"frozen {arch} ({self.embedder.n_parameters / 1e6:.2f} M parameters) -> shape/size "
            "attribute heads (attribute corpus, no grasp labels) -> logistic regression to grasp "
            "types; parameters counts the trained heads",
        )

    def _n_trainable(self) -> int:
        from spbench.data.attributes import corpus_types

        n_types, _, _, corpus_seed, include = self.corpus_params
        # Shape families the default corpus labels (a folder passed as corpus= may hold others).
        n_fam = len({o.shape_family for o in corpus_types(n_types, corpus_seed, include).object_types})
        d = self.embedder.feature_dim
        attr_heads = (d + 1) * n_fam + (d + 1) + (d + 1) * 3
        n_in = n_fam + 1 + 3 + 3 * n_fam + (d if self.grasp_input == "attributes+embedding" else 0)
        return attr_heads + (n_in + 1) * self.n_classes

    def corpus_folder(self) -> Path:
        if self.corpus is not None:
            return Path(self.corpus).expanduser()
        folder = corpus_dir(*self.corpus_params)
        if not ((folder / "metadata.parquet").is_file() and (folder / "corpus.json").is_file()):
            n_types, per_type = self.corpus_params[0], self.corpus_params[1]
            notice(
                f"{self.NAME}: rendering its attribute corpus ({n_types * per_type} images, several minutes "
                f"on a few cores; once, cached in {folder})"
            )
        return ensure_corpus(*self.corpus_params, progress=not quiet())

    def _grasp_input(self, z: np.ndarray) -> np.ndarray:
        assert self.heads is not None, f"{self.NAME}: predict before fit"  # fit sets the heads
        a = self.heads.transform(z)
        return np.column_stack([a, z]) if self.grasp_input == "attributes+embedding" else a

    def fit(self, train: LabelledSamples, val: LabelledSamples) -> None:
        """Attribute heads on the corpus, then the grasp head on ``train`` (``val`` is not used)."""
        from sklearn.linear_model import LogisticRegression
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        check_fit_inputs(train, model=self.NAME)
        self.n_classes, whole = fit_context(train, self.vocabulary, self.n_classes)
        if whole:  # no gaze: the whole image, for the corpus and the training samples alike
            self.embedder.use_whole_image()
        frame = load_corpus(self.corpus_folder())
        zc = embed_files(
            self.embedder,
            frame["image"],
            frame[["gaze_x", "gaze_y"]].to_numpy(np.float32),
            cache=self.feature_cache,
            progress=f"{self.NAME}: corpus embeddings",
        )
        self.heads = AttributeHeads(self.C_attr, self.alpha_size, self.seed).fit(
            zc,
            frame["shape_family"].astype(str),
            frame["has_handle"].astype(bool),
            frame[list(SIZE_COLUMNS)].to_numpy(np.float64),
        )
        z = embed_files(
            self.embedder,
            train.image_paths,
            train.focus,
            resolution=train.input_resolution,
            cache=self.feature_cache,
            progress=f"{self.NAME}: train embeddings",
        )
        self.classifier = make_pipeline(
            StandardScaler(), LogisticRegression(C=self.C_grasp, max_iter=3000, random_state=self.seed)
        ).fit(self._grasp_input(z), np.asarray(train.labels))
        self.n_train_, self.n_corpus_ = len(z), len(zc)

    def predict(self, batch: Batch) -> ModelOutput:
        z = self.embedder.embed(batch.images, batch.focus)
        if self.classifier is None:
            return ModelOutput(probs=uniform_probs(len(batch), self.n_classes), features=z)
        probs = classifier_probs(self.classifier, self._grasp_input(z), self.n_classes)
        return ModelOutput(probs=to_float32_probs(probs), features=z)
