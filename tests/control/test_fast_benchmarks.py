"""The compiled control steps of the benchmark controllers (``amgc.compiled.benchmarks``)
against their pure-numpy reference paths (each controller's ``step_reference``).

- agreement to 1e-10 (relative to the largest entry, floored at 1) of the torques, every
  public array, every diagnostic and, for the adaptive laws, the estimates ``L_hat`` over 20
  consecutive ticks with the plant's true model attached, on the heavy 4R (with and without
  armature), random chains of 3, 6 and 7 joints and the Panda; the compiled ticks are checked
  to be compiled (no fallback);
- GIC's Coriolis matrix: ``C dq`` = Coriolis torques, ``dM/dt - 2 C`` skew, equal to
  Pinocchio's ``computeCoriolisMatrix``;
- public attributes and diagnostics are views into the compiled buffers, current after
  either path;
- bad input raises exactly as on the reference path; other layouts give the reference numbers;
  refused adaptation steps raise the reference's error and leave the reference's state;
- pickling and copies rebuild the compiled path; the simulation's ``dt`` reaches the kernel;
- ``AMGC_DISABLE_JIT=1`` keeps every controller on the reference path (subprocess).

No timing assertions here.
"""

from __future__ import annotations

import copy
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import amgc
from amgc.control.registry import make_controller
from amgc.dynamics import fast
from amgc.errors import InputError, InputTypeError
from amgc.lie import pseudo_inertia as p4
from amgc.model.pinocchio_bridge import to_pinocchio
from amgc.model.robots import heavy_duty_4r, random_chain

RTOL = 1e-10
JIT = fast.JIT_ENABLED and not fast.jit_disabled_by_environment()
requires_jit = pytest.mark.skipif(not JIT, reason="compiled path disabled (AMGC_DISABLE_JIT / NUMBA_DISABLE_JIT)")

if JIT:
    from amgc.compiled import benchmarks as fb
    from amgc.compiled.linalg import eigh4


def _rel(a, b) -> float:
    """Max error relative to the largest entry of ``b``, floored at 1 (SI units); infinite
    entries must coincide."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    inf = np.isinf(b)
    assert np.array_equal(np.isinf(a), inf) and np.array_equal(a[inf], b[inf]), (a, b)
    a, b = a[~inf], b[~inf]
    if b.size == 0:
        return 0.0
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1.0))


ROBOTS = {
    "heavy4r": heavy_duty_4r,
    "heavy4r_armature": lambda: heavy_duty_4r(armature=25.0),
    "chain3": lambda: random_chain(3, 1),
    "chain6": lambda: random_chain(6, 2),
    "chain7": lambda: random_chain(7, 3),
}


@pytest.fixture(scope="module")
def panda(panda_urdf):
    with pytest.warns(UserWarning, match="locking joints"):
        return amgc.Robot.from_urdf(panda_urdf, tip="panda_link8")


def _get_robot(name, request):
    return request.getfixturevalue("panda") if name == "panda" else ROBOTS[name]()


#: name -> (registry name, gains); the adaptive laws' gamma is lowered for the light robots
#: in _gains so that 20 ticks of random errors move the estimates visibly but stay SPD.
CONTROLLERS = {
    "ctc": ("ctc", {}),
    "vdc-zhu": ("vdc", {"coriolis": "zhu"}),
    "vdc-lie": ("vdc", {"coriolis": "lie", "k_a": 30.0}),
    "gic": ("gic", {}),
    "slotine-li": ("slotine-li", {"sigma": 0.1, "gamma": 1e4}),  # slow: random states stay in P(4)
    "lee-natural": ("lee-natural", {"sigma": 0.1}),
}
ADAPTIVE = ("slotine-li", "lee-natural")

#: public arrays compared besides tau and the diagnostics
PUBLIC = {"ctc": (), "vdc": ("dq_r", "ddq_r", "V_r", "A_r", "F_r"), "gic": (),
          "slotine-li": ("V_r", "A_r", "F", "L_hat"), "lee-natural": ("V_r", "A_r", "F", "L_hat")}


def _gains(key, robot):
    name, gains = CONTROLLERS[key]
    gains = dict(gains)
    if name in ADAPTIVE and robot.total_mass < 1e3:
        gains["gamma"] = 1e3
    return name, gains


def _pair(key, robot, true_robot=None):
    """(compiled, reference) controllers of the same kind on ``robot``."""
    name, gains = _gains(key, robot)
    pair = make_controller(name, robot, **gains), make_controller(name, robot, **gains)
    if true_robot is not None:
        for c in pair:
            c.attach_plant_model(true_robot)
            c.reset()
    return pair


def _no_fallback(*args):
    raise AssertionError("the compiled kernel refused a tick it should have computed")


def _states(n, rng, ticks):
    """Random states near a random desired motion, plus the exponential's small-angle branch."""
    out = []
    for k in range(ticks):
        q = np.zeros(n) if k == 3 else (1e-6 * rng.normal(size=n) if k == 4 else rng.normal(size=n))
        dq, ddq = rng.normal(size=(2, n))
        q_d = q + 0.1 * rng.normal(size=n)
        dq_d = dq + 0.1 * rng.normal(size=n)
        out.append((q, dq, q_d, dq_d, ddq))
    return out


def _assert_same(fast_c, ref_c, name, where=""):
    assert _rel(fast_c.tau, ref_c.tau) < RTOL, f"tau {where}"
    d_fast, d_ref = fast_c.diagnostics(), ref_c.diagnostics()
    assert d_fast.keys() == d_ref.keys()
    for k in d_ref:
        tol = RTOL
        if k == "bregman":
            # eigenvalues of L_hat^-1 L_true: both paths are backward stable, so they agree to
            # eps * cond(L_hat) (the Panda's link 2 has cond 7.5e5)
            tol = max(RTOL, 1e-14 * max(np.linalg.cond(L) for L in ref_c.L_hat))
        assert _rel(d_fast[k], d_ref[k]) < tol, f"{k} {where}"
    for attr in PUBLIC[name]:
        assert _rel(getattr(fast_c, attr), getattr(ref_c, attr)) < RTOL, f"{attr} {where}"


# ---------------------------------------------------------------------------- agreement
@requires_jit
@pytest.mark.parametrize("key", list(CONTROLLERS))
@pytest.mark.parametrize("robot_name", [*ROBOTS, "panda"])
def test_compiled_step_matches_reference(robot_name, key, rng, request):
    robot = _get_robot(robot_name, request)
    name = CONTROLLERS[key][0]
    adaptive = name in ADAPTIVE
    fast_c, ref_c = _pair(key, robot, robot.with_density_scale(1.3) if adaptive else None)
    assert isinstance(fast_c._fast, fb.FastStep)
    fast_c._fast.reference = _no_fallback
    for k, (q, dq, q_d, dq_d, ddq) in enumerate(_states(robot.dof, rng, 20 if adaptive else 8)):
        tau = fast_c.step(0.01 * k, q, dq, q_d, dq_d, ddq)
        ref_c.step_reference(0.01 * k, q, dq, q_d, dq_d, ddq)
        assert tau is fast_c.tau
        _assert_same(fast_c, ref_c, name, f"at tick {k}")
    if adaptive:  # the estimates moved, and stayed together
        assert _rel(fast_c.L_hat, fast_c.L0) > 1e-9
        assert np.all(np.isfinite(fast_c.diagnostics()["bregman"]))


@requires_jit
@pytest.mark.parametrize("key", ["vdc-zhu", "gic", "lee-natural"])
def test_perfect_start_feedforward_on_the_compiled_path(key, rng):
    """The feed-forward exactness of the module docstrings holds on the compiled path too."""
    robot = heavy_duty_4r(armature=25.0)
    ctrl, _ = _pair(key, robot)
    ctrl._fast.reference = _no_fallback
    for _ in range(3):
        q, dq, ddq = rng.normal(size=(3, 4))
        tau = ctrl.step(0.0, q, dq, q, dq, ddq)
        ref = robot.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(tau, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


@requires_jit
@pytest.mark.parametrize("key", ["ctc", "vdc-zhu", "gic", "lee-natural"])
def test_closed_loop_runs_are_the_same_on_both_paths(key):
    """0.3 s of the circle on the native plant from an offset start, compiled vs reference."""
    from amgc.sim.closed_loop import simulate
    from amgc.sim.references import make_reference

    robot = heavy_duty_4r()
    ref = make_reference("circle", robot)
    q0 = ref.joint(0.0)[0] + 0.02
    runs = []
    for compiled in (True, False):
        ctrl = make_controller(CONTROLLERS[key][0], robot, **CONTROLLERS[key][1])
        if not compiled:
            ctrl._fast = None
        runs.append(simulate(ctrl, ref, duration=0.3, q0=q0, progress=False))
    a, b = runs
    assert _rel(a.q, b.q) < 1e-10 and _rel(a.tau, b.tau) < 1e-9
    for k in b.diagnostics:
        assert _rel(a.diagnostics[k], b.diagnostics[k]) < 1e-9, k


# ---------------------------------------------------------------------------- GIC's C
@requires_jit
@pytest.mark.parametrize("robot_name", ["heavy4r_armature", "chain6", "chain7", "panda"])
def test_gic_coriolis_matrix_is_pinocchios(robot_name, rng, request):
    robot = _get_robot(robot_name, request)
    n = robot.dof
    model = to_pinocchio(robot)
    data = model.createData()
    for _ in range(3):
        q, dq = rng.normal(size=(2, n))
        C = fb.coriolis_matrix(robot, q, dq)
        zero = np.zeros(n)
        coriolis = robot.inverse_dynamics(q, dq, zero) - robot.inverse_dynamics(q, zero, zero)
        assert _rel(C @ dq, coriolis) < 1e-12
        # dM/dt - 2 C is skew (dM/dt by central differences along dq)
        h = 1e-6
        dM = (robot.mass_matrix(q + h * dq) - robot.mass_matrix(q - h * dq)) / (2 * h)
        N = dM - 2 * C
        assert np.abs(N + N.T).max() < 1e-7 * max(1.0, np.abs(dM).max())
        C_pin = pin.computeCoriolisMatrix(model, data, q, dq)
        assert _rel(C, C_pin) < 1e-12


def _body_frame_coriolis(robot, q, dq, christoffel: bool) -> np.ndarray:
    """``sum_i J_i^T (M_i dJ_i + B_i J_i)`` in numpy, ``B = 1/2 (M ad_V - ad_V^T M - ad*(M V))``
    (Christoffel-consistent) or ``M ad_V - ad_V^T M``."""
    from amgc.lie import se3

    n = robot.dof
    data = robot.kinematics(q, robot.create_data())
    J, dJ = np.zeros((6, n)), np.zeros((6, n))
    C = np.zeros((n, n))
    for i in range(n):
        X, xi = data.X[i], robot.screws[i]
        J = X @ J
        dJ = X @ dJ - se3.ad(xi * dq[i]) @ J
        J[:, i] = xi
        V = J @ dq
        M, A = robot.spatial_inertias[i], se3.ad(V)
        B = M @ A - A.T @ M
        if christoffel:
            h = M @ V
            B = 0.5 * (B - np.column_stack([se3.ad(e).T @ h for e in np.eye(6)]))
        C += J.T @ (M @ dJ + B @ J)
    return C


def test_the_two_coriolis_factorisations(rng):
    """The Christoffel-consistent form is Pinocchio's; ``M ad_V - ad_V^T M`` has the same
    ``C dq`` and skew ``dM/dt - 2 C`` but is another matrix (GIC's docstring)."""
    robot = random_chain(6, 11)
    model = to_pinocchio(robot)
    data = model.createData()
    q, dq = rng.normal(size=(2, 6))
    C_pin = pin.computeCoriolisMatrix(model, data, q, dq)
    C_chr = _body_frame_coriolis(robot, q, dq, True)
    C_lie = _body_frame_coriolis(robot, q, dq, False)
    assert _rel(C_chr, C_pin) < 1e-12
    np.testing.assert_allclose(C_lie @ dq, C_pin @ dq, rtol=0, atol=1e-12 * np.abs(C_pin).max())
    assert np.abs(C_lie - C_pin).max() > 0.1 * np.abs(C_pin).max()


# ---------------------------------------------------------------------------- numerics
@requires_jit
def test_jacobi_eigensolver_and_pseudo_inverse_match_lapack(rng):
    for scale in (1.0, 1e-4, 1e4):
        for _ in range(20):
            B = rng.normal(size=(4, 4))
            A = scale * (B @ np.diag([1.0, 1e-2, 1e-5, 3.0]) @ B.T)
            w, U = np.zeros(4), np.zeros((4, 4))
            eigh4(A.copy(), w, U, True)
            assert np.allclose(np.sort(w), np.linalg.eigvalsh(A), rtol=0, atol=1e-14 * np.abs(A).max())
            assert np.abs(U @ np.diag(w) @ U.T - A).max() < 1e-14 * np.abs(A).max()
            assert np.abs(U.T @ U - np.eye(4)).max() < 1e-14
    for n in (1, 3, 4, 6, 7, 9):
        for rank in sorted({min(n, 6), min(n, 6) - 1}):
            if rank < 1:
                continue
            A = rng.normal(size=(6, rank)) @ rng.normal(size=(rank, n))
            A[:3] *= 7.0  # mixed units
            out = np.zeros((n, 6))
            fb._pinv(A, np.zeros((max(6, n), min(6, n))), np.zeros((min(6, n), min(6, n))), out)
            ref = np.linalg.pinv(A)
            assert np.abs(out - ref).max() < 1e-12 * np.abs(ref).max(), (n, rank)


@requires_jit
def test_exponential_step_matches_spd_exp_step_on_both_branches(rng):
    """Small steps take expm from its Taylor series, larger ones the reference's eigenvalues;
    both equal :func:`amgc.lie.pseudo_inertia.spd_exp_step`, which refuses |mu| > 700."""
    branches = set()
    for dt in (1e-6, 1e-3, 0.1, 1.0, 10.0, 1e3):
        for _ in range(5):
            B = rng.normal(size=(4, 4))
            L = B @ B.T + 0.1 * np.eye(4)
            D = rng.normal(size=(4, 4))
            D = D + D.T
            w, U = np.linalg.eigh(L)
            S, Si = (U * np.sqrt(w)) @ U.T, (U / np.sqrt(w)) @ U.T
            X = dt * (Si @ D @ Si)
            branches.add(bool(np.linalg.norm(X) <= fb._TAYLOR_NORM))
            out = np.full((4, 4), -1.0)
            ok = fb._spd_exp_step(S, Si, D, dt, np.zeros((4, 4, 4)), np.zeros(4), out)
            try:
                ref = p4.spd_exp_step(L, D, dt)
            except p4.InertiaError:
                assert not ok and np.all(out == -1.0)
                continue
            assert ok and _rel(out, ref) < 1e-12 * max(1.0, np.linalg.norm(X)), dt
            assert np.array_equal(out, out.T)
    assert branches == {True, False}


# ---------------------------------------------------------------------------- views
@requires_jit
@pytest.mark.parametrize("key", list(CONTROLLERS))
def test_public_arrays_are_views_of_the_compiled_buffers(key, rng):
    robot = random_chain(5, 4)
    ctrl, ref = _pair(key, robot, robot.with_density_scale(0.8) if CONTROLLERS[key][0] in ADAPTIVE else None)
    f = ctrl._fast
    name = CONTROLLERS[key][0]
    for attr in ("tau", *PUBLIC[name]):
        assert np.shares_memory(getattr(ctrl, attr), f.W), attr
    for k, v in ctrl.diagnostics().items():
        assert np.shares_memory(v, f.W), k
    gains = {"ctc": ("kp", "kd"), "vdc": ("lam", "Kv", "k_a"), "gic": ("K_p", "K_R", "K_d"),
             "slotine-li": ("Lambda", "Kv", "L0", "L_true"), "lee-natural": ("Lambda", "Kv", "L0", "L_true")}
    for attr in gains[name]:
        assert np.shares_memory(getattr(ctrl, attr), f.K), attr
    # either path leaves its results in the same arrays
    diag = ctrl.diagnostics()
    for step in (ctrl.step, ctrl.step_reference):
        q, dq, q_d, dq_d, ddq = rng.normal(size=(5, robot.dof))
        tau = step(0.0, q, dq, q_d, dq_d, ddq)
        ref.step_reference(0.0, q, dq, q_d, dq_d, ddq)
        assert tau is ctrl.tau and ctrl.diagnostics() is diag
        _assert_same(ctrl, ref, name)


@requires_jit
def test_gains_edited_in_place_reach_the_kernel(rng):
    robot = heavy_duty_4r()
    for key, attr in (("ctc", "kp"), ("vdc-zhu", "Kv"), ("gic", "K_d"), ("slotine-li", "Kv")):
        ctrl, ref = _pair(key, robot)
        for c in (ctrl, ref):
            getattr(c, attr)[...] *= 1.7
        q, dq, q_d, dq_d, ddq = rng.normal(size=(5, 4))
        ctrl.step(0.0, q, dq, q_d, dq_d, ddq)
        ref.step_reference(0.0, q, dq, q_d, dq_d, ddq)
        assert _rel(ctrl.tau, ref.tau) < RTOL, key


@pytest.mark.parametrize("n", range(1, 10))
@requires_jit
def test_workspace_layouts_match_the_kernels(n):
    for spec, size in ((fb.ctc_workspace, fb.ctc_work_size), (fb.vdc_workspace, fb.vdc_work_size),
                       (fb.gic_workspace, fb.gic_work_size), (fb.adaptive_workspace, fb.adaptive_work_size)):
        assert sum(int(np.prod(shape)) for _, shape in spec(n)) == size(n)


@requires_jit
def test_single_joint_and_wide_chains(rng):
    """n = 1 (every chain of kernels degenerates) and n = 9 > 6 (GIC's wide pseudo-inverse)."""
    for robot in (random_chain(1, 0), random_chain(9, 4)):
        for key in CONTROLLERS:
            ctrl, ref = _pair(key, robot, robot.with_density_scale(1.2) if CONTROLLERS[key][0] in ADAPTIVE else None)
            ctrl._fast.reference = _no_fallback
            for q, dq, q_d, dq_d, ddq in _states(robot.dof, rng, 6):
                ctrl.step(0.0, q, dq, q_d, dq_d, ddq)
                ref.step_reference(0.0, q, dq, q_d, dq_d, ddq)
                _assert_same(ctrl, ref, CONTROLLERS[key][0], f"{robot.name} {key}")


# ---------------------------------------------------------------------------- inputs
@pytest.mark.parametrize("key", list(CONTROLLERS))
def test_bad_input_raises_like_the_reference(key):
    robot = heavy_duty_4r()
    ctrl, ref = _pair(key, robot)
    z = np.zeros(4)
    nan = np.array([0.0, np.nan, 0.0, 0.0])
    cases = [(np.zeros(3), z, z, z, z), (z, np.zeros(5), z, z, z), (nan, z, z, z, z), (z, nan, z, z, z),
             (["a", "b", "c", "d"], z, z, z, z), (np.zeros((4, 1)), z, z, z, z)]
    for args in cases:
        with pytest.raises(Exception) as expected:
            ref.step_reference(0.0, *args)
        assert isinstance(expected.value, (InputError, InputTypeError, ValueError, TypeError))
        with pytest.raises(type(expected.value)) as got:
            ctrl.step(0.0, *args)
        assert str(got.value) == str(expected.value)


@pytest.mark.parametrize("key", list(CONTROLLERS))
def test_other_layouts_and_non_finite_desired_motion_give_the_reference_numbers(key, rng):
    robot = heavy_duty_4r()
    ctrl, ref = _pair(key, robot)
    q, dq, q_d, dq_d, ddq = rng.normal(size=(5, 4))
    ro = q.copy()
    ro.setflags(write=False)
    strided = np.repeat(dq, 2)[::2]
    bad_d = q_d.copy()
    bad_d[2] = np.nan
    for args in ((ro, strided, q_d, dq_d, ddq), (q.tolist(), dq.astype(np.float32), q_d, dq_d, ddq),
                 (q, dq, np.asfortranarray(q_d), tuple(dq_d), ddq), (q, dq, bad_d, dq_d, ddq)):
        with np.errstate(invalid="ignore"):
            try:
                ref.step_reference(0.0, *args)
            except Exception as exc:  # e.g. CTC's RNEA refuses a non-finite command
                with pytest.raises(type(exc)) as got:
                    ctrl.step(0.0, *args)
                assert str(got.value) == str(exc)
                continue
            ctrl.step(0.0, *args)
        np.testing.assert_array_equal(np.isnan(ctrl.tau), np.isnan(ref.tau))
        ok = ~np.isnan(ref.tau)
        if ok.any():
            assert _rel(ctrl.tau[ok], ref.tau[ok]) < RTOL


@requires_jit
def test_refused_adaptation_raises_and_leaves_the_reference_state():
    """An estimate that is no longer SPD (lee-natural: the exponential map needs L^{1/2}), or a
    step whose exp would overflow: the tick is redone by the reference path, which raises the
    reference's InertiaError after updating the links before the failing one."""
    robot = heavy_duty_4r()
    rng = np.random.default_rng(5)
    q, dq, q_d, dq_d, ddq = rng.normal(size=(5, 4))
    for setup, match in (
        (lambda c: c.L_hat.__setitem__(2, np.diag([1.0, 1.0, -1.0, 1.0])), "positive-definite"),
        (lambda c: setattr(c, "dt", 1e9), "under/overflow"),
    ):
        ctrl, ref = _pair("lee-natural", robot)
        for c in (ctrl, ref):
            setup(c)
        with pytest.raises(p4.InertiaError, match=match) as expected:
            ref.step_reference(0.0, q, dq, q_d, dq_d, ddq)
        with pytest.raises(p4.InertiaError) as got:
            ctrl.step(0.0, q, dq, q_d, dq_d, ddq)
        assert str(got.value) == str(expected.value)
        _assert_same(ctrl, ref, "lee-natural")


@requires_jit
def test_indefinite_estimate_is_allowed_for_slotine_li(rng):
    """The Euclidean law has no SPD constraint: the compiled path goes on (Lhat_min_eig < 0,
    bregman = inf) exactly like the reference."""
    robot = heavy_duty_4r()
    ctrl, ref = _pair("slotine-li", robot, robot.with_density_scale(1.1))
    for c in (ctrl, ref):
        c.L_hat[1] = np.diag([1.0, -2.0, 3.0, 100.0])
    ctrl._fast.reference = _no_fallback
    for q, dq, q_d, dq_d, ddq in _states(4, rng, 5):
        ctrl.step(0.0, q, dq, q_d, dq_d, ddq)
        ref.step_reference(0.0, q, dq, q_d, dq_d, ddq)
        _assert_same(ctrl, ref, "slotine-li")
    assert ctrl.diagnostics()["Lhat_min_eig"][1] < 0 and np.isinf(ctrl.diagnostics()["bregman"][1])


@requires_jit
def test_gic_falls_back_when_the_mass_matrix_is_not_positive_definite(rng):
    robot = heavy_duty_4r()
    ctrl, ref = _pair("gic", robot)
    ctrl._fast.K[0, fast._IM] = -1e9  # the kernel's model only: its Cholesky fails
    q, dq, q_d, dq_d, ddq = rng.normal(size=(5, 4))
    ctrl.step(0.0, q, dq, q_d, dq_d, ddq)  # ... so the (Pinocchio) reference computes the tick
    ref.step_reference(0.0, q, dq, q_d, dq_d, ddq)
    assert _rel(ctrl.tau, ref.tau) < RTOL


# ---------------------------------------------------------------------------- state
@requires_jit
def test_dt_gamma_sigma_reach_the_kernel(rng):
    robot = heavy_duty_4r()
    for key in ADAPTIVE:
        ctrl, ref = _pair(key, robot, robot.with_density_scale(1.2))
        for c in (ctrl, ref):
            c.dt, c.gamma, c.sigma = 4e-3, 3e3, 0.5
        assert ctrl._fast.K[-1, fb._AD_DT] == 4e-3
        for q, dq, q_d, dq_d, ddq in _states(4, rng, 5):
            ctrl.step(0.0, q, dq, q_d, dq_d, ddq)
            ref.step_reference(0.0, q, dq, q_d, dq_d, ddq)
            _assert_same(ctrl, ref, key)
        with pytest.raises(InputError, match="dt"):
            ctrl.dt = -1.0
        ctrl.reset()
        np.testing.assert_array_equal(ctrl.L_hat, ctrl.L0)


@requires_jit
@pytest.mark.parametrize("key", list(CONTROLLERS))
def test_pickle_and_copies_rebuild_the_compiled_path(key, rng):
    robot = random_chain(4, 7)
    adaptive = CONTROLLERS[key][0] in ADAPTIVE
    ctrl, _ = _pair(key, robot, robot.with_density_scale(1.2) if adaptive else None)
    states = _states(4, rng, 6)
    for args in states[:3]:
        ctrl.step(0.0, *args)
    clones = [pickle.loads(pickle.dumps(ctrl)), copy.copy(ctrl), copy.deepcopy(ctrl)]
    for clone in clones:
        assert isinstance(clone._fast, fb.FastStep) and clone._fast is not ctrl._fast
        assert not np.shares_memory(clone._fast.W, ctrl._fast.W)
        assert np.shares_memory(clone.tau, clone._fast.W)
        for k, v in clone.diagnostics().items():
            assert np.shares_memory(v, clone._fast.W) and np.array_equal(v, ctrl.diagnostics()[k]), k
        if adaptive:
            np.testing.assert_array_equal(clone.L_hat, ctrl.L_hat)
            assert clone.dt == ctrl.dt and clone._fast.K[-1, fb._AD_DT] == ctrl.dt
    for args in states[3:]:
        ctrl.step(0.0, *args)
        for clone in clones:
            clone.step(0.0, *args)
            np.testing.assert_array_equal(clone.tau, ctrl.tau)
            if adaptive:
                np.testing.assert_array_equal(clone.L_hat, ctrl.L_hat)


def test_pickle_without_the_compiled_path_round_trips(monkeypatch, rng):
    """A controller built with AMGC_DISABLE_JIT=1 is plain numpy; unpickled (with the flag
    still set) it stays so, with the same state."""
    monkeypatch.setenv("AMGC_DISABLE_JIT", "1")
    robot = heavy_duty_4r()
    for key in CONTROLLERS:
        ctrl, _ = _pair(key, robot)
        assert ctrl._fast is None
        q, dq, q_d, dq_d, ddq = rng.normal(size=(5, 4))
        ctrl.step(0.0, q, dq, q_d, dq_d, ddq)
        clone = pickle.loads(pickle.dumps(ctrl))
        assert clone._fast is None
        np.testing.assert_array_equal(clone.step(0.0, q, dq, q_d, dq_d, ddq), ctrl.step(0.0, q, dq, q_d, dq_d, ddq))


# ---------------------------------------------------------------------------- switch
def test_environment_variable_selects_the_reference_path(rng):
    """With AMGC_DISABLE_JIT=1 the controllers run their reference steps and neither numba nor
    this module is imported; the torques equal this process's compiled ones to 1e-10."""
    src = Path(amgc.__file__).resolve().parents[1]
    args = rng.normal(size=(5, 4))
    code = (
        "import sys, json, numpy as np, amgc\n"
        "from amgc.control.registry import make_controller\n"
        "r = amgc.robots.heavy_duty_4r()\n"
        f"args = np.array({args.tolist()!r})\n"
        f"controllers = {CONTROLLERS!r}\n"
        "out = {}\n"
        f"for later in (False, True):  # the adaptive ones import amgc.control.amgc (not ours)\n"
        "    for key, (name, gains) in controllers.items():\n"
        f"        if (name in {ADAPTIVE!r}) == later:\n"
        "            c = make_controller(name, r, **gains)\n"
        "            assert c._fast is None\n"
        "            out[key] = c.step(0.0, *args).tolist()\n"
        "    assert later or 'numba' not in sys.modules\n"
        "    assert 'amgc.compiled.benchmarks' not in sys.modules\n"
        "print(json.dumps(out))\n"
    )
    env = dict(os.environ, AMGC_DISABLE_JIT="1", PYTHONPATH=str(src) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    taus = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(taus) == set(CONTROLLERS)
    if JIT:
        robot = heavy_duty_4r()
        for key, (name, gains) in CONTROLLERS.items():
            c = make_controller(name, robot, **gains)
            assert c._fast is not None
            assert _rel(c.step(0.0, *args), taus[key]) < RTOL, key


def test_a_subclass_with_its_own_update_law_stays_on_the_reference_path():
    from amgc.control.adaptive_baselines import SlotineLiController

    class Frozen(SlotineLiController):
        def _update(self, i, Y, s):
            pass

    robot = heavy_duty_4r()
    ctrl = Frozen(robot)
    assert ctrl._fast is None
    q = np.full(4, 0.1)
    ctrl.step(0.0, q, q, 2 * q, q, q)
    np.testing.assert_array_equal(ctrl.L_hat, ctrl.L0)
    assert (SlotineLiController(robot)._fast is not None) == JIT
