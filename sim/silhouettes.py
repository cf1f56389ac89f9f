"""Where each object of a simulated scene lies in the camera image, pixel by pixel.

Drawn from the analytic outlines of :func:`sim.projection.project_outlines` (the ball's
ellipse, the goal's mouth polygon, the keeper's faces), in the camera's pixel-centre
convention (a pixel belongs to an outline when its centre lies inside). Used to mark the
objects in a simulator log's frames for ``soccerbot calibrate --log`` (the recorded ground
truth gives the poses) and by the perception tests to draw synthetic frames.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from sim.camera import CameraModel
from sim.projection import clip_to_image, project_outlines

OBJECTS = ("ball", "goal", "robot")


def silhouettes(camera: CameraModel, o: dict, i: int, shift: int = 4):
    """Each object's whole silhouette in scene ``i`` of the outlines ``o``.

    Returns:
        ``(masks, faces)``: ``{"ball", "goal", "robot"}: (H, W) uint8`` (0 or 255), and the
        keeper's visible faces as ``(face index, points)`` with points in ``cv2.fillPoly``
        fixed point (``shift`` fractional bits).
    """
    w, h = camera.width, camera.height
    s = 1 << shift
    masks = {}
    gm = np.zeros((h, w), np.uint8)
    if o["goal_ok"][i]:
        gp, _ = clip_to_image(o["goal_poly"][i] - 0.5, w, h)  # pixel centres at i + 0.5
        cv2.fillPoly(gm, [np.round(gp * s).astype(np.int32)], 255, cv2.LINE_8, shift)
    masks["goal"] = gm
    faces = []
    rm = np.zeros((h, w), np.uint8)
    for f in range(6):
        if o["robot_faces_ok"][i, f]:
            fp, empty = clip_to_image(o["robot_faces"][i, f], w, h)
            if not empty:
                pts = np.round((fp - 0.5) * s).astype(np.int32)
                faces.append((f, pts))
                cv2.fillPoly(rm, [pts], 255, cv2.LINE_8, shift)
    masks["robot"] = rm
    bm = np.zeros((h, w), np.uint8)
    if o["ball_ok"][i]:
        (cu, cv_), (a, b) = o["ball_center"][i], o["ball_axes"][i]
        big = 4 * max(w, h)
        if a < big and abs(cu) < big and abs(cv_) < big:
            cv2.ellipse(bm, (int(round((cu - 0.5) * s)), int(round((cv_ - 0.5) * s))),
                        (int(round(a * s)), int(round(b * s))),
                        math.degrees(o["ball_angle"][i]), 0, 360, 255, -1, cv2.LINE_8, shift)
    masks["ball"] = bm
    return masks, faces


def depth_order(o: dict, i: int) -> list[str]:
    """Painter's order of scene ``i``, far to near: the goal, then ball and keeper by depth."""
    near = ["ball", "robot"] if o["ball_depth"][i] > o["robot_depth"][i] else ["robot", "ball"]
    return ["goal", *near]


def visible_masks(camera: CameraModel, learner, ball, keeper) -> dict[str, np.ndarray]:
    """The pixels where each object is seen: its silhouette less the nearer objects and the
    learner's own chassis.

    Args:
        camera: the learner's camera.
        learner, keeper: poses ``(x m, y m, yaw rad)``; ball: ``(x m, y m)``.

    Returns:
        ``{"ball", "goal", "robot"}: (H, W) bool``.
    """
    args = (*learner, *ball, *keeper)
    o = project_outlines(camera, *args)
    masks, _ = silhouettes(camera, o, 0)
    own = project_outlines(camera, *args[:5], *args[:3])  # the learner's chassis, nearest
    cover = silhouettes(camera, own, 0)[0]["robot"] > 0
    out = {}
    for name in reversed(depth_order(o, 0)):  # nearest first
        out[name] = (masks[name] > 0) & ~cover
        cover = cover | (masks[name] > 0)
    return out
