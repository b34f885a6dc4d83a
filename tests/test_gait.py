"""Tests for hilma.gait: CPG trot trajectories, Bezier residuals and Go1 leg kinematics."""

import numpy as np
import pytest

from hilma.gait import (
    FootReferences,
    L1,
    L2,
    L3,
    LEG_SIDE,
    NEUTRAL_FOOT_XY,
    base_to_footprint,
    bezier_points,
    bezier_residual,
    foot_positions_base,
    footprint_to_base,
    gait_phase,
    joint_targets_from_feet,
    leg_fk,
    leg_ik,
    leg_phases,
    nominal_foot_targets,
    pair_params_to_legs,
    reference_foot_targets,
    residual_for_legs,
    sample_uniform,
    stance_displacement,
    swing_mask,
)

PERIOD = 0.5
STEP_H = 0.08
STANCE_Z = 0.02
GAIT = dict(period_s=PERIOD, step_height_m=STEP_H, stance_z_m=STANCE_Z)


def _rng():
    return np.random.default_rng(0)


def _random_params(rng, shape):
    return rng.uniform(-0.1, 0.1, size=shape + (7,))


# ---------------------------------------------------------------- Bezier


def test_bezier_z_zero_at_liftoff_and_touchdown():
    params = _random_params(_rng(), (64,))
    for s in (0.0, 1.0):
        res = bezier_residual(params, np.full(64, s))
        np.testing.assert_allclose(res[:, 2], 0.0, atol=1e-15)


def test_bezier_endpoints_equal_p0_and_p2():
    params = _random_params(_rng(), (10, 4))
    pts = bezier_points(params)
    assert pts.shape == (10, 4, 3, 3)
    np.testing.assert_allclose(bezier_residual(params, np.zeros((10, 4))), pts[..., 0, :])
    np.testing.assert_allclose(bezier_residual(params, np.ones((10, 4))), pts[..., 2, :])
    np.testing.assert_allclose(pts[..., 0, :2], params[..., 0:2])
    np.testing.assert_allclose(pts[..., 2, :2], params[..., 5:7])


def test_bezier_midpoint_hand_computed():
    # B(0.5) = P0/4 + P1/2 + P2/4.
    params = np.array([[0.04, -0.02, 0.0, 0.1, 0.2, 0.08, 0.02]])
    np.testing.assert_allclose(bezier_residual(params, np.array([0.5])), [[0.03, 0.05, 0.1]])


def test_pair_params_to_legs_mapping():
    params = np.stack([np.zeros(7), np.ones(7)])[None]  # (1,2,7): pair0 = 0, pair1 = 1
    legs = pair_params_to_legs(params)
    assert legs.shape == (1, 4, 7)
    np.testing.assert_array_equal(legs[0, :, 0], [0.0, 1.0, 1.0, 0.0])  # FL, FR, RL, RR


def test_residual_zero_in_stance():
    rng = _rng()
    params = _random_params(rng, (8, 4))
    is_swing = rng.random((8, 4)) < 0.5
    res = residual_for_legs(params, is_swing, rng.random((8, 4)))
    assert np.all(res[~is_swing] == 0.0)
    assert np.all(np.abs(res[is_swing]).sum(-1) > 0.0)


def test_reference_is_nominal_plus_swing_residual():
    rng = _rng()
    n = 16
    phi = rng.uniform(0, 2 * np.pi, n)
    cmd = rng.uniform(-0.5, 0.5, (n, 3))
    params = _random_params(rng, (n, 4))
    ref, is_swing, s = reference_foot_targets(phi, cmd, params, **GAIT)
    nom, is_swing_n, s_n = nominal_foot_targets(phi, cmd, **GAIT)
    np.testing.assert_array_equal(is_swing, is_swing_n)
    np.testing.assert_allclose(ref[~is_swing], nom[~is_swing])
    np.testing.assert_allclose(ref[is_swing], (nom + bezier_residual(params, s))[is_swing])


def test_sample_uniform_in_bounds():
    low, high = -np.arange(1, 8) * 0.01, np.arange(1, 8) * 0.01
    x = sample_uniform(_rng(), low, high, 100)
    assert x.shape == (100, 7)
    assert np.all(x >= low) and np.all(x <= high)


# ---------------------------------------------------------------- CPG


def test_gait_phase_wraps():
    np.testing.assert_allclose(gait_phase(np.array([0.0, 0.125, 0.5, 0.625]), PERIOD), [0, np.pi / 2, 0, np.pi / 2], atol=1e-12)


def test_diagonal_pairs_share_swing_state():
    phi = np.linspace(0, 2 * np.pi, 101, endpoint=False)
    sw = swing_mask(leg_phases(phi))
    assert sw.shape == (101, 4)
    np.testing.assert_array_equal(sw[:, 0], sw[:, 3])  # FL == RR
    np.testing.assert_array_equal(sw[:, 1], sw[:, 2])  # FR == RL
    np.testing.assert_array_equal(sw[:, 0], ~sw[:, 1])  # pairs in opposite phase
    np.testing.assert_array_equal(sw[:, 0], phi < np.pi)  # FL swings first half


def test_swing_apex_equals_step_height():
    # FL/RR at leg phase pi/2 -> s = 0.5 in swing; with zero command xy is neutral.
    pos, is_swing, s = nominal_foot_targets(np.array([np.pi / 2]), np.zeros((1, 3)), **GAIT)
    assert is_swing[0].tolist() == [True, False, False, True]
    np.testing.assert_allclose(s[0], 0.5)
    np.testing.assert_allclose(pos[0, [0, 3], 2], STANCE_Z + STEP_H)
    np.testing.assert_allclose(pos[0, [1, 2], 2], STANCE_Z)


@pytest.mark.parametrize("phi_edge", [np.pi, 2 * np.pi])
def test_continuity_across_transitions(phi_edge):
    # Both edges are a swing->stance transition for one pair and stance->swing for the other.
    rng = _rng()
    n, eps = 32, 1e-7
    cmd = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-1.5, 1.5, n)])
    before, sw_b, _ = nominal_foot_targets(np.full(n, phi_edge - eps), cmd, **GAIT)
    after, sw_a, _ = nominal_foot_targets(np.full(n, phi_edge + eps), cmd, **GAIT)
    assert np.all(sw_b != sw_a)  # every leg actually switched
    assert np.max(np.abs(after - before)) < 1e-6


def test_trajectory_smooth_over_full_cycle():
    # Max step between consecutive samples must shrink with the sample spacing (no jumps).
    cmd = np.array([[0.8, -0.3, 1.0]])
    phi = np.linspace(0, 2 * np.pi, 4001)
    pos, _, _ = nominal_foot_targets(phi, np.repeat(cmd, phi.size, 0), **GAIT)
    assert np.max(np.abs(np.diff(pos, axis=0))) < 1e-3


def test_zero_command_stance_feet_at_neutral():
    phi = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    pos, is_swing, _ = nominal_foot_targets(phi, np.zeros((50, 3)), **GAIT)
    neutral = np.broadcast_to(NEUTRAL_FOOT_XY, (50, 4, 2))
    np.testing.assert_allclose(pos[~is_swing][:, :2], neutral[~is_swing], atol=1e-15)
    np.testing.assert_allclose(pos[~is_swing][:, 2], STANCE_Z)
    np.testing.assert_allclose(pos[..., :2], neutral, atol=1e-15)  # swing stays put too


def test_forward_command_stance_displacement():
    vx = 0.6
    cmd = np.array([[vx, 0.0, 0.0]] * 2)
    # FL/RR stance starts at phi = pi (s=0) and would end at phi -> 2pi (s -> 1).
    phi = np.array([np.pi, 2 * np.pi - 1e-9])
    pos, is_swing, _ = nominal_foot_targets(phi, cmd, **GAIT)
    assert not is_swing[:, 0].any()
    disp = pos[1, 0] - pos[0, 0]
    np.testing.assert_allclose(disp, [-vx * PERIOD / 2, 0.0, 0.0], atol=1e-8)
    # Touchdown point is neutral + d/2 = neutral + 0.075 m in x.
    np.testing.assert_allclose(pos[0, 0, :2], NEUTRAL_FOOT_XY[0] + [0.075, 0.0])


def test_yaw_displacement_hand_computed():
    d = stance_displacement(np.array([[0.0, 0.0, 1.0]]), NEUTRAL_FOOT_XY, PERIOD)
    # omega x r for FL r = (0.1881, 0.12675): (-0.12675, 0.1881), times T/2 = 0.25.
    np.testing.assert_allclose(d[0, 0], [-0.12675 * 0.25, 0.1881 * 0.25])
    assert d.shape == (1, 4, 2)


def test_nominal_shapes():
    n = 7
    pos, is_swing, s = nominal_foot_targets(np.zeros(n), np.zeros((n, 3)), **GAIT)
    assert pos.shape == (n, 4, 3) and is_swing.shape == (n, 4) and s.shape == (n, 4)
    assert pos.dtype == np.float64 and is_swing.dtype == bool
    assert np.all((s >= 0) & (s < 1))


# ---------------------------------------------------------------- kinematics


def test_standing_pose_fk():
    q = np.tile([0.0, 0.9, -1.8], 4)[None]
    feet = foot_positions_base(q)
    assert feet.shape == (1, 4, 3)
    expected_z = -2 * 0.213 * np.cos(0.9)  # = -0.26478
    np.testing.assert_allclose(feet[0, :, 2], expected_z)
    assert abs(expected_z + 0.265) < 1e-3
    np.testing.assert_allclose(feet[0, :, :2], NEUTRAL_FOOT_XY, atol=1e-15)


def test_standing_pose_ik():
    feet = np.concatenate([NEUTRAL_FOOT_XY, np.full((4, 1), -2 * 0.213 * np.cos(0.9))], axis=1)[None]
    q = joint_targets_from_feet(feet)
    assert q.shape == (1, 12)
    np.testing.assert_allclose(q[0], np.tile([0.0, 0.9, -1.8], 4), atol=1e-9)


def test_fk_ik_round_trip_workspace_grid():
    xs = np.linspace(-0.2, 0.2, 9)
    ys = np.linspace(-0.15, 0.15, 7)
    zs = np.linspace(-0.38, -0.12, 9)
    grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    for side in (1.0, -1.0):
        sq = np.sum(grid**2, -1)
        reach = (sq - L1**2 < (L2 + L3) ** 2 * 0.98) & (grid[:, 1] ** 2 + grid[:, 2] ** 2 > L1**2 * 1.02)
        p = grid[reach]
        q = leg_ik(p, side)
        np.testing.assert_allclose(leg_fk(q, side), p, atol=1e-9)
        assert np.all(q[:, 2] <= 0.0)  # knee-backward branch


def test_ik_fk_round_trip_joint_space():
    rng = _rng()
    q = np.column_stack([rng.uniform(-0.8, 0.8, 400), rng.uniform(-1.0, 2.5, 400), rng.uniform(-2.7, -0.3, 400)])
    # IK returns the branch with the foot below the thigh in the leg plane (z' < 0).
    q = q[L2 * np.cos(q[:, 1]) + L3 * np.cos(q[:, 1] + q[:, 2]) > 1e-3]
    assert len(q) > 200
    for side in (1.0, -1.0):
        np.testing.assert_allclose(leg_ik(leg_fk(q, side), side), q, atol=1e-9)


def test_batched_base_fk_ik():
    rng = _rng()
    n = 5
    q = np.tile([0.0, 0.9, -1.8], (n, 4)) + rng.uniform(-0.3, 0.3, (n, 12))
    feet = foot_positions_base(q)
    assert feet.shape == (n, 4, 3)
    np.testing.assert_allclose(joint_targets_from_feet(feet), q, atol=1e-9)
    # Per-leg FK matches the base-frame batch for a right leg (FR, index 1).
    np.testing.assert_allclose(feet[:, 1] - [0.1881, -0.04675, 0.0], leg_fk(q[:, 3:6], LEG_SIDE[1]))


def test_footprint_to_base_flat():
    p = np.zeros((2, 4, 3))
    out = footprint_to_base(p, np.array([0.3, 0.25]))
    np.testing.assert_allclose(out[0, :, 2], -0.3)
    np.testing.assert_allclose(out[1, :, 2], -0.25)


def test_footprint_to_base_tilted_hand_computed():
    h, r = 0.3, 0.2
    # Ground point below the base with positive roll (left side up): base sees it at (0, -h sin r, -h cos r).
    out = footprint_to_base(np.zeros((1, 4, 3)), np.array([h]), roll=np.array([r]), pitch=np.array([0.0]))
    np.testing.assert_allclose(out[0, 0], [0.0, -h * np.sin(r), -h * np.cos(r)])
    # Pitch about y: foot at (0.2, 0, 0): base = (c*0.2 + s*h, 0, s*0.2 - c*h).
    pt = 0.1
    p = np.zeros((1, 4, 3))
    p[..., 0] = 0.2
    out = footprint_to_base(p, np.array([h]), roll=None, pitch=np.array([pt]))
    c, s = np.cos(pt), np.sin(pt)
    np.testing.assert_allclose(out[0, 0], [c * 0.2 + s * h, 0.0, s * 0.2 - c * h])


def test_footprint_base_round_trip():
    rng = _rng()
    n = 6
    p = rng.uniform(-0.3, 0.3, (n, 4, 3))
    h, roll, pitch = rng.uniform(0.2, 0.35, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n)
    back = base_to_footprint(footprint_to_base(p, h, roll, pitch), h, roll, pitch)
    np.testing.assert_allclose(back, p, atol=1e-12)


def test_reference_to_joints_pipeline_shapes():
    rng = _rng()
    n = 4
    params = pair_params_to_legs(rng.uniform(-0.03, 0.03, (n, 2, 7)))
    pos, _, _ = reference_foot_targets(rng.uniform(0, 6, n), rng.uniform(-0.5, 0.5, (n, 3)), params, **GAIT)
    q = joint_targets_from_feet(footprint_to_base(pos, np.full(n, 0.27), np.zeros(n), np.zeros(n)))
    assert q.shape == (n, 12) and np.all(np.isfinite(q))


def test_foot_references_with_updated_goals_equal_the_pure_function():
    rng = _rng()
    n = 6
    cmd, params = rng.uniform(-0.5, 0.5, (n, 3)), pair_params_to_legs(rng.uniform(-0.03, 0.03, (n, 2, 7)))
    refs = FootReferences(np.zeros((n, 3)), np.zeros((n, 4, 7)), **GAIT)
    refs.update(np.arange(n), cmd, params)
    new_cmd, new_params = rng.uniform(-0.5, 0.5, (2, 3)), pair_params_to_legs(rng.uniform(-0.03, 0.03, (2, 2, 7)))
    refs.update(np.array([1, 4]), new_cmd, new_params)  # two envs get new goals, the rest keep theirs
    cmd[[1, 4]], params[[1, 4]] = new_cmd, new_params
    phi = rng.uniform(0, 2 * np.pi, n)
    for got, want in zip(refs.at(phi), reference_foot_targets(phi, cmd, params, **GAIT)):
        np.testing.assert_array_equal(got, want)
    ids = np.array([4, 0])
    for got, want in zip(refs.at(phi[ids], ids), reference_foot_targets(phi[ids], cmd[ids], params[ids], **GAIT)):
        np.testing.assert_array_equal(got, want)
