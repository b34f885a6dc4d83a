"""StepOStone's stones on hand-placed states: placement along the course, stepping on top vs touching, terms."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from hilma.envs import stepostone_terms as terms
from hilma.envs.stepostone_course import (Stones, add_stones, draw_course, place_stones, stone_contact,
                                          stone_contact_sensors, stone_geoms)
from hilma.sim.depth import DepthCamera
from hilma.sim.scene import build_scene_spec, home_qpos
from hilma.spec.robot import RobotSpec
from hilma.spec.sensors import DepthCameraSpec
from hilma.spec.sim import SimSpec
from hilma.spec.tasks.stepostone import StepOStoneTask

ROBOT = RobotSpec()


@pytest.fixture(scope="module")
def scene():
    spec = build_scene_spec(ROBOT, SimSpec())
    add_stones(spec, 4, ROBOT)
    model = spec.compile()
    return model, mujoco.MjData(model)


def _read(model, data):
    names = [model.sensor(i).name for i in range(model.nsensor)]
    feet, robot = stone_contact_sensors(names, ROBOT)
    sd = lambda n: data.sensordata[model.sensor_adr[model.sensor(n).id]:][:model.sensor_dim[model.sensor(n).id]]
    found = np.array([[sd(f)[0] for f in feet]])
    normal = np.array([[sd(f)[1:4] for f in feet]])
    return stone_contact(found, normal, np.array([sd(robot)[0]]))


def _pose_robot(model, data, x: float, z: float):
    data.qpos[:] = home_qpos(model, ROBOT)
    data.qpos[:3] = [x, 0.0, z]
    data.qvel[:] = 0
    mujoco.mj_forward(model, data)


def _foot_xyz(model, data, k=0):
    return data.geom_xpos[model.geom(ROBOT.foot_geom_names[k]).id].copy()


def test_course_lies_ahead_across_the_path_and_inside_its_length():
    task = StepOStoneTask()
    stones = draw_course(np.random.default_rng(0), task, np.array([1.0, 2.0]), heading=math.pi / 2)
    assert 20 <= len(stones.yaw) <= task.num_stones  # >= 20 stones in a trial's path (the paper's 19-22)
    along = stones.centre_xy[:, 1] - 2.0
    assert along[0] == pytest.approx(task.first_stone_m) and np.all(np.diff(along) >= task.stone_spacing_m.low - 1e-9)
    across = stones.centre_xy[:, 0] - 1.0  # heading +y: left of the line is -x
    assert np.all(along <= task.course_length_m) and np.all(np.abs(across) <= task.lateral_offset_m.high + 1e-9)
    assert across.min() < -0.1 and across.max() > 0.1  # both sides of the path
    assert np.all((stones.half_size[:, 1] >= 0.025) & (stones.half_size[:, 1] <= 0.05))  # small blocks
    assert np.all(np.abs(np.degrees(stones.yaw - math.pi / 2)) <= task.yaw_jitter_deg)
    assert np.all((stones.half_size[:, 0] >= 0.015) & (stones.half_size[:, 0] <= 0.025))


def test_foot_on_top_is_stepping_and_on_the_side_is_touching(scene):
    model, data = scene
    _pose_robot(model, data, 0.0, 0.5)
    foot = _foot_xyz(model, data)
    radius = model.geom_size[model.geom(ROBOT.foot_geom_names[0]).id][0]
    height = 0.08
    # A stone right under the first foot, its top 1 mm into the foot: the foot stands on it.
    place_stones(model, Stones(centre_xy=foot[None, :2], yaw=np.zeros(1), half_size=np.array([[0.02, 0.1, height / 2]])))
    _pose_robot(model, data, 0.0, 0.5 - (foot[2] - radius - height) - 0.001)
    c = _read(model, data)
    assert c.stepped[0] and not c.touched[0]
    # The same stone beside the foot (its face 1 mm into the foot), the foot lower: the foot hits its side.
    _pose_robot(model, data, 0.0, 0.5 - (foot[2] - 0.05))
    foot = _foot_xyz(model, data)
    place_stones(model, Stones(centre_xy=np.array([[foot[0] + radius + 0.02 - 0.001, foot[1]]]), yaw=np.zeros(1),
                               half_size=np.array([[0.02, 0.1, height / 2]])))
    mujoco.mj_forward(model, data)
    c = _read(model, data)
    assert c.touched[0] and not c.stepped[0]


def test_a_calf_on_a_stone_is_touching(scene):
    model, data = scene
    _pose_robot(model, data, 0.0, 0.5)
    calf_body = model.geom_bodyid[model.geom(ROBOT.foot_geom_names[0]).id]
    calf = data.xpos[calf_body]
    # A tall stone through the calf's body origin (the knee), well above the foot.
    place_stones(model, Stones(centre_xy=calf[None, :2], yaw=np.zeros(1), half_size=np.array([[0.02, 0.02, 0.5]])))
    mujoco.mj_forward(model, data)
    c = _read(model, data)
    assert c.touched[0]


def test_stones_parked_off_the_course_touch_nothing(scene):
    model, data = scene
    place_stones(model, Stones(centre_xy=np.zeros((0, 2)), yaw=np.zeros(0), half_size=np.zeros((0, 3))))
    _pose_robot(model, data, 0.0, 0.3)
    c = _read(model, data)
    assert not c.touched[0] and not c.stepped[0]


def test_the_depth_camera_sees_a_placed_stone(scene):
    model, data = scene
    _pose_robot(model, data, 0.0, 0.32)
    cam = DepthCamera(model, DepthCameraSpec())
    before = cam.metric(data)
    place_stones(model, Stones(centre_xy=np.array([[0.9, 0.0]]), yaw=np.zeros(1),
                               half_size=np.array([[0.02, 0.25, 0.05]])))
    mujoco.mj_kinematics(model, data)
    after = cam.metric(data)
    assert np.sum(after < before - 0.05) >= 10  # the stone stands in front of the floor in a band of pixels
    assert stone_geoms(model).size == 4


def test_reward_terms_on_hand_built_states():
    s = terms.StepOStoneState(touched=np.array([True, False, False]), stepped=np.array([False, True, False]),
                              progress_m=np.array([0.1, 0.05, -0.02]), commanded_m=0.1)
    np.testing.assert_array_equal(terms.no_leg_contact(s), [0, 1, 1])
    np.testing.assert_array_equal(terms.no_stepping(s), [1, 0, 1])
    np.testing.assert_allclose(terms.progress(s), [1.0, 0.5, -0.2])
