"""The focus point: eye-tracker noise and the green star of the paper (§6.2, Fig. 11).

Classification models cannot select a bounding box, so the paper marks the
user's gaze on the input image with a distinctive green star.  ``draw_focus``
does that on a copy of an RGB array; the star's size scales with the image.
"""

from __future__ import annotations

import math

import numpy as np

from spbench.errors import InvalidInputError

STAR_RGB = (0, 255, 0)
STAR_OUTLINE_RGB = (0, 90, 0)


def star_polygon(cx: float, cy: float, outer: float, inner_ratio: float = 0.45, points: int = 5) -> np.ndarray:
    """Vertices (2*points, 2) of a star centred at (cx, cy) in pixels, one tip pointing up."""
    k = np.arange(2 * points)
    radius = np.where(k % 2 == 0, outer, outer * inner_ratio)
    angle = -math.pi / 2 + k * math.pi / points
    return np.stack([cx + radius * np.cos(angle), cy + radius * np.sin(angle)], axis=1)


def _inside_polygon(xs: np.ndarray, ys: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule point-in-polygon test, vectorised over pixel centres."""
    inside = np.zeros(xs.shape, dtype=bool)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    for ax, ay, bx, by in zip(x0, y0, x1, y1):
        crosses = (ay > ys) != (by > ys)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = ax + (ys - ay) * (bx - ax) / (by - ay)
        inside ^= crosses & (xs < x_cross)
    return inside


def star_mask(shape: tuple[int, int], gaze_xy: tuple[float, float], radius_px: float | None = None) -> np.ndarray:
    """Boolean (H, W) mask of the star for a normalised gaze (x, y) in [0, 1]."""
    h, w = shape
    radius = radius_px if radius_px is not None else max(2.5, 0.045 * min(h, w))
    cx, cy = gaze_xy[0] * w, gaze_xy[1] * h
    poly = star_polygon(cx, cy, radius)
    x_lo, x_hi = max(0, int(cx - radius) - 1), min(w, int(cx + radius) + 2)
    y_lo, y_hi = max(0, int(cy - radius) - 1), min(h, int(cy + radius) + 2)
    mask = np.zeros((h, w), dtype=bool)
    if x_lo >= x_hi or y_lo >= y_hi:
        return mask
    ys, xs = np.mgrid[y_lo:y_hi, x_lo:x_hi].astype(np.float64) + 0.5
    mask[y_lo:y_hi, x_lo:x_hi] = _inside_polygon(xs, ys, poly)
    return mask


def draw_focus(
    image: np.ndarray,
    gaze_xy: tuple[float, float],
    *,
    radius_px: float | None = None,
    color: tuple[int, int, int] = STAR_RGB,
    outline: tuple[int, int, int] = STAR_OUTLINE_RGB,
) -> np.ndarray:
    """A copy of ``image`` (H, W, 3) uint8 with a green star at the gaze.

    ``gaze_xy`` is normalised (x right, y down, origin top-left).  The star
    (default outer radius 4.5 % of the shorter side) gets a dark-green rim one
    pixel wide so it stays visible on green or bright backgrounds.  Pixels
    farther than the radius (+1 px) from the gaze are never changed.
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InvalidInputError(f"draw_focus: expected an (H, W, 3) uint8 image, found {image.shape} {image.dtype}")
    gx, gy = float(gaze_xy[0]), float(gaze_xy[1])
    if not (math.isfinite(gx) and math.isfinite(gy)):
        raise InvalidInputError(f"draw_focus: gaze ({gx}, {gy}) is not finite")
    h, w = image.shape[:2]
    radius = radius_px if radius_px is not None else max(2.5, 0.045 * min(h, w))
    out = image.copy()
    if outline is not None:
        rim = star_mask((h, w), (gx, gy), radius + 1.0)
        out[rim] = outline
    out[star_mask((h, w), (gx, gy), radius)] = color
    return out


def gaze_noise_px(sigma_deg: float, fov_deg: float, height_px: int) -> float:
    """Standard deviation in pixels of an eye-tracker error of ``sigma_deg`` visual angle
    for a camera whose vertical field of view ``fov_deg`` spans ``height_px`` pixels."""
    return sigma_deg * height_px / fov_deg


def add_gaze_noise(gaze_xy: np.ndarray, sigma_deg: float, fov_deg: float, rng: np.random.Generator) -> np.ndarray:
    """Gaussian eye-tracker error added to normalised gazes (N, 2), clipped into [0, 1]."""
    gaze = np.asarray(gaze_xy, dtype=np.float64)
    noisy = gaze + rng.normal(0.0, sigma_deg / fov_deg, size=gaze.shape)
    return np.clip(noisy, 0.0, 1.0 - 1e-9)
