"""Train and evaluate the paper's edge classifiers on GraspSynth small; record wall and CPU seconds.

Runs ``spbench evaluate MODEL --dataset graspsynth-v1 --split seedN --size small``
for every model and seed (one at a time), and writes one JSON line per run
(fit / predict / wall seconds from run.json, CPU seconds of the whole command
and its model process from ``getrusage``, the summed per-epoch CPU seconds of
training from the cache's curve.csv, and the two accuracies) to ``--log``.

    python perf/bench_paper_suite.py --out runs/paper --log perf/paper_suite.jsonl

Trained checkpoints are cached: a second invocation re-uses them (fit becomes a
load); pass ``--fresh-cache DIR`` to time real training in an empty cache.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from spbench.jobs.pipeline import PAPER_MODELS

#: The paper suite's edge models (its cloud stand-in, attribute-bottleneck, trains nothing worth timing).
MODELS = tuple(m for m in PAPER_MODELS if m.startswith("grasp-"))


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/paper", help="folder of the run folders")
    ap.add_argument("--log", default="perf/paper_suite.jsonl", help="JSON lines written here (appended)")
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--seeds", default="0,1,2", help="split seeds")
    ap.add_argument("--size", default="small")
    ap.add_argument("--fresh-cache", default=None, help="SPBENCH_CACHE for the runs (default: inherited)")
    ap.add_argument("-o", "--option", action="append", default=[], help="passed to every evaluate")
    args = ap.parse_args(argv)
    env = dict(os.environ)
    if args.fresh_cache:
        env["SPBENCH_CACHE"] = str(Path(args.fresh_cache).resolve())
    base = Path(env.get("SPBENCH_CACHE") or Path.home() / ".cache" / "spbench")
    for seed in args.seeds.split(","):
        for model in args.models.split(","):
            out = Path(args.out) / f"{model}-seed{seed}"
            cmd = [
                sys.executable,
                "-m",
                "spbench",
                "evaluate",
                model,
                "--dataset",
                "graspsynth-v1",
                "--split",
                f"seed{seed}",
                "--size",
                args.size,
                "--out",
                str(out),
                "--force",
                "--quiet",
            ]
            for opt in args.option:
                cmd += ["-o", opt]
            before_cpu, before = _children_cpu(), time.perf_counter()
            done = subprocess.run(cmd, env=env, capture_output=True, text=True)
            wall, cpu = time.perf_counter() - before, _children_cpu() - before_cpu
            row = {
                "model": model,
                "split": f"seed{seed}",
                "rc": done.returncode,
                "command_wall_s": round(wall, 1),
                "command_cpu_s": round(cpu, 1),
                "load_avg_1min": os.getloadavg()[0],
            }
            if done.returncode == 0:
                run = json.loads((out / "run.json").read_text())
                scores = json.loads((out / "scores" / "scores.json").read_text())
                row.update(
                    {
                        "fit_s": round(run["fit_time_s"], 1),
                        "predict_s": round(run["predict_time_s"], 1),
                        "conventional": scores["conventional_accuracy"]["estimate"],
                        "sp": scores["semantic_projection_accuracy"]["estimate"],
                    }
                )
                found = [*(base / "paper-models" / model).glob("*/curve.csv")]
                found += (base / "checkpoints" / model).glob("*.csv")
                curves = sorted(found, key=lambda p: p.stat().st_mtime)  # grasp-yolo keeps <key>.csv
                if curves:
                    with open(curves[-1]) as fh:
                        rows = list(csv.DictReader(fh))
                    row["train_cpu_s"] = round(sum(float(r["cpu_seconds"]) for r in rows), 1)
                    row["epochs"] = len(rows)
                    row["best_val"] = max(float(r["val_accuracy"]) for r in rows)
            else:
                row["error"] = done.stderr.strip().splitlines()[-3:]
            print(json.dumps(row), flush=True)
            with open(args.log, "a") as fh:
                fh.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
