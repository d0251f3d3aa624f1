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


def _assert_gic_within_bandwidth(robot):
    """GIC's damping and stiffness modes stay within 20 kappa and 4 lam kappa at every sample
    of the default reference (the discrete bound is 2/dt = 2000/s; kappa is 10 to 30/s)."""
    kappa, lam = defaults.bandwidths(robot)
    gic = defaults.default_gains("gic", robot)
    S = np.zeros((6, 6))
    S[:3, :3], S[3:, 3:] = defaults.rotational_stiffness(gic["K_R"]), gic["K_p"]
    for q in defaults._reference_samples(robot):
        M, Jt = robot.mass_matrix(q), robot.body_jacobian(q)
        damping = np.real(np.linalg.eigvals(np.linalg.solve(M, Jt.T @ gic["K_d"] @ Jt)))
        stiffness = np.real(np.linalg.eigvals(np.linalg.solve(M, Jt.T @ S @ Jt)))
        assert damping.max() <= 20 * kappa and stiffness.max() <= 4 * lam * kappa, robot.dof


def test_joint_space_and_task_space_gains_respect_the_bandwidth():
    """Slotine-Li's fastest velocity mode is kappa at home; GIC's damping and stiffness stay
    within a small multiple of 2 kappa M and lam kappa M along the whole default reference
    (so the discrete loop is stable at dt), on a 7-joint chain whose links weigh 0.05..500 kg."""
    robot = spread_chain(7, 3)
    kappa, lam = defaults.bandwidths(robot)
    q = default_home(robot)
    M = robot.mass_matrix(q)
    J = _body_jacobians(robot, q)
    sl = defaults.default_gains("slotine-li", robot)
    D = sl["Kv"] * np.einsum("kai,kaj->ij", J, J)
    assert np.max(np.real(np.linalg.eigvals(np.linalg.solve(M, D)))) == pytest.approx(kappa, rel=1e-9)
    _assert_gic_within_bandwidth(robot)


@pytest.mark.slow
@pytest.mark.parametrize("n", [3, 4, 5, 6, 8, 9])
def test_gic_gains_respect_the_bandwidth_along_the_reference(n):
    """The chains of tests/anyarm/test_runs.py: with gains shaped at home only, the 5-joint
    chain's damping reached 300 kappa half a circle later and the run diverged."""
    _assert_gic_within_bandwidth(spread_chain(n, n))


def test_gic_rotational_gain_gives_the_asked_small_angle_stiffness(rng):
    """The Hessian of GIC's potential at R = R_d is tr(K_R) 1 - K_R (finite differences of the
    elastic wrench), and rotational_gain meets a stiffness S where it can and stays below it
    (and SPD) where S violates the triangle inequality of its eigenvalues."""
    from amgc.control.gic import elastic_wrench
    from amgc.lie import so3

    R_d = so3.exp_so3(rng.normal(size=3))
    T_d = np.eye(4)
    T_d[:3, :3] = R_d
    for spread in (4.0, 1e4):
        U = so3.exp_so3(rng.normal(size=3))
        S = U @ np.diag([2.0, 3.0, spread]) @ U.T
        K_R = defaults.rotational_gain(S)
        assert np.all(np.linalg.eigvalsh(K_R) > 0)
        h = 1e-6
        H = np.empty((3, 3))
        for k in range(3):
            T = T_d.copy()
            T[:3, :3] = R_d @ so3.exp_so3(h * np.eye(3)[k])
            H[:, k] = elastic_wrench(T, T_d, np.eye(3), K_R)[:3] / h
        assert np.allclose(H, defaults.rotational_stiffness(K_R), rtol=1e-5, atol=1e-5)
        if spread == 4.0:
            assert np.allclose(defaults.rotational_stiffness(K_R), S)
        else:
            assert np.all(np.linalg.eigvalsh(S - defaults.rotational_stiffness(K_R)) > -1e-9)


def test_given_gains_win_over_defaults():
    robot = spread_chain(3, 0)
    c = make_controller("mgc", robot, dt=1e-3, Kv=5.0)
    assert c.gains()["Kv"] == 5.0
    assert make_controller("amgc", robot, dt=2e-3).dt == 2e-3
