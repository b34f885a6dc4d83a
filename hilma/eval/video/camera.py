"""Video cameras: a fixed camera (with a fit that frames given world points) or one tracking a body, and the
pinhole projection MuJoCo's free camera renders with (to fit a view and to find a point in a frame)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hilma.errors import HilmaUserError


@dataclass(frozen=True)
class FixedCamera:
    """MuJoCo's free camera: looks at `lookat` from `distance` m, azimuth and elevation in degrees."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth_deg: float
    elevation_deg: float

    def mjv(self, model: mujoco.MjModel) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance, cam.azimuth, cam.elevation = self.distance, self.azimuth_deg, self.elevation_deg
        return cam

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position, forward, up, right) in the world, as mjv_updateCamera computes them."""
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
        pos = np.asarray(self.lookat, dtype=np.float64) - self.distance * forward
        return pos, forward, up, np.cross(forward, up)

    def project(self, points: np.ndarray, fovy_deg: float, width: int, height: int) -> np.ndarray:
        """Pixel (column, row) of world points (n, 3) in a width x height image; rows count down from the top."""
        pos, forward, up, right = self.axes()
        rel = np.atleast_2d(points) - pos
        depth = rel @ forward
        if np.any(depth <= 0):
            raise ValueError("a point lies behind the camera")
        t = math.tan(math.radians(fovy_deg) / 2)
        x = (rel @ right) / (depth * t * width / height)
        y = (rel @ up) / (depth * t)
        return np.stack([(x + 1) / 2 * width, (1 - y) / 2 * height], axis=1)


@dataclass(frozen=True)
class TrackingCamera:
    """MuJoCo's tracking camera on a body (it follows the body's position, not its heading)."""

    body: str
    distance: float
    azimuth_deg: float
    elevation_deg: float

    def mjv(self, model: mujoco.MjModel) -> mujoco.MjvCamera:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.body)
        if body < 0:
            raise HilmaUserError(f"video: no body {self.body!r} to track in the model")
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = body
        cam.distance, cam.azimuth, cam.elevation = self.distance, self.azimuth_deg, self.elevation_deg
        return cam


Camera = FixedCamera | TrackingCamera


def fit_camera(points: np.ndarray, *, azimuth_deg: float, elevation_deg: float, fovy_deg: float, width: int,
               height: int, fill: float = 0.9) -> FixedCamera:
    """The closest fixed camera, looking at the centre of the points' floor footprint from the given direction,
    that keeps every point (n, 3) within the central `fill` of the image in both directions."""
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    lookat = (float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2), 0.0)
    margin = np.array([width, height]) * (1 - fill) / 2

    def fits(d: float) -> bool:
        cam = FixedCamera(lookat, d, azimuth_deg, elevation_deg)
        try:
            px = cam.project(pts, fovy_deg, width, height)
        except ValueError:
            return False
        return bool(np.all(px >= margin) and np.all(px <= np.array([width, height]) - margin))

    near, far = 0.1, 1.0
    while not fits(far):
        near, far = far, far * 2
        if far > 1e4:
            raise ValueError("no camera distance frames these points")
    for _ in range(40):  # bisection: the smallest distance that frames every point
        mid = (near + far) / 2
        near, far = (near, mid) if fits(mid) else (mid, far)
    return FixedCamera(lookat, far, azimuth_deg, elevation_deg)
