"""MeganePro MDS-1 → sampled scene-camera frames and a manifest.

Input layout (one folder, see docs/real-data.md for what was confirmed):

- one MATLAB file per subject (``S010.mat`` …) with at least the published
  fields ``ts`` (N×1 s), ``grasp`` (N×1 code, 0 = rest), ``object`` (N×1
  code), ``gazepoint`` (N×2) and ``gazepoint_invalid`` (N×1, non-zero =
  invalid); ``objectpart`` is used when present;
- per subject, its scene-camera video with the same stem (``S010.mp4`` …;
  read with OpenCV or imageio when one is installed), or a folder of
  extracted frames ``S010/000000.png`` … (0-based frame numbers, e.g.
  ``ffmpeg -i S010.mp4 -start_number 0 S010/%06d.png``).

Frame f of a subject shows time ``offset_s + f / fps``; it is a candidate when
the nearest ``ts`` row lies within half a frame, its grasp code is not rest,
its gaze is valid and inside the image.  ``n_frames`` candidates (default
10 000, as §4.1) are drawn uniformly without replacement over the whole set
with a fixed seed.  Output: ``OUT/manifest.csv`` (the generic manifest
format, grasp ids of the vocabulary), ``OUT/frames/<subject>/…`` and
``OUT/conversion.json`` (parameters, counts, label-file hash).  Everything is
checked and written to a temporary folder first, then renamed onto OUT.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from scipy.io import loadmat
from tqdm import tqdm

from spbench.data.adapters.manifest import load_manifest, normalise_manifest
from spbench.data.adapters.mds1_frames import InvalidMds1Error, open_frames
from spbench.errors import InvalidVocabularyError, OutputExistsError
from spbench.io import to_jsonable
from spbench.vocabulary import Vocabulary, load_vocabulary

REQUIRED_FIELDS = ("ts", "grasp", "object", "gazepoint", "gazepoint_invalid")
DEFAULT_FPS = 25.0  # Tobii Pro Glasses 2 scene camera; override with fps=


# ----------------------------------------------------------------------------- labels


@dataclass(frozen=True)
class Mds1Labels:
    """Grasp code → (name, grasp id or None when unmapped); object code → name."""

    grasps: Mapping[int, tuple[str, str | None]]
    objects: Mapping[int, str]
    confirmed: bool
    sha256: str
    source: str

    def object_name(self, code: int) -> str:
        return self.objects.get(int(code), f"object{int(code):02d}")


def load_mds1_labels(path: str | Path | None = None, *, vocabulary: Vocabulary | str = "v1") -> Mds1Labels:
    """Read a label file (default: the shipped, unconfirmed ``mds1_labels.yaml``)."""
    vocab = vocabulary if isinstance(vocabulary, Vocabulary) else load_vocabulary(vocabulary)
    if path is None:
        text = resources.files("spbench.data.adapters").joinpath("mds1_labels.yaml").read_text()
        source = "benchmark/data/adapters/mds1_labels.yaml"
    else:
        path = Path(path)
        if not path.is_file():
            raise InvalidMds1Error(f"{path}: MDS-1 label file not found")
        text, source = path.read_text(encoding="utf-8"), str(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InvalidMds1Error(f"{source}: cannot parse YAML ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("grasp_codes"), dict):
        raise InvalidMds1Error(f"{source}: expected 'grasp_codes' (code → {{name, feix}}) and 'object_codes'")
    grasps: dict[int, tuple[str, str | None]] = {}
    problems = []
    for code, entry in data["grasp_codes"].items():
        if not isinstance(entry, dict) or "name" not in entry:
            problems.append(f"{source}: grasp code {code}: expected {{name, feix}} or {{name, map_to}}")
            continue
        grasp_id = None
        if entry.get("map_to") is not None:
            if entry["map_to"] not in vocab.ids:
                problems.append(
                    f"{source}: grasp code {code} maps to {entry['map_to']!r}, not a grasp id of "
                    f"vocabulary {vocab.name!r}"
                )
            grasp_id = entry.get("map_to")
        elif entry.get("feix") is not None:
            try:
                grasp_id = vocab.by_feix(int(entry["feix"])).id
            except InvalidVocabularyError:
                grasp_id = None  # unmapped: the converter decides (error or --drop-unmapped)
        grasps[int(code)] = (str(entry["name"]), grasp_id)
    if 0 in grasps:
        problems.append(f"{source}: code 0 is rest and always dropped; remove it from grasp_codes")
    if problems:
        raise InvalidMds1Error(problems)
    objects = {int(k): str(v) for k, v in (data.get("object_codes") or {}).items()}
    return Mds1Labels(
        grasps, objects, bool(data.get("confirmed", False)), hashlib.sha256(text.encode("utf-8")).hexdigest(), source
    )


# ------------------------------------------------------------------------ MATLAB files


@dataclass(frozen=True)
class SubjectRecord:
    """One subject's synchronised streams, flattened to 1-D (N,) / (N, 2)."""

    subject: str
    ts: np.ndarray
    grasp: np.ndarray
    object: np.ndarray
    objectpart: np.ndarray | None
    gaze: np.ndarray
    gaze_invalid: np.ndarray


def read_subject(path: str | Path) -> SubjectRecord:
    """Read one subject's MATLAB file, checking fields and shapes."""
    path = Path(path)
    try:
        mat = loadmat(path, variable_names=[*REQUIRED_FIELDS, "objectpart"])
    except Exception as exc:  # scipy raises several kinds for corrupt files
        raise InvalidMds1Error(f"{path}: cannot read MATLAB file ({type(exc).__name__}: {exc})") from None
    missing = [f for f in REQUIRED_FIELDS if f not in mat]
    if missing:
        raise InvalidMds1Error(
            f"{path}: missing field(s) {', '.join(missing)}; MDS-1 subject files carry {', '.join(REQUIRED_FIELDS)}"
        )
    ts = np.asarray(mat["ts"], dtype=np.float64).reshape(-1)
    n = len(ts)
    problems = []
    flat = {}
    for name in ("grasp", "object", "gazepoint_invalid", "objectpart"):
        if name not in mat:
            continue
        arr = np.asarray(mat[name]).reshape(-1)
        if len(arr) != n:
            problems.append(f"{path}: field {name} has {len(arr)} rows, ts has {n}")
        flat[name] = arr
    gaze = np.asarray(mat["gazepoint"], dtype=np.float64)
    if gaze.ndim != 2 or gaze.shape != (n, 2):
        problems.append(f"{path}: field gazepoint has shape {gaze.shape}; expected ({n}, 2)")
    if n and np.any(np.diff(ts) < 0):
        problems.append(f"{path}: ts is not non-decreasing")
    if problems:
        raise InvalidMds1Error(problems)
    return SubjectRecord(
        subject=path.stem,
        ts=ts,
        grasp=flat["grasp"].astype(np.int64),
        object=flat["object"].astype(np.int64),
        objectpart=flat["objectpart"].astype(np.int64) if "objectpart" in flat else None,
        gaze=gaze,
        gaze_invalid=flat["gazepoint_invalid"].astype(bool),
    )


# ------------------------------------------------------------------------ pure core


def candidate_frames(
    record: SubjectRecord,
    *,
    fps: float,
    n_video_frames: int,
    offset_s: float = 0.0,
    frame_size: tuple[int, int] | None = None,
    gaze_units: str = "normalised",
) -> pd.DataFrame:
    """Frames of one subject that can become samples.

    Frame f shows time ``offset_s + f / fps``; its label row is the nearest
    ``ts`` sample, accepted within half a frame.  Kept: grasp code ≠ 0 (rest),
    gaze valid and inside [0, 1]².  Returns ``frame, t, grasp_code,
    object_code, objectpart, gaze_x, gaze_y`` (gaze normalised).
    """
    if len(record.ts) == 0 or n_video_frames <= 0:
        return pd.DataFrame(columns=["frame", "t", "grasp_code", "object_code", "objectpart", "gaze_x", "gaze_y"])
    frames = np.arange(n_video_frames)
    t = offset_s + frames / fps
    right = np.clip(np.searchsorted(record.ts, t), 0, len(record.ts) - 1)
    left = np.clip(right - 1, 0, len(record.ts) - 1)
    nearest = np.where(np.abs(record.ts[left] - t) <= np.abs(record.ts[right] - t), left, right)
    close = np.abs(record.ts[nearest] - t) <= 0.5 / fps
    gaze = record.gaze[nearest].astype(np.float64)
    if gaze_units == "pixels":
        if frame_size is None:
            raise InvalidMds1Error("gaze_units='pixels' needs the frame size")
        gaze = gaze / np.asarray(frame_size, dtype=np.float64)
    inside = np.isfinite(gaze).all(axis=1) & (gaze >= 0).all(axis=1) & (gaze <= 1).all(axis=1)
    keep = close & (record.grasp[nearest] != 0) & ~record.gaze_invalid[nearest] & inside
    rows = nearest[keep]
    return pd.DataFrame(
        {
            "frame": frames[keep],
            "t": t[keep],
            "grasp_code": record.grasp[rows],
            "object_code": record.object[rows],
            "objectpart": record.objectpart[rows] if record.objectpart is not None else np.zeros(len(rows), int),
            "gaze_x": gaze[keep, 0],
            "gaze_y": gaze[keep, 1],
        }
    )


def sample_uniform(candidates: pd.DataFrame, n: int, seed: int) -> pd.DataFrame:
    """Draw ``min(n, len)`` rows uniformly without replacement (seeded), in input order."""
    if n >= len(candidates):
        return candidates.reset_index(drop=True)
    rng = np.random.default_rng(seed)
    chosen = np.sort(rng.choice(len(candidates), size=n, replace=False))
    return candidates.iloc[chosen].reset_index(drop=True)


def label_samples(
    samples: pd.DataFrame, labels: Mds1Labels, *, object_type_from: str = "object", drop_unmapped: bool = False
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Attach ``object_type`` and ``grasp_type``; returns ``(table, counts)``.

    ``object_type_from``: ``object`` (the object's name), ``object_part``
    (``name-part{k}``) or ``object_grasp`` (``name-{grasp id}``) for datasets
    in which one object is grasped in several ways.
    """
    codes = samples["grasp_code"].astype(int)
    unknown = sorted(set(codes) - set(labels.grasps))
    unmapped = sorted(c for c in set(codes) if c in labels.grasps and labels.grasps[c][1] is None)
    problems = []
    if unknown:
        problems.append(f"grasp codes {unknown} are not in {labels.source}; add them to grasp_codes")
    if unmapped and not drop_unmapped:
        listed = ", ".join(f"{c} ({labels.grasps[c][0]})" for c in unmapped)
        problems.append(
            f"grasp codes {listed} have Feix numbers the vocabulary lacks; map them (map_to: <grasp "
            "id> in a --labels file) or pass --drop-unmapped"
        )
    if problems:
        raise InvalidMds1Error(problems)
    keep = ~codes.isin(unmapped).to_numpy()
    out = samples.loc[keep].copy()
    out["grasp_type"] = [labels.grasps[int(c)][1] for c in out["grasp_code"]]
    out["source_grasp_name"] = [labels.grasps[int(c)][0] for c in out["grasp_code"]]
    names = [labels.object_name(c) for c in out["object_code"]]
    if object_type_from == "object":
        out["object_type"] = names
    elif object_type_from == "object_part":
        out["object_type"] = [f"{n}-part{int(p)}" for n, p in zip(names, out["objectpart"])]
    elif object_type_from == "object_grasp":
        out["object_type"] = [f"{n}-{g}" for n, g in zip(names, out["grasp_type"])]
    else:
        raise InvalidMds1Error(
            f"object_type_from must be object, object_part or object_grasp; got {object_type_from!r}"
        )
    return out.reset_index(drop=True), {"dropped_unmapped": int((~keep).sum())}


# ------------------------------------------------------------------------------ shell


def convert_mds1(
    root: str | Path,
    out: str | Path,
    *,
    videos: str | Path | None = None,
    n_frames: int = 10_000,
    seed: int = 0,
    labels: str | Path | Mds1Labels | None = None,
    vocabulary: Vocabulary | str = "v1",
    fps: float | None = None,
    offset_s: float = 0.0,
    gaze_units: str = "normalised",
    object_type_from: str = "object",
    drop_unmapped: bool = False,
    image_format: str = "jpg",
    force: bool = False,
    progress: bool = True,
) -> Path:
    """Convert an MDS-1 folder into ``out`` (frames + manifest.csv); return the manifest path."""
    root, out = Path(root), Path(out)
    vocab = vocabulary if isinstance(vocabulary, Vocabulary) else load_vocabulary(vocabulary)
    labels = labels if isinstance(labels, Mds1Labels) else load_mds1_labels(labels, vocabulary=vocab)
    video_dir = Path(videos) if videos else root
    if out.exists() and any(out.iterdir()):
        if not force:
            raise OutputExistsError(f"{out}: exists and is not empty; pass --force to replace it")
        if not (out / "conversion.json").is_file():
            raise OutputExistsError(
                f"{out}: not an earlier MDS-1 conversion (no conversion.json); refusing to replace it even with --force"
            )
    if gaze_units not in ("normalised", "pixels"):
        raise InvalidMds1Error(f"gaze_units must be 'normalised' or 'pixels'; got {gaze_units!r}")
    mats = sorted(root.glob("*.mat"))
    if not mats:
        raise InvalidMds1Error(f"{root}: no subject MATLAB files (*.mat)")

    # 1. read and check everything before writing anything
    pools, sources, per_subject = [], {}, {}
    for mat in mats:
        record = read_subject(mat)
        source = open_frames(video_dir, record.subject)
        rate = fps or source.fps or DEFAULT_FPS
        cand = candidate_frames(
            record,
            fps=rate,
            n_video_frames=source.n_frames,
            offset_s=offset_s,
            frame_size=source.size,
            gaze_units=gaze_units,
        )
        cand.insert(0, "subject", record.subject)
        pools.append(cand)
        sources[record.subject] = source
        per_subject[record.subject] = {
            "video_frames": int(source.n_frames),
            "fps": float(rate),
            "candidates": len(cand),
        }
    pool = pd.concat(pools, ignore_index=True)
    if len(pool) == 0:
        raise InvalidMds1Error(
            f"{root}: no frame has a non-rest grasp label and a valid gaze; check fps, offset_s and gaze_units"
        )
    chosen = sample_uniform(pool, n_frames, seed)
    chosen, counts = label_samples(chosen, labels, object_type_from=object_type_from, drop_unmapped=drop_unmapped)
    chosen["image_path"] = [
        f"frames/{s}/{s}_{int(f):06d}.{image_format}" for s, f in zip(chosen["subject"], chosen["frame"])
    ]
    chosen["sample_id"] = [f"mds1-{s}-{int(f):06d}" for s, f in zip(chosen["subject"], chosen["frame"])]
    manifest = chosen[
        [
            "sample_id",
            "image_path",
            "object_type",
            "grasp_type",
            "gaze_x",
            "gaze_y",
            "subject",
            "frame",
            "t",
            "grasp_code",
            "object_code",
            "objectpart",
            "source_grasp_name",
        ]
    ]
    # the same checks the manifest adapter applies (e.g. one grasp type per object type), minus images
    normalise_manifest(manifest, root=out, vocabulary=vocab, source="MDS-1 conversion", check_images=False)

    # 2. write into a temporary sibling folder, then rename onto out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        from PIL import Image  # lazy: Pillow comes with the data / models extras

        bar = tqdm(total=len(manifest), desc="MDS-1 frames", unit="frame", disable=not progress)
        for subject, group in manifest.groupby("subject", sort=True):
            (tmp / "frames" / subject).mkdir(parents=True, exist_ok=True)
            targets = dict(zip(group["frame"].astype(int), group["image_path"]))
            for index, array in sources[subject].read(sorted(targets)):
                Image.fromarray(array).save(tmp / targets[index])
                bar.update(1)
        bar.close()
        manifest.to_csv(tmp / "manifest.csv", index=False)
        report = {
            "converter": "spbench mds1/1",
            "root": str(root.resolve()),
            "n_frames_requested": n_frames,
            "n_samples": len(manifest),
            "seed": seed,
            "offset_s": offset_s,
            "gaze_units": gaze_units,
            "object_type_from": object_type_from,
            "vocabulary": vocab.name,
            "labels_source": labels.source,
            "labels_sha256": labels.sha256,
            "labels_confirmed": labels.confirmed,
            "subjects": per_subject,
            "candidates": len(pool),
            **counts,
            "grasp_counts": manifest["grasp_type"].value_counts().sort_index().to_dict(),
        }
        (tmp / "conversion.json").write_text(json.dumps(to_jsonable(report), indent=2, sort_keys=True) + "\n")
        if out.exists():
            trash = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.replace(out, trash / out.name)
            os.replace(tmp, out)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    # round trip: the result must load through the generic adapter
    load_manifest(out / "manifest.csv", vocabulary=vocab)
    return out / "manifest.csv"
