"""Egocentric depth images by ray casting: one `mujoco.mj_multiRay` call per image, robot geoms left out."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hilma.spec.sensors import DepthCameraSpec

NUM_GEOM_GROUPS = 6  # mjNGROUP


def pinhole_directions(width: int, height: int, fovx_deg: float, fovy_deg: float) -> np.ndarray:
    """(H*W, 3) ray vectors (u, v, -1) in the camera frame (looks along -Z, +X right, +Y up), row-major with
    row 0 at the top: the distance along each is the planar z-depth."""
    tx, ty = math.tan(math.radians(fovx_deg) / 2), math.tan(math.radians(fovy_deg) / 2)
    u = (2 * (np.arange(width) + 0.5) / width - 1) * tx
    v = (1 - 2 * (np.arange(height) + 0.5) / height) * ty
    uu, vv = np.meshgrid(u, v)  # (H, W): uu varies along a row, vv down the image
    return np.stack([uu.ravel(), vv.ravel(), -np.ones(uu.size)], axis=1)


def camera_in_body(pitch_down_deg: float) -> np.ndarray:
    """(3,3) the camera frame's axes (columns) in a body frame with x forward, y left, z up: looking along +x
    (camera -Z), right = -y, up = +z, then pitched down about the body's y axis."""
    forward_looking = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    p = math.radians(pitch_down_deg)
    pitch = np.array([[math.cos(p), 0.0, math.sin(p)], [0.0, 1.0, 0.0], [-math.sin(p), 0.0, math.cos(p)]])
    return pitch @ forward_looking


def _subtree_bodies(model: mujoco.MjModel, root: int) -> set[int]:
    return {b for b in range(model.nbody) if _ancestor(model, b, root)}


def _ancestor(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body != root and body != 0:
        body = int(model.body_parentid[body])
    return body == root


def visible_groups(model: mujoco.MjModel, robot_root: int) -> np.ndarray:
    """The geom groups the camera sees: every group holding no geom of the robot's subtree. A group with both
    robot and world geoms would let the camera see its own legs, so it is an error (name the geoms)."""
    robot = _subtree_bodies(model, robot_root)
    robot_groups = {int(model.geom_group[g]) for g in range(model.ngeom) if model.geom_bodyid[g] in robot}
    shared = [g for g in range(model.ngeom) if model.geom_bodyid[g] not in robot
              and int(model.geom_group[g]) in robot_groups]
    if shared:
        names = ", ".join(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}" for g in shared[:3])
        raise ValueError(f"depth camera: geom(s) {names} share a geom group with the robot's geoms "
                         f"(groups {sorted(robot_groups)}); put world geoms in another group")
    return np.array([0 if g in robot_groups else 1 for g in range(NUM_GEOM_GROUPS)], dtype=np.uint8)


class DepthCamera:
    """A DepthCameraSpec on `body` of `model`: `image(data)` is one (H, W) normalised depth image of the
    state in `data` (whose kinematics must be current: mj_kinematics or mj_forward after setting qpos)."""

    def __init__(self, model: mujoco.MjModel, spec: DepthCameraSpec, body: str = "trunk"):
        self.model, self.spec = model, spec
        self.body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if self.body < 0:
            raise ValueError(f"depth camera: no body named {body!r} in the model")
        self.groups = visible_groups(model, int(model.body_rootid[self.body]))
        self.rays_cam = pinhole_directions(spec.width, spec.height, spec.fovx_deg, spec.fovy_deg)
        self.cam_in_body = camera_in_body(spec.pitch_down_deg)
        self.mount = np.asarray(spec.mount_pos_m, dtype=float)
        n = self.rays_cam.shape[0]
        self._geomid = np.zeros(n, dtype=np.int32)
        self._dist = np.zeros(n, dtype=np.float64)

    def pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(origin (3,), rotation (3,3)) of the camera in the world."""
        body_rot = data.xmat[self.body].reshape(3, 3)
        return data.xpos[self.body] + body_rot @ self.mount, body_rot @ self.cam_in_body

    def metric(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W) planar depth in metres, unclipped; rays that hit nothing within far_m read inf."""
        origin, rot = self.pose(data)
        vec = np.ascontiguousarray((self.rays_cam @ rot.T).ravel())
        mujoco.mj_multiRay(self.model, data, origin, vec, self.groups, 1, -1, self._geomid, self._dist, None,
                           self.rays_cam.shape[0], self.spec.far_m * float(np.linalg.norm(self.rays_cam, axis=1).max()))
        depth = np.where(self._geomid >= 0, self._dist, np.inf)
        return depth.reshape(self.spec.height, self.spec.width)

    def image(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> np.ndarray:
        """(H, W) float32 depth clipped to [near, far] and scaled to [0, 1], with the spec's sensor noise and
        missing pixels drawn from `rng` (required when the spec has any)."""
        return self.normalise(self.metric(data), rng)

    def normalise(self, depth: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        s = self.spec
        depth = np.minimum(depth, s.far_m)
        if s.noise_std_m > 0 or s.missing_prob > 0:
            if rng is None:
                raise ValueError("depth camera: a noisy camera needs an rng")
            depth = depth + rng.normal(0.0, 1.0, depth.shape) * s.noise_std_m * depth ** 2
            depth = np.where(rng.random(depth.shape) < s.missing_prob, 0.0, depth)
        return ((np.clip(depth, s.near_m, s.far_m) - s.near_m) / (s.far_m - s.near_m)).astype(np.float32)
