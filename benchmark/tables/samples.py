"""The samples table of a run and the record of where it came from (run.json's ``dataset``).

:func:`load_samples` reads a :class:`~spbench.config.DataConfig`: a built-in dataset's frozen split,
a real-data manifest (with its grasp-name mapping and a frozen split or its own split column), a
samples table file, or GraspSynth read back from an HF export.  For a manifest run,
:func:`write_run_truth` writes the split and the ground truth beside the run, so that its scores
carry the split's hash.  Moved here from the command line (``spbench.cli.run_inputs``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from spbench.config import DEFAULT_DATASET, DEFAULT_SIZE, DataConfig
from spbench.errors import InvalidInputError
from spbench.io import write_json_atomic, write_table_atomic
from spbench.splits import MANIFEST_NAME, Split, load_split, resolve_split_path, save_split
from spbench.tables.predictions import read_table
from spbench.vocabulary import BUILTIN_VOCABULARIES, Vocabulary, load_vocabulary, same_vocabulary

__all__ = ["RunSamples", "load_samples", "read_samples_table", "run_vocabulary_argument", "write_run_truth"]


@dataclass(frozen=True)
class RunSamples:
    """The samples of a run: the table, its provenance record for run.json (``source``), and for a
    manifest its one vocabulary (the mapping file's, agreeing with the one asked for) and its Split."""

    samples: pd.DataFrame
    source: dict[str, Any] = field(default_factory=dict)
    vocabulary: Vocabulary | None = None
    split: Split | None = None


def read_samples_table(path: Path) -> pd.DataFrame:
    """A samples table file (CSV/Parquet); relative image paths are taken from the file's folder."""
    frame = read_table(path, kind="samples", error=InvalidInputError)
    base = Path(path).resolve().parent
    for column in ("image", "depth"):
        if column in frame.columns:
            frame[column] = [str(p) if Path(str(p)).is_absolute() else str(base / str(p)) for p in frame[column]]
    frame["sample_id"] = frame["sample_id"].astype(str)
    return frame


def load_samples(data: DataConfig, vocabulary: str | Path | Vocabulary | None = None) -> RunSamples:
    """The samples ``data`` names and their provenance record (what run.json records under ``dataset``).

    ``vocabulary``: the run's vocabulary (name, file or object); with a manifest it must agree
    with the mapping file's (None: the mapping file's, else v1).
    """
    if data.hf_dataset is not None:
        return _hf_samples(data)
    if data.samples is not None:
        return RunSamples(read_samples_table(data.samples), {"samples": str(data.samples)})
    try:  # lazy: the dataset glue (and its renderer) is optional in a minimal install
        from spbench.data import datasets
    except ImportError:
        raise InvalidInputError(
            "--dataset/--manifest need spbench.data.datasets, which is not available; pass --samples TABLE"
        ) from None
    if data.manifest is not None:
        return _manifest_samples(data, vocabulary)
    dataset, size, appearance = data.dataset or DEFAULT_DATASET, data.size or DEFAULT_SIZE, data.appearance or "fixed"
    loaded = datasets.load_split_samples(dataset, data.split, size, generate=data.generate, appearance=appearance)
    info: dict[str, Any] = {"dataset": dataset, "split": data.split, "size": size}
    if appearance != "fixed":  # recorded only for the control, so fixed runs keep their fingerprints
        info["appearance"] = appearance
    info["split_hash"] = loaded.provenance.hash
    return RunSamples(loaded.samples, info)


def _manifest_samples(data: DataConfig, vocabulary: str | Path | Vocabulary | None) -> RunSamples:
    from spbench.data import datasets  # lazy: as in load_samples
    from spbench.data.adapters.manifest import manifest_vocabulary  # lazy: with spbench.data.datasets

    wanted = vocabulary if vocabulary is None or isinstance(vocabulary, Vocabulary) else str(vocabulary)
    vocab, grasp_mapping = manifest_vocabulary(data.mapping, wanted)
    split = data.split
    split_obj: int | Split | None
    if data.split_column:
        split_obj = None
    elif split.startswith("seed") and split[4:].isdigit():
        split_obj = int(split[4:])
    elif split.isdigit():
        split_obj = int(split)
    else:
        split_obj = load_split(resolve_split_path(split))
    manifest = Path(str(data.manifest))
    loaded = datasets.load_manifest_split(
        manifest, split_obj, mapping=grasp_mapping, vocabulary=vocab, split_column=data.split_column
    )
    frame = loaded.samples
    info = {
        "manifest": str(data.manifest),
        "split": f"column {data.split_column}" if data.split_column else split,
        "split_name": loaded.provenance.name,
        "mapping": str(data.mapping) if data.mapping else None,
        "focus": "none" if "focus" in frame.columns and (frame["focus"] == "none").all() else "gaze",
        "split_hash": loaded.provenance.hash,
    }
    return RunSamples(frame, info, vocabulary=vocab, split=loaded.split)


def _hf_samples(data: DataConfig) -> RunSamples:
    """GraspSynth read back from an HF export: the embedded route's record (``dataset``, ``split``, ``size``,
    ``appearance`` for the control variant, ``split_hash``) plus ``hf_dataset``, so the scores come from
    the same frozen split's truth as ``--dataset graspsynth-v1``'s.  A given size or appearance must agree."""
    from spbench.data import datasets  # lazy: the dataset glue, as in load_samples
    from spbench.data.hf_dataset import config_name  # lazy: with it

    path = Path(str(data.hf_dataset))
    loaded = datasets.load_hf_split_samples(path, data.split, size=data.size)
    frame = loaded.samples
    kinds = sorted({str(a) for a in frame["appearance"]}) if "appearance" in frame.columns else ["fixed"]
    if len(kinds) != 1:
        raise InvalidInputError(f"{path}: samples of several appearances ({', '.join(kinds)})")
    if data.appearance is not None and data.appearance != kinds[0]:
        raise InvalidInputError(
            f"--appearance {data.appearance}: {path} holds the {kinds[0]!r} variant; drop --appearance"
        )
    name = config_name(loaded.split)  # the config read (DIR may be a config folder itself)
    info: dict[str, Any] = {
        "dataset": datasets.GRASPSYNTH,
        "split": name,
        "size": loaded.split.params.get("size") or data.size or DEFAULT_SIZE,
    }
    if kinds[0] != "fixed":  # as the built-in route records it
        info["appearance"] = kinds[0]
    info["split_hash"] = loaded.provenance.hash
    info["hf_dataset"] = str(path)
    return RunSamples(frame, info)


def write_run_truth(run_dir: Path, frame: pd.DataFrame, split: Split) -> tuple[Path, Path]:
    """For a manifest run: the split (canonical, with its own hash manifest) and the ground
    truth of every split, train included (the train-majority chance line needs it), with the
    optional ``group`` and ``focus`` columns, under ``run_dir/split/``.  Returns both paths."""
    folder = Path(run_dir) / "split"
    folder.mkdir(parents=True, exist_ok=True)
    split_path, _ = save_split(split, folder / "split.json", manifest=folder / MANIFEST_NAME)
    columns = [c for c in ("sample_id", "split", "object_type", "grasp_type", "group", "focus") if c in frame.columns]
    truth_path = write_table_atomic(folder / "truth.csv", frame[columns])
    return split_path, truth_path


def run_vocabulary_argument(run_dir: Path, vocab: Vocabulary) -> str:
    """The vocabulary a run is scored with, as a name or file: a built-in name, else the vocabulary
    written into the run folder as vocabulary.json (so a vocabulary named by a mapping file travels
    with the run)."""
    if vocab.name in BUILTIN_VOCABULARIES and same_vocabulary(vocab, load_vocabulary(vocab.name)):
        return vocab.name
    return str(write_json_atomic(Path(run_dir) / "vocabulary.json", vocab.to_dict()))
