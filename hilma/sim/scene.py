"""Compose a MuJoCo scene with mujoco.MjSpec: robot MJCF + floor + PD position actuators + sensors + objects."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from hilma.sim.robot import (
    RobotModelError,
    actuator_name,
    foot_geom_name,
    home_qpos,
    robot_mjcf_path,
)
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec

FLOOR_GEOM = "floor"
HOME_KEY = "home"
TRUNK_TOUCH_SITE = "trunk_touch"

_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
_SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG, "pgs": mujoco.mjtSolver.mjSOL_PGS}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
_SHAPES = {
    "box": (mujoco.mjtGeom.mjGEOM_BOX, 3),
    "sphere": (mujoco.mjtGeom.mjGEOM_SPHERE, 1),
    "cylinder": (mujoco.mjtGeom.mjGEOM_CYLINDER, 2),
    "chamfered_box": (mujoco.mjtGeom.mjGEOM_MESH, 3),
}


@dataclass(frozen=True)
class SceneObject:
    """A rigid object in the scene: a load box, a ball, a fixed stepping stone.

    size is MuJoCo's half-size convention: box (hx, hy, hz), sphere (r,), cylinder (r, half-height).
    free=True gives the body a free joint named `<name>_root` (7 qpos, 6 dof appended after the robot's);
    free=False makes it static. The geom is `<name>_geom`; it collides with the robot and the floor.
    """

    name: str
    shape: Literal["box", "sphere", "cylinder", "chamfered_box"]
    size: tuple[float, ...]
    mass: float = 1.0
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    friction: float | tuple[float, float, float] = 0.8
    rgba: tuple[float, float, float, float] = (0.6, 0.5, 0.3, 1.0)
    free: bool = True
    condim: int = 3
    chamfer_m: float = 0.03  # chamfered_box only: how much of each edge is bevelled away

    def __post_init__(self):
        if self.shape not in _SHAPES:
            raise ValueError(f"SceneObject {self.name!r}: shape must be box, sphere or cylinder, got {self.shape!r}")
        n = _SHAPES[self.shape][1]
        if len(self.size) != n or any(s <= 0 for s in self.size):
            raise ValueError(f"SceneObject {self.name!r}: a {self.shape} needs {n} positive half-size(s), got {self.size}")
        if self.free and self.mass <= 0:
            raise ValueError(f"SceneObject {self.name!r}: a free object needs mass > 0")


def sensor_names(robot: RobotSpec) -> list[str]:
    """Names of the sensors build_scene adds, in sensordata order (39 values for the Go1):

    <foot>_pos (3, world framepos of each foot site) x4, <foot>_vel (3, world framelinvel) x4,
    <foot>_touch (1, normal contact force in the foot site sphere, N) x4, trunk_touch (1, same for a box
    site 1 cm around the trunk geom), trunk_quat (4, wxyz of the base body frame), imu_gyro (3, local
    angular velocity), imu_vel (3, velocimeter: local linear velocity at the imu site).
    """
    names = [f"{s}_pos" for s in robot.foot_sites]
    names += [f"{s}_vel" for s in robot.foot_sites]
    names += [f"{s}_touch" for s in robot.foot_sites]
    return names + ["trunk_touch", "trunk_quat", "imu_gyro", "imu_vel"]


def _friction3(f: float | Sequence[float]) -> list[float]:
    if isinstance(f, (int, float)):
        return [float(f), 0.005, 0.0001]
    return [float(x) for x in f]


def _add_sensors(spec: mujoco.MjSpec, robot: RobotSpec) -> None:
    S, O = mujoco.mjtSensor, mujoco.mjtObj
    site = O.mjOBJ_SITE
    for s in robot.foot_sites:  # world-frame foot position / linear velocity
        spec.add_sensor(name=f"{s}_pos", type=S.mjSENS_FRAMEPOS, objtype=site, objname=s)
    for s in robot.foot_sites:
        spec.add_sensor(name=f"{s}_vel", type=S.mjSENS_FRAMELINVEL, objtype=site, objname=s)
    for s in robot.foot_sites:  # sum of normal contact force inside the foot site sphere
        spec.add_sensor(name=f"{s}_touch", type=S.mjSENS_TOUCH, objtype=site, objname=s)
    spec.add_sensor(name="trunk_touch", type=S.mjSENS_TOUCH, objtype=site, objname=TRUNK_TOUCH_SITE)
    spec.add_sensor(name="trunk_quat", type=S.mjSENS_FRAMEQUAT, objtype=O.mjOBJ_XBODY, objname=robot.base_body)
    spec.add_sensor(name="imu_gyro", type=S.mjSENS_GYRO, objtype=site, objname="imu")
    spec.add_sensor(name="imu_vel", type=S.mjSENS_VELOCIMETER, objtype=site, objname="imu")


def chamfered_box_vertices(half: Sequence[float], chamfer: float) -> np.ndarray:
    """Vertices of a box with every corner cut (MuJoCo takes their convex hull): 24 points."""
    hx, hy, hz = half
    c = min(chamfer, 0.9 * min(half))
    verts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                corner = np.array([sx * hx, sy * hy, sz * hz])
                for axis in range(3):
                    v = corner.copy()
                    v[axis] -= np.sign(corner[axis]) * c
                    verts.append(v)
    return np.asarray(verts)


def _add_object(spec: mujoco.MjSpec, obj: SceneObject) -> None:
    body = spec.worldbody.add_body(name=obj.name, pos=list(obj.pos), quat=list(obj.quat))
    if obj.free:
        body.add_freejoint(name=f"{obj.name}_root")
    gtype, _ = _SHAPES[obj.shape]
    mesh = {}
    if obj.shape == "chamfered_box":
        spec.add_mesh(name=f"{obj.name}_mesh", uservert=chamfered_box_vertices(obj.size, obj.chamfer_m).ravel().tolist())
        mesh = {"meshname": f"{obj.name}_mesh"}
    geom = body.add_geom(
        name=f"{obj.name}_geom",
        type=gtype,
        **mesh,
        size=list(obj.size) + [0.0] * (3 - len(obj.size)),
        rgba=list(obj.rgba),
        friction=_friction3(obj.friction),
        condim=obj.condim,
        contype=1,
        conaffinity=1,
    )
    if obj.free:
        geom.mass = obj.mass  # inertia follows from the shape, uniform density


def build_scene_spec(robot: RobotSpec, sim: SimSpec, objects: Sequence[SceneObject] = (),
                     actuation: Literal["position", "motor"] = "position") -> mujoco.MjSpec:
    """The scene as an editable MjSpec (later tasks may add terrain before compiling); no home key yet."""
    spec = mujoco.MjSpec.from_file(str(robot_mjcf_path(robot)))
    spec.modelname = f"{robot.name}_scene"

    opt = spec.option
    opt.timestep = sim.timestep_s
    opt.integrator = _INTEGRATORS[sim.integrator]
    opt.solver = _SOLVERS[sim.solver]
    opt.cone = _CONES[sim.cone]
    opt.impratio = sim.impratio
    opt.iterations = sim.iterations
    opt.ls_iterations = sim.ls_iterations

    world = spec.worldbody
    world.add_light(name="sun", pos=[0, 0, 3], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    # condim 1 on the floor: contact condim is the max of the pair, so the other geom decides
    # (feet: sim.foot_condim). Friction is also the max of the pair.
    world.add_geom(
        name=FLOOR_GEOM,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        friction=_friction3(sim.floor_friction),
        condim=1,
        contype=1,
        conaffinity=1,
        rgba=[0.5, 0.55, 0.6, 1],
    )

    missing = []
    base = spec.body(robot.base_body)
    if base is None:
        raise RobotModelError(f"{robot_mjcf_path(robot)}: no body '{robot.base_body}'")
    base.pos = [0.0, 0.0, robot.base_init_height_m]  # qpos0 of the free joint = home base pose
    for s in robot.foot_sites:
        geom, site = spec.geom(foot_geom_name(s)), spec.site(s)
        if geom is None:
            missing.append(f"geom '{foot_geom_name(s)}'")
        else:
            geom.condim = sim.foot_condim
        if site is None:
            missing.append(f"site '{s}'")
        else:  # the touch sensor reads contacts inside the site volume: make it enclose the foot
            site.type = mujoco.mjtGeom.mjGEOM_SPHERE
            site.size = [max(float(site.size[0]), 1.25 * robot.foot_radius_m), 0, 0]
    if spec.site("imu") is None:
        missing.append("site 'imu'")
    trunk_geom = spec.geom(f"{robot.base_body}_geom")
    if trunk_geom is None or trunk_geom.type != mujoco.mjtGeom.mjGEOM_BOX:
        missing.append(f"box geom '{robot.base_body}_geom'")
    joint_ranges = []
    for jn in robot.joint_names:
        j = spec.joint(jn)
        if j is None:
            missing.append(f"joint '{jn}'")
        else:
            joint_ranges.append([float(j.range[0]), float(j.range[1])])
    if missing:
        raise RobotModelError(f"{robot_mjcf_path(robot)}: robot MJCF lacks {', '.join(missing)}")
    base.add_site(
        name=TRUNK_TOUCH_SITE,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=list(trunk_geom.pos),
        quat=list(trunk_geom.quat),
        size=[float(x) + 0.01 for x in trunk_geom.size],
        group=4,
    )

    # PD at the physics rate inside MuJoCo: force = kp (ctrl - q) - kv qdot, clipped to the torque limit.
    for jn, rng, tau in zip(robot.joint_names, joint_ranges, robot.torque_limit_nm):
        act = spec.add_actuator(name=actuator_name(jn), trntype=mujoco.mjtTrn.mjTRN_JOINT, target=jn)
        if actuation == "motor":  # torque control: the caller runs PD itself (hilma.sim.explicit_pd)
            act.set_to_motor()
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [-tau, tau]
        else:
            act.set_to_position(kp=robot.kp_nm_per_rad, kv=robot.kd_nms_per_rad)
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = rng
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-tau, tau]

    _add_sensors(spec, robot)
    for obj in objects:
        _add_object(spec, obj)
    return spec


def build_scene(robot: RobotSpec, sim: SimSpec, objects: Sequence[SceneObject] = (),
                actuation: Literal["position", "motor"] = "position") -> mujoco.MjModel:
    """Compile robot + floor + actuators + sensors + objects; keyframe 'home' = robot.home pose."""
    spec = build_scene_spec(robot, sim, objects, actuation)
    model = spec.compile()
    spec.add_key(name=HOME_KEY, qpos=home_qpos(model, robot).tolist())
    return spec.compile()


def sensor_slices(model: mujoco.MjModel) -> dict[str, slice]:
    """name -> slice of sensordata for every named sensor in `model`."""
    out = {}
    for i in range(model.nsensor):
        adr, dim = int(model.sensor_adr[i]), int(model.sensor_dim[i])
        out[model.sensor(i).name] = slice(adr, adr + dim)
    return out


def home_state(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) of the 'home' keyframe."""
    k = model.key(HOME_KEY)
    return k.qpos.copy(), k.qvel.copy()
