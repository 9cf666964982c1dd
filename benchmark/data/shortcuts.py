"""Is GraspSynth hard for the right reason?  Two probes for the dataset card.

- A colour-histogram classifier (logistic regression on per-channel
  histograms, of the whole image and of a window around the focus point):
  appearance is fixed per object type, so it should do well on seen types
  and fall towards chance on unseen ones.
- An attribute classifier given only the true shape and size attributes
  (shape family, has-handle, log bounding-box extents): the grasp rule is
  geometric, so it should be high on both.

Splits come from :func:`spbench.splits.make_split` (object-aware, docs/protocol.md §2).
Run: ``python -m spbench.data.shortcuts DIR [DIR ...] --seeds 0 1 2``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from spbench.data.graspsynth import load_metadata
from spbench.data.histograms import BINS, channel_histograms
from spbench.io import to_jsonable, write_json_atomic
from spbench.splits import SCORED_SPLITS, SPLIT_NAMES, make_split


def colour_histograms(
    rgb: np.ndarray, gaze_xy: tuple[float, float], bins: int = BINS, window: float = 0.25
) -> np.ndarray:
    """Per-channel histograms (normalised, :func:`channel_histograms`) of the whole image and
    of a square window of side ``2 * max(2, int(window * min(H, W) / 2))`` pixels from the gaze
    pixel minus half that side: a (6 * bins,) float64 vector."""
    h, w = rgb.shape[:2]
    cx, cy = int(gaze_xy[0] * w), int(gaze_xy[1] * h)
    half = max(2, int(window * min(h, w) / 2))
    crop = rgb[max(0, cy - half) : cy + half, max(0, cx - half) : cx + half]
    return np.concatenate([channel_histograms(rgb, bins), channel_histograms(crop, bins)])


def attribute_features(frame: pd.DataFrame) -> np.ndarray:
    """One-hot shape family, has-handle and log extents (cm): (N, F) float64."""
    onehot = pd.get_dummies(frame["shape_family"]).to_numpy(dtype=np.float64)
    sizes = np.log(frame[["size_max_cm", "size_mid_cm", "size_min_cm"]].to_numpy(dtype=np.float64))
    return np.column_stack([onehot, frame["has_handle"].to_numpy(dtype=np.float64), sizes])


def _fit_score(x: np.ndarray, y: np.ndarray, sides: np.ndarray, model: Any) -> dict[str, float]:
    # lazy: spbench.baselines.common imports this module for channel_histograms; only the audit fits
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    clf = make_pipeline(StandardScaler(), model).fit(x[sides == "train"], y[sides == "train"])
    return {side: float((clf.predict(x[sides == side]) == y[sides == side]).mean()) for side in SCORED_SPLITS}


def probe(directory: str | Path, seeds: Sequence[int] = (0, 1, 2)) -> dict[str, Any]:
    """Seen-validation and unseen-test accuracy of both probes on one generated directory,
    per split seed and averaged."""
    # lazy: Pillow is the data extra; scikit-learn only for the audit (see _fit_score)
    from PIL import Image
    from sklearn.linear_model import LogisticRegression
    from sklearn.tree import DecisionTreeClassifier

    directory = Path(directory)
    frame = load_metadata(directory)
    hist = np.stack(
        [
            colour_histograms(np.asarray(Image.open(directory / rel).convert("RGB")), (gx, gy))
            for rel, gx, gy in zip(frame["image"], frame["gaze_x"], frame["gaze_y"])
        ]
    )
    attrs = attribute_features(frame)
    y = frame["grasp_type"].to_numpy()
    per_seed: list[dict[str, Any]] = []
    for seed in seeds:
        split = make_split(frame[["sample_id", "object_type", "grasp_type"]], seed=seed, dataset="graspsynth-v1")
        side_of = {sid: side for side in SPLIT_NAMES for sid in split.ids(side)}
        sides = frame["sample_id"].map(side_of).to_numpy()
        per_seed.append(
            {
                "seed": seed,
                "n_seen_types": len(split.seen_object_types),
                "n_unseen_types": len(split.unseen_object_types),
                "colour_histogram": _fit_score(hist, y, sides, LogisticRegression(max_iter=3000, C=1.0)),
                "attributes_logistic": _fit_score(attrs, y, sides, LogisticRegression(max_iter=3000, C=10.0)),
                "attributes_tree": _fit_score(attrs, y, sides, DecisionTreeClassifier(random_state=0)),
            }
        )
    mean = {
        name: {side: float(np.mean([s[name][side] for s in per_seed])) for side in SCORED_SPLITS}
        for name in ("colour_histogram", "attributes_logistic", "attributes_tree")
    }
    return {
        "directory": str(directory),
        "n_samples": len(frame),
        "appearance": str(frame["appearance"].iloc[0]),
        "resolution": int(frame["width"].iloc[0]),
        "chance": 1 / 13,
        "per_seed": per_seed,
        "mean": mean,
    }


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Colour-histogram and attribute probes on GraspSynth.")
    parser.add_argument("dirs", nargs="+")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    results = [probe(d, args.seeds) for d in args.dirs]
    for r in results:
        print(
            f"{r['directory']} ({r['appearance']}, {r['n_samples']} images, {r['resolution']} px; "
            f"chance {r['chance']:.3f})"
        )
        for name, acc in r["mean"].items():
            print(f"  {name:20s} seen-val {acc['val']:.3f}  unseen-test {acc['test']:.3f}")
    if args.json:
        write_json_atomic(args.json, to_jsonable(results))


if __name__ == "__main__":
    main()
