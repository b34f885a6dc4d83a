"""The robot inside a compiled MuJoCo model: where its MJCF is, index arrays for its joints/feet, home pose."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hilma.errors import HilmaUserError
from hilma.spec.robot import RobotSpec

ASSETS_DIR = Path(__file__).resolve().parent / "assets"
BUNDLED_GO1_MJCF = ASSETS_DIR / "go1" / "go1.xml"


class RobotMjcfNotFoundError(FileNotFoundError, HilmaUserError):
    """robot.mjcf names a file that does not exist."""

    def __init__(self, path: Path | str):
        msg = "robot MJCF not found (robot.mjcf; leave it unset for the bundled Go1)"
        FileNotFoundError.__init__(self, 2, msg, str(path))
        self.lines = [f"{path}: {msg}"]

    def __str__(self) -> str:
        return self.lines[0]


class RobotModelError(HilmaUserError):
    """The MJCF lacks a joint, site, geom, body or actuator that the RobotSpec names, or they do not fit together."""


def robot_mjcf_path(robot: RobotSpec) -> Path:
    """The MJCF file of `robot`: the bundled Go1 when robot.mjcf is None, else that path (must exist)."""
    if robot.mjcf is None:
        return BUNDLED_GO1_MJCF
    path = Path(robot.mjcf).expanduser()
    if not path.is_file():
        raise RobotMjcfNotFoundError(path)
    return path


def actuator_name(joint_name: str) -> str:
    """Name of the position actuator the scene builder adds for a joint: FL_hip_joint -> FL_hip_motor."""
    return joint_name.removesuffix("_joint") + "_motor"


@dataclass(frozen=True)
class RobotIndex:
    """Integer indices of the robot's parts in one compiled model (all arrays in RobotSpec order)."""

    base_body: int
    root_qpos: np.ndarray  # (7,) qpos addresses of the free joint: x y z qw qx qy qz
    root_dof: np.ndarray  # (6,) dof addresses: world linear velocity, body-frame angular velocity
    joint_ids: np.ndarray  # (nj,)
    joint_qpos: np.ndarray  # (nj,) qpos address of each joint
    joint_dof: np.ndarray  # (nj,) dof address of each joint
    joint_range: np.ndarray  # (nj, 2) rad
    actuator_ids: np.ndarray  # (nj,) -1 where the joint has no actuator (bare robot MJCF)
    foot_sites: np.ndarray  # (nlegs,)
    foot_geoms: np.ndarray  # (nlegs,) -1 where absent
    robot_geoms: np.ndarray  # every geom on the robot's bodies


def _id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    return mujoco.mj_name2id(model, obj, name)


def joint_actuators(model: mujoco.MjModel, joint_ids: np.ndarray) -> list[list[int]]:
    """For each joint id, the ids of the actuators whose transmission is that joint."""
    on_joint = np.flatnonzero(model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT)
    return [[int(a) for a in on_joint if model.actuator_trnid[a, 0] == j] for j in joint_ids]


def actuator_ids(model: mujoco.MjModel, robot: RobotSpec, joint_ids: np.ndarray) -> np.ndarray:
    """(nj,) the actuator of each joint: robot.actuator_names if given, else the one actuator on that joint
    (-1 where there is none, or more than one)."""
    if robot.actuator_names is not None:
        return np.array([_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in robot.actuator_names], dtype=np.int64)
    return np.array([a[0] if len(a) == 1 else -1 for a in joint_actuators(model, joint_ids)], dtype=np.int64)


def robot_index(model: mujoco.MjModel, robot: RobotSpec) -> RobotIndex:
    """Look the RobotSpec's names up in `model`; RobotModelError lists every name that is missing."""
    missing: list[str] = []
    base = _id(model, mujoco.mjtObj.mjOBJ_BODY, robot.base_body)
    if base < 0:
        missing.append(f"body '{robot.base_body}'")
    jids = np.array([_id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot.joint_names], dtype=np.int64)
    missing += [f"joint '{n}'" for n, j in zip(robot.joint_names, jids) if j < 0]
    sites = robot.foot_site_names
    sids = np.array([_id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in sites], dtype=np.int64)
    missing += [f"site '{n}'" for n, s in zip(sites, sids) if s < 0]
    root_jnt = -1
    if base >= 0:
        root_jnt = int(model.body_jntadr[base])
        if root_jnt < 0 or model.jnt_type[root_jnt] != mujoco.mjtJoint.mjJNT_FREE:
            missing.append(f"free joint on body '{robot.base_body}'")
    if missing:
        raise RobotModelError(f"robot model lacks {', '.join(missing)}")
    qadr = int(model.jnt_qposadr[root_jnt])
    dadr = int(model.jnt_dofadr[root_jnt])
    aids = actuator_ids(model, robot, jids)
    gids = np.array([_id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in robot.foot_geom_names])
    # bodies of the robot = the base body's subtree
    in_robot = np.zeros(model.nbody, dtype=bool)
    for b in range(model.nbody):
        p = b
        while p > 0 and p != base:
            p = int(model.body_parentid[p])
        in_robot[b] = p == base
    robot_geoms = np.flatnonzero(in_robot[model.geom_bodyid])
    return RobotIndex(
        base_body=base,
        root_qpos=np.arange(qadr, qadr + 7),
        root_dof=np.arange(dadr, dadr + 6),
        joint_ids=jids,
        joint_qpos=model.jnt_qposadr[jids].astype(np.int64),
        joint_dof=model.jnt_dofadr[jids].astype(np.int64),
        joint_range=model.jnt_range[jids].copy(),
        actuator_ids=aids.astype(np.int64),
        foot_sites=sids,
        foot_geoms=gids.astype(np.int64),
        robot_geoms=robot_geoms,
    )


def stance_targets(model: mujoco.MjModel, robot: RobotSpec, index: RobotIndex | None = None) -> np.ndarray:
    """(nj,) PD targets that hold the default pose with the weight shared by the feet.

    Plain PD on default_joint_pos_rad sags (Go1, kp 30: the knees give ~0.15-0.3 rad and the trunk
    settles near 0.235 m instead of 0.285 m). Adding tau/kp, where tau = -J_foot^T (0, 0, m g / nlegs)
    is the static joint torque of a level stance, removes most of that sag.
    """
    idx = index or robot_index(model, robot)
    d = mujoco.MjData(model)
    d.qpos[:] = home_qpos(model, robot, idx)
    d.qpos[idx.root_qpos[2]] = robot.nominal_base_height_m
    mujoco.mj_kinematics(model, d)
    mujoco.mj_comPos(model, d)
    robot_mass = float(model.body_subtreemass[idx.base_body])
    weight = robot_mass * float(np.linalg.norm(model.opt.gravity)) / len(idx.foot_sites)
    jac = np.zeros((3, model.nv))
    tau = np.zeros(model.nv)
    for sid in idx.foot_sites:
        mujoco.mj_jacSite(model, d, jac, None, int(sid))
        tau -= jac.T @ np.array([0.0, 0.0, weight])
    return np.asarray(robot.default_joint_pos_rad) + tau[idx.joint_dof] / robot.kp_nm_per_rad


def home_qpos(model: mujoco.MjModel, robot: RobotSpec, index: RobotIndex | None = None) -> np.ndarray:
    """(nq,) qpos: model.qpos0 with the trunk upright at base_init_height_m and joints at the default pose."""
    idx = index or robot_index(model, robot)
    q = model.qpos0.copy()
    q[idx.root_qpos] = (0.0, 0.0, robot.base_init_height_m, 1.0, 0.0, 0.0, 0.0)
    q[idx.joint_qpos] = robot.default_joint_pos_rad
    return q
