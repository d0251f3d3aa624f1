"""The compiled (numba) dynamics path against the pure-numpy reference path.

``Robot.inverse_dynamics`` / ``mass_matrix`` / ``forward_dynamics`` run the kernels of
:mod:`amgc.dynamics.fast`; ``*_reference`` are the numpy recursions (which match Pinocchio,
tests/dynamics/test_against_pinocchio.py). No timing assertions here.
"""

from __future__ import annotations

import copy
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import amgc
from amgc.dynamics import fast
from amgc.errors import InputError, InputTypeError
from amgc.model.robots import random_chain

RTOL = 1e-10

requires_jit = pytest.mark.skipif(
    not fast.JIT_ENABLED or fast.jit_disabled_by_environment(),
    reason="compiled path disabled (AMGC_DISABLE_JIT / NUMBA_DISABLE_JIT)",
)


def _rel(a, b) -> float:
    """Max error relative to the largest entry of ``b``, floored at 1 (SI units) so that an
    exactly-zero quantity computed as +-1e-18 by either path does not fail."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1.0))


ROBOTS = {
    "heavy4r": lambda: amgc.robots.heavy_duty_4r(),
    "heavy4r_armature": lambda: amgc.robots.heavy_duty_4r(armature=50.0),
    "chain1": lambda: random_chain(1, 0),
    "chain3": lambda: random_chain(3, 1),
    "chain6": lambda: random_chain(6, 2),
    "chain9": lambda: random_chain(9, 4),
}


@pytest.fixture(params=list(ROBOTS), scope="module")
def robot(request) -> amgc.Robot:
    return ROBOTS[request.param]()


def _states(robot: amgc.Robot, rng: np.random.Generator, samples: int = 4):
    """Random states plus the small-angle (Taylor) branch of the exponential: q = 0, q ~ 1e-6."""
    n = robot.dof
    out = [tuple(rng.normal(size=n) for _ in range(4)) for _ in range(samples)]
    out.append((np.zeros(n), rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)))
    out.append((1e-6 * rng.normal(size=n), rng.normal(size=n), np.zeros(n), np.zeros(n)))
    return out


BODY_FIELDS = ("q", "dq", "ddq", "T_local", "X", "T_world", "T_world_tip", "V", "A", "F", "tau")


@requires_jit
def test_public_methods_use_the_compiled_path(robot):
    assert isinstance(robot._fast(), fast.FastDynamics)
    assert robot._fast() is robot._fast()  # built once, cached


def test_chains_mix_joint_kinds():
    for n, seed in ((6, 2), (9, 4)):
        assert {j.kind for j in random_chain(n, seed).joints} == {"revolute", "prismatic"}


@pytest.mark.parametrize("gravity", [True, False])
def test_inverse_dynamics_matches_reference(robot, rng, gravity):
    ws_fast, ws_ref = robot.create_data(), robot.create_data()
    for q, dq, ddq, _ in _states(robot, rng):
        tau = robot.inverse_dynamics(q, dq, ddq, ws_fast, gravity=gravity)
        tau_ref = robot.inverse_dynamics_reference(q, dq, ddq, ws_ref, gravity=gravity)
        assert tau is ws_fast.tau
        assert _rel(tau, tau_ref) < RTOL
        for name in BODY_FIELDS:
            assert _rel(getattr(ws_fast, name), getattr(ws_ref, name)) < RTOL, name
        # without a workspace: a new array, same numbers
        tau_own = robot.inverse_dynamics(q, dq, ddq, gravity=gravity)
        assert tau_own is not ws_fast.tau and _rel(tau_own, tau_ref) < RTOL


def test_mass_matrix_matches_reference(robot, rng):
    ws_fast, ws_ref = robot.create_data(), robot.create_data()
    for q, *_ in _states(robot, rng):
        H = robot.mass_matrix(q, ws_fast)
        H_ref = robot.mass_matrix_reference(q, ws_ref)
        assert H is ws_fast.mass_matrix
        assert _rel(H, H_ref) < RTOL
        assert np.array_equal(H, H.T)
        assert _rel(ws_fast.composite, ws_ref.composite) < RTOL
        for name in ("q", "T_local", "X", "T_world", "T_world_tip"):
            assert _rel(getattr(ws_fast, name), getattr(ws_ref, name)) < RTOL, name
        assert _rel(robot.mass_matrix(q), H_ref) < RTOL


def test_forward_dynamics_matches_reference(robot, rng):
    ws_fast, ws_ref = robot.create_data(), robot.create_data()
    for q, dq, _, tau in _states(robot, rng):
        ddq = robot.forward_dynamics(q, dq, tau, ws_fast)
        ddq_ref = robot.forward_dynamics_reference(q, dq, tau, ws_ref)
        assert _rel(ddq, ddq_ref) < RTOL
        assert ddq is not ws_fast.ddq_out and np.array_equal(ddq, ws_fast.ddq_out)
        assert _rel(ws_ref.ddq_out, ddq_ref) < RTOL
        # the workspace holds the bias pass and the mass matrix, as on the reference path
        for name in BODY_FIELDS + ("mass_matrix", "composite"):
            assert _rel(getattr(ws_fast, name), getattr(ws_ref, name)) < RTOL, name
        assert not ws_fast.ddq.any()
        if robot._fast() is not None:
            L = ws_fast.cholesky
            assert np.array_equal(L, np.tril(L))
            assert _rel(L @ L.T, ws_ref.mass_matrix) < 1e-12
        assert _rel(robot.forward_dynamics(q, dq, tau), ddq_ref) < RTOL
        # inverse of the inverse dynamics (scaled by the bias torques: tau may be zero)
        scale = max(np.abs(tau).max(), np.abs(ws_ref.tau).max())
        assert np.abs(robot.inverse_dynamics(q, dq, ddq) - tau).max() < 1e-9 * scale


def _rk4_reference(robot, q, dq, tau, damping, dt, substeps):
    """Classic RK4 on forward_dynamics_reference, as amgc.sim.plants._RK4Plant does it."""
    h = dt / substeps
    q, dq = q.copy(), dq.copy()

    def f(qs, vs):
        return robot.forward_dynamics_reference(qs, vs, tau - damping * vs)

    for _ in range(substeps):
        a1 = f(q, dq)
        q2, v2 = q + 0.5 * h * dq, dq + 0.5 * h * a1
        a2 = f(q2, v2)
        q3, v3 = q + 0.5 * h * v2, dq + 0.5 * h * a2
        a3 = f(q3, v3)
        q4, v4 = q + h * v3, dq + h * a3
        a4 = f(q4, v4)
        q = q + (h / 6.0) * (dq + 2.0 * v2 + 2.0 * v3 + v4)
        dq = dq + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q, dq


@pytest.mark.parametrize("substeps", [1, 3])
def test_rk4_step_matches_python_rk4_on_reference(robot, rng, substeps):
    fd = fast.FastDynamics(robot)
    n = robot.dof
    damping = rng.uniform(0.0, 2.0, size=n)
    for q0, dq0, _, tau in _states(robot, rng, samples=2):
        q, dq = q0.copy(), dq0.copy()
        fd.rk4_step(q, dq, tau, damping, 0.01, substeps)
        q_ref, dq_ref = _rk4_reference(robot, q0, dq0, tau, damping, 0.01, substeps)
        assert _rel(q, q_ref) < RTOL
        assert _rel(dq, dq_ref) < RTOL
    # scalar damping is accepted (converted)
    q, dq = q0.copy(), dq0.copy()
    fd.rk4_step(q, dq, tau, 0.5, 0.01, substeps)
    q_ref, dq_ref = _rk4_reference(robot, q0, dq0, tau, np.full(n, 0.5), 0.01, substeps)
    assert _rel(q, q_ref) < RTOL and _rel(dq, dq_ref) < RTOL


def test_fast_dynamics_methods_fill_and_return_the_workspace(rng):
    robot = random_chain(5, 3)
    fd = fast.FastDynamics(robot)
    ws, ref = robot.create_data(), robot.create_data()
    q, dq, ddq, tau = (rng.normal(size=5) for _ in range(4))
    assert fd.inverse_dynamics(q, dq, ddq, ws) is ws.tau
    assert fd.mass_matrix(q, ws) is ws.mass_matrix
    assert fd.forward_dynamics(q, dq, tau, ws) is ws.ddq_out
    assert fd.kinematics(q, ws) is ws
    robot.kinematics(q, ref)
    for name in ("q", "T_local", "X", "T_world", "T_world_tip"):
        assert _rel(getattr(ws, name), getattr(ref, name)) < RTOL, name


# ------------------------------------------------------------------ derived state
def test_pickle_round_trip(rng):
    for robot in (amgc.robots.heavy_duty_4r(armature=50.0), random_chain(6, 2)):
        q, dq, ddq, tau = (rng.normal(size=robot.dof) for _ in range(4))
        before = (robot.inverse_dynamics(q, dq, ddq), robot.mass_matrix(q), robot.forward_dynamics(q, dq, tau))
        assert "_fast_dynamics" in robot.__dict__  # the cache exists ...
        blob = pickle.dumps(robot)
        assert "_fast_dynamics" not in robot.__getstate__()  # ... but is not pickled
        clone = pickle.loads(blob)
        assert "_fast_dynamics" not in clone.__dict__
        after = (clone.inverse_dynamics(q, dq, ddq), clone.mass_matrix(q), clone.forward_dynamics(q, dq, tau))
        for a, b in zip(after, before):
            assert np.array_equal(a, b)
        assert clone.name == robot.name and clone.dof == robot.dof
        for copier in (copy.copy, copy.deepcopy):
            c = copier(robot)
            assert np.array_equal(c.inverse_dynamics(q, dq, ddq), before[0])


def test_variants_do_not_reuse_a_stale_cache(rng):
    """``dataclasses.replace`` builds a new robot, hence a new compiled-dynamics cache."""
    robot = amgc.robots.heavy_duty_4r()
    q, dq, ddq, tau = (rng.normal(size=4) for _ in range(4))
    robot.inverse_dynamics(q, dq, ddq)
    for variant in (
        robot.with_density_scale(1.1),
        robot.with_armature([1.0, 2.0, 3.0, 4.0]),
        robot.with_gravity(np.array([0.0, 9.81, 0.0])),
        robot.with_base_pose(amgc.lie.se3.exp(np.array([0.1, -0.2, 0.3, 1.0, 2.0, 3.0]))),
    ):
        assert _rel(variant.inverse_dynamics(q, dq, ddq), variant.inverse_dynamics_reference(q, dq, ddq)) < RTOL
        assert _rel(variant.mass_matrix(q), variant.mass_matrix_reference(q)) < RTOL
        assert _rel(variant.forward_dynamics(q, dq, tau), variant.forward_dynamics_reference(q, dq, tau)) < RTOL


# ------------------------------------------------------------------ inputs
def test_inputs_of_any_layout_are_accepted(rng):
    """Lists, read-only, strided, Fortran-ordered, float32 and integer arrays go through the
    validating fallback and give the reference results."""
    robot = random_chain(4, 5)
    q, dq, ddq, tau = (rng.normal(size=4) for _ in range(4))
    ro = q.copy()
    ro.setflags(write=False)
    strided = np.repeat(dq, 2)[::2]
    assert not strided.flags.c_contiguous
    for args in (
        (q.tolist(), dq.tolist(), ddq.tolist()),
        (ro, strided, np.asfortranarray(ddq)),
        (q.astype(np.float32), dq, np.round(ddq).astype(int)),
    ):
        assert _rel(robot.inverse_dynamics(*args), robot.inverse_dynamics_reference(*args)) < RTOL
        assert _rel(robot.mass_matrix(args[0]), robot.mass_matrix_reference(args[0])) < RTOL
        assert _rel(robot.forward_dynamics(args[0], args[1], tau.tolist()),
                    robot.forward_dynamics_reference(args[0], args[1], tau)) < RTOL
    assert _rel(robot.inverse_dynamics(q, dq, ddq, gravity=0),
                robot.inverse_dynamics_reference(q, dq, ddq, gravity=False)) < RTOL


def test_bad_input_raises_like_the_reference(rng):
    robot = amgc.robots.heavy_duty_4r()
    z = np.zeros(4)
    nan = np.array([0.0, 0.0, np.nan, 0.0])
    cases = [
        (lambda m: m(np.zeros(3), z, z), InputError, r"q: expected shape \(4,\), got shape \(3,\)"),
        (lambda m: m(z, np.zeros(5), z), InputError, r"dq: expected shape"),
        (lambda m: m(z, z, nan), InputError, r"ddq: expected finite values, got nan at index \(2,\)"),
        (lambda m: m(nan, np.zeros(5), z), InputError, r"q: expected finite"),
        (lambda m: m(["a", "b", "c", "d"], z, z), InputTypeError, "q: expected a numeric array"),
    ]
    for call, exc, match in cases:
        for method in (robot.inverse_dynamics, robot.inverse_dynamics_reference):
            with pytest.raises(exc, match=match):
                call(method)
    for method in (robot.forward_dynamics, robot.forward_dynamics_reference):
        with pytest.raises(InputError, match="tau: expected shape"):
            method(z, z, np.zeros((4, 1)))
        with pytest.raises(InputError, match="tau: expected finite"):
            method(nan, z, nan)  # tau is checked first
        with pytest.raises(InputError, match="dq: expected finite"):
            method(z, nan, z)
    for method in (robot.mass_matrix, robot.mass_matrix_reference):
        with pytest.raises(InputError, match=r"q: expected shape \(4,\), got shape \(4, 1\)"):
            method(np.zeros((4, 1)))


def test_rejected_input_leaves_the_workspace_untouched(rng):
    robot = amgc.robots.heavy_duty_4r()
    ws = robot.create_data()
    q, dq, ddq, tau = (rng.normal(size=4) for _ in range(4))
    robot.forward_dynamics(q, dq, tau, ws)
    snapshot = copy.deepcopy(ws.__dict__)
    bad = q.copy()
    bad[1] = np.inf
    for call in (
        lambda: robot.inverse_dynamics(q, dq, bad, ws),
        lambda: robot.mass_matrix(bad, ws),
        lambda: robot.forward_dynamics(q, bad, tau, ws),
    ):
        with pytest.raises(InputError):
            call()
    for name, value in snapshot.items():
        assert np.array_equal(getattr(ws, name), value), name


@requires_jit
def test_workspace_of_another_robot_is_rejected(rng):
    robot = amgc.robots.heavy_duty_4r()
    other = random_chain(3, 0).create_data()
    with pytest.raises(InputError, match="data.q: expected .* shape \\(4,\\)"):
        robot.inverse_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), other)
    with pytest.raises(InputError, match="data"):
        robot.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), other)


@requires_jit
def test_rk4_step_input_checks(rng):
    robot = random_chain(3, 1)
    fd = fast.FastDynamics(robot)
    q, dq, tau = (rng.normal(size=3) for _ in range(3))
    ro = q.copy()
    ro.setflags(write=False)
    with pytest.raises(InputError, match="q: expected a writable"):
        fd.rk4_step(ro, dq.copy(), tau, 0.0, 0.01)
    with pytest.raises(InputError, match="dq: expected a writable"):
        fd.rk4_step(q.copy(), dq.tolist(), tau, 0.0, 0.01)
    with pytest.raises(InputError, match="dt"):
        fd.rk4_step(q.copy(), dq.copy(), tau, 0.0, -0.01)
    with pytest.raises(InputError, match="substeps"):
        fd.rk4_step(q.copy(), dq.copy(), tau, 0.0, 0.01, 0)
    with pytest.raises(InputError, match="tau: expected finite"):
        fd.rk4_step(q.copy(), dq.copy(), np.full(3, np.nan), 0.0, 0.01)
    with pytest.raises(InputError, match="damping: expected shape"):
        fd.rk4_step(q.copy(), dq.copy(), tau, np.zeros(2), 0.01)
    # numpy scalars and ints for dt / substeps are fine
    q1, dq1 = q.copy(), dq.copy()
    fd.rk4_step(q1, dq1, tau, np.zeros(3), np.float64(0.01), np.int64(2))
    q2, dq2 = q.copy(), dq.copy()
    fd.rk4_step(q2, dq2, tau, np.zeros(3), 0.01, 2)
    assert np.array_equal(q1, q2) and np.array_equal(dq1, dq2)


def test_indefinite_mass_matrix_falls_back_to_a_general_solve(rng):
    """Cholesky failure (impossible for physical inertias) -> np.linalg.solve, like the reference."""
    robot = random_chain(3, 1)
    fd = fast.FastDynamics(robot)
    fd.C[0, fast._IM] = -1e3  # a negative armature makes M(q) indefinite
    ws = robot.create_data()
    q, dq, tau = (rng.normal(size=3) for _ in range(3))
    ddq = fd.forward_dynamics(q, dq, tau, ws)
    assert ws.mass_matrix[0, 0] < 0.0
    assert _rel(ws.mass_matrix @ ddq, tau - ws.tau) < 1e-10
    with pytest.raises(np.linalg.LinAlgError):
        fd.rk4_step(q.copy(), dq.copy(), tau, np.zeros(3), 0.01)


# ------------------------------------------------------------------ switch
def test_environment_variable_selects_the_reference_path():
    src = Path(amgc.__file__).resolve().parents[1]
    code = (
        "import sys, numpy as np, amgc\n"
        "r = amgc.robots.heavy_duty_4r()\n"
        "z = np.zeros(4)\n"
        "r.inverse_dynamics(z, z, z); r.mass_matrix(z); r.forward_dynamics(z, z, z)\n"
        "assert r._fast() is None, r._fast()\n"
        "assert 'numba' not in sys.modules and 'amgc.dynamics.fast' not in sys.modules\n"
        "print('ok')\n"
    )
    env = dict(os.environ, AMGC_DISABLE_JIT="1", PYTHONPATH=str(src) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_disable_flag_is_read_on_first_use(monkeypatch):
    monkeypatch.setenv("AMGC_DISABLE_JIT", "1")
    robot = random_chain(2, 0)
    assert robot._fast() is None
    q = np.array([0.3, -0.2])
    assert np.array_equal(robot.inverse_dynamics(q, q, q), robot.inverse_dynamics_reference(q, q, q))
    for off in ("0", "", "false"):
        monkeypatch.setenv("AMGC_DISABLE_JIT", off)
        assert (random_chain(2, 0)._fast() is None) == (not fast.JIT_ENABLED)
