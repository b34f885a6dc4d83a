"""StepOStone's stones: static box geoms of one `stones` body, placed per episode in each env's own model, and the
contact sensors that tell a foot on top of a stone from a leg that touches one (paper Sec. V-A4, VI-C)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hilma.spec.robot import RobotSpec
from hilma.spec.tasks.stepostone import StepOStoneTask

STONES_BODY = "stones"
ROBOT_STONE_SENSOR = "robot_stone"  # contacts between the robot's whole subtree and any stone: found
FOOT_STONE_SUFFIX = "_stone"  # per foot geom: found, normal of the nearest contact
PARKED_XY = (1.0e3, 1.0e3)  # stones not on the course wait here, far from everything
COURSE_BOUND_M = 2.0e3  # half size of a box around every stone, parked ones too
STONE_RGBA = (0.62, 0.45, 0.25, 1.0)
# [choice] A foot contact whose normal is within ~45 deg of vertical is the foot on the stone's top (stepping on
# it); anything flatter is the foot against a side, which counts as touching the stone.
TOP_NORMAL_Z = 0.7

_F = mujoco.mjtConDataField
REDUCE_MINDIST = 1  # a contact sensor's `reduce` attribute: keep the nearest contacts (MuJoCo XML reference)


def add_stones(spec: mujoco.MjSpec, num: int, robot: RobotSpec) -> None:
    """[choice] Stones are static geoms of one world-welded body, not light free bodies: 24 resting free boxes
    made a physics step ~7x dearer (BENCHMARKS.md, "StepOStone planners"), and one contact sensor per foot and one
    for the robot cover every stone. A light block tips out of the way when hit; a static one does not, so a hit
    stone is taken off the course instead (knock_down). Contacts are read at the end of each policy
    step (50 Hz), so a touch shorter than 20 ms can be missed; a foot on a stone stays there for its stance."""
    body = spec.worldbody.add_body(name=STONES_BODY)
    for k in range(num):
        body.add_geom(name=f"stone{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.1, 0.04],
                      pos=[*PARKED_XY, 0.04], rgba=list(STONE_RGBA), contype=1, conaffinity=1, condim=3)
    found_normal = (1 << int(_F.mjCONDATA_FOUND)) | (1 << int(_F.mjCONDATA_NORMAL))
    for foot in robot.foot_geom_names:
        spec.add_sensor(name=f"{foot}{FOOT_STONE_SUFFIX}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=foot, reftype=mujoco.mjtObj.mjOBJ_BODY,
                        refname=STONES_BODY, intprm=[found_normal, REDUCE_MINDIST, 1])
    spec.add_sensor(name=ROBOT_STONE_SENSOR, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_XBODY,
                    objname=robot.base_body, reftype=mujoco.mjtObj.mjOBJ_BODY, refname=STONES_BODY,
                    intprm=[1 << int(_F.mjCONDATA_FOUND), 0, 1])


def stone_geoms(model: mujoco.MjModel) -> np.ndarray:
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, STONES_BODY)
    return np.flatnonzero(model.geom_bodyid == body)


@dataclass(frozen=True)
class Stones:
    """One course: (K, 2) centres in the world, (K,) yaw, (K, 3) half sizes (half width along the course, half
    length across it, half height)."""

    centre_xy: np.ndarray
    yaw: np.ndarray
    half_size: np.ndarray


def draw_course(rng: np.random.Generator, task: StepOStoneTask, start_xy: np.ndarray, heading: float) -> Stones:
    """Stones one after another along the course from `start_xy` in direction `heading`: the first at
    first_stone_m, then gaps drawn from stone_spacing_m, each off the line by lateral_offset_m and turned by up to
    yaw_jitter_deg from lying across it; those beyond course_length_m are left out (parked)."""
    n = task.num_stones
    along = task.first_stone_m + np.concatenate([[0.0], np.cumsum(rng.uniform(*task.stone_spacing_m.as_tuple(), n - 1))])
    across = rng.uniform(*task.lateral_offset_m.as_tuple(), n)
    half = np.stack([rng.uniform(*task.stone_width_m.as_tuple(), n) / 2,
                     rng.uniform(*task.stone_length_m.as_tuple(), n) / 2,
                     rng.uniform(*task.stone_height_m.as_tuple(), n) / 2], axis=1)
    yaw = heading + np.radians(rng.uniform(-task.yaw_jitter_deg, task.yaw_jitter_deg, n))
    keep = along <= task.course_length_m
    c, s = math.cos(heading), math.sin(heading)
    xy = np.asarray(start_xy, dtype=float) + along[:, None] * [c, s] + across[:, None] * [-s, c]
    return Stones(centre_xy=xy[keep], yaw=yaw[keep], half_size=half[keep])


def place_stones(model: mujoco.MjModel, stones: Stones, knocked: np.ndarray | None = None) -> None:
    """Write a course into `model` (an env's own copy): pose and size of the first K stone geoms, the rest
    parked, and the `knocked` ones (K,) bool, knocked down already, gone (knock_down). Sizes change per episode,
    so each geom's bounding sphere and box follow."""
    geoms = stone_geoms(model)
    k = len(stones.yaw)
    if k > len(geoms):
        raise ValueError(f"a course of {k} stones in a scene with {len(geoms)}")
    model.geom_size[geoms[:k]] = stones.half_size
    model.geom_pos[geoms[:k], :2] = stones.centre_xy
    model.geom_pos[geoms[:k], 2] = stones.half_size[:, 2]
    half_yaw = stones.yaw / 2
    model.geom_quat[geoms[:k]] = np.stack([np.cos(half_yaw), 0 * half_yaw, 0 * half_yaw, np.sin(half_yaw)], axis=1)
    model.geom_pos[geoms[k:]] = [*PARKED_XY, 0.04]
    model.geom_rbound[geoms] = np.linalg.norm(model.geom_size[geoms], axis=1)
    model.geom_aabb[geoms, :3] = 0.0
    model.geom_aabb[geoms, 3:] = model.geom_size[geoms]
    # The body's bounding-volume tree was built at compile time around the parked stones, and MuJoCo's midphase
    # prunes with it: make every node cover the whole course, so each stone is tested by its own bounding sphere.
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, STONES_BODY)
    nodes = slice(model.body_bvhadr[body], model.body_bvhadr[body] + model.body_bvhnum[body])
    model.bvh_aabb[nodes] = [0.0, 0.0, 0.0, *[COURSE_BOUND_M] * 3]
    if knocked is not None:
        knock_down(model, np.flatnonzero(knocked))


def knock_down(model: mujoco.MjModel, stones: np.ndarray) -> None:
    """Take these stones (indices into the course) off the course in `model` (an env's own copy): parked, out of
    the physics and the depth image (StepOStoneTask.knock_down_hit_stones)."""
    model.geom_pos[stone_geoms(model)[stones]] = [*PARKED_XY, 0.04]


@dataclass(frozen=True)
class StoneContact:
    """Per env, at one instant: a foot on top of a stone (stepping), and any other robot-stone contact (a leg,
    calf, trunk, or a foot against a stone's side: touching)."""

    stepped: np.ndarray  # (N,) bool
    touched: np.ndarray  # (N,) bool


def stone_contact(foot_found: np.ndarray, foot_normal: np.ndarray, robot_found: np.ndarray) -> StoneContact:
    """foot_found (N, F) contacts per foot; foot_normal (N, F, 3) the nearest contact's normal; robot_found (N,)
    contacts of the whole robot. Contacts beyond the feet's are a leg or the trunk touching."""
    on_top = (foot_found > 0) & (np.abs(foot_normal[..., 2]) > TOP_NORMAL_Z)
    against_side = (foot_found > 0) & ~on_top
    others = robot_found > foot_found.sum(axis=1)
    return StoneContact(stepped=on_top.any(axis=1), touched=against_side.any(axis=1) | others)


def stone_contact_sensors(names: list[str], robot: RobotSpec) -> tuple[list[str], str]:
    """The foot sensors (in foot order) and the robot sensor of a scene built with add_stones."""
    feet = [f"{foot}{FOOT_STONE_SUFFIX}" for foot in robot.foot_geom_names]
    missing = [s for s in [*feet, ROBOT_STONE_SENSOR] if s not in names]
    if missing:
        raise ValueError(f"scene has no stone contact sensor(s) {missing}: build it with add_stones")
    return feet, ROBOT_STONE_SENSOR


# ---------------------------------------------------------------- Table II's per-stone counts


def far_faces(stones: Stones, start_xy: np.ndarray, heading: float) -> np.ndarray:
    """(K,) how far along the course (from `start_xy` in direction `heading`) each stone's far face lies: its
    centre plus its box's half extent along the course (a stone turned by yaw_jitter reaches further)."""
    e = np.array([math.cos(heading), math.sin(heading)])
    along = (stones.centre_xy - np.asarray(start_xy, dtype=float)) @ e
    rel = stones.yaw - heading
    return along + np.abs(np.cos(rel)) * stones.half_size[:, 0] + np.abs(np.sin(rel)) * stones.half_size[:, 1]


def passed_now(hind_feet_along: np.ndarray, far_face: np.ndarray) -> np.ndarray:
    """(N, K) the stones whose far face both hind feet are beyond now: hind_feet_along (N,) is the hind foot
    least far along the course, far_face (N, K) the stones' (inf: not on the course). A stone passed once stays
    passed (the caller ORs over the trial)."""
    return hind_feet_along[:, None] > far_face


def stones_in_contact(data: mujoco.MjData, stone_of_geom: np.ndarray) -> np.ndarray:
    """The stones (indices into the course) any contact in `data` involves; stones are static, so a contact with
    one is the robot's. stone_of_geom: (ngeom,) the stone index of each geom, -1 for the others."""
    if data.ncon == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = stone_of_geom[data.contact.geom[:data.ncon]]
    return np.unique(pairs[pairs >= 0])


def nearest_stone(points_xy: np.ndarray, stones: Stones) -> np.ndarray:
    """[choice] (1,) the stone whose footprint is nearest any of `points_xy` (P, 2) (the feet), none on an empty
    course: a contact the sensors saw (one physics step older than the state) that the current state no longer
    has belongs to the stone beside the legs."""
    if not len(stones.yaw):
        return np.zeros(0, dtype=np.int64)
    rel = points_xy[:, None, :] - stones.centre_xy[None]  # (P, K, 2)
    c, s = np.cos(stones.yaw), np.sin(stones.yaw)
    local = np.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], axis=-1)
    outside = np.maximum(np.abs(local) - stones.half_size[None, :, :2], 0.0)
    return np.array([int(np.argmin(np.linalg.norm(outside, axis=-1).min(axis=0)))])
