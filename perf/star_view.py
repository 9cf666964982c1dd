"""What a ``-plus`` paper model sees: GraspSynth small images with the focus star, at the network's input sizes.

Draws the star exactly as the plugins do (``spbench.data.focus.draw_focus`` on the rendered image, then
the bilinear, antialiased resize of ``spbench.baselines.training.stack_uint8`` to ``image_size``), for a
few test images at each ``--sizes`` value, and prints the star's measured extent in input pixels (the
width of the pixels the star changed, its dark rim included).

    python perf/star_view.py --out docs/img/star_inputs.png --sizes 64,128
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np


def star_extent_px(image: np.ndarray, gaze: tuple[float, float], size: int) -> float:
    """Widest row or column of pixels that the star changed, in the ``size`` px input."""
    from spbench.baselines.training import stack_uint8
    from spbench.data.focus import draw_focus

    plain = stack_uint8([image], size)[0].numpy().astype(int)
    star = stack_uint8([draw_focus(image, gaze)], size)[0].numpy().astype(int)
    changed = np.abs(plain - star).sum(0) > 24  # more than a rounding difference
    if not changed.any():
        return 0.0
    ys, xs = np.nonzero(changed)
    return float(max(xs.max() - xs.min() + 1, ys.max() - ys.min() + 1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="PNG to write")
    ap.add_argument("--sizes", default="64,128", help="network input sides in pixels")
    ap.add_argument("--images", type=int, default=4, help="test images shown")
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spbench.api import load_dataset_samples
    from spbench.baselines.training import stack_uint8
    from spbench.data.focus import draw_focus
    from spbench.data.image_cache import load_images

    samples, _ = load_dataset_samples("graspsynth-v1", "seed0", "small")
    rows = samples[samples["split"] == "test"].iloc[:: max(1, int((samples["split"] == "test").sum()) // args.images)]
    rows = rows.head(args.images)
    images = load_images(rows["image"].tolist(), None)
    sizes = [int(s) for s in args.sizes.split(",")]
    fig, axes = plt.subplots(len(sizes), len(rows), figsize=(2.2 * len(rows), 2.7 * len(sizes)), squeeze=False)
    for i, size in enumerate(sizes):
        widths = []
        for j, (image, (_, row)) in enumerate(zip(images, rows.iterrows(), strict=True)):
            gaze = (float(row["gaze_x"]), float(row["gaze_y"]))
            widths.append(star_extent_px(image, gaze, size))
            shown = stack_uint8([draw_focus(image, gaze)], size)[0].permute(1, 2, 0).numpy()
            ax = axes[i][j]
            ax.imshow(shown, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{size} px input; star {widths[-1]:.0f} px", fontsize=8)
        native = images[0].shape[0]
        print(
            f"{size} px input (rendered at {native} px): star {np.mean(widths):.1f} px across (mean of {len(widths)})"
        )
    fig.suptitle("what grasp-*-plus sees (GraspSynth small, test images, split seed0)", fontsize=9)
    fig.tight_layout()
    tmp = args.out.with_name(f".{args.out.name}.tmp")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(tmp, format="png", dpi=100)
    os.replace(tmp, args.out)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
