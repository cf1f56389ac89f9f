"""Scenes for checking perception against the analytic projection (tests and benchmark).

* :func:`sample_scenes`: random poses with partial views and the keeper in front of the goal.
* :func:`synthetic_image`: a cv2 drawing of the projected outlines (no pybullet needed).
* :func:`render_images`: the same scenes rendered by ``sim.world.PybulletWorld``.
* :func:`degrade`: the camera conditions (noise, brightness, contrast, blur, JPEG).
* :func:`camera_faults`: a real camera's faults together (white-balance cast, gamma,
  desaturation, vignetting, soft lens, noise, JPEG).
* :func:`visible_masks`: each object's visible pixels (what a labeller marks).
* :func:`score`: the error figures of measured features against the projection.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from sim.camera import CameraModel
from sim.projection import project_features, project_outlines
from sim.rules import boxes_touch
from sim.silhouettes import depth_order, silhouettes
from sim.silhouettes import visible_masks as sim_visible_masks
from spec.field import (
    BALL_RADIUS_M,
    COLOR_BALL,
    COLOR_FIELD,
    COLOR_GOAL,
    COLOR_KEEPER,
    COLOR_LEARNER,
    COLOR_WALL,
    HALF_LENGTH_M,
    HALF_WIDTH_M,
    ROBOT_LENGTH_M,
)

KEYS = ("learner_x", "learner_y", "learner_yaw", "ball_x", "ball_y", "keeper_x", "keeper_y",
        "keeper_yaw")
CONDITIONS = ("clean", "noise8", "bright+30", "bright-30", "contrast+30", "contrast-30",
              "blur", "jpeg70")


def sample_scenes(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """n random scenes (arrays (n,) keyed by :data:`KEYS`): the learner anywhere facing
    roughly the goal, the ball mostly in its view (near, far, cut by the border), the keeper
    mostly on its guard line in front of the goal; no bodies overlap."""
    out = {k: np.zeros(0) for k in KEYS}
    while len(out["learner_x"]) < n:
        m = 2 * n
        lx = rng.uniform(-HALF_LENGTH_M + 0.4, HALF_LENGTH_M - 0.6, m)
        ly = rng.uniform(-HALF_WIDTH_M + 0.35, HALF_WIDTH_M - 0.35, m)
        to_goal = np.arctan2(-ly, HALF_LENGTH_M - lx)
        lyaw = to_goal + rng.normal(0.0, 0.45, m)
        dist = rng.uniform(0.35, 3.5, m)
        ang = lyaw + rng.uniform(-0.7, 0.7, m)
        bx, by = lx + dist * np.cos(ang), ly + dist * np.sin(ang)
        guard = rng.random(m) < 0.8
        kx = np.where(guard, rng.uniform(2.3, 2.75, m), rng.uniform(-1.5, 2.75, m))
        ky = np.where(guard, rng.uniform(-0.95, 0.95, m), rng.uniform(-1.6, 1.6, m))
        kyaw = np.where(guard, np.pi + rng.normal(0, 0.25, m), rng.uniform(-np.pi, np.pi, m))
        ok = (np.abs(bx) < HALF_LENGTH_M - BALL_RADIUS_M) & (
            np.abs(by) < HALF_WIDTH_M - BALL_RADIUS_M)
        ok &= ~boxes_touch(lx, ly, lyaw, kx, ky, kyaw, margin=0.05)
        clear = ROBOT_LENGTH_M / 2 * math.sqrt(2) + BALL_RADIUS_M + 0.02
        ok &= (np.hypot(bx - kx, by - ky) > clear) & (np.hypot(bx - lx, by - ly) > clear)
        for k, v in zip(KEYS, (lx, ly, lyaw, bx, by, kx, ky, kyaw)):
            out[k] = np.concatenate([out[k], v[ok]])
    return {k: v[:n] for k, v in out.items()}


def scene_args(scenes: dict[str, np.ndarray], i: int | slice = slice(None)):
    return tuple(scenes[k][i] for k in KEYS)


def _rgb(c, scale: float = 1.0) -> tuple[int, int, int]:
    return tuple(int(round(min(255, 255 * v * scale))) for v in c)


_draw_masks = silhouettes
_order = depth_order


def synthetic_image(camera: CameraModel, scenes: dict, i: int) -> np.ndarray:
    """A flat-shaded drawing of scene i from the projected outlines, RGB (H, W, 3) uint8."""
    o = project_outlines(camera, *scene_args(scenes, slice(i, i + 1)))
    masks, faces = _draw_masks(camera, o, 0)
    h, w = camera.height, camera.width
    img = np.empty((h, w, 3), np.uint8)
    img[:] = _rgb(COLOR_FIELD)
    img[: h // 3] = _rgb(COLOR_WALL)
    for name in _order(o, 0):
        if name == "goal":
            img[masks["goal"] > 0] = _rgb(COLOR_GOAL)
        elif name == "ball":
            img[masks["ball"] > 0] = _rgb(COLOR_BALL, 0.9)
        else:
            for f, pts in faces:  # faces shaded differently, as a renderer would
                cv2.fillPoly(img, [pts], _rgb(COLOR_KEEPER, 0.75 + 0.05 * f), cv2.LINE_8, 4)
    a = scene_args(scenes, slice(i, i + 1))
    own = project_outlines(camera, *a[:5], *a[:3])  # the learner's own chassis, nearest
    for _, pts in _draw_masks(camera, own, 0)[1]:
        cv2.fillPoly(img, [pts], _rgb(COLOR_LEARNER), cv2.LINE_8, 4)
    return img


def visible_masks(camera: CameraModel, scenes: dict, i: int) -> dict[str, np.ndarray]:
    """The pixels of scene i where each object is seen (:func:`sim.silhouettes.visible_masks`:
    what a labeller marks), ``{"ball", "goal", "robot"}: (H, W) bool``."""
    a = [float(v) for v in scene_args(scenes, i)]
    return sim_visible_masks(camera, a[0:3], a[3:5], a[5:8])


def occlusion(camera: CameraModel, scenes: dict) -> np.ndarray:
    """Fraction of each object's silhouette covered by nearer objects or the learner's own
    chassis, (N, 3) (ball, goal, robot)."""
    n = len(scenes[KEYS[0]])
    a = scene_args(scenes)
    o = project_outlines(camera, *a)
    # The learner's own chassis (the bumper at the image bottom) hides whatever is behind it.
    own = project_outlines(camera, *a[:5], *a[:3])
    out = np.zeros((n, 3))
    names = ("ball", "goal", "robot")
    for i in range(n):
        masks, _ = _draw_masks(camera, o, i)
        own_mask = _draw_masks(camera, own, i)[0]["robot"]
        order = _order(o, i)
        for k, name in enumerate(names):
            area = np.count_nonzero(masks[name])
            if not area:
                continue
            nearer = order[order.index(name) + 1:]
            cover = own_mask.copy()
            for other in nearer:
                cover |= masks[other]
            out[i, k] = np.count_nonzero(masks[name] & cover) / area
    return out


def render_images(world, camera: CameraModel, scenes: dict) -> list[np.ndarray]:
    """Render every scene with a ``sim.world.PybulletWorld``."""
    imgs = []
    for i in range(len(scenes[KEYS[0]])):
        a = scene_args(scenes, i)
        world.place(learner=a[0:3], ball=a[3:5], keeper=a[5:8])
        imgs.append(world.render(camera))
    return imgs


def degrade(img: np.ndarray, condition: str, rng: np.random.Generator) -> np.ndarray:
    """Apply one camera condition of :data:`CONDITIONS` to an RGB uint8 image."""
    f = img.astype(np.float32)
    if condition == "clean":
        return img
    if condition == "noise8":
        f = f + rng.normal(0.0, 8.0, img.shape)
    elif condition.startswith("bright"):
        f = f * (1.0 + float(condition[6:]) / 100)
    elif condition.startswith("contrast"):
        f = (f - 128.0) * (1.0 + float(condition[8:]) / 100) + 128.0
    elif condition == "blur":
        return cv2.GaussianBlur(img, (5, 5), 1.0)
    elif condition == "jpeg70":
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                               [cv2.IMWRITE_JPEG_QUALITY, 70])
        return cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    else:
        raise ValueError(f"unknown condition {condition!r}; valid: {CONDITIONS}")
    return np.clip(np.round(f), 0, 255).astype(np.uint8)


#: A real camera's faults: a warm white-balance cast (per-channel gains R, G, B), gamma,
#: desaturation towards grey, vignetting (brightness lost at the corners), a soft lens
#: (Gaussian sigma, px at 320x240), sensor noise (sigma, 0..255), JPEG quality, and the
#: spread of the auto exposure from frame to frame (relative).
CAMERA_FAULTS = {"cast": (1.15, 1.0, 0.82), "gamma": 1.4, "desaturate": 0.35,
                 "vignette": 0.35, "blur_px": 1.0, "noise": 4.0, "jpeg": 75, "exposure": 0.08}


def camera_faults(img: np.ndarray, rng: np.random.Generator, faults: dict | None = None
                  ) -> np.ndarray:
    """The frame as a real camera with :data:`CAMERA_FAULTS` (or ``faults``) would give it,
    RGB uint8 (H, W, 3); the noise and the exposure are drawn from ``rng`` per frame."""
    p = {**CAMERA_FAULTS, **(faults or {})}
    h, w = img.shape[:2]
    scale = w / 320
    f = img.astype(np.float32) / 255.0
    f = cv2.GaussianBlur(f, (0, 0), p["blur_px"] * scale) if p["blur_px"] > 0 else f
    f = f * np.array(p["cast"], np.float32) * (1.0 + rng.uniform(-1, 1) * p["exposure"])
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    f = f * (1.0 - p["vignette"] * r2)[..., None]
    f = np.clip(f, 0.0, 1.0) ** p["gamma"]
    grey = f @ np.array([0.299, 0.587, 0.114], np.float32)
    f = f + p["desaturate"] * (grey[..., None] - f)
    f = f * 255.0 + rng.normal(0.0, p["noise"], f.shape)
    out = np.clip(np.round(f), 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(p["jpeg"])])
    return cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _fully_in_view(camera, o):
    """(N, 3) whether each object's whole silhouette lies inside the image (1 px margin)."""
    w, h = camera.width, camera.height

    def inside(p):
        return (p[..., 0] >= 1) & (p[..., 0] <= w - 1) & (p[..., 1] >= 1) & (p[..., 1] <= h - 1)

    (cu, cv_), r = o["ball_center"].T, o["ball_axes"][:, 0]
    ball = o["ball_ok"] & (cu - r >= 1) & (cu + r <= w - 1) & (cv_ - r >= 1) & (cv_ + r <= h - 1)
    goal = o["goal_ok"] & inside(o["goal_poly"]).all(axis=1)
    faces_in = inside(o["robot_faces"]).all(axis=2) | ~o["robot_faces_ok"]
    robot = faces_in.all(axis=1) & o["robot_faces_ok"].any(axis=1)
    return np.stack([ball, goal, robot], axis=1)


def score(camera: CameraModel, scenes: dict, measured: list, occluded: np.ndarray,
          occl_tol: float = 0.02) -> dict:
    """Error figures of measured :class:`perception.Features` against the projection.

    Centroid errors (px) over objects both call visible and whose silhouette is at most
    ``occl_tol`` covered by nearer objects; area errors (relative) and goal corner errors (px)
    over those also fully in view; visibility agreement over all scenes and objects.
    """
    ball, goal, robot, vis = project_features(camera, *scene_args(scenes), return_visible=True)
    o = project_outlines(camera, *scene_args(scenes))
    full = _fully_in_view(camera, o)
    half = np.array([camera.width / 2, camera.height / 2])
    truth = (ball, goal, robot)
    mvis = np.array([[m.ball_visible, m.goal_visible, m.robot_visible] for m in measured])
    meas = [np.array([m.ball for m in measured]), np.array([m.goal for m in measured]),
            np.array([m.robot for m in measured])]
    res: dict = {"n": len(measured), "visibility_agree": float((mvis == vis).all(axis=1).mean()),
                 "visibility_agree_per_object": (mvis == vis).mean(axis=0).tolist()}
    cen, area, corners = [], [], []
    for k in range(3):
        both = vis[:, k] & mvis[:, k] & (occluded[:, k] <= occl_tol)
        d = (meas[k][both, 1:3] - truth[k][both, 1:3]) * half
        cen.append(np.hypot(d[:, 0], d[:, 1]))
        fv = both & full[:, k]
        area.append(np.abs(meas[k][fv, 0] / np.maximum(truth[k][fv, 0], 1e-12) - 1))
        if k == 1:
            dc = (meas[1][fv, 3:] - truth[1][fv, 3:]).reshape(-1, 4, 2) * half
            corners = np.hypot(dc[..., 0], dc[..., 1]).ravel()
    allc = np.concatenate(cen)
    res["centroid_px_median"] = float(np.median(allc)) if allc.size else float("nan")
    res["centroid_px_p95"] = float(np.percentile(allc, 95)) if allc.size else float("nan")
    for k, name in enumerate(("ball", "goal", "robot")):
        res[f"{name}_centroid_px_median"] = float(np.median(cen[k])) if cen[k].size else np.nan
        res[f"{name}_centroid_px_p95"] = (float(np.percentile(cen[k], 95)) if cen[k].size
                                          else np.nan)
        res[f"{name}_area_relerr_median"] = float(np.median(area[k])) if area[k].size else np.nan
        res[f"{name}_n_full"] = int(area[k].size)
    res["goal_corner_px_median"] = float(np.median(corners)) if len(corners) else np.nan
    res["goal_corner_px_p95"] = float(np.percentile(corners, 95)) if len(corners) else np.nan
    res["goal_corner_px_max"] = float(np.max(corners)) if len(corners) else np.nan
    return res
