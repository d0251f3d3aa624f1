"""The benchmark controllers: VDC (``amgc.control.vdc``) and geometric impedance control
(``amgc.control.gic``).

- feed-forward exactness: with a perfect model and a perfect start both return the inverse
  dynamics of the desired motion (VDC on any chain, armature included; GIC on chains whose
  tip Jacobian has full column rank: UR5, a random 6-dof chain, and the 4R);
- the 4R tracks a joint-sine reference from a perfect start under GIC to < 1e-6 m;
- closed-loop convergence on the heavy 4R from the benchmark check configuration;
- the two skew-symmetric Coriolis choices of VDC and the ``d/dt Ad_{g_ed}`` formula of GIC
  (against finite differences);
- bad gains raise :class:`amgc.errors.InputError` naming the gain.

The closed loops are integrated here with a plain RK4 on ``robot.forward_dynamics``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import amgc
from amgc.control.gic import Ad_dot, GeometricImpedanceController, elastic_wrench
from amgc.control.vdc import VirtualDecompositionController, lie_coriolis, zhu_coriolis
from amgc.errors import InputError
from amgc.lie import se3
from amgc.model.robots import heavy_duty_4r, random_chain

Q0_DEG = (-10.0, 70.0, -90.0, -70.0)
QD_DEG = (2.60, 55.81, -80.19, -65.62)


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def heavy4r():
    return heavy_duty_4r()


@pytest.fixture(scope="module")
def ur5(ur5_urdf):
    """The UR5 from ``example-robot-data`` (tip ``tool0``)."""
    return amgc.Robot.from_urdf(ur5_urdf, tip="tool0")


def _robot(name: str):
    if name == "heavy4r_armature":
        return heavy_duty_4r(armature=25.0)
    if name == "chain6":
        return random_chain(6, seed=11)
    if name == "chain7":
        return random_chain(7, seed=3)
    raise AssertionError(name)


# ---------------------------------------------------------------------------- RK4 loop
def _rk4(acc, t, q, dq, dt):
    """One RK4 step of ``ddq = acc(t, q, dq)``."""
    k1q, k1v = dq, acc(t, q, dq)
    k2q, k2v = dq + 0.5 * dt * k1v, acc(t + 0.5 * dt, q + 0.5 * dt * k1q, dq + 0.5 * dt * k1v)
    k3q, k3v = dq + 0.5 * dt * k2v, acc(t + 0.5 * dt, q + 0.5 * dt * k2q, dq + 0.5 * dt * k2v)
    k4q, k4v = dq + dt * k3v, acc(t + dt, q + dt * k3q, dq + dt * k3v)
    return (q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q),
            dq + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))


def _tip_position(robot, q):
    return robot.forward_kinematics(q).T_world_tip[:3, 3]


# ---------------------------------------------------------------------------- VDC
def test_vdc_coriolis_choices_are_skew_and_reproduce_euler_poincare(rng):
    robot = random_chain(5, seed=2)
    for M in robot.spatial_inertias:
        for _ in range(5):
            V = rng.normal(size=6)
            ep = se3.coad(V) @ M @ V  # ad_V^T (M V)
            for C in (zhu_coriolis(M, V[:3]), lie_coriolis(M, V)):
                assert np.abs(C + C.T).max() < 1e-12 * np.abs(M).max() * np.abs(V).max()
                np.testing.assert_allclose(C @ V, -ep, atol=1e-12 * np.abs(ep).max())
            # Zhu's C depends on omega only.
            W = V.copy()
            W[3:] = rng.normal(size=3)
            np.testing.assert_array_equal(zhu_coriolis(M, V[:3]), zhu_coriolis(M, W[:3]))


@pytest.mark.parametrize("coriolis", ["zhu", "lie"])
@pytest.mark.parametrize("name", ["heavy4r_armature", "chain7", "ur5"])
def test_vdc_feedforward_is_inverse_dynamics_at_perfect_start(name, coriolis, rng, request):
    robot = request.getfixturevalue("ur5") if name == "ur5" else _robot(name)
    n = robot.dof
    ctrl = VirtualDecompositionController(robot, lam=3.0, Kv=500.0, k_a=10.0, coriolis=coriolis)
    for _ in range(3):
        q, dq, ddq = rng.normal(size=(3, n))
        tau = ctrl.step(0.0, q, dq, q, dq, ddq)
        ref = robot.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(tau, ref, rtol=0, atol=1e-11 * max(1.0, np.abs(ref).max()))
        # ... and the required twists are the actual ones.
        assert ctrl.diagnostics()["twist_error_norm"].max() < 1e-12 * max(1.0, np.abs(dq).max())


def test_vdc_feedback_opposes_the_error(heavy4r):
    """Zero velocity, position error only: VDC's torque minus gravity pushes toward q_d."""
    q_d = np.deg2rad(QD_DEG)
    z = np.zeros(4)
    ctrl = VirtualDecompositionController(heavy4r)
    for j in range(4):
        q = q_d.copy()
        q[j] -= 0.01
        tau = ctrl.step(0.0, q, z, q_d, z, z) - heavy4r.gravity_torques(q)
        assert tau[j] > 0.0


def test_vdc_gain_forms(heavy4r):
    n = heavy4r.dof
    K = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) * 100
    for Kv in (100.0, np.diag(K), K, np.broadcast_to(K, (n, 6, 6))):
        c = VirtualDecompositionController(heavy4r, lam=[1, 2, 3, 4], Kv=Kv)
        assert c.Kv.shape == (n, 6, 6)
    c = VirtualDecompositionController(heavy4r, Kv=np.broadcast_to(K, (n, 6, 6)))
    np.testing.assert_array_equal(c.Kv[2], K)
    g = json.loads(json.dumps(c.gains()))
    assert g["lam"] == [5.0] * 4 and g["k_a"] == [0.0] * 4 and g["coriolis"] == "zhu"
    assert np.allclose(g["Kv"], K)


# ---------------------------------------------------------------------------- GIC
@pytest.mark.parametrize("name", ["ur5", "chain6", "heavy4r_armature"])
def test_gic_feedforward_is_inverse_dynamics_at_perfect_start(name, rng, request):
    """n = 6 (UR5, random chain with armature and prismatic joints) and n = 4 < 6 (the 4R,
    full column rank, where ``J^-1 = J^+`` and ``J^T J^-T = 1``)."""
    robot = request.getfixturevalue("ur5") if name == "ur5" else _robot(name)
    n = robot.dof
    ctrl = GeometricImpedanceController(robot, K_p=300.0, K_R=50.0, K_d=20.0)
    for _ in range(3):
        q, dq, ddq = rng.normal(size=(3, n))
        tau = ctrl.step(0.0, q, dq, q, dq, ddq)
        ref = robot.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(tau, ref, rtol=0, atol=1e-10 * max(1.0, np.abs(ref).max()))
        d = ctrl.diagnostics()
        assert d["position_error"][0] < 1e-12 and d["rotation_error"][0] < 1e-12
        assert d["twist_error_norm"][0] < 1e-11 * max(1.0, np.abs(dq).max())


def test_gic_dynamically_consistent_inverse(rng):
    for robot in (random_chain(7, seed=3), heavy_duty_4r()):
        ctrl = GeometricImpedanceController(robot)
        q, dq = rng.normal(size=(2, robot.dof))
        _, J, _, M, _, _ = ctrl._actual_terms(q, dq)
        Ji = ctrl.consistent_inverse(J, M)
        Minv = np.linalg.inv(M)
        # The defining formula, M^-1 J^T (J M^-1 J^T)^+ (pinv of a rank-min(n,6) 6x6 matrix).
        ref = Minv @ J.T @ np.linalg.pinv(J @ Minv @ J.T, rcond=1e-10)
        np.testing.assert_allclose(Ji, ref, atol=1e-8 * np.abs(ref).max())
        if robot.dof < 6:
            np.testing.assert_allclose(Ji @ J, np.eye(robot.dof), atol=1e-10)
        else:
            np.testing.assert_allclose(J @ Ji, np.eye(6), atol=1e-10)


def test_ad_dot_matches_finite_differences(rng):
    """``d/dt Ad_{g^-1 g_d}`` for ``dg/dt = g V_b^``, ``dg_d/dt = g_d V_d^`` (eq. G4)."""
    for _ in range(5):
        g0, gd0 = se3.exp(rng.normal(size=6)), se3.exp(rng.normal(size=6))
        V_b, V_d = rng.normal(size=6), rng.normal(size=6)

        def Ad_ed(t):
            return se3.Ad(se3.inverse(g0 @ se3.exp(t * V_b)) @ gd0 @ se3.exp(t * V_d))

        h = 1e-6
        fd = (Ad_ed(h) - Ad_ed(-h)) / (2 * h)
        np.testing.assert_allclose(Ad_dot(Ad_ed(0.0), V_d, V_b), fd, atol=1e-7 * np.abs(fd).max())


def test_gic_desired_twist_derivative_matches_finite_differences(rng):
    """``dV*_d`` (G1, G3, G4: recursion accelerations, Ad_dot) against a central difference of
    ``V*_d(t) = Ad_{g(q(t))^-1 g_d(q_d(t))} J_b(q_d(t)) dq_d(t)`` along quadratic joint paths."""
    robot = random_chain(6, seed=4)
    ctrl = GeometricImpedanceController(robot)
    q0, dq0, ddq0, qd0, dqd0, ddqd0 = rng.normal(size=(6, robot.dof))

    def V_star(t, with_derivative=False):
        q, dq = q0 + t * dq0 + 0.5 * t * t * ddq0, dq0 + t * ddq0
        qd, dqd = qd0 + t * dqd0 + 0.5 * t * t * ddqd0, dqd0 + t * ddqd0
        T = robot.forward_kinematics(q).T_world_tip
        V_b = robot.body_jacobian(q) @ dq
        T_d, V_d, dV_d = (a.copy() for a in ctrl.desired_tip_motion(qd, dqd, ddqd0))
        np.testing.assert_allclose(V_d, robot.body_jacobian(qd) @ dqd, atol=1e-12)
        V_ds, dV_ds = ctrl.tip_reference(T, V_b, T_d, V_d, dV_d)
        return (V_ds, dV_ds) if with_derivative else V_ds

    h = 1e-6
    fd = (V_star(h) - V_star(-h)) / (2 * h)
    _, dV_ds = V_star(0.0, with_derivative=True)
    np.testing.assert_allclose(dV_ds, fd, atol=1e-7 * np.abs(fd).max())


def test_gic_elastic_wrench_is_the_potential_gradient(rng):
    """``f_G`` is the body-frame gradient of ``1/2 e_p^T K_p e_p + tr(K_R (1 - R_d^T R))``,
    ``e_p = R_d^T (p - p_d)``: ``d/ds P(g exp(s W^)) = f_G . W`` (our (omega, v) order)."""
    A = rng.normal(size=(3, 3))
    K_p, K_R = A @ A.T + np.eye(3), np.diag([1.0, 2.0, 3.0])
    T, T_d = se3.exp(rng.normal(size=6)), se3.exp(rng.normal(size=6))

    def P(Tx):
        e = T_d[:3, :3].T @ (Tx[:3, 3] - T_d[:3, 3])
        return 0.5 * e @ K_p @ e + np.trace(K_R @ (np.eye(3) - T_d[:3, :3].T @ Tx[:3, :3]))

    f = elastic_wrench(T, T_d, K_p, K_R)
    for _ in range(4):
        W = rng.normal(size=6)
        h = 1e-6
        fd = (P(T @ se3.exp(h * W)) - P(T @ se3.exp(-h * W))) / (2 * h)
        assert abs(f @ W - fd) < 1e-6 * max(1.0, abs(fd))


def test_gic_tracks_tip_motion_from_perfect_start_on_4r(heavy4r):
    """Smooth joint sines, perfect start, the controller evaluated at every RK4 stage
    (continuous-time law): the tip stays on the desired tip path to < 1e-6 m for 1 s."""
    robot = heavy4r
    qc = np.deg2rad(Q0_DEG)
    a = np.array([0.3, 0.2, 0.25, 0.3])
    w = np.array([1.0, 1.5, 2.0, 2.5])
    ph = np.array([0.0, 0.5, 1.0, 1.5])

    def desired(t):
        s, c = np.sin(w * t + ph), np.cos(w * t + ph)
        return qc + a * s, a * w * c, -a * w * w * s

    ctrl = GeometricImpedanceController(robot)
    data = robot.create_data()

    def acc(t, q, dq):
        return robot.forward_dynamics(q, dq, ctrl.step(t, q, dq, *desired(t)), data)

    dt, steps = 1e-3, 1000
    q, dq, _ = desired(0.0)
    worst = 0.0
    for k in range(steps):
        q, dq = _rk4(acc, k * dt, q, dq, dt)
        if (k + 1) % 50 == 0:
            err = np.linalg.norm(_tip_position(robot, q) - _tip_position(robot, desired((k + 1) * dt)[0]))
            worst = max(worst, err)
    assert worst < 1e-6  # measured ~1e-11 m


# ---------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("cls", [VirtualDecompositionController, GeometricImpedanceController])
def test_closed_loop_converges_on_heavy_4r(cls, heavy4r):
    """Default gains, from the benchmark check configuration to a fixed pose, 3 s, RK4 at 2 ms
    with zero-order hold. Measured (default gains): tip error 1.37 m -> 0.061 m (VDC),
    -> 0.043 m (GIC), monotonically."""
    robot = heavy4r
    q = np.deg2rad(Q0_DEG)
    dq = np.zeros(4)
    q_d = np.deg2rad(QD_DEG)
    z = np.zeros(4)
    ctrl = cls(robot)
    ctrl.reset()
    data = robot.create_data()
    p_d = _tip_position(robot, q_d)
    e0 = np.linalg.norm(_tip_position(robot, q) - p_d)
    dt, steps = 2e-3, 1500
    errors = []
    for k in range(steps):
        tau = ctrl.step(k * dt, q, dq, q_d, z, z).copy()
        assert np.all(np.isfinite(tau))
        q, dq = _rk4(lambda t, qq, vv: robot.forward_dynamics(qq, vv, tau, data), k * dt, q, dq, dt)
        if (k + 1) % 250 == 0:
            errors.append(np.linalg.norm(_tip_position(robot, q) - p_d))
    assert e0 > 1.0
    assert errors[-1] < 0.1 * e0
    assert np.all(np.diff(errors) < 0.0)
    for v in ctrl.diagnostics().values():
        assert np.all(np.isfinite(v))
    if cls is GeometricImpedanceController:
        ctrl.step(0.0, q, dq, q_d, z, z)
        assert abs(ctrl.diagnostics()["position_error"][0] - errors[-1]) < 1e-12


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(lam=np.ones(3)), r"lam: expected shape \(4,\), got shape \(3,\)"),
        (dict(lam=-1.0), r"lam: expected positive values"),
        (dict(lam=[1.0, np.nan, 1.0, 1.0]), r"lam: expected finite values"),
        (dict(Kv=np.eye(5)), r"Kv: expected shape \(6, 6\) or \(4, 6, 6\).*got shape \(5, 5\)"),
        (dict(Kv=-np.eye(6)), r"Kv: expected a symmetric positive definite matrix"),
        (dict(Kv=np.ones((3, 6, 6))), r"Kv: expected shape \(6, 6\) or \(4, 6, 6\).*got shape \(3, 6, 6\)"),
        (dict(Kv=np.triu(np.ones((6, 6)))), r"Kv: expected a symmetric matrix"),
        (dict(k_a=[0.0, -1.0, 0.0, 0.0]), r"k_a: expected non-negative values"),
        (dict(coriolis="com"), r"coriolis: expected one of"),
    ],
)
def test_vdc_bad_gains_raise(kwargs, match, heavy4r):
    with pytest.raises(InputError, match=match):
        VirtualDecompositionController(heavy4r, **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(K_p=np.eye(6)), r"K_p: expected shape \(3, 3\), got shape \(6, 6\)"),
        (dict(K_p=0.0), r"K_p: expected a symmetric positive definite matrix"),
        (dict(K_R=np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])), r"K_R: expected a symmetric"),
        (dict(K_R=[1.0, 1.0]), r"K_R: expected shape \(3, 3\), got shape \(2,\)"),
        (dict(K_d=np.eye(3)), r"K_d: expected shape \(6, 6\), got shape \(3, 3\)"),
        (dict(K_d=[1.0, 1.0, 1.0, 1.0, 1.0, np.inf]), r"K_d: expected finite values"),
    ],
)
def test_gic_bad_gains_raise(kwargs, match, heavy4r):
    with pytest.raises(InputError, match=match):
        GeometricImpedanceController(heavy4r, **kwargs)


def test_gains_are_json_and_diagnostics_have_fixed_shapes(heavy4r):
    z = np.zeros(4)
    q = np.deg2rad(Q0_DEG)
    for ctrl in (VirtualDecompositionController(heavy4r), GeometricImpedanceController(heavy4r)):
        json.dumps(ctrl.gains())
        shapes = {k: v.shape for k, v in ctrl.diagnostics().items()}
        ids = {k: id(v) for k, v in ctrl.diagnostics().items()}
        out = ctrl.step(0.0, q, z, q + 0.1, z, z)
        assert out.shape == (4,) and out is ctrl.tau
        assert {k: v.shape for k, v in ctrl.diagnostics().items()} == shapes
        assert {k: id(v) for k, v in ctrl.diagnostics().items()} == ids
    assert GeometricImpedanceController(heavy4r).gains()["K_d"][0][0] == 1.0e4
    assert VirtualDecompositionController(heavy4r).name == "vdc"
    assert GeometricImpedanceController(heavy4r).name == "gic"
