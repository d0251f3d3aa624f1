"""MGC module equations against independent evaluations.

- ``A^r_i`` is the time derivative of ``V^r_i`` along a trajectory (central differences);
- ``ddtheta^r_i`` is the time derivative of ``dtheta^r_i`` (eq. ``dthetar``);
- ``Fri`` reduces to the inverse-dynamics wrench ``Fi`` when ``V^r = V`` and ``A^r = A``;
- the feed-forward is exact: on the desired trajectory the torque is the inverse dynamics.
"""

from __future__ import annotations

import numpy as np
import pytest

import amgc
from amgc.control.mgc import ModularGeometricController
from amgc.errors import InputError
from amgc.model.robots import random_chain


def _trajectory(n: int, seed: int):
    """Smooth actual and desired joint trajectories with exact derivatives."""
    rng = np.random.default_rng(seed)
    a, w, ph = rng.normal(size=(3, n)) * [[0.4], [1.5], [1.0]]
    b, v, ps = rng.normal(size=(3, n)) * [[0.4], [1.2], [1.0]]
    off = rng.normal(scale=0.3, size=n)

    def actual(t):
        return a * np.sin(w * t + ph), a * w * np.cos(w * t + ph)

    def desired(t):
        q = off + b * np.sin(v * t + ps)
        return q, b * v * np.cos(v * t + ps), -b * v * v * np.sin(v * t + ps)

    return actual, desired


@pytest.mark.parametrize("robot", [amgc.robots.heavy_duty_4r(armature=10.0), random_chain(6, 4)], ids=["4r", "chain6"])
def test_required_acceleration_is_derivative_of_required_twist(robot):
    """Gravity rides along as the base acceleration A_0 (docs/BENCHMARK.md §1), so
    ``dV^r_i/dt = A^r_i - Ad_{T_i^{-1}} A_0`` with ``T_i`` the body's actual world pose."""
    from amgc.lie import se3

    ctrl = ModularGeometricController(robot, k_a=5.0, plant_wrench_diagnostics=False)
    actual, desired = _trajectory(robot.dof, 3)

    def tick(t):
        q, dq = actual(t)
        ctrl.step(t, q, dq, *desired(t))
        st = ctrl.state
        T = robot.forward_kinematics(q).T_world_body
        gravity = np.array([se3.Ad_inv(Ti) @ robot.base_acceleration for Ti in T])
        return (
            st.V_r.copy(),
            st.A_r - gravity,
            st.dtheta_r.copy(),
            st.ddtheta_r.copy(),
            st.eta.copy(),
            st.eta_dot.copy(),
        )

    t0, h = 0.7, 1e-5
    Vr_p, _, dr_p, _, eta_p, _ = tick(t0 + h)
    Vr_m, _, dr_m, _, eta_m, _ = tick(t0 - h)
    Vr, Ar, dr, ddr, eta, eta_dot = tick(t0)
    scale = max(1.0, np.abs(Ar).max())
    assert np.abs((eta_p - eta_m) / (2 * h) - eta_dot).max() < 1e-6 * max(1.0, np.abs(eta_dot).max())
    assert np.abs((Vr_p - Vr_m) / (2 * h) - Ar).max() < 1e-6 * scale
    assert np.abs((dr_p - dr_m) / (2 * h) - ddr).max() < 1e-6 * max(1.0, np.abs(ddr).max())


@pytest.mark.parametrize("robot", [amgc.robots.heavy_duty_4r(armature=25.0), random_chain(5, 8), random_chain(7, 9)],
                         ids=["4r", "chain5", "chain7"])
def test_feedforward_is_exact_on_the_desired_trajectory(robot):
    """``theta = theta^d``: e = I, eta = 0, V^r = V = V^d, A^r = A^d, so Fri gives the wrenches
    of eq. Fi and tau equals the inverse dynamics, and dthetar holds without residual."""
    ctrl = ModularGeometricController(robot, k_a=3.0)
    _, desired = _trajectory(robot.dof, 5)
    for t in (0.0, 0.4, 1.3):
        q, dq, ddq = desired(t)
        tau = ctrl.step(t, q, dq, q, dq, ddq)
        data = robot.create_data()
        tau_id = robot.inverse_dynamics(q, dq, ddq, data)
        assert np.allclose(tau, tau_id, rtol=1e-10, atol=1e-8 * np.abs(tau_id).max())
        assert np.allclose(ctrl.state.F_r, data.F, rtol=1e-10, atol=1e-8 * np.abs(data.F).max())
        assert np.allclose(ctrl.state.dtheta_r, dq, atol=1e-12)
        assert ctrl.diagnostics()["dthetar_residual"].max() < 1e-12
        assert ctrl.diagnostics()["lyapunov_total"][0] < 1e-20


def test_required_wrench_takes_only_the_childs_wrench():
    """Changing body 1's inertia changes only F^r of body 1 and its ancestors."""
    robot = random_chain(4, 2)
    _, desired = _trajectory(4, 1)
    q, dq, ddq = desired(0.3)
    qa = q + 0.05
    c1 = ModularGeometricController(robot)
    c1.step(0.3, qa, dq, q, dq, ddq)
    F1 = c1.state.F_r.copy()
    M = robot.spatial_inertias.copy()
    M[1] *= 2.0
    c2 = ModularGeometricController(robot.with_inertias(M))
    c2.step(0.3, qa, dq, q, dq, ddq)
    F2 = c2.state.F_r
    assert np.allclose(F1[2:], F2[2:], rtol=1e-13)
    assert not np.allclose(F1[:2], F2[:2])


def test_gain_validation_names_the_gain():
    robot = amgc.robots.heavy_duty_4r()
    with pytest.raises(InputError, match="Gamma"):
        ModularGeometricController(robot, Gamma=[1.0, 2.0])
    with pytest.raises(InputError, match="Kv"):
        ModularGeometricController(robot, Kv=np.ones((5, 5)))
    with pytest.raises(InputError, match=r"k_a: expected non-negative values, got -1.0 at index \(0,\)"):
        ModularGeometricController(robot, k_a=-1.0)


def test_inertia_scaled_damping_option():
    robot = random_chain(5, 3)
    a = ModularGeometricController(robot, Kv_per_inertia=20.0)
    b = ModularGeometricController(robot, Kv=20.0 * robot.spatial_inertias)
    assert np.allclose(a.Kv, b.Kv)
    with pytest.raises(InputError, match="Kv_per_inertia"):
        ModularGeometricController(robot, Kv_per_inertia=-1.0)
