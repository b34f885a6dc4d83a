"""Compose a MuJoCo scene with mujoco.MjSpec: robot MJCF + floor + PD position actuators + sensors + objects."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Callable, Literal

import mujoco
import numpy as np

from hilma.sim.robot import (
    RobotModelError,
    actuator_ids,
    actuator_name,
    home_qpos,
    joint_actuators,
    robot_mjcf_path,
)
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec

FLOOR_GEOM = "floor"
HOME_KEY = "home"
TRUNK_TOUCH_SITE = "trunk_touch"
TRUNK_TOUCH_MARGIN_M = 0.01  # the trunk touch site is this much larger than the trunk geoms on every side
LEG_CONTACT_SUFFIX = "_floor_contact"  # build_scene(leg_floor_contacts=True): one contact sensor per leg geom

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
    solref: tuple[float, float] | None = None  # contact (time constant s, damping ratio); None = MuJoCo's
    # The sliding friction of its contacts with the floor, set by an explicit contact pair (MuJoCo otherwise takes
    # the larger of the two geoms' frictions, so an object cannot be more slippery than the floor); None = that rule.
    floor_friction: float | None = None

    def __post_init__(self):
        if self.shape not in _SHAPES:
            raise ValueError(f"SceneObject {self.name!r}: shape must be box, sphere or cylinder, got {self.shape!r}")
        n = _SHAPES[self.shape][1]
        if len(self.size) != n or any(s <= 0 for s in self.size):
            raise ValueError(f"SceneObject {self.name!r}: a {self.shape} needs {n} positive half-size(s), got {self.size}")
        if self.free and self.mass <= 0:
            raise ValueError(f"SceneObject {self.name!r}: a free object needs mass > 0")


def sensor_names(robot: RobotSpec) -> list[str]:
    """Names of the sensors build_scene adds, in sensordata order (39 values for the Go1); they are the
    scene's only sensors (a model's own are dropped):

    <foot>_pos (3, world framepos of each foot site) x4, <foot>_vel (3, world framelinvel) x4,
    <foot>_touch (1, normal contact force in the foot site sphere, N) x4, trunk_touch (1, same for a box
    site 1 cm around the trunk geoms), trunk_quat (4, wxyz of the base body frame), imu_gyro (3, local
    angular velocity), imu_vel (3, velocimeter: local linear velocity at the imu site).
    """
    feet = robot.foot_site_names
    names = [f"{s}_pos" for s in feet]
    names += [f"{s}_vel" for s in feet]
    names += [f"{s}_touch" for s in feet]
    return names + ["trunk_touch", "trunk_quat", "imu_gyro", "imu_vel"]


def _friction3(f: float | Sequence[float]) -> list[float]:
    if isinstance(f, (int, float)):
        return [float(f), 0.005, 0.0001]
    return [float(x) for x in f]


def _add_sensors(spec: mujoco.MjSpec, robot: RobotSpec) -> None:
    S, O = mujoco.mjtSensor, mujoco.mjtObj
    site = O.mjOBJ_SITE
    feet = robot.foot_site_names
    for s in feet:  # world-frame foot position / linear velocity
        spec.add_sensor(name=f"{s}_pos", type=S.mjSENS_FRAMEPOS, objtype=site, objname=s)
    for s in feet:
        spec.add_sensor(name=f"{s}_vel", type=S.mjSENS_FRAMELINVEL, objtype=site, objname=s)
    for s in feet:  # sum of normal contact force inside the foot site sphere
        spec.add_sensor(name=f"{s}_touch", type=S.mjSENS_TOUCH, objtype=site, objname=s)
    spec.add_sensor(name="trunk_touch", type=S.mjSENS_TOUCH, objtype=site, objname=TRUNK_TOUCH_SITE)
    spec.add_sensor(name="trunk_quat", type=S.mjSENS_FRAMEQUAT, objtype=O.mjOBJ_XBODY, objname=robot.base_body)
    spec.add_sensor(name="imu_gyro", type=S.mjSENS_GYRO, objtype=site, objname=robot.imu_site)
    spec.add_sensor(name="imu_vel", type=S.mjSENS_VELOCIMETER, objtype=site, objname=robot.imu_site)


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


def _add_floor_pair(spec: mujoco.MjSpec, obj: SceneObject) -> None:
    """The object-floor contact as an explicit pair (MuJoCo then drops the dynamic one for these two geoms): the
    object's floor_friction sliding, everything else as MuJoCo would mix the two geoms for a dynamic contact (the
    larger condim, torsional and rolling friction, margin and gap; solref and solimp weighted by solmix, a direct
    solref the smaller of the two)."""
    a, b = spec.geom(FLOOR_GEOM), spec.geom(f"{obj.name}_geom")
    wa, wb = float(a.solmix), float(b.solmix)
    mix = 0.5 if wa + wb < mujoco.mjMINVAL else wa / (wa + wb)
    ra, rb = np.asarray(a.solref, float), np.asarray(b.solref, float)
    solref = mix * ra + (1 - mix) * rb if ra[0] > 0 and rb[0] > 0 else np.minimum(ra, rb)
    solimp = mix * np.asarray(a.solimp, float) + (1 - mix) * np.asarray(b.solimp, float)
    fa, fb = np.asarray(a.friction, float), np.asarray(b.friction, float)
    spin, roll = max(fa[1], fb[1]), max(fa[2], fb[2])
    spec.add_pair(name=f"{obj.name}_floor", geomname1=FLOOR_GEOM, geomname2=b.name, condim=max(a.condim, b.condim),
                  friction=[obj.floor_friction, obj.floor_friction, spin, roll, roll], solref=solref.tolist(),
                  solimp=solimp.tolist(), margin=max(a.margin, b.margin), gap=max(a.gap, b.gap))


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
    if obj.solref is not None:
        geom.solref = list(obj.solref)
    if obj.floor_friction is not None:
        _add_floor_pair(spec, obj)
    if obj.free:
        geom.mass = obj.mass  # inertia follows from the shape, uniform density


def _box_around(probe: mujoco.MjModel, geoms: Sequence[int]) -> tuple[list[float], list[float], list[float]]:
    """(pos, quat, half-size), in the geoms' body frame, of a box TRUNK_TOUCH_MARGIN_M larger on every side than the
    bounding box of `geoms` (all on one body): in the geom's own frame for one geom, in the body frame for several."""
    if len(geoms) == 1:
        g = geoms[0]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, probe.geom_quat[g])
        # the bounding box's centre is the geom's origin except for meshes
        pos, quat = probe.geom_pos[g] + rot.reshape(3, 3) @ probe.geom_aabb[g, :3], probe.geom_quat[g]
        half = probe.geom_aabb[g, 3:]
    else:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        corners = []
        for g in geoms:
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, probe.geom_quat[g])
            local = probe.geom_aabb[g, :3] + signs * probe.geom_aabb[g, 3:]
            corners.append(local @ rot.reshape(3, 3).T + probe.geom_pos[g])
        lo, hi = np.concatenate(corners).min(axis=0), np.concatenate(corners).max(axis=0)
        pos, quat, half = (lo + hi) / 2, np.array([1.0, 0.0, 0.0, 0.0]), (hi - lo) / 2
    return [float(x) for x in pos], [float(x) for x in quat], [float(x) + TRUNK_TOUCH_MARGIN_M for x in half]


def _trunk_geoms(probe: mujoco.MjModel, robot: RobotSpec, base: int) -> list[int]:
    """Ids of the trunk geoms: the named ones, or every collision geom of the base body."""
    if robot.trunk_geom_names:
        return [probe.geom(n).id for n in robot.trunk_geom_names]
    on_base = np.flatnonzero(probe.geom_bodyid == base)
    return [int(g) for g in on_base if probe.geom_contype[g] or probe.geom_conaffinity[g]]


def _model_actuator_problems(probe: mujoco.MjModel, robot: RobotSpec, actuation: str) -> list[str]:
    """What stops the model's own actuators from being driven by hilma as they are (actuators: model)."""
    jids = np.array([probe.joint(n).id for n in robot.joint_names])
    aids = actuator_ids(probe, robot, jids)
    if robot.actuator_names is not None:
        bad = [f"'{n}'" for n, a in zip(robot.actuator_names, aids) if a < 0]
        if bad:
            return [f"actuator {', '.join(bad)} (robot.actuator_names)"]
    else:
        bad = [f"'{n}' ({len(a)})" for n, a in zip(robot.joint_names, joint_actuators(probe, jids)) if len(a) != 1]
        if bad:
            return [f"exactly one actuator on joint {', '.join(bad)} (or name them in robot.actuator_names)"]
    problems = []
    nj = len(robot.joint_names)
    if probe.nu != nj or list(aids) != list(range(nj)):
        names = [probe.actuator(i).name or f"#{i}" for i in range(probe.nu)]
        problems.append(f"its actuators {names} to be the joints' {nj}, in joint_names order (hilma writes ctrl "
                        "column i for joint i)")
    for a, j in zip(aids, jids):
        if probe.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or probe.actuator_trnid[a, 0] != j:
            problems.append(f"actuator '{probe.actuator(a).name}' to drive joint '{probe.joint(j).name}'")
    gain, bias = probe.actuator_gainprm[aids], probe.actuator_biasprm[aids]
    plain = ((probe.actuator_dyntype[aids] == mujoco.mjtDyn.mjDYN_NONE).all()
             and (probe.actuator_gaintype[aids] == mujoco.mjtGain.mjGAIN_FIXED).all()
             and (probe.actuator_gear[aids, 0] == 1.0).all())
    if actuation == "motor":
        if not (plain and (probe.actuator_biastype[aids] == mujoco.mjtBias.mjBIAS_NONE).all()
                and np.all(gain[:, 0] == 1.0)):
            problems.append("torque motors (gain 1, gear 1, no bias), since this env runs PD itself (explicit PD); "
                            "or set robot.actuators: replace")
    else:
        servo = plain and (probe.actuator_biastype[aids] == mujoco.mjtBias.mjBIAS_AFFINE).all() and np.all(
            (bias[:, 0] == 0.0) & (bias[:, 1] == -gain[:, 0]))
        if not servo:
            problems.append("position servos (kp (ctrl - q) - kv qdot, gear 1), since this env sends joint targets "
                            "as ctrl; or set robot.actuators: replace")
        elif not np.allclose(gain[:, 0], robot.kp_nm_per_rad):
            problems.append(f"position servos with kp = robot.kp_nm_per_rad ({robot.kp_nm_per_rad:g}); they have kp "
                            f"{sorted(set(gain[:, 0].round(6).tolist()))} (set kp_nm_per_rad to theirs: the stance "
                            "offset and the torque estimate use it)")
    return problems


def _add_leg_floor_contacts(spec: mujoco.MjSpec, probe: mujoco.MjModel, robot: RobotSpec) -> None:
    """A contact sensor (data 'found': the number of contacts, at most 1) between the floor and each named
    collision geom of every leg's thigh and calf, i.e. the foot geom's body and its parent, the foot geom left out:
    legged_gym's `collision` term (thigh/calf on the ground). Named `<geom>_floor_contact`."""
    feet = {probe.geom(g).id for g in robot.foot_geom_names}
    for g in sorted(feet):
        calf = int(probe.geom_bodyid[g])
        for body in (int(probe.body_parentid[calf]), calf):
            for geom in np.flatnonzero(probe.geom_bodyid == body):
                name = probe.geom(int(geom)).name
                if int(geom) in feet or not name or not (probe.geom_contype[geom] or probe.geom_conaffinity[geom]):
                    continue
                spec.add_sensor(name=f"{name}{LEG_CONTACT_SUFFIX}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                                objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=name, reftype=mujoco.mjtObj.mjOBJ_GEOM,
                                refname=FLOOR_GEOM, intprm=[1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND), 0, 1])


def build_scene_spec(robot: RobotSpec, sim: SimSpec, objects: Sequence[SceneObject] = (),
                     actuation: Literal["position", "motor"] = "position",
                     leg_floor_contacts: bool = False) -> mujoco.MjSpec:
    """The scene as an editable MjSpec (later tasks may add terrain before compiling); no home key yet.

    The robot MJCF is used as it is; its parts are found through the names in `robot`. The model's own sensors
    and keyframes are dropped (the scene adds its sensors and the 'home' key; the model's names, e.g. imu_gyro
    or home, would clash); its actuators are replaced or kept as robot.actuators says.
    """
    path = robot_mjcf_path(robot)
    spec = mujoco.MjSpec.from_file(str(path))
    spec.modelname = f"{robot.name}_scene"
    for element in [*spec.sensors, *spec.keys]:
        spec.delete(element)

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

    missing, wrong = [], []
    base = spec.body(robot.base_body)
    if base is None:
        raise RobotModelError(f"{path}: no body '{robot.base_body}'")
    base.pos = [0.0, 0.0, robot.base_init_height_m]  # qpos0 of the free joint = home base pose
    own_sites = robot.foot_sites is not None
    for gname, sname in zip(robot.foot_geom_names, robot.foot_site_names):
        geom, site = spec.geom(gname), spec.site(sname)
        if geom is None:
            missing.append(f"geom '{gname}'")
        else:
            geom.condim = sim.foot_condim
        if not own_sites:
            if site is not None:
                wrong.append(f"site '{sname}' exists, and foot_sites: null would add one of that name (name the "
                             "model's foot sites in robot.foot_sites)")
        elif site is None:
            missing.append(f"site '{sname}'")
        elif geom is not None and site.parent.name != geom.parent.name:
            wrong.append(f"site '{sname}' is on body '{site.parent.name}', its foot geom '{gname}' on "
                         f"'{geom.parent.name}': a touch sensor there sees no foot contact (robot.foot_sites: null "
                         "lets hilma add sites on the foot geoms)")
        else:  # the touch sensor reads contacts inside the site volume: make it enclose the foot
            site.type = mujoco.mjtGeom.mjGEOM_SPHERE
            site.size = [max(float(site.size[0]), 1.25 * robot.foot_radius_m), 0, 0]
    if spec.site(robot.imu_site) is None:
        missing.append(f"site '{robot.imu_site}'")
    for gname in robot.trunk_geom_names:
        geom = spec.geom(gname)
        if geom is None:
            missing.append(f"geom '{gname}' (robot.trunk_geoms)")
        elif geom.parent.name != robot.base_body:
            wrong.append(f"trunk geom '{gname}' is on body '{geom.parent.name}', not on base_body "
                         f"'{robot.base_body}'")
    if spec.site(TRUNK_TOUCH_SITE) is not None:
        wrong.append(f"site '{TRUNK_TOUCH_SITE}' exists (hilma adds it)")
    joint_ranges = []
    for jn in robot.joint_names:
        j = spec.joint(jn)
        if j is None:
            missing.append(f"joint '{jn}'")
        else:
            joint_ranges.append([float(j.range[0]), float(j.range[1])])
    if robot.actuators == "replace":
        joints = set(robot.joint_names)
        for act in list(spec.actuators):
            if act.trntype == mujoco.mjtTrn.mjTRN_JOINT and act.target in joints:
                spec.delete(act)  # hilma's own replace it below
            else:
                wrong.append(f"actuator '{act.name}' does not drive one of joint_names (hilma's envs drive exactly "
                             "those joints; robot.actuators: replace removes only their actuators)")
    if missing or wrong:
        raise RobotModelError(f"{path}: " + "; ".join(
            ([f"robot MJCF lacks {', '.join(missing)}"] if missing else []) + wrong))

    # A compiled copy of the scene so far resolves geom frames and sizes (fromto, euler, meshes, defaults).
    probe = spec.compile()
    if robot.actuators == "model":
        problems = _model_actuator_problems(probe, robot, actuation)
        if problems:
            raise RobotModelError(f"{path}: robot.actuators is 'model', which needs " + "; ".join(problems))
    base_id = probe.body(robot.base_body).id
    trunk = _trunk_geoms(probe, robot, base_id)
    if not trunk:
        raise RobotModelError(f"{path}: body '{robot.base_body}' has no collision geom (robot.trunk_geoms: [])")
    pos, quat, size = _box_around(probe, trunk)
    base.add_site(name=TRUNK_TOUCH_SITE, type=mujoco.mjtGeom.mjGEOM_BOX, pos=pos, quat=quat, size=size, group=4)
    if not own_sites:  # a touch site on each foot geom's own body, centred on the geom
        for gname, sname in zip(robot.foot_geom_names, robot.foot_site_names):
            g = probe.geom(gname).id
            spec.geom(gname).parent.add_site(name=sname, type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                             pos=[float(x) for x in probe.geom_pos[g]],
                                             size=[1.25 * robot.foot_radius_m, 0, 0], group=4)

    # PD at the physics rate inside MuJoCo: force = kp (ctrl - q) - kv qdot, clipped to the torque limit.
    for jn, rng, tau in zip(robot.joint_names, joint_ranges, robot.torque_limit_nm):
        if robot.actuators == "model":
            break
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
    if leg_floor_contacts:  # after the others: sensordata columns of every other sensor stay where they are
        _add_leg_floor_contacts(spec, probe, robot)
    for obj in objects:
        _add_object(spec, obj)
    return spec


def build_scene(robot: RobotSpec, sim: SimSpec, objects: Sequence[SceneObject] = (),
                actuation: Literal["position", "motor"] = "position",
                leg_floor_contacts: bool = False,
                edit: Callable[[mujoco.MjSpec], None] | None = None) -> mujoco.MjModel:
    """Compile robot + floor + actuators + sensors + objects; keyframe 'home' = robot.home pose.
    leg_floor_contacts: also a contact sensor per thigh/calf geom and the floor (the baselines' collision term).
    edit: what a task adds to the MjSpec before it is compiled (StepOStone's stones and their sensors)."""
    spec = build_scene_spec(robot, sim, objects, actuation, leg_floor_contacts)
    if edit is not None:
        edit(spec)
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
