"""GraspSynth v1 scene sampling: the pure part of the generator.

One sample's scene (target object, distractors, camera, light, table colours)
and its gaze are drawn from the sample's own ``np.random.Generator``
(:func:`spbench.data.graspsynth.sample_rng`); nothing here renders or writes
files.  :mod:`spbench.data.graspsynth` (the generator's shell) calls it.
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from spbench.data.catalogue import MATERIALS, Catalogue, ObjectType, part_extents
from spbench.data.render import TABLE_SIZE, Camera, Light, PartShape, Scene, SceneObject, axis_quaternion, specular_of


class SceneOptions(Protocol):
    """What a scene needs of the generation's options: a
    :class:`spbench.data.graspsynth.GenerationConfig` is one (the generator imports this module, so this
    module names only the two fields it reads)."""

    @property
    def appearance(self) -> str: ...

    @property
    def image_size(self) -> int: ...


_TABLE_TONES = ("#c8a27a", "#8b5a3c", "#e9e4da", "#9ea3a8", "#5d7f63", "#d9cbb0", "#4a4e57", "#b7c4cf")
_FLOOR_TONES = ("#6b6159", "#3f3f46", "#a39c92", "#5a4632", "#7d8a96")


def _hex_rgb(color: str) -> np.ndarray:
    return np.array([int(color[i : i + 2], 16) for i in (1, 3, 5)], dtype=np.float64) / 255.0


def _vec3(values: Iterable[float]) -> tuple[float, float, float]:
    """Three numbers as a tuple of Python floats (a point, a direction or an RGB tint)."""
    x, y, z = map(float, values)
    return (x, y, z)


def _rgba(rgb: np.ndarray) -> tuple[float, float, float, float]:
    r, g, b = np.clip(rgb, 0.0, 1.0)
    return (float(r), float(g), float(b), 1.0)


def object_colors(obj: ObjectType, appearance: str, rng: np.random.Generator) -> tuple[list[np.ndarray], str]:
    """Part colours (RGB in [0, 1]) and material of one instance.

    ``fixed``: the catalogue palette with a small brightness jitter;
    ``random``: every palette entry and the material redrawn.
    """
    if appearance == "random":
        cols = [
            np.array(colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.1, 1.0), rng.uniform(0.25, 1.0)))
            for _ in obj.appearance.palette
        ]
        return cols, str(MATERIALS[rng.integers(len(MATERIALS))])
    gain = rng.uniform(0.92, 1.08)
    return [_hex_rgb(c) * gain for c in obj.appearance.palette], obj.appearance.material


def place_object(
    obj: ObjectType,
    dims: dict[str, float],
    colors: Sequence[np.ndarray],
    material: str,
    xy: Sequence[float],
    yaw: float,
) -> SceneObject:
    """World-space parts of one object standing on the table at ``xy`` (m) turned by ``yaw`` (rad)."""
    parts = obj.resolve(dims)
    lift = -min(0.0, float(part_extents(parts)[0, 2]))  # never below the table top
    c, s = math.cos(yaw), math.sin(yaw)
    shapes = []
    for p in parts:
        x, y, z = p.at
        pos = (xy[0] + c * x - s * y, xy[1] + s * x + c * y, z + lift)
        shapes.append(
            PartShape(p.prim, p.size, pos, axis_quaternion(p.axis, yaw), _rgba(colors[p.color]), specular_of(material))
        )
    return SceneObject(obj.name, tuple(shapes))


def _footprint(obj: ObjectType, dims: dict[str, float]) -> float:
    box = part_extents(obj.resolve(dims))
    return float(np.hypot(*(np.abs(box[:, :2]).max(axis=0))))


@dataclass(frozen=True)
class SceneDraw:
    """A sampled scene plus the draws that become metadata."""

    scene: Scene
    dims: dict[str, float]
    material: str
    distance_m: float
    elevation_deg: float
    azimuth_deg: float


def sample_scene(cat: Catalogue, obj: ObjectType, config: SceneOptions, rng: np.random.Generator) -> SceneDraw:
    """Draw one scene: target on the table, 0-3 distractors, camera at reach distance, light."""
    dims = obj.sample_dims(rng)
    colors, material = object_colors(obj, config.appearance, rng)
    txy = (rng.uniform(-0.15, 0.15), rng.uniform(-0.10, 0.10))
    objects = [place_object(obj, dims, colors, material, txy, rng.uniform(0, 2 * math.pi))]
    placed = [(txy, _footprint(obj, dims))]
    others = [o for o in cat.object_types if o.name != obj.name]
    for _ in range(int(rng.integers(0, 4))):
        d_obj = others[int(rng.integers(len(others)))]
        d_dims = d_obj.sample_dims(rng)
        d_colors, d_mat = object_colors(d_obj, config.appearance, rng)
        radius = _footprint(d_obj, d_dims)
        yaw = rng.uniform(0, 2 * math.pi)
        for _attempt in range(12):
            ang, dist = rng.uniform(0, 2 * math.pi), rng.uniform(0.06, 0.30)
            xy = (txy[0] + dist * math.cos(ang), txy[1] + dist * math.sin(ang))
            inside = abs(xy[0]) < TABLE_SIZE[0] / 2 - 0.05 and abs(xy[1]) < TABLE_SIZE[1] / 2 - 0.05
            free = all(math.dist(xy, q) > r + radius + 0.01 for q, r in placed)
            if inside and free:
                objects.append(place_object(d_obj, d_dims, d_colors, d_mat, xy, yaw))
                placed.append((xy, radius))
                break
    # Egocentric camera: the user sits on the -y side and looks down at the target.
    height = float(part_extents(obj.resolve(dims))[1, 2])
    distance = rng.uniform(0.30, 0.60)
    elevation = rng.uniform(40.0, 75.0)
    azimuth = -90.0 + rng.uniform(-35.0, 35.0)
    look = np.array([txy[0], txy[1], height / 2]) + np.append(rng.normal(0, 0.015, 2), 0.0)
    el, az = math.radians(elevation), math.radians(azimuth)
    eye = look + distance * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    camera = Camera(_vec3(eye), _vec3(look), float(rng.uniform(48.0, 54.0)))
    l_el, l_az = math.radians(rng.uniform(35, 85)), rng.uniform(0, 2 * math.pi)
    tint = 1.0 + rng.uniform(-0.08, 0.08) * np.array([1.0, 0.0, -1.0])
    light = Light(
        (math.cos(l_el) * math.cos(l_az), math.cos(l_el) * math.sin(l_az), math.sin(l_el)),
        _vec3(tint),
        float(rng.uniform(0.45, 0.7)),
        float(rng.uniform(0.4, 0.65)),
        float(rng.uniform(0.2, 0.5)),
        bool(rng.random() < 0.5),
    )
    table = _hex_rgb(_TABLE_TONES[int(rng.integers(len(_TABLE_TONES)))]) * rng.uniform(0.9, 1.1)
    grid = table * (0.6 if table.mean() > 0.45 else 1.6)
    floor = _hex_rgb(_FLOOR_TONES[int(rng.integers(len(_FLOOR_TONES)))]) * rng.uniform(0.85, 1.15)
    size = config.image_size
    scene = Scene(tuple(objects), camera, light, _rgba(table), _rgba(grid), _rgba(floor), size, size)
    return SceneDraw(scene, dims, material, float(distance), float(elevation), float(azimuth))


def sample_gaze(
    target: np.ndarray,
    fov_deg: float,
    rng: np.random.Generator,
    *,
    off_target: bool,
    sigma_deg: float = 1.0,
    max_tries: int = 200,
) -> tuple[float, float]:
    """A focus point (normalised x, y) for a boolean target mask (H, W).

    On target: a fixation on a uniformly drawn target pixel plus Gaussian
    eye-tracker error of ``sigma_deg`` visual angle, redrawn until it lands on
    the target (the error model conditional on the user looking at it).
    Off target: a uniform point of the image outside the target mask.
    """
    h, w = target.shape
    px_per_deg = h / fov_deg
    if off_target:
        for _ in range(max_tries):
            x, y = rng.uniform(0, w), rng.uniform(0, h)
            if not target[int(y), int(x)]:
                return x / w, y / h
        return rng.uniform(), rng.uniform()  # the target fills the whole image
    rows, cols = np.nonzero(target)
    k = int(rng.integers(len(rows)))
    fx, fy = cols[k] + rng.uniform(), rows[k] + rng.uniform()
    for _ in range(max_tries):
        x, y = fx + rng.normal(0, sigma_deg * px_per_deg), fy + rng.normal(0, sigma_deg * px_per_deg)
        if 0 <= x < w and 0 <= y < h and target[int(y), int(x)]:
            return x / w, y / h
    return fx / w, fy / h


def boxes_from_instance(instance: np.ndarray, n_objects: int) -> list[tuple[float, float, float, float] | None]:
    """Normalised boxes (x0, y0, x1, y1) of instances 1..n (None if not visible)."""
    h, w = instance.shape
    out: list[tuple[float, float, float, float] | None] = []
    for k in range(1, n_objects + 1):
        rows, cols = np.nonzero(instance == k)
        if len(rows) == 0:
            out.append(None)
        else:
            out.append((cols.min() / w, rows.min() / h, (cols.max() + 1) / w, (rows.max() + 1) / h))
    return out
