"""Tests for hilma.sim on real MuJoCo: the Go1 asset, scene composition, BatchedSim and the bench probes."""

import mujoco
import numpy as np
import pytest

from hilma.sim.batch import BatchedSim
from hilma.sim.bench import batched_sim_steps_per_s, raw_physics_steps_per_s
from hilma.sim.robot import (
    BUNDLED_GO1_MJCF,
    RobotMjcfNotFoundError,
    home_qpos,
    robot_index,
    robot_mjcf_path,
    stance_targets,
)
from hilma.sim.scene import SceneObject, build_scene, home_state, sensor_names, sensor_slices
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec

ROBOT, SIM = RobotSpec(), SimSpec()


@pytest.fixture(scope="module")
def model():
    return build_scene(ROBOT, SIM)


def _upright_cos(quat: np.ndarray) -> np.ndarray:
    """cos of the angle between the trunk z axis and world z, from (..., 4) wxyz quaternions."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    return 1.0 - 2.0 * (x * x + y * y)


def test_bundled_asset_loads_offline():
    bare = mujoco.MjModel.from_xml_path(str(robot_mjcf_path(ROBOT)))
    assert robot_mjcf_path(ROBOT) == BUNDLED_GO1_MJCF
    assert (bare.nq, bare.nv, bare.nu, bare.nsensor) == (19, 18, 0, 0)
    assert bare.ngeom > 0 and mujoco.mj_name2id(bare, mujoco.mjtObj.mjOBJ_SITE, "imu") >= 0


def test_missing_mjcf_is_a_clear_file_not_found(tmp_path):
    missing = tmp_path / "nope.xml"
    with pytest.raises(FileNotFoundError) as err:
        robot_mjcf_path(RobotSpec(mjcf=str(missing)))
    assert isinstance(err.value, RobotMjcfNotFoundError)
    assert str(missing) in str(err.value)


def test_scene_sizes_joint_order_and_mass(model):
    assert (model.nq, model.nv, model.nu) == (19, 18, 12)
    assert [model.joint(i + 1).name for i in range(12)] == list(ROBOT.joint_names)
    assert model.joint(0).name == "root" and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    # actuator i drives joint i, with the spec's gains and torque limits
    assert list(model.actuator_trnid[:, 0]) == list(range(1, 13))
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], ROBOT.kp_nm_per_rad)
    np.testing.assert_allclose(model.actuator_biasprm[:, 1:3], [[-ROBOT.kp_nm_per_rad, -ROBOT.kd_nms_per_rad]] * 12)
    np.testing.assert_allclose(model.actuator_forcerange[:, 1], ROBOT.torque_limit_nm)
    assert 12.0 <= model.body_subtreemass[1] <= 13.0
    assert model.opt.timestep == SIM.timestep_s and model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    feet = [model.geom(f"{s}_geom") for s in ROBOT.foot_sites]
    assert all(g.condim[0] == SIM.foot_condim and g.size[0] == pytest.approx(0.02) for g in feet)


def test_sensors_and_home_key(model):
    names = sensor_names(ROBOT)
    assert [model.sensor(i).name for i in range(model.nsensor)] == names
    sl = sensor_slices(model)
    assert sl["FL_foot_pos"] == slice(0, 3) and sl["trunk_quat"].stop - sl["trunk_quat"].start == 4
    qpos, qvel = home_state(model)
    np.testing.assert_allclose(qpos, home_qpos(model, ROBOT))
    assert qpos[2] == ROBOT.base_init_height_m and not qvel.any()
    np.testing.assert_allclose(qpos[7:], ROBOT.default_joint_pos_rad)


def test_fk_feet_below_hips_matches_gait_kinematics(model):
    from hilma.gait import foot_positions_base

    d = mujoco.MjData(model)
    d.qpos[:] = home_qpos(model, ROBOT)
    mujoco.mj_forward(model, d)
    for leg, site in zip(ROBOT.legs, ROBOT.foot_sites):
        drop = d.body(f"{leg}_hip").xpos[2] - d.site(site).xpos[2]
        assert drop == pytest.approx(0.265, abs=0.002)
    # random poses: MuJoCo's site positions (base frame) equal the gait module's analytic FK
    rng = np.random.default_rng(0)
    idx = robot_index(model, ROBOT)
    lo, hi = idx.joint_range[:, 0], idx.joint_range[:, 1]
    for _ in range(5):
        q = rng.uniform(lo, np.minimum(hi, lo + 2.5))
        d.qpos[idx.joint_qpos] = q
        mujoco.mj_kinematics(model, d)
        base = d.site_xpos[idx.foot_sites] - d.qpos[:3]
        np.testing.assert_allclose(base, foot_positions_base(q[None])[0], atol=1e-9)


def _stand(model, targets, seconds=2.0):
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    d.ctrl[:] = targets
    mujoco.mj_step(model, d, nstep=int(round(seconds / model.opt.timestep)))
    return d


def test_standing_under_pd(model):
    idx = robot_index(model, ROBOT)
    sl = sensor_slices(model)
    # plain PD on the default pose: upright, feet down, but kp 30 lets the knees sag ~5 cm
    d = _stand(model, ROBOT.default_joint_pos_rad)
    assert _upright_cos(d.qpos[3:7]) > np.cos(np.radians(10))
    assert 0.21 <= d.qpos[2] <= 0.30
    # with the static stance torque added to the targets the trunk holds its nominal height
    d = _stand(model, stance_targets(model, ROBOT, idx))
    assert 0.24 <= d.qpos[2] <= 0.33
    assert d.qpos[2] == pytest.approx(ROBOT.nominal_base_height_m, abs=0.01)
    assert _upright_cos(d.qpos[3:7]) > np.cos(np.radians(3))
    feet_z = d.site_xpos[idx.foot_sites, 2]
    np.testing.assert_allclose(feet_z, ROBOT.foot_radius_m, atol=0.005)
    touch = np.concatenate([d.sensordata[sl[f"{s}_touch"]] for s in ROBOT.foot_sites])
    assert touch.sum() == pytest.approx(model.body_subtreemass[1] * 9.81, rel=0.05)
    assert d.sensordata[sl["trunk_touch"]][0] == 0.0


def test_scene_objects():
    box = SceneObject("load", "box", (0.1, 0.08, 0.05), mass=2.5, pos=(0.0, 0.0, 0.5))
    stone = SceneObject("stone0", "cylinder", (0.1, 0.05), pos=(1.0, 0.0, 0.05), free=False)
    ball = SceneObject("ball", "sphere", (0.1,), mass=0.4, pos=(2.0, 0.0, 0.1))
    m = build_scene(ROBOT, SIM, [box, stone, ball])
    assert (m.nq, m.nv) == (19 + 7 + 7, 18 + 6 + 6)
    assert m.body("load").mass[0] == pytest.approx(2.5)
    assert m.joint("load_root").type == mujoco.mjtJoint.mjJNT_FREE
    assert m.body("stone0").jntnum[0] == 0
    qpos, _ = home_state(m)
    np.testing.assert_allclose(qpos[m.joint("load_root").qposadr[0]:][:3], (0.0, 0.0, 0.5))
    with pytest.raises(ValueError):
        SceneObject("bad", "box", (0.1, 0.1))



def _slide_m(floor_friction: float | None, v0: float = 1.0, seconds: float = 0.6):
    """A box launched along x at v0 on the floor (the robot 2 m away): how far it slides, and the sliding friction
    of its floor contacts, and the rest of their parameters."""
    box = SceneObject("load", "box", (0.14, 0.1, 0.08), mass=2.5, pos=(2.0, 0.0, 0.08), friction=0.35,
                      floor_friction=floor_friction)
    m = build_scene(ROBOT, SIM, [box])
    d = mujoco.MjData(m)
    qpos, _ = home_state(m)
    d.qpos[:] = qpos
    adr, vadr = m.joint("load_root").qposadr[0], m.joint("load_root").dofadr[0]
    d.qpos[adr:adr + 3] = (2.0, 0.0, 0.08)
    mujoco.mj_forward(m, d)
    geom = m.geom("load_geom").id
    floor = [c for c in d.contact[:d.ncon] if {c.geom1, c.geom2} == {geom, m.geom("floor").id}]
    mu = [float(c.friction[0]) for c in floor]
    rest = [(c.dim, *c.friction[2:], *c.solref, *c.solreffriction, *c.solimp, c.includemargin) for c in floor]
    d.qvel[vadr] = v0
    mujoco.mj_step(m, d, nstep=int(seconds / m.opt.timestep))
    return float(d.qpos[adr] - 2.0), mu, rest


def test_an_object_slides_on_its_floor_friction_not_the_larger_of_the_pair():
    """MuJoCo takes the larger of two geoms' frictions: a load of friction 0.35 on the 1.0 floor meets 1.0. Its
    floor_friction (an explicit contact pair) makes its floor contacts 0.35 (and only those: one contact set, not
    two), and it slides as far as Coulomb friction says, v0^2 / (2 mu g)."""
    plain, plain_mu, plain_rest = _slide_m(None)
    slippery, slippery_mu, slippery_rest = _slide_m(0.35)
    assert plain_mu and set(plain_mu) == {SIM.floor_friction}
    assert len(slippery_mu) == len(plain_mu) and set(slippery_mu) == {0.35}
    assert slippery_rest == plain_rest  # the rest of the contact (condim, torsion, roll, solver) as MuJoCo mixes it
    assert plain == pytest.approx(1.0 / (2 * SIM.floor_friction * 9.81), rel=0.1)
    assert slippery == pytest.approx(1.0 / (2 * 0.35 * 9.81), rel=0.1)

@pytest.fixture
def sim(model):
    s = BatchedSim(model, 4, threads=2, seed=0)
    qpos, qvel = home_state(model)
    s.reset(None, np.tile(qpos, (4, 1)), np.tile(qvel, (4, 1)))
    yield s
    s.close()


def test_batched_determinism_and_reset(sim, model):
    ctrl = np.tile(ROBOT.default_joint_pos_rad, (4, 1))
    for _ in range(25):
        bad = sim.step(ctrl, 4)
    assert not bad.any()
    assert sim.qpos.shape == (4, 19) and sim.qvel.shape == (4, 18) and sim.sensordata.shape == (4, model.nsensordata)
    np.testing.assert_array_equal(sim.qpos[0], sim.qpos[3])
    np.testing.assert_array_equal(sim.sensordata[1], sim.sensordata[2])
    assert sim.time[0] == pytest.approx(25 * 4 * SIM.timestep_s)
    # the same as stepping one MjData by hand
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    d.ctrl[:] = ctrl[0]
    for _ in range(25):
        d.qacc_warmstart[:] = 0  # rollout starts each call from a cold solver
        mujoco.mj_step(model, d, nstep=4)
    np.testing.assert_allclose(sim.qpos[0], d.qpos, atol=1e-9)
    assert sim.sensor("FL_foot_touch").shape == (4, 1) and (sim.sensor("FL_foot_touch") > 0).all()
    # reset one env: state, time and sensors refreshed at the new state
    qpos, _ = home_state(model)
    sim.reset([1], qpos[None])
    np.testing.assert_array_equal(sim.qpos[1], qpos)
    assert sim.time[1] == 0.0 and not sim.qvel[1].any()
    np.testing.assert_allclose(sim.sensor("trunk_quat")[1], [1, 0, 0, 0])
    foot = sim.sensor("FL_foot_pos")[1]
    assert foot[2] == pytest.approx(ROBOT.base_init_height_m - 0.265, abs=0.002)
    sim.apply_base_velocity_kick([2], [[0.5, 0.0, 0.0]])
    assert sim.qvel[2, 0] == pytest.approx(sim.qvel[0, 0] + 0.5)


def test_batched_nan_flags_only_that_env(sim):
    ctrl = np.tile(ROBOT.default_joint_pos_rad, (4, 1))
    sim.step(ctrl, 2)
    sim.qpos[2, 3] = np.nan
    bad = sim.step(ctrl, 2)
    assert bad.tolist() == [False, False, True, False]
    assert np.isfinite(sim.qpos[[0, 1, 3]]).all()
    qvel = sim.qvel.copy()
    qvel[0, 8] = 5e3  # a diverged joint speed
    sim.reset([0], sim.qpos[0][None], qvel[0][None])
    assert sim.bad.tolist() == [True, False, True, False]
    assert sim.step(ctrl, 1).tolist() == [True, False, True, False]
    assert sim.qvel[0, 8] == 5e3  # bad envs are not stepped until reset
    sim.reset([0, 2], np.tile(home_state(sim.models[0])[0], (2, 1)))
    assert not sim.step(ctrl, 1).any()


def test_set_model_params_per_env(sim):
    kp, kd = ROBOT.kp_nm_per_rad, ROBOT.kd_nms_per_rad
    m_trunk = sim.models[0].body_mass[1]
    sim.set_model_params([1, 3], kp_scale=[0.5, 2.0], kd_scale=2.0, friction_scale=0.5, base_mass_add_kg=[1.0, -0.5])
    m0, m1, m3 = sim.models[0], sim.models[1], sim.models[3]
    assert m0.actuator_gainprm[0, 0] == kp and m1.actuator_gainprm[0, 0] == 0.5 * kp
    assert m3.actuator_biasprm[5, 1] == -2.0 * kp and m3.actuator_biasprm[5, 2] == pytest.approx(-2.0 * kd)
    floor = m1.geom("floor").id
    assert m1.geom_friction[floor, 0] == 0.5 * m0.geom_friction[floor, 0]
    foot = m1.geom("FL_foot_geom").id
    assert m1.geom_friction[foot, 0] == 0.5 * m0.geom_friction[foot, 0]
    assert m1.body_mass[1] == pytest.approx(m_trunk + 1.0) and m3.body_mass[1] == pytest.approx(m_trunk - 0.5)
    assert m1.body_subtreemass[1] == pytest.approx(m0.body_subtreemass[1] + 1.0)
    # relative to nominal, not compounding
    sim.set_model_params([1], kp_scale=0.5)
    assert m1.actuator_gainprm[0, 0] == 0.5 * kp
    # the heavier env sinks lower than the nominal one under the same PD
    qpos, _ = home_state(m0)
    sim.reset(None, np.tile(qpos, (4, 1)))
    sim.set_model_params([1], kp_scale=1.0, base_mass_add_kg=3.0)
    ctrl = np.tile(ROBOT.default_joint_pos_rad, (4, 1))
    for _ in range(50):
        sim.step(ctrl, 4)
    assert sim.qpos[1, 2] < sim.qpos[0, 2] - 0.005
    shared = BatchedSim(m0, 2, threads=1, per_env_models=False)
    with pytest.raises(RuntimeError):
        shared.set_model_params([0], kp_scale=2.0)
    shared.close()


def test_latency_holds_previous_ctrl_per_env(model):
    """An env with latency L applies the previous step()'s ctrl for its first L physics steps, others none."""
    qpos, _ = home_state(model)
    lat = BatchedSim(model, 3, threads=1)
    ref = BatchedSim(model, 3, threads=1)
    a = np.tile(ROBOT.default_joint_pos_rad, (3, 1))
    b = a + 0.3
    for s in (lat, ref):
        s.reset(None, np.tile(qpos, (3, 1)), ctrl=a)
    lat.set_latency([1, 2], [2, 4])
    lat.step(b, 4)
    np.testing.assert_array_equal(lat.step_controls[0], np.tile(b[0], (4, 1)))
    np.testing.assert_array_equal(lat.step_controls[1], np.stack([a[1], a[1], b[1], b[1]]))
    np.testing.assert_array_equal(lat.step_controls[2], np.tile(a[2], (4, 1)))  # a whole step late
    # the same physics as a rollout of those controls by hand (two physics steps of a, then b)
    ref.step(a, 2)
    ref.step(b, 2)
    np.testing.assert_allclose(lat.qpos[1], ref.qpos[1], atol=1e-9)
    assert np.abs(lat.qpos[0] - ref.qpos[0]).max() > 1e-6  # env 0 had no latency: it differs
    lat.step(a, 4)
    np.testing.assert_array_equal(lat.step_controls[2], np.tile(b[2], (4, 1)))  # b arrives a step late
    with pytest.raises(ValueError, match="more than one step"):
        lat.step(a, 3)
    with pytest.raises(ValueError, match=">= 0"):
        lat.set_latency([0], -1)
    lat.close()
    ref.close()


def test_bench_probes_run(model):
    raw = raw_physics_steps_per_s(model, 8, threads=2, seconds=0.1)
    batched = batched_sim_steps_per_s(model, 8, threads=2, seconds=0.1)
    assert raw > 1000 and batched > 1000


def test_user_mjcf_path_and_missing_names(tmp_path):
    from hilma.sim.robot import RobotModelError

    good = tmp_path / "go1_copy.xml"
    good.write_text(BUNDLED_GO1_MJCF.read_text())
    assert build_scene(RobotSpec(mjcf=str(good)), SIM).nu == 12
    broken = tmp_path / "broken.xml"
    broken.write_text(BUNDLED_GO1_MJCF.read_text().replace('name="RR_foot_geom"', 'name="RR_toe"'))
    with pytest.raises(RobotModelError, match="RR_foot_geom"):
        build_scene(RobotSpec(mjcf=str(broken)), SIM)
