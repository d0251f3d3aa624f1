"""Default home and default reference of any arm."""

from __future__ import annotations

import numpy as np
import pytest

import amgc
from amgc.errors import InputError
from amgc.lie.so3 import log_so3
from amgc.model.home import conditioning, default_home, search_box
from amgc.sim.references import (
    PositionCircleReference,
    default_reference,
    default_reference_name,
    make_reference,
)


def test_default_home_is_deterministic_inside_the_limits_and_well_conditioned():
    ur5 = amgc.robots.load("ur5")
    h = default_home(ur5)
    assert np.array_equal(h, default_home(ur5))
    lo, hi = search_box(ur5)
    assert np.all(h >= lo) and np.all(h <= hi)
    mid = np.array([0.5 * sum(j.position_limits) for j in ur5.joints])
    assert conditioning(ur5, mid) < -20  # the middle of UR5's limits is singular
    assert conditioning(ur5, h) > conditioning(ur5, mid) + 20
    assert np.linalg.svd(ur5.body_jacobian(h), compute_uv=False).min() > 1e-2
    G = ur5.gravity_torques(h)
    assert np.all(np.abs(G) <= 0.5 * np.array([j.effort_limit for j in ur5.joints]) + 1e-9)


def test_benchmark_4r_home_is_unchanged():
    assert np.array_equal(default_home(amgc.robots.heavy_duty_4r()), np.zeros(4))


@pytest.mark.parametrize("n, name", [(1, "joint-sine"), (2, "joint-sine"), (3, "position-circle"),
                                     (5, "position-circle"), (6, "pose-circle"), (9, "pose-circle")])
def test_default_reference_fits_the_joint_count(n, name):
    robot = amgc.robots.random_chain(n, 4)
    assert default_reference_name(robot) == name
    ref = default_reference(robot)
    assert ref.name == name
    ref.validate(np.linspace(0.0, 10.0, 21))
    assert default_reference_name(amgc.robots.heavy_duty_4r()) == "circle"


def test_pose_circle_refuses_five_joints_and_points_at_position_circle():
    so101 = amgc.robots.load("so101")
    with pytest.raises(InputError, match="position-circle"):
        make_reference("pose-circle", so101, q_home=default_home(so101))


def _fd_errors(ref, t, h):
    s0, sp, sm = ref.sample(t), ref.sample(t + h), ref.sample(t - h)
    e1 = np.abs((sp.q - sm.q) / (2 * h) - s0.dq).max()
    e2 = np.abs((sp.dq - sm.dq) / (2 * h) - s0.ddq).max()
    return e1, e2


@pytest.mark.parametrize("n", [3, 4, 5])
def test_position_circle_tracks_the_circle_with_exact_derivatives(n):
    robot = amgc.robots.random_chain(n, 4)
    ref = PositionCircleReference(robot, q_home=default_home(robot))
    t = np.linspace(0.0, 10.0, 101)
    s = ref.sample(t)
    fk = np.array([robot.forward_kinematics(q).T_world_tip[:3, 3] for q in s.q])
    assert np.abs(fk - s.p_tip).max() < 1e-9
    assert np.linalg.norm(s.p_tip - s.p_tip[0], axis=1).max() == pytest.approx(0.2, rel=1e-3)  # diameter
    # central differences: second order (the error falls 4x when h halves)
    times = np.array([1.3, 4.1, 7.7])
    a, b = _fd_errors(ref, times, 0.02), _fd_errors(ref, times, 0.01)
    for coarse, fine in zip(a, b):
        assert coarse < 1e-3 and 3.6 < coarse / fine < 4.4


def test_singularity_error_suggests_home():
    robot = amgc.robots.load("ur5")
    with pytest.raises(InputError, match="--home"):
        make_reference("pose-circle", robot, q_home=np.zeros(6)).validate([0.0, 1.0])


def _orientation_stats(ref):
    s = ref.sample(np.linspace(0.0, 10.0, 201))
    R0 = s.T_tip[0, :3, :3]
    angle = [np.linalg.norm(log_so3(R0.T @ T[:3, :3])) for T in s.T_tip]
    tool_pitch = np.arccos(np.clip(s.T_tip[:, 2, 2], -1.0, 1.0))  # tool (z) axis to the vertical
    return np.degrees(max(angle)), np.degrees(np.ptp(tool_pitch))


def test_position_circle_holds_the_orientation_the_arm_can_hold():
    """SO-101 (5 joints: pan, three parallel pitch joints, roll): with the orientation task
    (default) the tool's pitch stays within 5 deg over the circle and the whole orientation
    error is a third of the free one (measured: pitch range 3.7 vs 51 deg, largest error 16.8
    vs 56 deg; the rest is the yaw the pan must make)."""
    robot = amgc.robots.load("so101")
    q_home = default_home(robot)
    held = _orientation_stats(PositionCircleReference(robot, q_home=q_home))
    free = _orientation_stats(PositionCircleReference(robot, q_home=q_home, orientation_gain=0.0, check_limits=False))
    assert held[1] < 5.0 < 20.0 < free[1]
    assert held[0] < 0.4 * free[0]
