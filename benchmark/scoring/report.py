"""Write the per-model score outputs of ``spbench score`` (scores.json,
reliability.csv, confusion tables, calibrators, figures) and a terminal summary."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from spbench.io import OutputRecord, file_sha256, write_json_atomic, write_table_atomic
from spbench.scoring import figures
from spbench.scoring.metrics import Reliability
from spbench.scoring.score import SIDE_OF_SPLIT, ScoreResult
from spbench.vocabulary import Vocabulary


def reliability_frame(result: ScoreResult) -> pd.DataFrame:
    """All reliability tables in one long table: calibrator, side, bin, lower, upper, ..."""
    parts = []
    for (name, split), table in result.reliability.items():
        frame = table.to_frame()
        frame.insert(0, "side", SIDE_OF_SPLIT[split])
        frame.insert(0, "calibrator", name)
        parts.append(frame)
    return pd.concat(parts, ignore_index=True)


def previous_outputs(out_dir: Path) -> dict[str, str | None]:
    """The files an earlier ``spbench score`` recorded in ``out_dir/scores.json``: name -> SHA-256.

    Records of older versions list names only (value None): such files cannot be
    told from a person's edits, so they are never removed.
    """
    try:
        files = json.loads((Path(out_dir) / "scores.json").read_text(encoding="utf-8")).get("files", {})
    except (OSError, ValueError, AttributeError):
        return {}
    if isinstance(files, dict):
        return {str(k): (str(v) if isinstance(v, str) else None) for k, v in files.items()}
    if isinstance(files, list):
        return {str(k): None for k in files}
    return {}


def remove_stale(
    out_dir: Path, previous: dict[str, str | None], current: dict[str, str]
) -> tuple[list[str], list[str]]:
    """Delete the files of an earlier run that this run did not write again.

    A file is removed only when it lies inside ``out_dir``, the earlier run
    recorded it, and its bytes still have the SHA-256 recorded then (so a file
    a person edited since is kept, whatever its modification time).  Returns
    (removed, kept because changed).
    """
    out_dir = Path(out_dir).resolve()
    removed, kept = [], []
    for rel in sorted(set(previous) - set(current)):
        target = out_dir / rel
        if target.is_symlink() or not target.resolve().is_relative_to(out_dir) or not target.is_file():
            continue
        digest = previous[rel]
        if digest is None or file_sha256(target) != digest:
            kept.append(rel)
            continue
        target.unlink()
        removed.append(rel)
    return removed, kept


#: One figure to draw: ("reliability", stem, (tables, side)) or ("confusion", stem, (matrix, names, title)).
FigureJob = (
    tuple[Literal["reliability"], str, tuple[dict[str, tuple[Reliability, float]], str]]
    | tuple[Literal["confusion"], str, tuple[np.ndarray, tuple[str, ...], str]]
)


def _figure_jobs(result: ScoreResult, vocabulary: Vocabulary) -> list[FigureJob]:
    """The figures of a scoring run as (kind, stem, arguments) with small inputs only."""
    calibration = result.summary["calibration"]
    jobs: list[FigureJob] = []
    for split, side in SIDE_OF_SPLIT.items():
        tables: dict[str, tuple[Reliability, float]] = {}
        for name in result.probs:
            if (name, split) in result.reliability:
                ece = calibration[name]["sides"][side]["expected_calibration_error"]
                tables[name] = (result.reliability[(name, split)], ece)
        if tables:
            jobs.append(("reliability", f"reliability_{side}", (tables, f"{side} types")))
        if split in result.confusion:
            key = "conventional_accuracy" if split == "val" else "semantic_projection_accuracy"
            acc = result.summary[key]["estimate"]
            jobs.append(
                (
                    "confusion",
                    f"confusion_{side}",
                    (
                        result.confusion[split],
                        vocabulary.ids,
                        f"Confusion on {side} object types ({split}), accuracy {acc:.3f}",
                    ),
                )
            )
    return jobs


def _draw(job: FigureJob, out_dir: Path) -> list[Path]:
    if job[0] == "reliability":
        tables, side = job[2]
        fig = figures.reliability_grid(tables, side=side)
    else:
        matrix, names, title = job[2]
        fig = figures.confusion_figure(matrix, names, title=title)
    return figures.save_figure(fig, out_dir / job[1])


def write_figures(out_dir: Path, jobs: list[FigureJob]) -> list[Path]:
    """Draw and save the figures, one after the other.  (Forked workers were
    tried: on the shared 2-core machine they were 10-40 % slower than this.)"""
    return [path for job in jobs for path in _draw(job, out_dir)]


def write_score_outputs(
    out_dir: Path,
    result: ScoreResult,
    vocabulary: Vocabulary,
    *,
    make_figures: bool = True,
    record: OutputRecord | None = None,
) -> list[Path]:
    """Write every file of a scoring run into ``out_dir`` (already prepared).

    ``scores.json`` comes last.  With ``record`` (the :func:`spbench.io.recording`
    this run writes under), it lists under ``files`` every file the run wrote
    (the HGN report's too) with its SHA-256, so a later ``--force`` run can
    remove exactly those it does not write again.
    """
    out_dir = Path(out_dir)
    written = [write_table_atomic(out_dir / "reliability.csv", reliability_frame(result))]
    for split, matrix in result.confusion.items():
        frame = pd.DataFrame(matrix, index=vocabulary.ids, columns=vocabulary.ids)
        frame.insert(0, "true_grasp_type", vocabulary.ids)
        written.append(write_table_atomic(out_dir / f"confusion_{SIDE_OF_SPLIT[split]}.csv", frame))
    for name, fitted in result.fitted.items():
        if hasattr(fitted, "save"):
            target = out_dir / "calibrators" / f"{name}.json"
            target.parent.mkdir(exist_ok=True)
            fitted.save(target)
            written.append(target)
    if make_figures:
        written += write_figures(out_dir, _figure_jobs(result, vocabulary))
    # scores.json last: its presence marks a complete run
    if record is not None:
        # scores.json itself is always rewritten; it cannot hold its own hash
        result.summary["files"] = {**dict(sorted(record.files.items())), "scores.json": None}
    # written from the validated document: its fields, in the contract's order (spbench.scoring.document)
    written.append(write_json_atomic(out_dir / "scores.json", result.document.to_dict()))
    return written


def _fmt(value: float | None, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "n/a"
    return f"{value:.{digits}f}"


def _interval(entry: Mapping[str, float | None] | None) -> str:
    if not entry:
        return "n/a"
    return f"{_fmt(entry['estimate'])} [{_fmt(entry['low'])}, {_fmt(entry['high'])}]"


def chance_and_noise_lines(summary: Mapping[str, Any], *, percent: bool = False) -> list[str]:
    """The train-majority chance line and the label-noise ceilings (absent in older scores); fractions as the
    terminal prints them, or ``percent`` as report.md and the site do."""

    def _fmt(value: float | None, digits: int = 3) -> str:
        if value is None or (isinstance(value, float) and not np.isfinite(value)):
            return "n/a"
        return f"{100 * value:.1f} %" if percent else f"{value:.{digits}f}"

    lines = []
    majority = (summary.get("chance_lines") or {}).get("majority_class")
    if majority:
        acc = majority.get("accuracy") or {}
        if majority.get("grasp_type") is None:
            lines.append(f"chance (train majority):      n/a ({majority.get('reason', 'no train rows')})")
        else:
            lines.append(
                f"chance (train majority):      seen {_fmt(acc.get('seen'))}, unseen "
                f"{_fmt(acc.get('unseen'))} (always {majority['grasp_type']}, "
                f"{_fmt(majority['train_share'])} of train)"
            )
    noise = summary.get("label_noise")
    if noise:
        parts = [
            f"{split} {_fmt(entry['off_majority'])} (ceiling {_fmt(entry['ceiling'])})"
            for split, entry in noise.items()
            if entry.get("n")
        ]
        lines.append("label noise (off majority):   " + ", ".join(parts))
    return lines


def summary_text(summary: Mapping[str, Any]) -> str:
    """A short human-readable block for the terminal."""
    boot = summary["bootstrap"]
    lines = [
        f"samples: {summary['n']['val']} seen-validation, {summary['n']['test']} unseen-test "
        f"({summary['n']['object_types']['seen']} / {summary['n']['object_types']['unseen']} object types)"
        + ("; no gaze (focus: image centre)" if summary.get("focus") == "none" else ""),
        f"chance (1/K):                 {_fmt(summary['chance'])}",
        *chance_and_noise_lines(summary),
        f"conventional accuracy (seen): {_interval(summary.get('conventional_accuracy'))}",
        f"SP accuracy (unseen):         {_interval(summary.get('semantic_projection_accuracy'))}",
        f"  95% intervals: {boot['method']} bootstrap, {boot['n_resamples']} resamples, seed {boot['seed']}",
        f"{'calibrator':<15}{'ECE seen':>10}{'ECE unseen':>12}{'NLL unseen':>12}{'Brier unseen':>14}",
    ]
    for name, entry in summary["calibration"].items():
        if not entry.get("available"):
            lines.append(f"{name:<15}{'n/a':>10}{'n/a':>12}{'n/a':>12}{'n/a':>14}   ({entry.get('reason')})")
            continue
        sides = entry.get("sides", {})
        seen, unseen = sides.get("seen", {}), sides.get("unseen", {})
        in_sample = "*" if seen.get("fitted_on_this_split") else " "
        lines.append(
            f"{name:<15}{_fmt(seen.get('expected_calibration_error')) + in_sample:>10}"
            f"{_fmt(unseen.get('expected_calibration_error')):>12}"
            f"{_fmt(unseen.get('negative_log_likelihood')):>12}{_fmt(unseen.get('brier_score')):>14}"
        )
    if any(e.get("sides", {}).get("seen", {}).get("fitted_on_this_split") for e in summary["calibration"].values()):
        lines.append("* in-sample: calibrators are fitted on the seen validation split")
    return "\n".join(lines)
