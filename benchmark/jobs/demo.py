"""A synthetic example for the scoring demo: ground truth plus an edge and a
cloud model's predictions, generated from a seed.

This is not a dataset: it exists so that ``spbench demo`` can show every
output of ``spbench score`` on a fresh install in seconds.  Its numbers mean
nothing about real models.  The edge model is accurate and over-confident on
seen object types and weaker on unseen ones; its features put unseen types far
from the seen ones, so density-aware calibration has something to find.  The
cloud model is slower and more accurate on unseen types.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from spbench.api import ScoreResult, score_files
from spbench.config import ScoreConfig
from spbench.io import prepare_output_dir, write_table_atomic, write_text_atomic
from spbench.tables.predictions import validate_output, write_predictions
from spbench.vocabulary import Vocabulary, load_vocabulary
from spbench.wording import python_wording


@dataclass(frozen=True)
class DemoData:
    """Truth table (DataFrame), edge and cloud probability matrices aligned with it,
    edge features (N, D) and per-sample edge latencies in ms."""

    truth: pd.DataFrame
    edge_probs: np.ndarray
    cloud_probs: np.ndarray
    edge_features: np.ndarray
    edge_latency_ms: np.ndarray


def _softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=1, keepdims=True)
    e = np.exp(z)
    probs: np.ndarray = e / e.sum(axis=1, keepdims=True)
    return probs


def _model_probs(
    rng: np.random.Generator, labels: np.ndarray, skill: np.ndarray, temperature: float, k: int
) -> np.ndarray:
    """Logits with the true class boosted by ``skill`` (per sample), sharpened by 1/temperature."""
    logits = rng.normal(0.0, 1.0, size=(len(labels), k))
    logits[np.arange(len(labels)), labels] += skill
    return _softmax(logits / temperature)


def make_demo(
    vocabulary: Vocabulary,
    *,
    seed: int = 0,
    types_per_grasp: int = 5,
    samples_per_type: int = 40,
    feature_dim: int = 16,
) -> DemoData:
    """Generate the demo tables; deterministic in ``seed``."""

    rng = np.random.default_rng(seed)
    k = vocabulary.n_classes
    rows = []
    for g, grasp in enumerate(vocabulary.ids):
        n_unseen = max(1, round(types_per_grasp * 0.45))
        for t in range(types_per_grasp):
            type_unseen = t < n_unseen
            obj = f"{grasp}_object_{t}"
            for i in range(samples_per_type):
                rows.append((f"demo-{obj}-{i:03d}", obj, grasp, g, type_unseen))
    ids, objects, grasps, labels, unseen = map(np.array, zip(*rows))
    split = np.where(unseen, "test", "train")
    seen_idx = np.flatnonzero(~unseen)
    val_idx = rng.choice(seen_idx, size=len(seen_idx) // 10, replace=False)
    split[val_idx] = "val"
    truth = pd.DataFrame({"sample_id": ids, "split": split, "object_type": objects, "grasp_type": grasps})

    # per object type: a feature centroid near its grasp's centroid; unseen types drift away
    grasp_centres = rng.normal(0, 3.0, size=(k, feature_dim))
    obj_names, obj_code = np.unique(objects, return_inverse=True)
    obj_grasp = np.array([labels[obj_code == j][0] for j in range(len(obj_names))])
    obj_unseen = np.array([unseen[obj_code == j][0] for j in range(len(obj_names))])
    drift = np.where(obj_unseen, 4.0, 0.7)[:, None]
    obj_centres = grasp_centres[obj_grasp] + drift * rng.normal(0, 1, size=(len(obj_names), feature_dim))
    features = obj_centres[obj_code] + rng.normal(0, 0.6, size=(len(ids), feature_dim))

    edge_skill = np.where(unseen, rng.normal(1.2, 1.0, len(ids)), rng.normal(3.2, 1.0, len(ids)))
    edge = _model_probs(rng, labels, edge_skill, temperature=0.3, k=k)  # over-confident
    cloud_skill = np.where(unseen, rng.normal(3.2, 1.0, len(ids)), rng.normal(3.6, 1.0, len(ids)))
    cloud = _model_probs(rng, labels, cloud_skill, temperature=1.0, k=k)
    latency = rng.gamma(shape=16.0, scale=12.0 / 16.0, size=len(ids))  # ~12 ms edge compute
    return DemoData(truth, edge.astype(np.float32), cloud.astype(np.float32), features.astype(np.float32), latency)


#: Declared latency profile of the demo, written beside its inputs.
PROFILE = """\
# Declared latency profile of the demo (milliseconds), in the paper's setting:
# edge model on a Jetson Orin NX 16GB, cloud model on an A100 behind a 50 ms round trip.
name: demo (declared)
source: declared
deadline_ms: 150
edge:
  device: Jetson Orin NX 16GB (declared)
  latency_ms: {mean: 12.0, std: 3.0}
network:
  description: 50 ms round trip
  latency_ms: {mean: 50.0, std: 10.0}
cloud:
  device: NVIDIA A100 (declared)
  latency_ms: {mean: 60.0, std: 15.0}
"""


@dataclass(frozen=True)
class DemoInputs:
    """The files :func:`write_demo_inputs` wrote (all under ``folder``)."""

    folder: Path
    truth: Path
    edge: Path
    cloud: Path
    profile: Path


@python_wording
def write_demo_inputs(
    out: str | Path,
    *,
    seed: int = 0,
    overwrite: bool = False,
    vocabulary: Vocabulary | None = None,
    force: bool | None = None,
) -> DemoInputs:
    """Write the demo's truth.csv, edge_predictions.parquet (with features and latencies),
    cloud_predictions.csv and profile.yaml under ``out/inputs``; ``out`` must be new or
    empty unless ``overwrite`` (``force``: its deprecated old name)."""
    if force is not None:
        # stacklevel: here, the python_wording wrapper, then the caller's line
        warnings.warn("write_demo_inputs(force=...) is deprecated; use overwrite=...", DeprecationWarning, stacklevel=3)
        overwrite = overwrite or force
    vocab = vocabulary or load_vocabulary("v1")
    root = prepare_output_dir(out, force=overwrite)
    data = make_demo(vocab, seed=seed)
    inputs = root / "inputs"
    truth_path = write_table_atomic(inputs / "truth.csv", data.truth)
    ids = data.truth["sample_id"].to_numpy()
    edge = validate_output(
        data.edge_probs,
        ids,
        n_classes=vocab.n_classes,
        features=data.edge_features,
        latency_ms=data.edge_latency_ms,
        source="demo edge model",
    )
    cloud = validate_output(data.cloud_probs, ids, n_classes=vocab.n_classes, source="demo cloud model")
    edge_path = write_predictions(inputs / "edge_predictions.parquet", edge, vocab)
    cloud_path = write_predictions(inputs / "cloud_predictions.csv", cloud, vocab)
    profile = write_text_atomic(inputs / "profile.yaml", PROFILE)
    return DemoInputs(inputs, truth_path, edge_path, cloud_path, profile)


#: Where ``spbench demo`` writes when no folder is named.
DEFAULT_DEMO_OUT = Path("spbench-demo")


@python_wording
def run_demo(
    out: str | Path = DEFAULT_DEMO_OUT,
    *,
    seed: int = 0,
    config: ScoreConfig = ScoreConfig(),
    overwrite: bool = False,
) -> tuple[DemoInputs, ScoreResult]:
    """What ``spbench demo`` does: :func:`write_demo_inputs` into ``out/inputs``, then score the edge
    model with the cloud model (the HGN analysis, the demo's latency profile) into ``out/scores``
    with :func:`spbench.api.score_files`."""
    inputs = write_demo_inputs(out, seed=seed, overwrite=overwrite)
    result = score_files(
        inputs.edge,
        truth=inputs.truth,
        config=config,
        cloud=inputs.cloud,
        latency=inputs.profile,
        out=Path(out) / "scores",
        overwrite=True,
    )
    return inputs, result
