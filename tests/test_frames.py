"""hilma.envs.frames: quaternion -> roll/pitch/yaw and the yaw-aligned footprint frame, against rotations built by
hand and against MuJoCo's own quaternion functions."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from hilma.envs.frames import (YawFrame, footprint_to_world, quat_to_rpy, rotate_yaw, world_to_footprint,
                               wrap_angle)

PI = math.pi


def axis_quat(axis: str, angle: float) -> np.ndarray:
    """wxyz quaternion of a rotation by `angle` about the x, y or z axis."""
    q = np.zeros(4)
    q[0] = math.cos(angle / 2)
    q["xyz".index(axis) + 1] = math.sin(angle / 2)
    return q


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (wxyz): rotate by b, then by a."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return qmul(axis_quat("z", yaw), qmul(axis_quat("y", pitch), axis_quat("x", roll)))


def mj_mat(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=np.float64))
    return m.reshape(3, 3)


def random_quats(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# ---------------------------------------------------------------- quat_to_rpy


@pytest.mark.parametrize("q, rpy", [
    (np.array([1.0, 0, 0, 0]), (0.0, 0.0, 0.0)),
    (axis_quat("z", PI / 2), (0.0, 0.0, PI / 2)),  # 90 deg yaw: (cos 45, 0, 0, sin 45)
    (np.array([math.sqrt(0.5), 0, 0, -math.sqrt(0.5)]), (0.0, 0.0, -PI / 2)),
    (axis_quat("x", 0.3), (0.3, 0.0, 0.0)),
    (axis_quat("x", -2.5), (-2.5, 0.0, 0.0)),  # roll beyond 90 deg: lying on its back-ish side
    (axis_quat("y", -0.4), (0.0, -0.4, 0.0)),
    (axis_quat("y", 1.2), (0.0, 1.2, 0.0)),
    (axis_quat("z", 3.0), (0.0, 0.0, 3.0)),
])
def test_known_rotations(q, rpy):
    np.testing.assert_allclose(quat_to_rpy(q[None]), [rpy], atol=1e-12)


def test_composed_rotation_gives_back_its_angles_and_sign_does_not_matter():
    cases = [(0.3, -0.2, 1.0), (-1.0, 0.5, -2.9), (2.0, -1.3, 0.1), (0.0, 0.0, PI - 1e-6)]
    q = np.stack([zyx(*c) for c in cases])
    np.testing.assert_allclose(quat_to_rpy(q), cases, atol=1e-9)
    np.testing.assert_allclose(quat_to_rpy(-q), cases, atol=1e-9)  # q and -q are the same rotation
    # two yaws compose by adding (wrapped), whatever the order
    a, b = 2.5, 1.5
    both = np.stack([qmul(axis_quat("z", a), axis_quat("z", b)), qmul(axis_quat("z", b), axis_quat("z", a))])
    np.testing.assert_allclose(quat_to_rpy(both)[:, 2], wrap_angle(np.array([a + b] * 2)), atol=1e-12)
    # roll then yaw about the world z is not yaw then roll: the order is ZYX (yaw applied last, in the world)
    r, y = 0.4, 0.9
    np.testing.assert_allclose(quat_to_rpy(qmul(axis_quat("z", y), axis_quat("x", r)))[0], [r, 0, y], atol=1e-12)
    assert abs(quat_to_rpy(qmul(axis_quat("x", r), axis_quat("z", y)))[0, 1]) > 0.1  # the other order pitches


def test_agrees_with_mujocos_rotation_matrix_on_random_quaternions():
    q = random_quats(500)
    rpy = quat_to_rpy(q)
    mats = np.stack([mj_mat(x) for x in q])
    # ZYX Euler angles straight from the matrix R = Rz(yaw) Ry(pitch) Rx(roll)
    expect = np.stack([np.arctan2(mats[:, 2, 1], mats[:, 2, 2]), -np.arcsin(np.clip(mats[:, 2, 0], -1, 1)),
                       np.arctan2(mats[:, 1, 0], mats[:, 0, 0])], axis=1)
    np.testing.assert_allclose(rpy, expect, atol=1e-9)
    assert np.all(np.abs(rpy[:, 1]) <= PI / 2) and np.all(np.abs(rpy[:, [0, 2]]) <= PI)
    # and the angles rebuild the same rotation: Rz Ry Rx from the returned rpy equals MuJoCo's matrix
    rebuilt = np.stack([mj_mat(zyx(*a)) for a in rpy])
    np.testing.assert_allclose(rebuilt, mats, atol=1e-9)


def test_round_trip_through_mujocos_euler_to_quat():
    rng = np.random.default_rng(1)
    rpy = np.stack([rng.uniform(-PI, PI, 200), rng.uniform(-PI / 2 + 1e-3, PI / 2 - 1e-3, 200),
                    rng.uniform(-PI, PI, 200)], axis=1)
    q = np.zeros((200, 4))
    for i, (r, p, y) in enumerate(rpy):
        mujoco.mju_euler2Quat(q[i], np.array([y, p, r]), "zyx")  # intrinsic z, then y, then x
    np.testing.assert_allclose(quat_to_rpy(q), rpy, atol=1e-9)


def test_pitch_at_the_poles_is_finite():
    up = axis_quat("y", PI / 2) * (1 + 1e-12)  # rounding pushes 2(wy - zx) just past 1
    down = axis_quat("y", -PI / 2) * (1 + 1e-12)
    rpy = quat_to_rpy(np.stack([up, down]))
    assert np.isfinite(rpy).all()
    np.testing.assert_allclose(rpy[:, 1], [PI / 2, -PI / 2], atol=1e-6)


def test_batch_shapes_strided_input_and_no_mutation():
    q = random_quats(7, seed=2)
    state = np.zeros((7, 19))
    state[:, 3:7] = q  # a qpos-like array: the quaternion columns are a strided view
    view = state[:, 3:7]
    assert not view.flags["C_CONTIGUOUS"]
    out = quat_to_rpy(view)
    assert out.shape == (7, 3)
    np.testing.assert_array_equal(out, quat_to_rpy(np.ascontiguousarray(q)))
    np.testing.assert_array_equal(view, q)  # input untouched
    np.testing.assert_array_equal(out[3], quat_to_rpy(q[3:4])[0])  # rows are independent
    assert quat_to_rpy(np.zeros((0, 4))).shape == (0, 3)


def test_wrap_angle():
    a = np.array([0.0, PI, -PI, 3 * PI / 2, -3 * PI / 2, 2 * PI, 7.0, -7.0, 1e-9])
    out = wrap_angle(a)
    np.testing.assert_allclose(out, [0, -PI, -PI, -PI / 2, PI / 2, 0, 7 - 2 * PI, -7 + 2 * PI, 1e-9], atol=1e-12)
    assert np.all(out >= -PI) and np.all(out < PI)
    np.testing.assert_allclose(np.cos(out), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(out), np.sin(a), atol=1e-12)


# ---------------------------------------------------------------- footprint frame


def test_ninety_degree_yaw_footprint():
    base, yaw = np.array([[1.0, 2.0]]), np.array([PI / 2])  # facing +y
    p = np.array([[[1.0, 3.0, 0.5], [2.0, 2.0, 0.1], [0.0, 2.0, 0.0], [1.0, 2.0, 0.7]]])
    fp = world_to_footprint(p, base, yaw)
    # 1 m along +y is straight ahead, +x is to the right, -x to the left, the base itself is the origin
    np.testing.assert_allclose(fp, [[[1, 0, 0.5], [0, -1, 0.1], [0, 1, 0.0], [0, 0, 0.7]]], atol=1e-12)
    np.testing.assert_allclose(footprint_to_world(fp, base, yaw), p, atol=1e-12)
    np.testing.assert_allclose(rotate_yaw(np.array([[0.0, 1.0]]), yaw), [[1.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(rotate_yaw(np.array([[1.0, 0.0]]), yaw), [[0.0, -1.0]], atol=1e-12)


def test_footprint_agrees_with_mujoco_and_round_trips():
    rng = np.random.default_rng(3)
    n, k = 6, 5
    base, yaw = rng.normal(size=(n, 2)), rng.uniform(-4, 4, n)  # yaw outside [-pi, pi) too
    p = rng.normal(size=(n, k, 3))
    fp = world_to_footprint(p, base, yaw)
    assert fp.shape == (n, k, 3)
    for i in range(n):
        inv = np.zeros(4)
        mujoco.mju_negQuat(inv, axis_quat("z", yaw[i]))  # the inverse rotation: world -> footprint
        for j in range(k):
            rel = np.array([p[i, j, 0] - base[i, 0], p[i, j, 1] - base[i, 1], p[i, j, 2]])
            want = np.zeros(3)
            mujoco.mju_rotVecQuat(want, rel, inv)
            np.testing.assert_allclose(fp[i, j], want, atol=1e-12)
    np.testing.assert_allclose(footprint_to_world(fp, base, yaw), p, atol=1e-12)
    np.testing.assert_allclose(world_to_footprint(footprint_to_world(p, base, yaw), base, yaw), p, atol=1e-12)
    np.testing.assert_array_equal(fp[..., 2], p[..., 2])  # heights are not touched
    # distances from the base are preserved in the plane
    np.testing.assert_allclose(np.linalg.norm(fp[..., :2], axis=-1),
                               np.linalg.norm(p[..., :2] - base[:, None], axis=-1), atol=1e-12)
    # the YawFrame does the same conversions
    frame = YawFrame.of(base, yaw)
    np.testing.assert_array_equal(frame.points_from_world(p), fp)
    v = rng.normal(size=(n, 2))
    np.testing.assert_allclose(frame.vectors_from_world(v), rotate_yaw(v, yaw), atol=1e-15)
    # a vector is a point seen from a base at the origin
    vp = np.concatenate([v, np.zeros((n, 1))], axis=1)[:, None]
    np.testing.assert_allclose(rotate_yaw(v, yaw), world_to_footprint(vp, np.zeros((n, 2)), yaw)[:, 0, :2],
                               atol=1e-12)


def test_rotate_yaw_composes_and_each_row_uses_its_own_yaw():
    rng = np.random.default_rng(4)
    v, a, b = rng.normal(size=(8, 2)), rng.uniform(-PI, PI, 8), rng.uniform(-PI, PI, 8)
    np.testing.assert_allclose(rotate_yaw(rotate_yaw(v, a), b), rotate_yaw(v, a + b), atol=1e-12)
    np.testing.assert_allclose(rotate_yaw(rotate_yaw(v, a), -a), v, atol=1e-12)
    rows = np.stack([rotate_yaw(v[i:i + 1], a[i:i + 1])[0] for i in range(8)])
    np.testing.assert_array_equal(rotate_yaw(v, a), rows)
    heading = np.stack([np.cos(a), np.sin(a)], axis=1)
    np.testing.assert_allclose(rotate_yaw(heading, a), np.tile([1.0, 0.0], (8, 1)), atol=1e-12)


def test_yaw_of_a_tilted_base_is_its_heading():
    """The footprint x axis is the base's x axis projected on the ground, for any roll and pitch."""
    q = random_quats(300, seed=5)
    yaw = quat_to_rpy(q)[:, 2]
    ahead = np.zeros((300, 3))
    for i, x in enumerate(q):
        mujoco.mju_rotVecQuat(ahead[i], np.array([1.0, 0.0, 0.0]), x)
    keep = np.linalg.norm(ahead[:, :2], axis=1) > 1e-3  # not pointing straight up or down
    local = rotate_yaw(ahead[keep, :2], yaw[keep])
    np.testing.assert_allclose(local[:, 1], 0.0, atol=1e-9)
    assert (local[:, 0] > 0).all()
