"""The ball's silhouette fits on outline rays: the cone of a sphere and the direction of a ball
resting on the ground, on rays constructed from known cones."""

import math

import numpy as np
import pytest

from perception.ball_fit import fit_cone, fit_ground

F = 277.0  # px, a 320-px-wide image with a 60 degree field of view


def cone_rays(axis, alpha, angles):
    """Unit rays at half-angle ``alpha`` around unit ``axis``, at the given azimuths."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    u = np.cross(axis, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    a = np.asarray(angles)
    rays = (np.cos(alpha) * axis[:, None]
            + np.sin(alpha) * (np.cos(a) * u[:, None] + np.sin(a) * v[:, None]))
    return np.ascontiguousarray(rays)


def ground_axis(x, y, cam_h, pitch, radius):
    """Axis and half-angle of a resting ball seen along image direction (x, y)."""
    c = np.array([x, y, 1.0]) / math.sqrt(x * x + y * y + 1.0)
    down = c[1] * math.cos(pitch) + c[2] * math.sin(pitch)
    return c, math.asin(radius / ((cam_h - radius) / down))


def test_a_whole_outline_gives_the_cone_back_with_every_point_used():
    axis, alpha = np.array([0.1, 0.2, 1.0]), 0.05
    rays = cone_rays(axis, alpha, np.linspace(0, 2 * np.pi, 60, endpoint=False))
    ok, cx, cy, cz, fitted, all_used = fit_cone(rays, F)
    assert ok and all_used
    assert np.allclose([cx, cy, cz], axis / np.linalg.norm(axis), atol=1e-9)
    assert fitted == pytest.approx(alpha, abs=1e-9)


def test_points_cut_by_an_occluder_are_dropped_and_the_cone_refitted():
    axis, alpha = np.array([0.0, 0.1, 1.0]), 0.06
    rim = cone_rays(axis, alpha, np.linspace(0, 1.5 * np.pi, 45))
    # an occluder's edge: points well inside the cone (half the half-angle)
    cut = cone_rays(axis, alpha / 2, np.linspace(1.55 * np.pi, 1.95 * np.pi, 12))
    ok, cx, cy, cz, fitted, all_used = fit_cone(np.hstack([rim, cut]), F)
    assert ok and not all_used
    assert np.allclose([cx, cy, cz], axis / np.linalg.norm(axis), atol=1e-6)
    assert fitted == pytest.approx(alpha, abs=1e-6)


def test_the_column_selection_layout_fits_the_same():
    rays = cone_rays([0.2, -0.1, 1.0], 0.04, np.linspace(0, 2 * np.pi, 40, endpoint=False))
    assert fit_cone(np.asfortranarray(rays), F) == fit_cone(rays, F)


def test_too_few_points_or_a_degenerate_outline_is_no_fit():
    few = cone_rays([0.0, 0.0, 1.0], 0.05, np.linspace(0, 2, 4))
    assert not fit_cone(few, F)[0]
    same = np.repeat(np.array([[0.0], [0.0], [1.0]]), 10, axis=1)  # one direction ten times
    assert not fit_cone(same, F)[0]


@pytest.mark.parametrize("off_px", [(0.0, 0.0), (1.0, -1.0), (-2.0, 1.5)])
def test_a_short_arc_of_a_resting_ball_gives_its_direction(off_px):
    cam_h, pitch, radius = 0.25, math.radians(22.0), 0.1  # the simulator's camera and ball
    x, y = 0.08, -0.25  # about 1.3 m ahead
    axis, alpha = ground_axis(x, y, cam_h, pitch, radius)
    edge = 0.5 / F
    # a quarter of the outline, as where the image border cuts the ball; the outline points
    # lie ``edge`` inside the true silhouette. Started a pixel or two off, as from the
    # linear fit of a short arc.
    arc = cone_rays(axis, alpha - edge, np.linspace(0.2, 0.2 + np.pi / 2, 30))
    start = x + off_px[0] / F, y + off_px[1] / F
    ok, cx, cy, cz, fitted, _ = fit_ground(arc, *start, F, cam_h, pitch, radius, edge)
    assert ok
    assert np.allclose([cx, cy, cz], axis, atol=1e-6)
    assert fitted == pytest.approx(alpha, abs=1e-6)


def test_a_ray_that_does_not_go_down_is_no_ground_fit():
    cam_h, pitch, radius = 0.3, 0.0, 0.1
    rays = cone_rays([0.0, -0.5, 1.0], 0.05, np.linspace(0, 2 * np.pi, 30, endpoint=False))
    ok, *_ = fit_ground(rays, 0.0, -0.5, F, cam_h, pitch, radius, 0.5 / F)
    assert not ok
