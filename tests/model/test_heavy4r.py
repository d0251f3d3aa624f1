"""docs/BENCHMARK.md §3 check values for the benchmark heavy-duty 4R."""

from __future__ import annotations

import numpy as np
import pytest

import amgc


def test_tip_position_at_check_configuration():
    robot = amgc.robots.heavy_duty_4r()
    q = np.deg2rad([-10.0, 70.0, -90.0, -70.0])
    p = robot.forward_kinematics(q).T_world_tip[:3, 3]
    assert np.allclose(p, [4.919, -0.867, -0.973], atol=5e-4)
    p_d0 = np.array([5.5, 0.25, -0.433])
    assert np.linalg.norm(p - p_d0) == pytest.approx(1.370, abs=1e-3)


def test_static_torques_at_desired_start():
    robot = amgc.robots.heavy_duty_4r()
    q = np.deg2rad([2.60, 55.81, -80.19, -65.62])
    tau = robot.gravity_torques(q) / 1e3
    assert np.allclose(tau, [0.0, 127.0, 59.5, 0.0], atol=0.1)


def test_mass_reach_and_density_scale():
    robot = amgc.robots.heavy_duty_4r()
    assert robot.total_mass == pytest.approx(9350.0)
    q = np.deg2rad([0.0, 0.0, 0.0, -90.0])  # boom and arm horizontal, tool vertical
    assert robot.forward_kinematics(q).T_world_tip[0, 3] == pytest.approx(7.0)
    heavy = amgc.robots.heavy_duty_4r(density_scale=1.1)
    assert heavy.total_mass == pytest.approx(1.1 * 9350.0)
    assert np.allclose(heavy.gravity_torques(q), 1.1 * robot.gravity_torques(q))
    assert np.allclose(robot.with_density_scale(1.1).spatial_inertias, heavy.spatial_inertias)


def test_gravity_points_down_the_z_axis():
    robot = amgc.robots.heavy_duty_4r()
    assert np.allclose(robot.gravity, [0.0, 0.0, 9.81])
    assert np.allclose(robot.base_acceleration, [0, 0, 0, 0, 0, -9.81])


def test_model_is_immutable():
    robot = amgc.robots.heavy_duty_4r()
    with pytest.raises(Exception):
        robot.bodies[0].spatial_inertia[0, 0] = 1.0
    with pytest.raises(Exception):
        robot.gravity[2] = 0.0
    with pytest.raises(Exception):
        robot.name = "other"
