"""The paper suite's results as Markdown tables, read from the run folders of ``spbench pipeline``.

Reads ``RUNS/<model>-seed<N>/`` (``scores/scores.json``, ``run.json``, ``latency.json``) of every model
given (default: the paper suite's) and prints two tables: one row per model and split seed
(conventional and SP accuracy with their 95 % cluster-bootstrap intervals, the drop, unseen ECE raw and
after temperature scaling, fit and whole-run seconds, batch-1 latency), and the mean ± std (ddof = 1)
over the seeds.  What docs/baselines.md shows was printed by

    python perf/paper_table.py runs/paper/runs
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from spbench.jobs.pipeline import PAPER_MODELS

MODELS = PAPER_MODELS  # the suite: every edge model plain and -plus, and the cloud stand-in


def _interval(block: dict) -> str:
    return f"{block['estimate']:.3f} [{block['low']:.3f}, {block['high']:.3f}]"


def _ece(scores: dict, calibrator: str) -> str:
    block = scores["calibration"].get(calibrator) or {}
    side = (block.get("sides") or {}).get("unseen") or {}
    value = side.get("expected_calibration_error")
    return "–" if value is None else f"{value:.3f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, help="the pipeline's runs/ folder")
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--seeds", default="0,1,2")
    args = ap.parse_args(argv)
    models, seeds = args.models.split(","), [int(s) for s in args.seeds.split(",")]
    print("| model | split | conventional (seen val) | SP (unseen test) | drop | ECE unseen raw / TS | fit s | run s |")
    print("|---|---|---|---|---|---|---|---|")
    summary: dict[str, tuple[list[float], list[float]]] = {}
    for seed in seeds:
        for model in models:
            run = args.runs / f"{model}-seed{seed}"
            if not (run / "scores" / "scores.json").is_file():
                print(f"| {model} | seed{seed} | not run | | | | | |")
                continue
            scores = json.loads((run / "scores" / "scores.json").read_text())
            record = json.loads((run / "run.json").read_text())
            conv, sp = scores["conventional_accuracy"], scores["semantic_projection_accuracy"]
            summary.setdefault(model, ([], []))
            summary[model][0].append(conv["estimate"])
            summary[model][1].append(sp["estimate"])
            print(
                f"| {model} | seed{seed} | {_interval(conv)} | {_interval(sp)} | "
                f"{conv['estimate'] - sp['estimate']:+.3f} | {_ece(scores, 'raw')} / {_ece(scores, 'temperature')} | "
                f"{record.get('fit_time_s') or 0:.0f} | {record['wall_time_s']:.0f} |"
            )
    print()
    print("| model | seeds | conventional mean ± std | SP mean ± std | drop (mean) |")
    print("|---|---|---|---|---|")
    for model, (conv_list, sp_list) in summary.items():
        c, s = np.asarray(conv_list), np.asarray(sp_list)

        def fmt(v: np.ndarray) -> str:
            return f"{v.mean():.3f} ± {v.std(ddof=1):.3f}" if len(v) > 1 else f"{v[0]:.3f}"

        print(f"| {model} | {len(c)} | {fmt(c)} | {fmt(s)} | {c.mean() - s.mean():+.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
