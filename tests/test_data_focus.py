"""The focus star: drawn at the gaze, nowhere else."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spbench.data.focus import add_gaze_noise, draw_focus, gaze_noise_px, star_mask, star_polygon
from spbench.errors import InvalidInputError


def test_star_changes_pixels_near_gaze_only():
    img = np.full((100, 120, 3), 77, np.uint8)
    out = draw_focus(img, (0.25, 0.6), radius_px=8)
    changed = np.any(out != img, axis=2)
    assert changed.sum() > 20
    ys, xs = np.nonzero(changed)
    dist = np.hypot(xs + 0.5 - 30, ys + 0.5 - 60)
    assert dist.max() <= 8 + 1 + 1e-9
    assert (out[60, 30] == (0, 255, 0)).all()  # the centre is green
    assert (img == 77).all()  # input untouched


@settings(max_examples=40, deadline=None)
@given(st.floats(0, 1), st.floats(0, 1), st.integers(16, 96), st.integers(16, 96))
def test_star_local_property(gx, gy, h, w):
    img = np.zeros((h, w, 3), np.uint8)
    out = draw_focus(img, (gx, gy))
    ys, xs = np.nonzero(np.any(out != img, axis=2))
    radius = max(2.5, 0.045 * min(h, w)) + 1
    if len(xs):
        assert np.hypot(xs + 0.5 - gx * w, ys + 0.5 - gy * h).max() <= radius + 1e-9


def test_star_polygon_matches_plain_geometry():
    poly = star_polygon(0.0, 0.0, 10.0)
    assert poly.shape == (10, 2)
    assert poly[0] == pytest.approx((0.0, -10.0))  # tip pointing up (y down)
    radii = np.hypot(poly[:, 0], poly[:, 1])
    assert radii[::2] == pytest.approx([10.0] * 5) and radii[1::2] == pytest.approx([4.5] * 5)


def test_star_mask_against_plain_loop():
    mask = star_mask((30, 30), (0.5, 0.5), 9.0)
    poly = star_polygon(15.0, 15.0, 9.0)

    def inside(x, y):  # ray casting, one point at a time
        c = False
        for i in range(len(poly)):
            (ax, ay), (bx, by) = poly[i], poly[(i + 1) % len(poly)]
            if (ay > y) != (by > y) and x < ax + (y - ay) * (bx - ax) / (by - ay):
                c = not c
        return c

    loop = np.array([[inside(c + 0.5, r + 0.5) for c in range(30)] for r in range(30)])
    assert (mask == loop).all()


def test_bad_image():
    with pytest.raises(InvalidInputError, match="uint8"):
        draw_focus(np.zeros((4, 4), np.uint8), (0.5, 0.5))
    with pytest.raises(InvalidInputError, match="finite"):
        draw_focus(np.zeros((4, 4, 3), np.uint8), (float("nan"), 0.5))


def test_gaze_noise_scale():
    assert gaze_noise_px(1.0, 50.0, 200) == pytest.approx(4.0)
    rng = np.random.default_rng(0)
    g = add_gaze_noise(np.full((20000, 2), 0.5), 1.0, 50.0, rng)
    assert g.std(axis=0) == pytest.approx([0.02, 0.02], rel=0.05)
