"""Exports of a generated GraspSynth directory (or any table with the same columns).

- :func:`export_imagefolder`: images plus ``metadata.csv`` (Hugging Face
  "imagefolder" convention: a ``file_name`` column).
- :func:`export_yolo`: YOLO detection layout (``images/``, ``labels/``, ``data.yaml``).
- :func:`export_llava`: the paper's training conversations (§4.3, Fig. 7):
  one question, one answer naming object, size, shape, grasp type and reasoning.
- :func:`export_hf_dataset`: GraspSynth as a Hugging Face dataset, one
  ``datasets.DatasetDict`` (train/val/test) per frozen split with Image and
  ClassLabel features and a dataset card (``spbench data export hf``; the
  format is :mod:`spbench.data.hf_dataset`); needs the optional ``datasets`` package.
- :func:`export_hf`: the older flat table, one ``datasets.Dataset`` with an Image
  feature and depth/mask paths (``save_to_disk`` and Parquet), kept for scripts.

Leakage guard: YOLO and LLaVA exports take ``sample_ids`` (for example the
train split) and ``allowed_types`` (seen object types); boxes of other types
in the same image are dropped, so no grasp label of an unseen type leaks into
training data.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from spbench.data import hf_dataset
from spbench.data.catalogue import load_catalogue
from spbench.data.datasets import assign_split
from spbench.data.focus import draw_focus
from spbench.data.graspsynth import load_metadata
from spbench.data.prompts import INFERENCE_QUESTION, TRAIN_QUESTION
from spbench.errors import InvalidInputError, describe_ids
from spbench.io import prepare_output_dir, write_json_atomic, write_table_atomic, write_text_atomic
from spbench.splits import SPLIT_NAMES, Split
from spbench.vocabulary import load_vocabulary

if TYPE_CHECKING:
    import pandas as pd


def _select(frame: pd.DataFrame, sample_ids: Iterable[str] | None) -> pd.DataFrame:
    if sample_ids is None:
        return frame
    wanted = list(sample_ids)
    missing = sorted(set(wanted) - set(frame["sample_id"]))
    if missing:
        raise InvalidInputError(f"export: sample ids not in the dataset: {describe_ids(missing)}")
    return frame[frame["sample_id"].isin(set(wanted))]


def _load(src_dir: Path) -> pd.DataFrame:
    return load_metadata(src_dir)


def _write_image(src: Path, dst: Path, gaze: tuple[float, float] | None) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if gaze is None:
        shutil.copyfile(src, dst)
        return
    from PIL import Image  # lazy: Pillow comes with the data / models extras

    rgb = np.asarray(Image.open(src).convert("RGB"))
    Image.fromarray(draw_focus(rgb, gaze)).save(dst)


def export_imagefolder(
    src_dir: str | Path,
    out: str | Path,
    *,
    sample_ids: Iterable[str] | None = None,
    focus: bool = False,
    force: bool = False,
) -> Path:
    """Copy images to ``out/images/{grasp_type}/{sample_id}.png`` and write ``out/metadata.csv``
    (every metadata column plus ``file_name``); with ``focus`` the green star is drawn in."""
    src_dir, out = Path(src_dir), prepare_output_dir(out, force=force)
    frame = _select(_load(src_dir), sample_ids).copy()
    names = []
    for row in frame.itertuples(index=False):
        rel = f"images/{row.grasp_type}/{row.sample_id}.png"
        _write_image(src_dir / row.image, out / rel, (row.gaze_x, row.gaze_y) if focus else None)
        names.append(rel)
    frame.insert(0, "file_name", names)
    frame["focus_drawn"] = bool(focus)
    write_table_atomic(out / "metadata.csv", frame)
    return out


def yolo_lines(
    objects_json: str, class_of: dict[str, int], key: str = "grasp_type", allowed_types: set[str] | None = None
) -> list[str]:
    """YOLO label lines ``"cls cx cy w h"`` (normalised) for one sample's ``objects`` JSON."""
    lines = []
    for obj in json.loads(objects_json):
        if obj["box"] is None:
            continue
        if allowed_types is not None and obj["object_type"] not in allowed_types:
            continue
        x0, y0, x1, y1 = obj["box"]
        lines.append(f"{class_of[obj[key]]} {(x0 + x1) / 2:.6f} {(y0 + y1) / 2:.6f} {x1 - x0:.6f} {y1 - y0:.6f}")
    return lines


def export_yolo(
    src_dir: str | Path,
    out: str | Path,
    *,
    splits: dict[str, str] | None = None,
    classes: str = "grasp_type",
    allowed_types: Iterable[str] | None = None,
    vocabulary: str = "v1",
    force: bool = False,
) -> Path:
    """YOLO layout: ``images/{split}/{id}.png``, ``labels/{split}/{id}.txt``, ``data.yaml``.

    ``splits`` maps sample id -> split name (default: all ``train``; samples
    not in the mapping are left out).  ``classes`` is ``grasp_type`` (the
    vocabulary's order) or ``object_type`` (catalogue order).
    """
    if classes not in ("grasp_type", "object_type"):
        raise InvalidInputError(f"export_yolo: classes {classes!r}; expected 'grasp_type' or 'object_type'")
    src_dir, out = Path(src_dir), prepare_output_dir(out, force=force)
    frame = _load(src_dir)
    if splits is not None:
        frame = _select(frame, splits.keys())
    if classes == "grasp_type":
        names = list(load_vocabulary(vocabulary).ids)
    else:
        names = list(load_catalogue().names)
    class_of = {n: k for k, n in enumerate(names)}
    allowed = None if allowed_types is None else set(allowed_types)
    used = set()
    for row in frame.itertuples(index=False):
        split = splits[row.sample_id] if splits is not None else "train"
        used.add(split)
        _write_image(src_dir / row.image, out / "images" / split / f"{row.sample_id}.png", None)
        lines = yolo_lines(row.objects, class_of, classes, allowed)
        write_text_atomic(out / "labels" / split / f"{row.sample_id}.txt", "\n".join(lines) + ("\n" if lines else ""))
    data = {"path": str(out.resolve()), "names": {k: n for k, n in enumerate(names)}, "nc": len(names)}
    for split in sorted(used):
        data[{"validation": "val"}.get(split, split)] = f"images/{split}"
    write_text_atomic(out / "data.yaml", yaml.safe_dump(data, sort_keys=False))
    return out


def llava_answer(row: Mapping[str, Any], reasoning: str, display_name: str) -> str:
    """The answer of one training conversation (§4.3): object, size, shape, grasp type, reasoning."""
    obj = str(row["object_type"]).replace("_", " ")
    return (
        f"The object of interest is a {obj}, a {row['shape_family'].replace('_', ' ')} about "
        f"{row['size_max_cm']:.1f} cm on its longest side and {row['size_min_cm']:.1f} cm on its "
        f"shortest. {reasoning} The suitable grasp type is {display_name}."
    )


def llava_conversations(
    frame: pd.DataFrame, *, image_column: str = "image", vocabulary: str = "v1"
) -> list[dict[str, Any]]:
    """LLaVA-format records ``{"id", "image", "conversations": [human, gpt]}`` for a metadata table."""
    cat = load_catalogue()
    vocab = load_vocabulary(vocabulary)
    display = {g.id: g.display_name for g in vocab.grasp_types}
    out: list[dict[str, Any]] = []
    for _, row in frame.iterrows():
        reasoning = cat.get(row["object_type"]).reasoning
        out.append(
            {
                "id": row["sample_id"],
                "image": row[image_column],
                "conversations": [
                    {"from": "human", "value": f"<image>\n{TRAIN_QUESTION}"},
                    {"from": "gpt", "value": llava_answer(row, reasoning, display[row["grasp_type"]])},
                ],
            }
        )
    return out


def export_llava(
    src_dir: str | Path,
    out: str | Path,
    *,
    sample_ids: Iterable[str] | None = None,
    focus: bool = True,
    force: bool = False,
) -> Path:
    """Write ``out/conversations.json`` (training, Fig. 7), ``out/inference_prompt.txt`` (Fig. 8),
    the images (with the focus star drawn in unless ``focus=False``) under ``out/images`` and
    ``out/export.json`` (format, focus, number of conversations)."""
    src_dir, out = Path(src_dir), prepare_output_dir(out, force=force)
    frame = _select(_load(src_dir), sample_ids).copy()
    rels = []
    for row in frame.itertuples(index=False):
        rel = f"images/{row.sample_id}.png"
        _write_image(src_dir / row.image, out / rel, (row.gaze_x, row.gaze_y) if focus else None)
        rels.append(rel)
    frame["image"] = rels
    write_json_atomic(out / "conversations.json", llava_conversations(frame))
    write_text_atomic(out / "inference_prompt.txt", f"<image>\n{INFERENCE_QUESTION}\n")
    write_json_atomic(out / "export.json", {"format": "llava", "focus": bool(focus), "n_samples": len(frame)})
    return out


def export_hf_dataset(
    src_dir: str | Path,
    out: str | Path,
    splits: Sequence[Split],
    *,
    sides: Sequence[str] = SPLIT_NAMES,
    force: bool = False,
) -> Path:
    """GraspSynth as a Hugging Face dataset (what ``spbench data export hf`` writes): for every
    frozen split a ``datasets.DatasetDict`` of ``sides`` (default train, val, test) saved with
    ``save_to_disk`` under ``out/{name}`` (``seed0``, ...), and the dataset card ``out/README.md``;
    returns ``out``.  Layout, features and card: :mod:`spbench.data.hf_dataset`.

    ``src_dir`` must hold every sample of each split with the split's object and grasp types
    and generator version.  Written atomically (a temporary folder renamed onto ``out``); a
    non-empty ``out`` is replaced only with ``force``, and only if it is an earlier export.
    """
    src_dir = Path(src_dir)
    hf_dataset.import_datasets("export --format hf")  # before the images are read
    hf_dataset.check_export_target(Path(out), force)
    frame = _load(src_dir).reset_index(drop=True)
    frame["sample_id"] = frame["sample_id"].astype(str)
    hf_dataset.check_files(frame, src_dir)
    assigned = [
        (split, assign_split(frame, split, source=str(src_dir), complete=True, check_version=True)) for split in splits
    ]
    return hf_dataset.write_hf_export(src_dir, out, frame, assigned, sides=sides, force=force)


def export_hf(
    src_dir: str | Path, out: str | Path, *, sample_ids: Iterable[str] | None = None, force: bool = False
) -> Path:
    """The older flat export: one Hugging Face ``datasets.Dataset`` saved with ``save_to_disk``
    under ``out/dataset`` and as ``out/data.parquet``; returns ``out``.
    ``spbench data export hf`` writes :func:`export_hf_dataset` instead.

    ``image`` is an ``Image`` feature whose PNG bytes are embedded (path
    ``{sample_id}.png``), so both copies stand alone without ``src_dir``.
    ``depth``, ``mask`` and ``seg`` stay strings: paths relative to ``src_dir``
    (the source directory is recorded in ``out/export.json``).  Every other
    metadata column is kept as it is.
    """
    try:
        import datasets  # lazy: the hf extra (spbench[hf])
    except ImportError:
        raise InvalidInputError(
            "export --format hf needs the optional package 'datasets' "
            "(pip install datasets); the imagefolder export works without it"
        ) from None
    src_dir, out = Path(src_dir), prepare_output_dir(out, force=force)
    frame = _select(_load(src_dir), sample_ids).reset_index(drop=True)
    missing = [rel for rel in frame["image"] if not (src_dir / rel).is_file()]
    if missing:
        raise InvalidInputError(
            f"{src_dir}: images listed in metadata.parquet are missing: "
            f"{describe_ids(missing)}; regenerate or resume the dataset"
        )
    frame["image"] = [
        {"bytes": (src_dir / rel).read_bytes(), "path": f"{sid}.png"}
        for rel, sid in zip(frame["image"], frame["sample_id"])
    ]
    for col in ("depth", "mask", "seg"):
        if col in frame.columns:
            frame[col] = [str(rel) for rel in frame[col]]
    ds = datasets.Dataset.from_pandas(frame, preserve_index=False)
    ds = ds.cast_column("image", datasets.Image())
    ds.save_to_disk(str(out / "dataset"))
    ds.to_parquet(str(out / "data.parquet"))
    write_json_atomic(
        out / "export.json",
        {
            "format": "hf",
            "source": str(src_dir.resolve()),
            "n_samples": len(frame),
            "datasets_version": datasets.__version__,
            "relative_to_source": ["depth", "mask", "seg"],
        },
    )
    return out
