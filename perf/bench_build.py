"""Leaderboard build time against the number of entries (issue 10).

    python perf/bench_build.py                          # 10 and 100 entries, default scoring options
    python perf/bench_build.py --entries 10 100 1000    # also 1000 (setup scores every entry: ~1 s each)
    python perf/bench_build.py --calibrators temperature --bootstrap 200   # a cheaper scoring

Each entry is one seed on GraspSynth ``small`` seed0 (1 256 val + test rows,
published predictions, the frozen split): synthetic probabilities that differ
per entry, scored once by ``benchmark.scoring.score`` when the entries are
made (setup, not timed), then ``spbench leaderboard build`` in a fresh process
re-scores every entry from its predictions, draws its figures and renders the
pages.  Each size is built twice, side by side: with an empty re-score cache
(``cold``: every entry re-scored, on ``--jobs`` processes) and again with the
cache the first build left (``warm``: what a rebuild after adding an entry
costs).  Printed per build: wall time, time per entry, and the phases
(validation with re-scoring, model figures, pair pages, measured in the build
process with profile hooks), so the growth can be read as linear or not.
Timings are of this machine, in one run, side by side.

    python perf/bench_build.py --committed              # the repository's submissions/, --jobs 1 against all CPUs

``--committed`` builds the committed entries instead (12 entries, 36 seeds,
11 HGN pairs whose pages redo each pair's analysis and draw 7 figures), each
time with an empty re-score cache: once on one process and once on ``--jobs``
(default: every CPU), and prints the two side by side with their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def make_entries(root: Path, n: int, *, calibrators: tuple[str, ...], bootstrap: int) -> Path:
    """``n`` one-seed submissions under ``root/subs`` (setup; not timed)."""
    import pandas as pd

    from benchmark.cli.score import load_truth
    from benchmark.datasets import truth_table
    from benchmark.io import write_json_atomic
    from benchmark.predictions import read_predictions
    from benchmark.scoring import ScoreConfig, score
    from benchmark.submission import make_submission
    from benchmark.vocabulary import load_vocabulary

    vocab = load_vocabulary("v1")
    frame = truth_table("graspsynth-v1", "seed0", size="small")
    truth_rows = frame[frame["split"].isin(["val", "test"])]
    labels = vocab.encode(truth_rows["grasp_type"])
    truth, split_info = load_truth(None, "graspsynth-v1", "seed0", "small", vocab)  # what `spbench score` reads
    config = ScoreConfig(calibrators=calibrators, n_resamples=bootstrap)
    subs = root / "subs"
    for i in range(n):
        rng = np.random.default_rng(i)
        probs = rng.dirichlet(np.ones(vocab.n_classes), size=len(truth_rows))
        probs[np.arange(len(labels)), labels] += rng.uniform(0, 3) * rng.random(len(labels))
        probs /= probs.sum(axis=1, keepdims=True)
        run = root / "runs" / f"entry{i:04d}-seed0"
        (run / "scores").mkdir(parents=True)
        table = pd.DataFrame(probs.astype(np.float32), columns=list(vocab.ids))
        table.insert(0, "sample_id", truth_rows["sample_id"].to_numpy())
        table.to_parquet(run / "predictions.parquet", index=False)
        meta = {
            "name": f"entry{i:04d}",
            "version": "1",
            "parameters": 1000 + i,
            "roles": ["cloud" if i % 5 == 0 else "edge"],
            "uses_focus_point": True,
            "uses_depth": False,
            "latency_source": "measured",
            "vocabulary": "v1",
        }
        (run / "run.json").write_text(json.dumps({"model": meta}))
        result = score(read_predictions(run / "predictions.parquet", vocab), truth, vocab, config)
        result.summary["split"] = split_info
        write_json_atomic(run / "scores" / "scores.json", result.summary)
        make_submission([run], subs, authors=["perf"], licence="MIT")
        if (i + 1) % 25 == 0:
            print(f"  made {i + 1}/{n} entries", file=sys.stderr)
    return subs


PROFILED_BUILD = r"""
import sys, time, json
sys.path.insert(0, {root!r})
import benchmark.verify as verify
import leaderboard.build as build
spent = {{"rescore": 0.0, "model_figures": 0.0, "pair_pages": 0.0}}
def timed(module, name, key):
    original = getattr(module, name)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            spent[key] += time.perf_counter() - start
    setattr(module, name, wrapper)
import benchmark.submission as submission
timed(submission, "check_submissions", "rescore")
timed(build, "write_model_figures", "model_figures")
timed(build, "site_pairs", "pair_pages")
start = time.perf_counter()
result = build.build_site({subs!r}, {out!r}, jobs={jobs!r}, force=True)
spent["total"] = time.perf_counter() - start
spent["pairs"] = result.n_pairs
print(json.dumps(spent))
"""


def build_once(subs: Path, out: Path, cache: Path, jobs: int | None) -> dict:
    """Build the site in a fresh process with ``SPBENCH_CACHE=cache``; its phase times (seconds)
    and the wall time of the process."""
    code = PROFILED_BUILD.format(root=str(ROOT), subs=str(subs), out=str(out), jobs=jobs)
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "TQDM_DISABLE": "1", "SPBENCH_CACHE": str(cache), "SPBENCH_RESCORE_CACHE": "1"},
    )
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(done.stderr[-3000:])
    phases = json.loads(done.stdout.strip().splitlines()[-1])
    phases["process_wall"] = wall
    return phases


def committed(jobs: int) -> None:
    """The committed submissions, built cold on one process and on ``jobs``, side by side."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="spbench-bench-build-") as tmp:
        for n_jobs in (1, jobs):
            cache = Path(tmp) / f"cache-{n_jobs}"  # empty: every seed re-scored, every pair page drawn
            phases = build_once(ROOT / "submissions", Path(tmp) / f"site-{n_jobs}", cache, n_jobs)
            rows.append((n_jobs, phases))
            print(f"jobs={n_jobs}: build {phases['total']:.1f} s", file=sys.stderr)
    print(
        f"\nleaderboard build of the committed submissions, cold re-score cache, {os.cpu_count()} CPUs, "
        f"load average {os.getloadavg()[0]:.1f}\n"
    )
    print("| jobs | HGN pairs | build s | validate + re-score s | model figures s | pair pages s | rest s |")
    print("|---|---|---|---|---|---|---|")
    for n_jobs, p in rows:
        rest = p["total"] - p["rescore"] - p["model_figures"] - p["pair_pages"]
        print(
            f"| {n_jobs} | {p['pairs']} | {p['total']:.1f} | {p['rescore']:.1f} | {p['model_figures']:.1f} | "
            f"{p['pair_pages']:.1f} | {rest:.1f} |"
        )
    (_, one), (_, many) = rows
    print(
        f"jobs {jobs} against 1: build x{one['total'] / many['total']:.2f} faster, "
        f"re-scoring x{one['rescore'] / many['rescore']:.2f}, pair pages x{one['pair_pages'] / many['pair_pages']:.2f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--entries", type=int, nargs="+", default=[10, 100])
    parser.add_argument(
        "--calibrators",
        default="temperature,dirichlet,density_aware",
        help="calibrators each entry was scored with (re-scoring repeats them; default: spbench score's)",
    )
    parser.add_argument("--bootstrap", type=int, default=1000, help="bootstrap resamples of each entry's scores")
    parser.add_argument("--jobs", type=int, default=None, help="re-scoring processes (default: the CPUs)")
    parser.add_argument(
        "--committed", action="store_true", help="build the repository's submissions/ on 1 and on --jobs processes"
    )
    args = parser.parse_args()
    if args.committed:
        committed(args.jobs or len(os.sched_getaffinity(0)))
        return
    calibrators = tuple(c for c in args.calibrators.split(",") if c)
    rows = []
    with tempfile.TemporaryDirectory(prefix="spbench-bench-build-") as tmp:
        for n in args.entries:
            root = Path(tmp) / f"n{n}"
            t0 = time.perf_counter()
            subs = make_entries(root, n, calibrators=calibrators, bootstrap=args.bootstrap)
            setup = time.perf_counter() - t0
            cache = root / "cache"  # the datasets' cache is not needed: entries carry their predictions
            for state in ("cold", "warm"):
                phases = build_once(subs, root / "site", cache, args.jobs)
                rows.append((n, state, phases))
                print(f"n={n} {state}: setup {setup:.1f} s, build {phases['total']:.1f} s", file=sys.stderr)
    print(
        f"\nleaderboard build, GraspSynth small seed0 entries (calibrators: {','.join(calibrators) or 'none'}, "
        f"{args.bootstrap} resamples), {os.cpu_count()} CPUs, re-scoring jobs {args.jobs or 'default'}, "
        f"load average {os.getloadavg()[0]:.1f}\n"
    )
    print(
        "| entries | re-score cache | HGN pairs | build s | per entry s | validate + re-score s "
        "| model figures s | pair pages s | rest s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for n, state, p in rows:
        rest = p["total"] - p["rescore"] - p["model_figures"] - p["pair_pages"]
        print(
            f"| {n} | {state} | {p['pairs']} | {p['total']:.1f} | {p['total'] / n:.3f} | {p['rescore']:.1f} | "
            f"{p['model_figures']:.1f} | {p['pair_pages']:.1f} | {rest:.1f} |"
        )
    for state in ("cold", "warm"):
        same = [(n, p) for n, s, p in rows if s == state]
        if len(same) > 1:
            (n0, a), (n1, b) = same[0], same[-1]
            print(
                f"growth {n0} -> {n1} entries ({state}): x{b['total'] / a['total']:.1f} build time "
                f"for x{n1 / n0:.0f} entries"
            )


if __name__ == "__main__":
    main()
