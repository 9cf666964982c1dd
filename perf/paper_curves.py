"""Collect the paper models' validation curves from the checkpoint cache into CSV files and PNG figures.

Every trained paper model keeps its per-epoch history in the cache: ``info.json`` of a
``$SPBENCH_CACHE/paper-models/<model>/<key>/`` entry (grasp-vit, grasp-clip, grasp-effnet and their
``-plus`` variants) or the sidecar JSON of ``$SPBENCH_CACHE/checkpoints/<model>/<key>.pt`` (grasp-yolo).
This script copies chosen histories to ``OUT/<label>.csv`` (epoch, validation accuracy, losses, wall and
CPU seconds per epoch and summed) and draws each ``--figure`` as ``OUT/<name>.png``: validation
accuracy against the epoch and against the summed training minutes, one line per curve.

    python perf/paper_curves.py --out docs/curves \\
        --curve grasp-vit-64px-e20=runs/cache/paper-models/grasp-vit/<key> \\
        --curve grasp-vit-128px-e40=latest:grasp-vit \\
        --figure grasp-vit=grasp-vit-64px-e20,grasp-vit-128px-e40

``latest:MODEL`` is the newest entry of MODEL in the cache (``--cache``, default ``$SPBENCH_CACHE``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path
from typing import Any


def _cache(arg: str | None) -> Path:
    env = arg or os.environ.get("SPBENCH_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "spbench"


def _info_file(where: str, cache: Path) -> Path:
    """The JSON holding a trained model's history: an entry folder, its info.json, a yolo sidecar, or latest:MODEL."""
    if where.startswith("latest:"):
        model = where.split(":", 1)[1]
        found = [*(cache / "paper-models" / model).glob("*/info.json"), *(cache / "checkpoints" / model).glob("*.json")]
        if not found:
            raise SystemExit(
                f"no trained {model} in {cache} (paper-models/{model}/*/info.json, checkpoints/{model}/*.json)"
            )
        return max(found, key=lambda p: p.stat().st_mtime)
    path = Path(where).expanduser()
    if path.is_dir():
        path = path / "info.json"
    if path.suffix == ".pt":
        path = path.with_suffix(".json")
    if not path.is_file():
        raise SystemExit(f"{where}: no info.json or checkpoint sidecar there")
    return path


def read_history(path: Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The per-epoch rows of a history file, with cumulative seconds added, and the run's options."""
    info = json.loads(path.read_text())
    rows = [dict(r) for r in info.get("history") or []]
    if not rows:
        raise SystemExit(f"{path}: no history (trained before histories were kept?)")
    wall = cpu = 0.0
    for row in rows:
        wall += float(row.get("seconds", float("nan")))
        cpu += float(row.get("cpu_seconds", float("nan")))
        row["total_seconds"], row["total_cpu_seconds"] = round(wall, 2), round(cpu, 2)
    return rows, dict(info.get("options") or {})


def write_csv(rows: list[dict[str, Any]], target: Path) -> None:
    fields = list(dict.fromkeys(k for r in rows for k in r))
    tmp = target.with_name(f".{target.name}.tmp")
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    os.replace(tmp, target)


def draw(name: str, curves: dict[str, list[dict[str, Any]]], target: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (by_epoch, by_time) = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
    for label, rows in curves.items():
        acc = [float(r["val_accuracy"]) for r in rows]
        by_epoch.plot([int(r["epoch"]) for r in rows], acc, marker=".", label=label)
        by_time.plot([float(r["total_seconds"]) / 60.0 for r in rows], acc, marker=".", label=label)
    by_epoch.set_xlabel("epoch")
    by_time.set_xlabel("training minutes (wall, 2 cores)")
    by_epoch.set_ylabel("validation accuracy (seen types)")
    by_epoch.set_ylim(0, 1)
    for ax in (by_epoch, by_time):
        ax.grid(alpha=0.3)
    by_time.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{name}: {title}")
    fig.tight_layout()
    tmp = target.with_name(f".{target.name}.tmp")
    fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    os.replace(tmp, target)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="folder for LABEL.csv and NAME.png")
    ap.add_argument("--cache", default=None, help="spbench cache (default $SPBENCH_CACHE or ~/.cache/spbench)")
    ap.add_argument("--curve", action="append", default=[], metavar="LABEL=WHERE", help="a history to copy")
    ap.add_argument("--figure", action="append", default=[], metavar="NAME=LABEL,LABEL", help="curves drawn together")
    ap.add_argument("--title", default="validation curves on GraspSynth small, split seed0", help="figure titles")
    args = ap.parse_args(argv)
    cache = _cache(args.cache)
    args.out.mkdir(parents=True, exist_ok=True)
    curves: dict[str, list[dict[str, Any]]] = {}
    for item in args.curve:
        label, _, where = item.partition("=")
        if not where:
            raise SystemExit(f"--curve {item!r}: expected LABEL=WHERE")
        path = _info_file(where, cache)
        curves[label], options = read_history(path)
        write_csv(curves[label], args.out / f"{label}.csv")
        best = max(curves[label], key=lambda r: float(r["val_accuracy"]))
        print(
            f"{label}: {len(curves[label])} epochs, best val {float(best['val_accuracy']):.3f} at epoch "
            f"{best['epoch']}, {curves[label][-1]['total_seconds']:.0f} s ({path})"
        )
    for item in args.figure:
        name, _, labels = item.partition("=")
        missing = [lab for lab in labels.split(",") if lab not in curves]
        if missing:
            raise SystemExit(f"--figure {name}: no --curve named {', '.join(missing)}")
        draw(name, {lab: curves[lab] for lab in labels.split(",")}, args.out / f"{name}.png", args.title)
        print(f"{args.out / name}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
