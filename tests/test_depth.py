"""Depth by ray casting: pinhole rays, depth of a known box, the robot left out of its own image, noise."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from hilma.sim.depth import DepthCamera, camera_in_body, pinhole_directions
from hilma.spec.sensors import DepthCameraSpec

# A free "trunk" with a "leg" hanging in front of the camera (robot groups 1 and 2), a floor, and a wall whose
# face is at x = 2 m (group 0).
SCENE = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <geom name="wall" type="box" pos="2.5 0 1" size="0.5 5 1"/>
    <body name="trunk" pos="0 0 0.5">
      <freejoint/>
      <geom name="torso" type="box" size="0.2 0.1 0.05" group="1"/>
      <body name="leg" pos="0.45 0 0">
        <geom name="shin" type="capsule" size="0.02" fromto="0 0 0.1 0 0 -0.1" group="2"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _scene(xml: str = SCENE):
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return model, data


def test_rays_follow_the_pinhole_formula():
    w, h, fx, fy = 43, 29, 87.0, 58.0
    rays = pinhole_directions(w, h, fx, fy)
    assert rays.shape == (w * h, 3) and np.all(rays[:, 2] == -1)
    i, j = 7, 20  # column, row (row 0 at the top)
    u = (2 * (i + 0.5) / w - 1) * math.tan(math.radians(fx) / 2)
    v = (1 - 2 * (j + 0.5) / h) * math.tan(math.radians(fy) / 2)
    np.testing.assert_allclose(rays[j * w + i], [u, v, -1])
    assert rays[0, 0] < 0 < rays[0, 1]  # top-left pixel looks left and up
    # The outermost pixel centres sit half a pixel inside the field of view.
    assert math.degrees(2 * math.atan(-rays[0, 0])) == pytest.approx(fx * (1 - 1 / w), rel=0.02)


def test_camera_axes_look_forward_then_pitch_down():
    level = camera_in_body(0.0)
    np.testing.assert_allclose(level @ [0, 0, -1], [1, 0, 0], atol=1e-12)  # looks along +x
    np.testing.assert_allclose(level @ [1, 0, 0], [0, -1, 0], atol=1e-12)  # image right = body -y
    down = camera_in_body(30.0) @ [0, 0, -1]
    np.testing.assert_allclose(down, [math.cos(math.radians(30)), 0, -math.sin(math.radians(30))], atol=1e-12)


def test_depth_of_a_wall_is_planar_and_the_robot_is_not_seen():
    model, data = _scene()
    spec = DepthCameraSpec(width=9, height=7, fovx_deg=40, fovy_deg=30, pitch_down_deg=0.0,
                           mount_pos_m=(0.25, 0.0, 0.0), far_m=5.0)
    cam = DepthCamera(model, spec)
    depth = cam.metric(data)
    # Every ray hits the wall's face at x = 2 m: the planar depth from x = 0.25 m is 1.75 m at every pixel (the
    # shin right in front of the lens is in a robot group and is not seen).
    np.testing.assert_allclose(depth, 1.75, atol=1e-9)
    img = cam.image(data)
    np.testing.assert_allclose(img, (1.75 - spec.near_m) / (spec.far_m - spec.near_m), atol=1e-6)


def test_floor_depth_under_a_pitched_camera_and_misses_read_far():
    model, data = _scene(SCENE.replace('pos="2.5 0 1"', 'pos="50 0 -5"'))
    spec = DepthCameraSpec(width=5, height=5, fovx_deg=20, fovy_deg=20, pitch_down_deg=45.0,
                           mount_pos_m=(0.25, 0.0, 0.0), far_m=3.0)
    cam = DepthCamera(model, spec)
    depth = cam.metric(data)
    # The centre ray goes 45 deg down from 0.5 m: it meets the floor at range 0.5 * sqrt(2) (planar = range).
    assert depth[2, 2] == pytest.approx(0.5 * math.sqrt(2), abs=1e-9)
    # Lower rows look steeper and see the floor nearer; the top row (35 deg down) sees it farther.
    assert depth[4, 2] < depth[2, 2] < depth[0, 2]
    level = cam.normalise(cam.metric(data) * 0 + np.inf)
    assert np.all(level == 1.0)  # nothing within far_m: the far clip


def test_robot_and_world_sharing_a_group_is_an_error():
    xml = SCENE.replace('<geom name="wall" type="box"', '<geom name="wall" type="box" group="1"')
    model, _ = _scene(xml)
    with pytest.raises(ValueError, match="wall share a geom group with the robot"):
        DepthCamera(model, DepthCameraSpec())


def test_noise_and_missing_pixels_are_seeded():
    model, data = _scene()
    spec = DepthCameraSpec(width=20, height=10, fovx_deg=40, fovy_deg=30, pitch_down_deg=0.0,
                           mount_pos_m=(0.25, 0.0, 0.0), noise_std_m=0.01, missing_prob=0.2)
    cam = DepthCamera(model, spec)
    a = cam.image(data, np.random.default_rng(3))
    b = cam.image(data, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert 0.1 < np.mean(a == 0.0) < 0.3  # missing pixels read 0 m: the near clip
    with pytest.raises(ValueError, match="needs an rng"):
        cam.image(data)
