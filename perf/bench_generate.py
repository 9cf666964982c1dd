"""Time GraspSynth generation (wall clock, images per second) for one size.

    python perf/bench_generate.py --size full --workers 2 --out /tmp/gs_full/data
    python perf/bench_generate.py --size full --variants-only      # renderer variants only

Generates from scratch into --out (default: a fresh temporary directory) and
prints total seconds, images/s and ms per image per worker, with the load
average sampled every 10 s during the run (the machine may be shared: a load
above the core count means the workers did not have the cores to themselves).

Before that, in the same process and interleaved scene by scene, it times the
renderer variants on the same scenes at the size's resolution:

- ``empty world``: every scene built in a fresh world (the pre-reuse path,
  ``Renderer(reuse=False)``);
- ``reused world``: table, floor and grid kept and recoloured (the default);
- ``split grid (proposal)``: every grid line cut into 4 pieces, which
  rasterises far fewer empty pixels but is *not* pixel-identical (the count
  of differing pixels is printed); it would need a new generator version;
- ``no shadows (info)``: what the shadow pass costs (changes images).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import threading
import time
from pathlib import Path


def _grid_split_renderer(pieces: int = 4):
    """A Renderer whose grid lines are cut into ``pieces`` equal pieces (the proposal, measured only)."""
    import numpy as np

    from spbench.data import render as R

    class SplitGrid(R.Renderer):
        def _environment(self, scene):
            tx, ty = R.TABLE_SIZE
            top = R.PartShape(
                "box",
                (tx, ty, R.TABLE_THICKNESS),
                (0.0, 0.0, -R.TABLE_THICKNESS / 2),
                (0, 0, 0, 1),
                scene.table_rgba,
                0.1,
            )
            floor = R.PartShape("box", (8.0, 8.0, 0.02), (0.0, 0.0, -0.75), (0, 0, 0, 1), scene.floor_rgba, 0.0)
            t, f = self._body((top,)), self._body((floor,))
            g, w, h, n = R.GRID_SPACING, R.GRID_LINE_WIDTH, 0.0004, pieces
            lines = []
            for x in np.arange(-tx / 2 + g, tx / 2 - 1e-9, g):
                for k in range(n):
                    lines.append(
                        R.PartShape(
                            "box",
                            (w, ty / n, h),
                            (float(x), -ty / 2 + (k + 0.5) * ty / n, h / 2),
                            (0, 0, 0, 1),
                            scene.grid_rgba,
                            0.0,
                        )
                    )
            for y in np.arange(-ty / 2 + g, ty / 2 - 1e-9, g):
                for k in range(n):
                    lines.append(
                        R.PartShape(
                            "box",
                            (tx / n, w, h),
                            (-tx / 2 + (k + 0.5) * tx / n, float(y), h / 2),
                            (0, 0, 0, 1),
                            scene.grid_rgba,
                            0.0,
                        )
                    )
            return t, f, self._body(tuple(lines)), len(lines) - 1

    return SplitGrid()


def time_variants(config, n_scenes: int = 40) -> None:
    """Print ms per render of each variant on the same scenes, interleaved (fair under load)."""
    from dataclasses import replace

    import numpy as np

    from spbench.data.catalogue import load_catalogue
    from spbench.data.graspsynth import sample_rng
    from spbench.data.render import Renderer
    from spbench.data.scenes import sample_scene

    cat = load_catalogue()
    types = [cat.object_types[k % len(cat)] for k in range(n_scenes)]
    scenes = [
        sample_scene(cat, o, config, sample_rng(config, o.name, k // len(cat))).scene for k, o in enumerate(types)
    ]
    variants = {
        "empty world": (Renderer(reuse=False), False),
        "reused world": (Renderer(), False),
        "split grid (proposal)": (_grid_split_renderer(), False),
        "no shadows (info)": (Renderer(), True),
    }
    times = {k: [] for k in variants}
    differ = {k: 0 for k in variants}
    for scene in scenes:
        ref = None
        for name, (renderer, no_shadow) in variants.items():
            s = replace(scene, light=replace(scene.light, shadow=False)) if no_shadow else scene
            t0 = time.perf_counter()
            out = renderer.render(s)
            times[name].append(time.perf_counter() - t0)
            if ref is None:
                ref = out
            else:
                differ[name] += int((ref.rgb != out.rgb).any(axis=-1).sum() + (ref.instance != out.instance).sum())
    base = statistics.median(times["empty world"])
    print(
        f"renderer variants, {n_scenes} scenes at {config.image_size} px, median ms per render "
        f"(load average {os.getloadavg()[0]:.1f}):"
    )
    for name in variants:
        med = statistics.median(times[name])
        print(f"  {name:24s} {med * 1000:6.1f} ms  x{med / base:.2f}  differing pixels vs empty world: {differ[name]}")
    _ = np


class LoadSampler(threading.Thread):
    """Samples the 1-minute load average every ``period`` seconds."""

    def __init__(self, period: float = 10.0) -> None:
        super().__init__(daemon=True)
        self.period, self.samples, self._halt = period, [os.getloadavg()[0]], threading.Event()

    def run(self) -> None:
        while not self._halt.wait(self.period):
            self.samples.append(os.getloadavg()[0])

    def stop(self) -> list[float]:
        self._halt.set()
        self.join()
        self.samples.append(os.getloadavg()[0])
        return self.samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="small", choices=["tiny", "small", "full"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--appearance", default="fixed", choices=["fixed", "random"])
    parser.add_argument("--out", type=Path, default=None, help="output directory (must not hold other data)")
    parser.add_argument("--keep", action="store_true", help="keep the temporary output")
    parser.add_argument("--scenes", type=int, default=40, help="scenes for the renderer-variant timing")
    parser.add_argument("--variants-only", action="store_true", help="time the renderer variants only")
    args = parser.parse_args()

    from spbench.data.graspsynth import GenerationConfig, default_workers, generate, load_metadata

    config = GenerationConfig(size=args.size, seed=args.seed, appearance=args.appearance)
    time_variants(config, args.scenes)
    if args.variants_only:
        return
    workers = args.workers or default_workers()
    # Never the user cache: other processes may be reading it.
    out = args.out or Path(tempfile.mkdtemp(prefix="gs-bench-")) / "data"
    sampler = LoadSampler()
    sampler.start()
    t0 = time.perf_counter()
    generate(out, config, workers=workers, progress=True)
    total = time.perf_counter() - t0
    loads = sampler.stop()
    n = len(load_metadata(out))
    print(
        f"size={args.size} appearance={args.appearance} images={n} resolution={config.image_size} "
        f"workers={workers} cpus={os.cpu_count()}"
    )
    print(
        f"total {total:.1f} s, {n / total:.1f} images/s, {total / n * 1000 * workers:.1f} ms per image per "
        f"worker; load average during the run: mean {statistics.mean(loads):.1f}, "
        f"min {min(loads):.1f}, max {max(loads):.1f} ({len(loads)} samples)"
    )
    print(f"output: {out}")
    if not (args.keep or args.out):
        shutil.rmtree(out.parent, ignore_errors=True)


if __name__ == "__main__":
    main()
