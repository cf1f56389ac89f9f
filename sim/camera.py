"""The camera model: a pinhole camera mounted on the learner, defined once.

Used by the pybullet camera (to build its view and projection matrices), by the analytic
ground-truth projection that perception is checked against, and by the fast simulator.

Conventions:
    * Camera frame as in OpenCV: x right, y down, z forward (optical axis).
    * Pixel coordinates (u, v): u to the right, v down, the image spans ``[0, width) x
      [0, height)``; pixel (i, j) covers ``[i, i+1) x [j, j+1)`` so its centre is at
      ``(i + 0.5, j + 0.5)``.
    * Square pixels: ``fx = fy = (width / 2) / tan(hfov / 2)``, principal point at the centre.

Why these defaults (80 degrees wide, pitched 22 degrees down, 0.10 m ahead of the centre,
0.25 m up): the ball resting on the front bumper must stay in view while the robot dribbles it
(its centre projects to v ~ 171 of 240), and the goal's top edge must stay in view from 0.6 m to
5 m away (v ~ 20 to 41). A 60 degree camera pitched 15 degrees lost the ball exactly while
the robot pushed it, which made shooting unlearnable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class CameraModel:
    """Intrinsics and mounting of the learner's camera.

    Attributes:
        width, height: image size in pixels.
        hfov_rad: horizontal field of view.
        mount_x_m, mount_y_m, mount_z_m: camera centre in the robot frame (x forward, y left,
            z up from the ground).
        pitch_rad: downward tilt of the optical axis (positive = looking down).
        near_m, far_m: clipping distances of the renderer.
    """

    width: int = 320
    height: int = 240
    hfov_rad: float = math.radians(80.0)
    mount_x_m: float = 0.10
    mount_y_m: float = 0.0
    mount_z_m: float = 0.25
    pitch_rad: float = math.radians(22.0)
    near_m: float = 0.02
    far_m: float = 12.0

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ValueError(
                f"camera image must be at least 8x8 pixels, got {self.width}x{self.height}"
            )
        if not 0 < self.hfov_rad < math.pi:
            raise ValueError(f"hfov_rad must be in (0, pi), got {self.hfov_rad}")
        if not 0 < self.near_m < self.far_m:
            raise ValueError("need 0 < near_m < far_m")

    @property
    def fx(self) -> float:
        return (self.width / 2) / math.tan(self.hfov_rad / 2)

    @property
    def fy(self) -> float:
        return self.fx

    @property
    def cx(self) -> float:
        return self.width / 2

    @property
    def cy(self) -> float:
        return self.height / 2

    @property
    def vfov_rad(self) -> float:
        return 2 * math.atan((self.height / 2) / self.fy)

    def with_resolution(self, width: int, height: int) -> CameraModel:
        """The same camera at another resolution (same horizontal field of view)."""
        return CameraModel(
            width, height, self.hfov_rad, self.mount_x_m, self.mount_y_m, self.mount_z_m,
            self.pitch_rad, self.near_m, self.far_m,
        )

    def intrinsic_matrix(self) -> np.ndarray:
        """3x3 K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    # --- poses -----------------------------------------------------------------------------
    def camera_position(self, x, y, yaw):
        """World position of the camera centre for robot pose(s) ``(x, y, yaw)``.

        Accepts scalars or arrays of one shape; returns ``(cam_x, cam_y, cam_z)``.
        """
        c, s = np.cos(yaw), np.sin(yaw)
        cam_x = x + c * self.mount_x_m - s * self.mount_y_m
        cam_y = y + s * self.mount_x_m + c * self.mount_y_m
        cam_z = np.full_like(np.asarray(cam_x, dtype=float), self.mount_z_m)
        return cam_x, cam_y, cam_z

    def world_to_camera(self, points, x, y, yaw):
        """World points to camera-frame coordinates, batched over robot poses.

        Args:
            points: world points, shape (..., P, 3).
            x, y, yaw: robot pose(s), broadcastable to the batch shape ``...``.

        Returns:
            Camera-frame points, shape (..., P, 3) (x right, y down, z forward).
        """
        pts = np.asarray(points, dtype=float)
        x = np.asarray(x, dtype=float)[..., None]
        y = np.asarray(y, dtype=float)[..., None]
        yaw = np.asarray(yaw, dtype=float)[..., None]
        cam_x, cam_y, cam_z = self.camera_position(x, y, yaw)
        dx, dy, dz = pts[..., 0] - cam_x, pts[..., 1] - cam_y, pts[..., 2] - cam_z
        c, s = np.cos(yaw), np.sin(yaw)
        # Into the robot's heading frame: forward f, left l, up z.
        f = c * dx + s * dy
        l = -s * dx + c * dy
        # Pitch down by pitch_rad about the left axis.
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        forward = cp * f - sp * dz
        up = sp * f + cp * dz
        return np.stack([-l, -up, forward], axis=-1)

    def project_camera(self, pc):
        """Camera-frame points (..., 3) to pixel coordinates (..., 2); z must be > 0."""
        pc = np.asarray(pc, dtype=float)
        z = pc[..., 2]
        u = self.cx + self.fx * pc[..., 0] / z
        v = self.cy + self.fy * pc[..., 1] / z
        return np.stack([u, v], axis=-1)

    def project(self, points, x, y, yaw):
        """World points (..., P, 3) to pixels (..., P, 2) and depth (..., P), batched."""
        pc = self.world_to_camera(points, x, y, yaw)
        depth = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = self.project_camera(pc)
        return uv, depth

    # --- renderer matrices (OpenGL convention, column-major flattening as pybullet wants) ---
    def view_matrix(self, x: float, y: float, yaw: float) -> list[float]:
        """The 4x4 view matrix for pybullet's ``getCameraImage`` (column-major, 16 floats)."""
        cam = np.array([float(v) for v in self.camera_position(x, y, yaw)])
        c, s = math.cos(yaw), math.sin(yaw)
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        forward = np.array([c * cp, s * cp, -sp])
        up = np.array([c * sp, s * sp, cp])
        right = np.cross(forward, up)
        # OpenGL camera: x right, y up, looking along -z.
        rot = np.stack([right, up, -forward])
        m = np.eye(4)
        m[:3, :3] = rot
        m[:3, 3] = -rot @ cam
        return m.T.reshape(-1).tolist()

    def projection_matrix(self) -> list[float]:
        """The 4x4 OpenGL projection matrix matching this pinhole model (column-major)."""
        n, f = self.near_m, self.far_m
        w, h = self.width, self.height
        m = np.zeros((4, 4))
        m[0, 0] = 2 * self.fx / w
        m[1, 1] = 2 * self.fy / h
        # pybullet's TinyRenderer samples each pixel at its corner rather than its centre, so
        # without this half-pixel shift every rendered object sits ~(+0.5, -0.5) px away from
        # where project() puts it (measured by benchmarks/bench_perception.py).
        m[0, 2] = 1 - 2 * self.cx / w + 1.0 / w
        m[1, 2] = 2 * self.cy / h - 1 + 1.0 / h
        m[2, 2] = -(f + n) / (f - n)
        m[2, 3] = -2 * f * n / (f - n)
        m[3, 2] = -1.0
        return m.T.reshape(-1).tolist()


DEFAULT_CAMERA = CameraModel()
