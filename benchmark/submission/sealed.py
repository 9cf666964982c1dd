"""The sealed tier: the unseen test scenes drawn afresh from the maintainer's seal, and the gap to the frozen score.

A frozen split names its unseen object types; its test images are a public function of the catalogue and
the public generator seed, so a plugin can render them again and read the labels off (issue 21, route 5).
The sealed draw renders the *same unseen types* (and any private object types the maintainer adds, from a
catalogue file of their own) with a generator seed derived from the seal
(:mod:`spbench.submission.seal`): new scenes, under ids derived from the seal too (``sealed-`` and 20 hex
digits; they say nothing about the type and sort in no public order), written under those ids only (no
object type in any path).  No file in the package or the cache, and no rendering with public seeds, holds
them.

:func:`render_sealed` draws one frozen split's sealed test scenes (I/O); :func:`paired_gap` compares a
model's accuracy on the frozen unseen test with its accuracy on the sealed one, resampling the same
object types on both sides (cluster bootstrap, PROTOCOL §8) (pure); :func:`combine_seeds` averages the
seeds' replicates, and :func:`sealed_verdict` says when the frozen score exceeds the sealed score by more
than the paired interval (memorised or leaked), or the plugin failed on the sealed draw.
"""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from numpy.typing import ArrayLike

from spbench.data import graspsynth
from spbench.data.catalogue import Catalogue, CatalogueError, load_catalogue, parse_catalogue
from spbench.errors import InvalidInputError
from spbench.scoring import stats
from spbench.splits import Split
from spbench.submission.seal import Seal

#: Prefix of a sealed sample id; the rest is 20 hex digits derived from the seal.
SEALED_ID_PREFIX = "sealed-"
#: What a flagged entry is called on the site and in the ledger: its frozen SP exceeds its sealed SP by more
#: than the paired interval ...
FLAG = "memorised or leaked"
#: ... or its plugin ran on the frozen scenes but failed on the sealed ones.
FAILED = "failed on the sealed draw"
#: Bootstrap of the paired comparison (the protocol's defaults).
N_RESAMPLES, BOOTSTRAP_SEED, CONFIDENCE = 1000, 0, 0.95


# ------------------------------------------------------------------------------------- private object types


@dataclass(frozen=True)
class PrivateTypes:
    """The catalogue a sealed draw renders with (the built-in one plus the maintainer's private types), the
    private types' names, and the SHA-256 of the private catalogue file (None without one)."""

    catalogue: Catalogue
    names: tuple[str, ...] = ()
    sha256: str | None = None


def load_private_types(path: str | Path | None) -> PrivateTypes:
    """The built-in catalogue merged with the object types of the catalogue file at ``path`` (same format as
    ``benchmark/data/catalogue.yaml``: ``vocabulary`` and ``objects``, optional ``rules``).  Their names must
    be new, their grasp types the vocabulary's; the merged catalogue is validated as the built-in one is."""
    if path is None:
        return PrivateTypes(load_catalogue())
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{path}: private catalogue not found (a YAML file like benchmark/data/catalogue.yaml)")
    raw = path.read_bytes()
    try:
        private = yaml.safe_load(raw.decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise CatalogueError(f"{path}: cannot parse YAML ({exc})") from None
    builtin = yaml.safe_load(resources.files("spbench.data").joinpath("catalogue.yaml").read_text())
    if not isinstance(private, dict) or not isinstance(private.get("objects"), list) or not private["objects"]:
        raise CatalogueError(f"{path}: expected a mapping with an 'objects' list (as in benchmark/data/catalogue.yaml)")
    if str(private.get("vocabulary", builtin["vocabulary"])) != str(builtin["vocabulary"]):
        raise CatalogueError(
            f"{path}: vocabulary {private.get('vocabulary')!r}; private types must use the built-in catalogue's "
            f"{builtin['vocabulary']!r}"
        )
    known = {o["name"] for o in builtin["objects"]}
    names = tuple(str(o.get("name")) for o in private["objects"] if isinstance(o, dict))
    clash = sorted(set(names) & known)
    if clash:
        raise CatalogueError(f"{path}: object types {', '.join(clash)} are in the built-in catalogue; rename them")
    merged = {
        **builtin,
        "rules": {**builtin.get("rules", {}), **(private.get("rules") or {})},
        "objects": [*builtin["objects"], *private["objects"]],
    }
    catalogue = parse_catalogue(merged, source=f"{path} (with the built-in catalogue)")
    return PrivateTypes(catalogue, names, hashlib.sha256(raw).hexdigest())


# ------------------------------------------------------------------------------------------- the sealed draw


def draw_label(split: Split, size: str) -> str:
    """What a sealed draw is derived from besides the seal: the dataset, its version and the size, not the split
    seed.  So an object type's sealed scenes are the same in every split where it is unseen, as its frozen
    scenes are (one public generator seed), and the comparison pools seeds alike on both sides."""
    return f"{split.dataset}/{split.dataset_version}/{size}"


def generation_seed(seal: Seal, label: str) -> int:
    """The GraspSynth generator seed of a sealed draw: 256 bits derived from the seal (never a public seed)."""
    return int.from_bytes(seal.derive(f"graspsynth-seed\0{label}"), "big")


def sealed_sample_id(seal: Seal, label: str, object_type: str, index: int) -> str:
    """The id of one sealed sample: derived from the seal, so it names neither the type nor a public order."""
    return SEALED_ID_PREFIX + seal.derive(f"sample-id\0{label}\0{object_type}\0{index}").hex()[:20]


@dataclass(frozen=True)
class SealedDraw:
    """One frozen split's sealed test scenes: ``samples`` (``sample_id, split, image, depth, gaze_x, gaze_y,
    object_type, grasp_type``; split ``test``; absolute paths under the draw's folder), the frozen split's
    unseen types and the private ones it adds, and images per type."""

    samples: pd.DataFrame
    object_types: tuple[str, ...]
    private_types: tuple[str, ...]
    per_type: int
    label: str

    def for_split(self, split: Split) -> SealedDraw:
        """The part of a draw made for several splits (:func:`render_sealed` with a list) that ``split`` tests:
        its unseen types and the private ones."""
        types = tuple(split.unseen_object_types)
        missing = sorted(set(types) - set(self.object_types))
        if missing:
            raise InvalidInputError(f"split {split.name}: the sealed draw lacks its unseen types {', '.join(missing)}")
        keep = self.samples["object_type"].isin([*types, *self.private_types])
        return SealedDraw(
            self.samples[keep].reset_index(drop=True), types, self.private_types, self.per_type, self.label
        )


SAMPLE_COLUMNS = ("sample_id", "split", "image", "depth", "gaze_x", "gaze_y", "object_type", "grasp_type")


def render_sealed(
    seal: Seal,
    split: Split | Sequence[Split],
    size: str,
    out: str | Path,
    *,
    private: PrivateTypes | None = None,
    per_type: int | None = None,
    progress: Callable[[int, int], object] | None = None,
) -> SealedDraw:
    """Render the sealed test scenes of ``split`` into the (new or empty) folder ``out``.

    The types are the split's unseen object types, then ``private``'s; ``per_type`` images each (default: the
    size's, as in the frozen split).  A list of splits (of one dataset) renders the union of their unseen
    types once; :meth:`SealedDraw.for_split` then gives each split its part.  Files are
    ``out/images/<id>.png`` and ``out/depth/<id>.png``; the generator's own layout (object type in the path)
    is rendered in a staging folder and removed.  ``progress(done, total)`` after each image.
    """
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise InvalidInputError(f"{out}: not empty; a sealed draw is rendered into a new folder")
    private = private or PrivateTypes(load_catalogue())
    splits = [split] if isinstance(split, Split) else list(split)
    labels = {draw_label(s, size) for s in splits}
    if len(labels) != 1:
        raise InvalidInputError(f"render_sealed: splits of one dataset and version, not {', '.join(sorted(labels))}")
    (label,) = labels
    config = graspsynth.GenerationConfig(size=size, seed=generation_seed(seal, label), per_type=per_type)
    types = tuple(dict.fromkeys(t for s in splits for t in s.unseen_object_types))
    missing = [t for t in types if t not in private.catalogue.names]
    if missing:
        raise InvalidInputError(f"unseen types {', '.join(missing)} of the splits are not in the catalogue")
    every = types + tuple(t for t in private.names if t not in types)
    staging = out / ".staging"
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "depth").mkdir(exist_ok=True)
    rows = []
    total, done = len(every) * config.n_per_type, 0
    try:
        for object_type in every:
            for index in range(config.n_per_type):
                row = graspsynth.render_sample(private.catalogue, config, object_type, index, staging)
                sid = sealed_sample_id(seal, label, object_type, index)
                image, depth = out / "images" / f"{sid}.png", out / "depth" / f"{sid}.png"
                (staging / row["image"]).replace(image)
                (staging / row["depth"]).replace(depth)
                rows.append(
                    {
                        "sample_id": sid,
                        "split": "test",
                        "image": str(image.resolve()),
                        "depth": str(depth.resolve()),
                        "gaze_x": float(row["gaze_x"]),
                        "gaze_y": float(row["gaze_y"]),
                        "object_type": object_type,
                        "grasp_type": row["grasp_type"],
                    }
                )
                done += 1
                if progress is not None:
                    progress(done, total)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    frame = pd.DataFrame(rows, columns=list(SAMPLE_COLUMNS)).sort_values("sample_id", ignore_index=True)
    return SealedDraw(frame, types, tuple(private.names), config.n_per_type, label)


def sealed_samples(frozen: pd.DataFrame, draw: SealedDraw) -> pd.DataFrame:
    """What the model runs on: the frozen split's seen train and validation samples, every column kept (it
    trains on them exactly as in the frozen run, e.g. with GraspSynth's ``objects`` boxes), and the sealed
    test scenes in place of the frozen test (their other columns empty)."""
    seen = frozen[frozen["split"].isin(["train", "val"])]
    test = draw.samples if "depth" in seen.columns else draw.samples.drop(columns="depth")
    return pd.concat([seen, test], ignore_index=True)


# ------------------------------------------------------------------------------------------- the comparison


def _interval(estimate: float, replicates: np.ndarray) -> dict[str, Any]:
    return stats.percentile_interval(estimate, replicates, confidence=CONFIDENCE, method="cluster").to_dict()


def _per_type(
    frozen_correct: np.ndarray, frozen_types: np.ndarray, sealed_correct: np.ndarray, sealed_types: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(sorted shared types (T,), per-type sums (T, 4): frozen correct, frozen n, sealed correct, sealed n)."""
    types = np.unique(frozen_types)
    shared = np.isin(sealed_types, types)
    if not np.isin(types, sealed_types).all():
        raise InvalidInputError("paired_gap: the sealed draw lacks some of the frozen split's unseen types")
    f_at, s_at = np.searchsorted(types, frozen_types), np.searchsorted(types, sealed_types[shared])
    sums = np.zeros((len(types), 4))
    for column, at, weights in ((0, f_at, frozen_correct), (2, s_at, sealed_correct[shared])):
        sums[:, column] = np.bincount(at, weights=weights, minlength=len(types))
        sums[:, column + 1] = np.bincount(at, minlength=len(types))
    return types, sums


def _resampled(weights: np.ndarray, sums: np.ndarray) -> np.ndarray:
    """(R, 3) frozen, sealed and frozen − sealed accuracy per resample, from type weights (R, T) and sums (T, 4)."""
    totals = weights @ sums
    with np.errstate(invalid="ignore", divide="ignore"):  # a resample that drew none of a seed's types: NaN
        frozen, sealed = totals[:, 0] / totals[:, 1], totals[:, 2] / totals[:, 3]
    return np.column_stack([frozen, sealed, frozen - sealed])


def _weights(n_types: int, n_resamples: int, seed: int) -> np.ndarray:
    """(R, T) times each of T types is drawn in each resample (T draws with replacement, PROTOCOL §8)."""
    plan = stats.make_plan(n_types, n_resamples=n_resamples, seed=seed)
    return np.concatenate([w for _start, w in plan.weight_blocks()])


def paired_gap(
    frozen_correct: ArrayLike,
    frozen_types: ArrayLike,
    sealed_correct: ArrayLike,
    sealed_types: ArrayLike,
    *,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> dict[str, Any]:
    """Frozen against sealed accuracy on the frozen split's unseen types, resampled in pairs.

    ``frozen_correct`` (N,) 0/1 per frozen test sample and ``frozen_types`` its object type; the same for the
    sealed test samples (whose types are the frozen ones plus, possibly, private ones).  Each bootstrap
    resample draws object types with replacement and takes all their frozen *and* sealed samples, so the
    difference frozen − sealed has a paired interval.  Returns ``{"frozen_sp", "sealed_sp", "difference"}``
    (intervals as :meth:`spbench.scoring.stats.Interval.to_dict`), ``"private_sp"`` (accuracy on the
    private types alone, None without any), ``"n_frozen"``, ``"n_sealed"``, ``"object_types"``,
    ``"replicates"`` (the (R, 3) frozen, sealed, difference replicates) and ``"type_sums"`` (types and their
    sums, for :func:`combine_seeds`).
    """
    fc, ft = np.asarray(frozen_correct, np.float64), np.asarray(frozen_types).astype(str)
    sc, st = np.asarray(sealed_correct, np.float64), np.asarray(sealed_types).astype(str)
    if fc.shape != ft.shape or sc.shape != st.shape or not len(fc):
        raise InvalidInputError("paired_gap: one object type per sample, and at least one frozen sample")
    types, sums = _per_type(fc, ft, sc, st)
    replicates = _resampled(_weights(len(types), n_resamples, seed), sums)
    frozen_sp, sealed_sp = float(sums[:, 0].sum() / sums[:, 1].sum()), float(sums[:, 2].sum() / sums[:, 3].sum())
    private = sc[~np.isin(st, types)]
    return {
        "frozen_sp": _interval(frozen_sp, replicates[:, 0]),
        "sealed_sp": _interval(sealed_sp, replicates[:, 1]),
        "difference": _interval(frozen_sp - sealed_sp, replicates[:, 2]),
        "private_sp": float(private.mean()) if len(private) else None,
        "n_frozen": int(len(fc)),
        "n_sealed": int(len(sc)),
        "object_types": int(len(types)),
        "replicates": replicates,
        "type_sums": (types, sums),
    }


def combine_seeds(
    per_seed: list[dict[str, Any]], *, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> dict[str, Any]:
    """The mean over seeds of :func:`paired_gap` results, with :func:`sealed_verdict`'s verdict under ``"flag"``.

    An object type unseen in several splits has the same frozen scenes in each (and the same sealed ones, see
    :func:`draw_label`), so the seeds are not independent: each resample draws every type of the seeds' union
    once, with replacement, and uses the *same* draw in every seed holding it; the per-seed accuracies of a
    resample are averaged over the seeds, then the percentile interval taken.  One seed gives its own
    :func:`paired_gap` intervals.
    """
    if not per_seed:
        raise InvalidInputError("combine_seeds: no seeds")
    union = np.unique(np.concatenate([s["type_sums"][0] for s in per_seed]))
    weights = _weights(len(union), n_resamples, seed)
    reps = np.mean(
        [_resampled(weights[:, np.searchsorted(union, s["type_sums"][0])], s["type_sums"][1]) for s in per_seed], axis=0
    )
    out: dict[str, Any] = {
        key: _interval(float(np.mean([s[key]["estimate"] for s in per_seed])), reps[:, k])
        for k, key in enumerate(("frozen_sp", "sealed_sp", "difference"))
    }
    privates = [s["private_sp"] for s in per_seed if s.get("private_sp") is not None]
    out["private_sp"] = float(np.mean(privates)) if privates else None
    out["flag"] = sealed_verdict(out)
    return out


def sealed_verdict(result: dict[str, Any] | None) -> str | None:
    """:data:`FLAG` when the frozen SP exceeds the sealed SP by more than the paired interval (the lower end of
    the paired 95 % interval of frozen − sealed lies above 0), :data:`FAILED` when the record says the plugin
    failed on the sealed draw (``"failed"``), else None."""
    if (result or {}).get("failed"):
        return FAILED
    low = ((result or {}).get("difference") or {}).get("low")
    if isinstance(low, (int, float)) and not isinstance(low, bool) and np.isfinite(low) and low > 0:
        return FLAG
    return None


def sealed_flag(result: dict[str, Any] | None) -> bool:
    """True when :func:`sealed_verdict` flags the result (memorised or leaked, or failed on the sealed draw)."""
    return sealed_verdict(result) is not None
