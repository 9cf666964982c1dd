"""Leaderboard build time against the number of entries (issue 10).

    python perf/bench_build.py                          # 10 and 100 entries, default scoring options
    python perf/bench_build.py --entries 10 100 1000    # also 1000 (setup scores every entry: ~1 s each)
    python perf/bench_build.py --calibrators temperature --bootstrap 200   # a cheaper scoring

Each entry is one seed on GraspSynth ``small`` seed0 (1 256 val + test rows,
published predictions, the frozen split): synthetic probabilities that differ
per entry, scored once by ``spbench.scoring.score.score`` when the entries are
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

    python perf/bench_build.py --pairs 40 80             # HGN pairs: N synthetic pairs, cold and warm

``--pairs N ...`` times the build against the number of HGN pairs (issue 24).  The committed entries
are copied under new names (hard links, only ``submission.yaml``'s name rewritten): ``--clouds`` copies
(default 10) of the committed cloud entry and N / clouds copies of the committed edge entries, taken in
turn, so that edge x cloud gives N pairs (100 edge x 10 cloud is the issue's 1 000).  Each size is
built ``cold`` (``SPBENCH_RESCORE_CACHE=0``: every entry re-scored, every pair analysed and drawn) and
``warm`` (the re-score and pair caches of an earlier build of the same entries), on ``--jobs`` processes
(default: every CPU); printed per build: seconds, seconds per pair, the pairs' seconds (``site_pairs``:
cache look-ups, analyses, figures) and seconds per pair, the pair pages' writing (``write_pair_pages``),
and the line through the two sizes extrapolated to 1 000 pairs.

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

    from spbench.config import ScoreConfig
    from spbench.data.datasets import truth_table
    from spbench.io import write_json_atomic
    from spbench.scoring.score import score
    from spbench.splits import SCORED_SPLITS
    from spbench.submission.make import make_submission
    from spbench.tables.predictions import read_predictions
    from spbench.tables.truth import load_truth
    from spbench.vocabulary import load_vocabulary

    vocab = load_vocabulary("v1")
    frame = truth_table("graspsynth-v1", "seed0", size="small")
    truth_rows = frame[frame["split"].isin(SCORED_SPLITS)]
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
import spbench.submission.verify as verify
import spbench.leaderboard.build as build
spent = {{"rescore": 0.0, "model_figures": 0.0, "pair_pages": 0.0, "pair_writes": 0.0}}
def timed(module, name, key):
    original = getattr(module, name)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            spent[key] += time.perf_counter() - start
    setattr(module, name, wrapper)
import spbench.submission.checks as submission
timed(submission, "check_submissions", "rescore")
timed(build, "write_model_figures", "model_figures")
timed(build, "site_pairs", "pair_pages")
timed(build, "write_pair_pages", "pair_writes")
start = time.perf_counter()
result = build.build_site({subs!r}, {out!r}, jobs={jobs!r}, force=True)
spent["total"] = time.perf_counter() - start
spent["pairs"] = result.n_pairs
print(json.dumps(spent))
"""


def build_once(subs: Path, out: Path, cache: Path, jobs: int | None, *, rescore_cache: bool = True) -> dict:
    """Build the site in a fresh process with ``SPBENCH_CACHE=cache`` (and the re-score cache on or off);
    its phase times (seconds) and the wall time of the process."""
    code = PROFILED_BUILD.format(root=str(ROOT), subs=str(subs), out=str(out), jobs=jobs)
    start = time.perf_counter()
    env = {
        **os.environ,
        "TQDM_DISABLE": "1",
        "SPBENCH_CACHE": str(cache),
        "SPBENCH_RESCORE_CACHE": "1" if rescore_cache else "0",
    }
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False, env=env)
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


def make_pairs(root: Path, n: int, *, clouds: int) -> tuple[Path, int]:
    """Copies of the committed entries under ``root/subs`` whose edge x cloud pairs number ``n`` (rounded up
    to a whole number of edges per cloud): (the folder, the number of pairs).  Hard links, so no data is
    copied; each copy's ``submission.yaml`` names it."""
    import re
    import shutil

    import yaml

    source = ROOT / "submissions"
    roles = {}
    for folder in sorted(p for p in source.iterdir() if (p / "submission.yaml").is_file()):
        meta = yaml.safe_load((folder / "submission.yaml").read_text(encoding="utf-8"))
        roles[folder.name] = set(meta["model"]["roles"])
    edges = [name for name, r in roles.items() if "edge" in r and "cloud" not in r]
    cloud_sources = [name for name, r in roles.items() if "cloud" in r and "edge" not in r]
    n_clouds = max(1, min(clouds, n))
    n_edges = -(-n // n_clouds)
    subs = root / "subs"
    subs.mkdir(parents=True)
    copies = [(edges[i % len(edges)], f"{edges[i % len(edges)]}-e{i:03d}") for i in range(n_edges)]
    copies += [
        (cloud_sources[j % len(cloud_sources)], f"{cloud_sources[j % len(cloud_sources)]}-c{j:02d}")
        for j in range(n_clouds)
    ]
    for name, new in copies:
        shutil.copytree(source / name, subs / new, copy_function=os.link)
        meta = subs / new / "submission.yaml"
        text = meta.read_text(encoding="utf-8")
        meta.unlink()  # a hard link: write a new file, not through the link into the repository's
        meta.write_text(re.sub(r"^name: .*$", f"name: {new}", text, count=1, flags=re.M), encoding="utf-8")
    return subs, n_edges * n_clouds


def pairs_mode(sizes: list[int], *, clouds: int, jobs: int | None) -> None:
    """Build time against the number of HGN pairs, cold and warm (see the module's docstring)."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="spbench-bench-pairs-") as tmp:
        for n in sizes:
            root = Path(tmp) / f"p{n}"
            subs, n_pairs = make_pairs(root, n, clouds=clouds)
            cache = root / "cache"
            for state in ("cold", "warm"):
                if state == "warm":  # fill the re-score cache first (not timed): a rebuild's state
                    build_once(subs, root / "site", cache, jobs, rescore_cache=True)
                phases = build_once(subs, root / "site", cache, jobs, rescore_cache=state == "warm")
                rows.append((n_pairs, state, phases))
                print(f"pairs={n_pairs} {state}: build {phases['total']:.1f} s", file=sys.stderr)
    n_jobs = jobs or len(os.sched_getaffinity(0))
    print(
        f"\nleaderboard build against HGN pairs (copies of the committed entries, {clouds} cloud copies), "
        f"{os.cpu_count()} CPUs, jobs {n_jobs}, load average {os.getloadavg()[0]:.1f}\n"
    )
    print(
        "| pairs | state | entries | build s | per pair s | validate + re-score s | pairs s "
        "| pairs per pair s | pair pages written s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for n, state, p in rows:
        entries = -(-n // min(clouds, n)) + min(clouds, n)
        print(
            f"| {n} | {state} | {entries} | {p['total']:.1f} | {p['total'] / n:.3f} | {p['rescore']:.1f} | "
            f"{p['pair_pages']:.1f} | {p['pair_pages'] / n:.3f} | {p['pair_writes']:.1f} |"
        )
    for state in ("cold", "warm"):
        same = [(n, p["total"]) for n, s, p in rows if s == state]
        if len(same) > 1:
            (n0, t0), (n1, t1) = same[0], same[-1]
            slope = (t1 - t0) / (n1 - n0)
            print(
                f"{state}: {n0} -> {n1} pairs x{t1 / t0:.2f} build time for x{n1 / n0:.1f} pairs; "
                f"{slope:.3f} s per added pair; 1 000 pairs extrapolated: {t0 + slope * (1000 - n0):.0f} s"
            )


def main() -> None:
    from spbench.scoring.stats import DEFAULT_N_RESAMPLES

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--entries", type=int, nargs="+", default=[10, 100])
    parser.add_argument(
        "--calibrators",
        default="temperature,dirichlet,density_aware",
        help="calibrators each entry was scored with (re-scoring repeats them; default: spbench score's)",
    )
    parser.add_argument(
        "--bootstrap", type=int, default=DEFAULT_N_RESAMPLES, help="bootstrap resamples of each entry's scores"
    )
    parser.add_argument("--jobs", type=int, default=None, help="re-scoring processes (default: the CPUs)")
    parser.add_argument(
        "--committed", action="store_true", help="build the repository's submissions/ on 1 and on --jobs processes"
    )
    parser.add_argument("--pairs", type=int, nargs="+", default=None, help="time N synthetic HGN pairs instead")
    parser.add_argument("--clouds", type=int, default=10, help="cloud entries of --pairs (edges: N / clouds)")
    args = parser.parse_args()
    if args.pairs:
        pairs_mode(args.pairs, clouds=args.clouds, jobs=args.jobs)
        return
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
