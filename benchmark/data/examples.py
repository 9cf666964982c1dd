"""Rendered example grid for the dataset card (``spbench data examples``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from spbench.data.catalogue import load_catalogue
from spbench.data.focus import draw_focus
from spbench.data.graspsynth import GenerationConfig, _renderer, sample_rng
from spbench.data.scenes import sample_gaze, sample_scene
from spbench.io import write_with


def example_grid(
    *, appearance: str = "fixed", resolution: int = 160, focus: bool = True, per_grasp: int = 2, seed: int = 0
) -> np.ndarray:
    """(H, W, 3) uint8 grid: one column per grasp type, ``per_grasp`` object types per column,
    each tile captioned with object type (top) and grasp type (column header)."""
    from PIL import Image, ImageDraw  # lazy: Pillow comes with the data / models extras

    cat = load_catalogue()
    config = GenerationConfig(size="small", seed=seed, appearance=appearance, resolution=resolution)
    caption = 14
    columns = []
    for grasp, names in cat.by_grasp().items():
        tiles = []
        for name in names[:per_grasp]:
            rng = sample_rng(config, name, 0)
            obj = cat.get(name)
            while True:
                draw = sample_scene(cat, obj, config, rng)
                result = _renderer().render(draw.scene)
                target = result.instance == 1
                if target.any():
                    break
            rgb = result.rgb
            if focus:
                rgb = draw_focus(rgb, sample_gaze(target, draw.scene.camera.fov_deg, rng, off_target=False))
            tile = Image.new("RGB", (resolution, resolution + caption), "white")
            tile.paste(Image.fromarray(rgb), (0, caption))
            ImageDraw.Draw(tile).text((2, 1), name.replace("_", " "), fill=(0, 0, 0))
            tiles.append(np.asarray(tile))
        head = Image.new("RGB", (resolution, caption), (230, 230, 230))
        ImageDraw.Draw(head).text((2, 1), grasp, fill=(0, 0, 120))
        columns.append(np.concatenate([np.asarray(head)] + tiles, axis=0))
    # two bands of columns so the grid stays readable
    half = (len(columns) + 1) // 2
    bands = [columns[:half], columns[half:]]
    blank = np.full_like(columns[0], 255)
    bands[1] = bands[1] + [blank] * (half - len(bands[1]))
    return np.concatenate([np.concatenate(b, axis=1) for b in bands], axis=0)


def write_example_grid(out: str | Path, **kwargs: Any) -> Path:
    """Render :func:`example_grid` (``kwargs``: its options) and write it as PNG atomically."""
    from PIL import Image  # lazy: Pillow comes with the data / models extras

    grid = example_grid(**kwargs)
    return write_with(out, lambda tmp: Image.fromarray(grid).save(tmp, format="PNG"))
