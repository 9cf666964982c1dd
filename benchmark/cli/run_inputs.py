"""What ``spbench evaluate`` and ``spbench merge`` do around the model run: parse
``-o`` options, load the samples and their provenance (:func:`load_run_samples`,
recorded in run.json), write a manifest run's split and truth, and score the run
(:func:`run_scoring`).  Moved out of :mod:`spbench.cli.evaluate`, which
re-exports every name.
"""

from __future__ import annotations

from pathlib import Path

import click
import yaml

from spbench.api import score_run
from spbench.cli.score import echo_score_result, parse_calibrators
from spbench.config import ScoreConfig
from spbench.errors import InvalidInputError
from spbench.io import write_json_atomic, write_table_atomic
from spbench.splits import MANIFEST_NAME, load_split, resolve_split_path, save_split
from spbench.tables.predictions import read_table
from spbench.vocabulary import BUILTIN_VOCABULARIES, load_vocabulary, same_vocabulary


def parse_options(items) -> dict:
    """``("lr=0.1", "name=abc")`` -> ``{"lr": 0.1, "name": "abc"}`` (values parsed as YAML scalars)."""
    options = {}
    for item in items or ():
        if "=" not in item:
            raise InvalidInputError(f"--option {item!r}: expected KEY=VALUE")
        key, value = item.split("=", 1)
        if not key.isidentifier():
            raise InvalidInputError(f"--option {item!r}: {key!r} is not a valid argument name")
        try:
            options[key] = yaml.safe_load(value) if value else ""
        except yaml.YAMLError:
            options[key] = value
    return options


def _split_list(value: str) -> tuple[str, ...]:
    splits = tuple(v.strip() for v in value.split(",") if v.strip())
    unknown = [s for s in splits if s not in ("train", "val", "test")]
    if not splits or unknown:
        raise InvalidInputError(f"--splits {value!r}: expected a comma-separated subset of val,test,train")
    return splits


def read_samples_table(path: Path):
    """A samples table file (CSV/Parquet); relative image paths are taken from the file's folder."""
    frame = read_table(path, kind="samples", error=InvalidInputError)
    if "image" in frame.columns:
        base = path.resolve().parent
        frame["image"] = [str(p) if Path(str(p)).is_absolute() else str(base / str(p)) for p in frame["image"]]
    if "depth" in frame.columns:
        base = path.resolve().parent
        frame["depth"] = [str(p) if Path(str(p)).is_absolute() else str(base / str(p)) for p in frame["depth"]]
    frame["sample_id"] = frame["sample_id"].astype(str)
    return frame


def load_run_samples(
    dataset,
    split,
    size,
    manifest,
    samples_path,
    generate,
    *,
    mapping=None,
    vocabulary=None,
    split_column=None,
    appearance="fixed",
):
    """The samples table and a description of where it came from (recorded in run.json).

    For a manifest, ``info["split_object"]`` holds the Split (written beside the
    run so that the scores carry its hash) and ``info["vocabulary_object"]`` the
    run's one vocabulary (``vocabulary`` and the mapping file's must agree).
    """
    given = [n for n, v in (("--manifest", manifest), ("--samples", samples_path)) if v]
    if len(given) > 1 or (given and dataset):
        raise InvalidInputError("pass one of --dataset, --manifest or --samples")
    if (mapping or split_column) and not manifest:
        raise InvalidInputError("--mapping and --split-column go with --manifest")
    if appearance != "fixed" and (manifest or samples_path):
        raise InvalidInputError("--appearance goes with a built-in dataset, not with --manifest or --samples")
    if samples_path:
        frame = read_samples_table(samples_path)
        return frame, {"samples": str(samples_path)}
    try:  # lazy: the dataset glue (and its renderer) is optional in a minimal install
        from spbench.data import datasets
    except ImportError:
        raise InvalidInputError(
            "--dataset/--manifest need spbench.data.datasets, which is not available; pass --samples TABLE"
        ) from None
    if manifest:
        from spbench.data.adapters.manifest import manifest_vocabulary  # lazy: with spbench.data.datasets, above

        vocab, grasp_mapping = manifest_vocabulary(mapping, vocabulary)
        if split_column:
            split_obj = None
        elif split.startswith("seed") and split[4:].isdigit():
            split_obj = int(split[4:])
        elif split.isdigit():
            split_obj = int(split)
        else:
            split_obj = load_split(resolve_split_path(split))
        loaded = datasets.load_manifest_split(
            manifest, split_obj, mapping=grasp_mapping, vocabulary=vocab, split_column=split_column
        )
        frame = loaded.samples
        info = {
            "manifest": str(manifest),
            "split": f"column {split_column}" if split_column else split,
            "split_name": loaded.provenance.name,
            "mapping": str(mapping) if mapping else None,
            "focus": "none" if "focus" in frame.columns and (frame["focus"] == "none").all() else "gaze",
        }
        info["split_hash"] = loaded.provenance.hash
        return frame, {**info, "vocabulary_object": vocab, "split_object": loaded.split}
    dataset = dataset or "graspsynth-v1"
    loaded = datasets.load_split_samples(dataset, split, size, generate=generate, appearance=appearance)
    info = {"dataset": dataset, "split": split, "size": size}
    if appearance != "fixed":  # recorded only for the control, so fixed runs keep their fingerprints
        info["appearance"] = appearance
    info["split_hash"] = loaded.provenance.hash
    return loaded.samples, info


def write_run_truth(run_dir: Path, frame, split) -> tuple[Path, Path]:
    """For a manifest run: the split (canonical, with its own hash manifest) and the ground
    truth of every split, train included (the train-majority chance line needs it), with the
    optional ``group`` and ``focus`` columns, under ``run_dir/split/``.  Returns both paths."""
    folder = Path(run_dir) / "split"
    folder.mkdir(parents=True, exist_ok=True)
    split_path, _ = save_split(split, folder / "split.json", manifest=folder / MANIFEST_NAME)
    columns = [c for c in ("sample_id", "split", "object_type", "grasp_type", "group", "focus") if c in frame.columns]
    truth_path = write_table_atomic(folder / "truth.csv", frame[columns])
    return split_path, truth_path


def run_vocabulary_argument(run_dir: Path, vocab) -> str:
    """What `spbench score --vocabulary` gets: a built-in name, else the vocabulary written
    into the run folder (so a vocabulary named by a mapping file travels with the run)."""
    if vocab.name in BUILTIN_VOCABULARIES and same_vocabulary(vocab, load_vocabulary(vocab.name)):
        return vocab.name
    return str(write_json_atomic(Path(run_dir) / "vocabulary.json", vocab.to_dict()))


def run_score_config(bootstrap: int = 1000, calibrators: str | None = None) -> ScoreConfig:
    """The scoring options of a run: ``--bootstrap`` and ``--calibrators`` (None: the default set)."""
    return ScoreConfig(n_resamples=bootstrap, calibrators=parse_calibrators(calibrators))


def run_scoring(
    run_dir: Path,
    *,
    truth: Path | None,
    dataset_info: dict,
    vocabulary: str,
    force: bool = True,
    bootstrap: int = 1000,
    calibrators: str | None = None,
    split: Path | None = None,
    figures: bool = True,
) -> None:
    """Score a finished run into ``run_dir/scores`` (:func:`spbench.api.score_run`), or say why not.

    ``bootstrap``: resamples of the 95 % intervals (score's ``--bootstrap``);
    ``calibrators``: score's ``--calibrators`` (None: its default);
    ``split``: the frozen split the truth was cut from (checked, its hash recorded).
    Earlier scores in ``run_dir/scores`` are always replaced (``force`` is kept for callers).
    """
    result = score_run(
        run_dir,
        truth=truth,
        source=dataset_info,
        vocabulary=vocabulary,
        config=run_score_config(bootstrap, calibrators),
        split=split,
        figures=figures,
    )
    if result is None:
        click.echo(
            "no ground truth for this run (the samples carry no labels); scoring skipped. "
            "Run `spbench score PREDICTIONS --truth FILE` later"
        )
        return
    echo_score_result(result, figures=figures)
