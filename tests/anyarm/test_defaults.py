"""Robot-scaled default gains (amgc.control.defaults, docs/GAINS.md)."""

from __future__ import annotations

import numpy as np
import pytest

import amgc
from amgc.control import defaults
from amgc.control.registry import make_controller
from amgc.lie import se3
from amgc.model.home import default_home, is_benchmark_4r

ALL = ("mgc", "amgc", "vdc", "gic", "ctc", "slotine-li", "lee-natural")


def spread_chain(n: int, seed: int) -> amgc.Robot:
    """A random chain whose link masses span 0.05 .. 500 kg (both ends present)."""
    r = amgc.robots.random_chain(n, seed)
    rng = np.random.default_rng(seed + 100)
    target = np.exp(rng.uniform(np.log(0.05), np.log(500.0), n))
    target[0], target[-1] = 500.0, 0.05
    scale = target / np.array([b.mass for b in r.bodies])
    return r.with_inertias(r.spatial_inertias * scale[:, None, None])


@pytest.mark.parametrize("name", ALL)
def test_benchmark_4r_keeps_the_papers_gains_exactly(name):
    """No gains given on the 4R (any density, any base pose) = the gains written out."""
    paper = defaults.paper_gains(name)
    for robot in (amgc.robots.heavy_duty_4r(), amgc.robots.heavy_duty_4r(density_scale=1.1),
                  amgc.robots.heavy_duty_4r().with_base_pose(se3.exp(np.array([0.1, 0.2, 0.3, 1, 2, 3])))):
        assert is_benchmark_4r(robot)
        implicit = make_controller(name, robot).gains()
        explicit = make_controller(name, robot, **paper).gains()
        assert implicit == explicit
        assert make_controller(name, robot, dt=1e-3).gains() == explicit


def test_paper_values_are_the_published_ones():
    g = defaults.default_gains("mgc", amgc.robots.heavy_duty_4r())
    assert tuple(g["Gamma"]) == (30.0, 30.0, 30.0, 20.0, 0.1, 10.0) and g["Kv"] == 2000.0
    a = defaults.default_gains("amgc", amgc.robots.heavy_duty_4r())
    assert a["gamma"] == 1e4 and a["sigma"] == 0.1


def _body_jacobians(robot, q):
    data = robot.kinematics(q, robot.create_data())
    J = np.zeros((robot.dof, 6, robot.dof))
    for i in range(robot.dof):
        for j in range(i + 1):
            J[i, :, j] = se3.Ad(se3.inverse(data.T_world[i]) @ data.T_world[j]) @ robot.screws[j]
    return J


@pytest.mark.parametrize("n", [2, 5, 9])
def test_body_velocity_gains_give_one_joint_space_bandwidth(n, rng):
    """K_v,i = kappa M_i and k_a = kappa I_m: the joint-space damping is kappa M(q) at every q,
    however unequal the links (0.05 .. 500 kg)."""
    robot = spread_chain(n, n)
    g = defaults.default_gains("mgc", robot)
    kappa, lam = defaults.bandwidths(robot)
    for _ in range(3):
        q = rng.uniform(-np.pi, np.pi, n)
        J = _body_jacobians(robot, q)
        D = np.einsum("kai,kab,kbj->ij", J, g["Kv"], J) + np.diag(g["k_a"])
        M = robot.mass_matrix(q)
        assert np.abs(D - kappa * M).max() <= 1e-10 * np.abs(kappa * M).max()
    assert np.allclose(g["Gamma"], lam) and lam == pytest.approx(kappa / 2)


def test_bandwidth_is_limited_by_the_arm_and_by_the_control_period():
    robot = spread_chain(6, 1)
    g = float(np.linalg.norm(robot.gravity))
    k_arm = defaults.N_ARM * np.sqrt(g / amgc.model.home.reach(robot))
    assert defaults.bandwidths(robot, 1e-4)[0] == pytest.approx(k_arm)
    assert defaults.bandwidths(robot, 0.05)[0] == pytest.approx(defaults.C_DT / 0.05)
    slow = make_controller("ctc", robot, dt=0.05).gains()
    lam = defaults.C_DT / 0.05 / 2
    assert np.allclose(slow["kp"], lam**2) and np.allclose(slow["kd"], 2 * lam)


def test_joint_space_and_task_space_gains_respect_the_bandwidth():
    """Slotine-Li's fastest velocity mode is kappa at home; GIC's damping and stiffness stay
    within 2 kappa M and 2 lam kappa M (so the discrete loop is stable at dt)."""
    robot = spread_chain(7, 3)
    kappa, lam = defaults.bandwidths(robot)
    q = default_home(robot)
    M = robot.mass_matrix(q)
    J = _body_jacobians(robot, q)
    sl = defaults.default_gains("slotine-li", robot)
    D = sl["Kv"] * np.einsum("kai,kaj->ij", J, J)
    assert np.max(np.real(np.linalg.eigvals(np.linalg.solve(M, D)))) == pytest.approx(kappa, rel=1e-9)
    gic = defaults.default_gains("gic", robot)
    Jt = robot.body_jacobian(q)
    Kd = Jt.T @ gic["K_d"] @ Jt
    K = Jt[3:].T @ gic["K_p"] @ Jt[3:] + Jt[:3].T @ (2 * gic["K_R"]) @ Jt[:3]
    assert np.max(np.real(np.linalg.eigvals(np.linalg.solve(M, Kd)))) <= 2 * kappa * 1.01
    assert np.max(np.real(np.linalg.eigvals(np.linalg.solve(M, K)))) <= 2 * lam * kappa * 1.01


def test_given_gains_win_over_defaults():
    robot = spread_chain(3, 0)
    c = make_controller("mgc", robot, dt=1e-3, Kv=5.0)
    assert c.gains()["Kv"] == 5.0
    assert make_controller("amgc", robot, dt=2e-3).dt == 2e-3
