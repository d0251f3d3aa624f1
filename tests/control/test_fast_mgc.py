"""The compiled MGC/AMGC tick (:mod:`amgc.compiled.mgc`) against the numpy reference path.

``controller.step`` runs the kernel, ``controller.step_reference`` the module objects of
:mod:`amgc.control.modules` and the reference adaptation of :mod:`amgc.control.amgc`. Every
per-tick quantity is compared: torques, the module state (``eta``, ``eta_dot``, ``V^e``,
``V^r``, ``A^r``, ``F^r``, residual, ``dtheta^r``, ``ddtheta^r``), the actual and desired
passes, all diagnostics, the power flows, and AMGC's ``L_hat`` / ``M_hat`` after each tick.
No timing assertions here.
"""

from __future__ import annotations

import copy
import os
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import amgc
from amgc.control.amgc import AdaptiveModularGeometricController as AMGC
from amgc.control.mgc import ModularGeometricController as MGC
from amgc.errors import InputError, InputTypeError
from amgc.lie import pseudo_inertia as p4
from amgc.lie.pseudo_inertia import InertiaError
from amgc.model.robot import _jit_disabled_by_environment
from amgc.model.robots import random_chain
from strategies import smooth_trajectory

RTOL = 1e-10


def _jit_on() -> bool:
    if _jit_disabled_by_environment():
        return False
    from amgc.compiled import mgc as fast_mgc

    return fast_mgc.JIT_ENABLED


requires_jit = pytest.mark.skipif(not _jit_on(), reason="compiled path disabled (AMGC_DISABLE_JIT / NUMBA_DISABLE_JIT)")
pytestmark = requires_jit


def _rel(a, b, floor: float = 1.0) -> float:
    """Max error relative to the largest entry of ``b``, floored at ``floor`` (SI units: an
    exactly-zero quantity computed as +-1e-17 by either path must not fail)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return np.inf
    both_inf = np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b))
    if np.any(np.isinf(a) != np.isinf(b)) or np.any(np.isnan(a) != np.isnan(b)):
        return np.inf
    ok = ~(both_inf | np.isnan(b))
    if not ok.any():
        return 0.0
    return float(np.abs(a[ok] - b[ok]).max() / max(np.abs(b[ok]).max(), floor))


def _rel_rows(a, b, floor: float = 1e-300) -> float:
    """Per body (first axis), max error relative to that body's largest entry (``L_hat``,
    ``M_hat``, eigenvalues: the Panda's link inertias are ~1e-3 kg m^2)."""
    return max(_rel(x, y, floor=floor) for x, y in zip(np.asarray(a), np.asarray(b)))


# ------------------------------------------------------------------ robots and states
@pytest.fixture(scope="module")
def panda(panda_urdf) -> amgc.Robot:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the locked finger joints
        return amgc.Robot.from_urdf(panda_urdf, tip="panda_link8")


ROBOTS = {
    "heavy4r": lambda: amgc.robots.heavy_duty_4r(),
    "heavy4r_armature": lambda: amgc.robots.heavy_duty_4r(armature=50.0),
    "chain3": lambda: random_chain(3, 1),
    "chain6": lambda: random_chain(6, 2),
    "chain7": lambda: random_chain(7, 3),
}


@pytest.fixture(params=[*ROBOTS, "panda"], scope="module")
def robot(request, panda) -> amgc.Robot:
    return panda if request.param == "panda" else ROBOTS[request.param]()


def test_chains_mix_joint_kinds():
    for n, seed in ((3, 1), (6, 2), (7, 3)):
        assert {j.kind for j in random_chain(n, seed).joints} == {"revolute", "prismatic"}


def _states(robot: amgc.Robot, rng: np.random.Generator):
    """Generic states, zero error (q = q_d: log at the identity, every small-angle branch),
    tiny errors, and joint-1 errors that put body 1's rotation error in each branch of the
    SO(3) log and of the Q-series: 1e-7, 0.1 (< Q_SERIES_ANGLE), 1.0, pi - 3e-4 (near pi)."""
    n = robot.dof
    out = [tuple(rng.normal(size=n) for _ in range(5)) for _ in range(3)]
    q, dq, ddq = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    out.append((q, dq, q.copy(), dq.copy(), ddq))                         # zero error
    out.append((q + 1e-7 * rng.normal(size=n), dq, q, dq + 1e-7, ddq))     # tiny error
    for d in (1e-7, 0.1, 1.0, np.pi - 3e-4):
        q_d = q.copy()
        q_d[0] -= d
        out.append((q, dq, q_d, rng.normal(size=n), ddq))
    return out


def _snapshot(ctrl) -> dict[str, np.ndarray]:
    """Copies of everything a tick writes."""
    st = ctrl.state
    out = {"tau": ctrl.tau.copy()}
    for k in ("eta", "eta_dot", "V_e", "V_r", "A_r", "F_r", "residual", "dtheta_r", "ddtheta_r"):
        out[k] = getattr(st, k).copy()
    for pre, data in (("actual.", ctrl._actual), ("desired.", ctrl._desired)):
        for k in ("q", "dq", "ddq", "T_local", "X", "T_world", "T_world_tip", "V", "A"):
            out[pre + k] = getattr(data, k).copy()
    for k, v in ctrl.diagnostics().items():
        out["diag." + k] = np.array(v, copy=True)
    if isinstance(ctrl, AMGC):
        out["L_hat"] = ctrl.L_hat.copy()
        out["M_hat"] = ctrl.M_hat.copy()
    return out


#: Compared body by body, relative to the body's own scale (floor). d_R = |log eig(L_hat^-1 L)|
#: is computed from eigenvalues with absolute errors ~1e-16 cond(L_hat) by either path, so at
#: L_hat = L both return round-off noise: floor 1e-6.
_PER_BODY = {"L_hat": 1e-300, "M_hat": 1e-300, "diag.Lhat_min_eig": 1e-300, "diag.Lhat_norm": 1e-300,
             "diag.bregman": 1e-300, "diag.riemannian_distance": 1e-6, "diag.lambda_max_ratio": 1e-300}


def _assert_agree(fast: dict, ref: dict, what: str = "") -> None:
    """Every quantity of two snapshots (the power flows, written only by
    ``observe_plant_wrench``, are compared where they are computed)."""
    assert fast.keys() == ref.keys()
    for k in ref:
        if k.startswith("diag.power"):
            continue
        if k in _PER_BODY:
            x, y = (fast[k][:, None], ref[k][:, None]) if fast[k].ndim == 1 else (fast[k], ref[k])
            err = _rel_rows(x, y, _PER_BODY[k])
        else:
            err = _rel(fast[k], ref[k])
        assert err < RTOL, f"{what}{k}: relative error {err:.2e}"


# ------------------------------------------------------------------ MGC
@pytest.mark.parametrize("k_a", [0.0, 7.5])
def test_mgc_step_matches_reference(robot, rng, k_a):
    fast, ref = MGC(robot, k_a=k_a), MGC(robot, k_a=k_a)
    assert fast._kernel is not None
    n = robot.dof
    for j, state in enumerate(_states(robot, rng)):
        tau = fast.step(0.0, *state)
        tau_ref = ref.step_reference(0.0, *state)
        assert tau is fast.tau and tau_ref is ref.tau
        _assert_agree(_snapshot(fast), _snapshot(ref), f"state {j}: ")
        F = rng.normal(scale=100.0, size=(n, 6))
        fast.observe_plant_wrench(F)
        ref.observe_plant_wrench_reference(F)
        # the flows are sums of products that cancel: relative to the size of the products
        dF = np.abs(ref.state.F_r - F)
        scale = max(float((dF * np.abs(ref.state.V_r - ref._actual.V)).sum()),
                    float((dF * np.abs(ref.state.residual)).sum()))
        for k in ("power_flow", "power_residual"):
            assert _rel(fast.diagnostics()[k], ref.diagnostics()[k], floor=max(scale, 1.0)) < RTOL, k


def test_mgc_per_body_gains_and_general_kv(rng):
    """Per-body Gamma, non-diagonal Kv and Kz (e.g. scaled inertias) go through the packing."""
    robot = random_chain(5, 7)
    n = robot.dof
    Gamma = rng.uniform(1.0, 40.0, size=(n, 6))
    Kv = 20.0 * robot.spatial_inertias
    A = rng.normal(size=(n, 6, 6))
    Kz = np.einsum("nij,nkj->nik", A, A)
    kw = dict(Gamma=Gamma, Kv=Kv, Kz=Kz, k_a=rng.uniform(0.0, 3.0, size=n))
    fast, ref = MGC(robot, **kw), MGC(robot, **kw)
    assert np.array_equal(fast.Gamma, Gamma) and np.array_equal(fast.Kv, Kv) and np.array_equal(fast.Kz, Kz)
    for state in _states(robot, rng):
        fast.step(0.0, *state)
        ref.step_reference(0.0, *state)
        _assert_agree(_snapshot(fast), _snapshot(ref))


def test_gain_structures_are_detected_and_give_the_full_products(rng):
    """A diagonal Kv/Kz is applied by its diagonal, a spatial-inertia-shaped one by its ten
    parameters, any other by every entry (P's structure codes); each gives the numbers of the
    full 6x6 products (the same products of the nonzero entries)."""
    from amgc.compiled import mgc as fast_mgc

    robot = random_chain(5, 7)
    n = robot.dof
    A = rng.normal(size=(n, 6, 6))
    full = np.einsum("nij,nkj->nik", A, A)
    inertia = 20.0 * robot.spatial_inertias
    cases = ((2000.0, fast_mgc.GAIN_DIAGONAL), (np.diag(rng.uniform(1.0, 9.0, size=6)), fast_mgc.GAIN_DIAGONAL),
             (inertia, fast_mgc.GAIN_INERTIA), (full, fast_mgc.GAIN_FULL))
    for K, code in cases:
        ctrl = MGC(robot, Kv=K, Kz=K)
        cols = [ctrl._layout["P"][k][0] for k in ("Kv_structure", "Kz_structure")]
        assert np.all(ctrl._P[:n, cols] == code)
        generic = MGC(robot, Kv=K, Kz=K)
        generic._P[:n, cols] = fast_mgc.GAIN_FULL
        for state in _states(robot, rng):
            ctrl.step(0.0, *state)
            generic.step(0.0, *state)
            _assert_agree(_snapshot(ctrl), _snapshot(generic))
    skew = inertia.copy()
    skew[:, 0, 1] += 1.0  # not symmetric: no longer a spatial inertia's form
    assert fast_mgc.gain_structure(skew[0]) == fast_mgc.GAIN_FULL


def test_mgc_feedforward_is_exact_on_the_fast_path(rng):
    """q = q_d: tau equals the inverse dynamics and dthetar has no residual (as the reference)."""
    robot = amgc.robots.heavy_duty_4r(armature=25.0)
    ctrl = MGC(robot, k_a=3.0)
    q, dq, ddq = (rng.normal(size=4) for _ in range(3))
    tau = ctrl.step(0.0, q, dq, q, dq, ddq)
    tau_id = robot.inverse_dynamics_reference(q, dq, ddq)
    assert np.allclose(tau, tau_id, rtol=1e-10, atol=1e-8 * np.abs(tau_id).max())
    assert ctrl.diagnostics()["dthetar_residual"].max() < 1e-12
    assert ctrl.diagnostics()["lyapunov_total"][0] < 1e-20


# ------------------------------------------------------------------ AMGC
_trajectory = smooth_trajectory


def _no_fallback():
    raise AssertionError("the compiled adaptation handed a step to the reference path")


@pytest.mark.parametrize("update", ["exp", "euler"])
def test_amgc_ticks_match_reference(robot, rng, update):
    """20 consecutive ticks with the true pseudo-inertias attached (densities x1.1): in lock
    step (the reference starts every tick from the compiled path's estimates, so the
    comparison is of one tick's arithmetic) every quantity agrees, and running free the
    estimates and torques agree over all ticks."""
    kw = dict(update=update, k_a=2.0, true_robot=robot.with_density_scale(1.1))
    fast, lock, free = AMGC(robot, **kw), AMGC(robot, **kw), AMGC(robot, **kw)
    fast._adapt = fast._adapt_diagnostics = _no_fallback  # every step on the compiled path
    moved = 0.0
    for k, state in enumerate(_trajectory(robot, rng, 20)):
        lock.L_hat[:] = fast.L_hat
        lock.M_hat[:] = fast.M_hat
        fast.step(0.0, *state)
        lock.step_reference(0.0, *state)
        free.step_reference(0.0, *state)
        _assert_agree(_snapshot(fast), _snapshot(lock), f"tick {k}: ")
        assert _rel_rows(fast.L_hat, free.L_hat) < RTOL, k
        assert _rel_rows(fast.M_hat, free.M_hat) < RTOL, k
        assert _rel(fast.tau, free.tau) < RTOL, k
        moved = max(moved, float(np.abs(fast.L_hat - fast.L0).max() / np.abs(fast.L0).max()))
    assert moved > 1e-7  # the estimates did move
    assert np.all(np.isfinite(fast.diagnostics()["bregman"]))


@pytest.mark.parametrize("update", ["exp", "euler"])
def test_amgc_without_true_model_and_fast_adaptation(rng, update):
    """No true model (no distance diagnostics), gamma 100x smaller than the paper's."""
    robot = random_chain(6, 2)
    kw = dict(update=update, gamma=1e2, sigma=0.5)
    fast, ref = AMGC(robot, **kw), AMGC(robot, **kw)
    fast._adapt = fast._adapt_diagnostics = _no_fallback
    assert "bregman" not in fast.diagnostics()
    for k, state in enumerate(_trajectory(robot, rng, 20)):
        ref.L_hat[:] = fast.L_hat
        ref.M_hat[:] = fast.M_hat
        fast.step(0.0, *state)
        ref.step_reference(0.0, *state)
        _assert_agree(_snapshot(fast), _snapshot(ref), f"tick {k}: ")


def test_amgc_true_model_equal_to_the_estimate_gives_zero_bregman(rng):
    robot = amgc.robots.heavy_duty_4r()
    fast, ref = AMGC(robot, true_robot=robot), AMGC(robot, true_robot=robot)
    state = _trajectory(robot, rng, 1)[0]
    fast.step(0.0, *state)
    ref.step_reference(0.0, *state)
    assert np.array_equal(fast.diagnostics()["bregman"], np.zeros(4))  # exactly, as the reference
    assert np.array_equal(ref.diagnostics()["bregman"], np.zeros(4))
    # d_R of equal matrices: round-off of log(1 +- 1e-15) on both paths
    assert fast.diagnostics()["riemannian_distance"].max() < 1e-7
    assert ref.diagnostics()["riemannian_distance"].max() < 1e-7
    a, b = _snapshot(fast), _snapshot(ref)
    del a["diag.riemannian_distance"], b["diag.riemannian_distance"]
    _assert_agree(a, b)


def test_amgc_euler_leaving_p4_matches_reference():
    """S1's initial error with gamma = 1e2: one explicit-Euler step leaves P(4) (see
    test_amgc.py); the compiled path reports the same negative eigenvalue and infinite
    distances as the reference."""
    from amgc.experiments.scenarios import get_scenario
    from amgc.sim.references import make_reference

    robot = amgc.robots.heavy_duty_4r()
    ref_traj = make_reference("circle", robot)
    q, dq = get_scenario("nominal").initial_state(ref_traj)
    kw = dict(update="euler", gamma=1e2, law="paper", true_robot=robot.with_density_scale(1.1))
    fast, ref = AMGC(robot, **kw), AMGC(robot, **kw)
    seen_negative = False
    for k in range(3):
        q_d, dq_d, ddq_d = ref_traj.joint(1e-3 * k)
        ref.L_hat[:] = fast.L_hat
        ref.M_hat[:] = fast.M_hat
        fast.step(0.0, q, dq, q_d, dq_d, ddq_d)
        ref.step_reference(0.0, q, dq, q_d, dq_d, ddq_d)
        _assert_agree(_snapshot(fast), _snapshot(ref), f"tick {k}: ")
        seen_negative |= bool(fast.diagnostics()["Lhat_min_eig"].min() < 0.0)
    assert seen_negative
    assert np.isinf(fast.diagnostics()["bregman"]).any()


def test_large_exp_steps_go_to_the_reference_and_overflow_raises_the_same_error(rng):
    """|dt L^-1/2 D L^-1/2| > 1: the compiled exponential map hands the step to the reference
    ``_adapt`` (same numbers); past |eig| = 700 both paths raise the same InertiaError and
    leave the same partially updated estimates."""
    robot = amgc.robots.heavy_duty_4r()
    state = _trajectory(robot, rng, 1, error=0.3)[0]
    # moderate: the reference's exponential map without overflow
    fast, ref = AMGC(robot, gamma=50.0), AMGC(robot, gamma=50.0)
    calls = []
    original = fast._adapt
    fast._adapt = lambda: (calls.append(1), original())[1]
    fast.step(0.0, *state)
    ref.step_reference(0.0, *state)
    assert calls, "expected the reference fallback for this step"
    _assert_agree(_snapshot(fast), _snapshot(ref))
    # overflow
    fast, ref = AMGC(robot, gamma=1e-3, law="paper"), AMGC(robot, gamma=1e-3, law="paper")
    with pytest.raises(InertiaError) as ref_err:
        ref.step_reference(0.0, *state)
    with pytest.raises(InertiaError) as fast_err:
        fast.step(0.0, *state)
    assert "exp would under/overflow" in str(fast_err.value)
    assert str(fast_err.value) == str(ref_err.value)
    assert _rel_rows(fast.L_hat, ref.L_hat) < RTOL
    assert _rel_rows(fast.M_hat, ref.M_hat) < RTOL


def test_amgc_closed_loop_matches_reference_path():
    """A short S2 run (plant densities x1.1, the true model attached by the loop, dt set by
    the loop) through ``simulate``: compiled vs reference tick."""
    from amgc.sim.closed_loop import simulate
    from amgc.sim.references import make_reference

    robot = amgc.robots.heavy_duty_4r()
    ref_traj = make_reference("circle", robot)
    runs = []
    for compiled in (True, False):
        ctrl = AMGC(robot, dt=0.5)  # the loop sets dt = 1e-3
        if not compiled:
            ctrl.step = ctrl.step_reference
            ctrl.observe_plant_wrench = ctrl.observe_plant_wrench_reference
        runs.append(simulate(ctrl, ref_traj, duration=0.2, plant_robot=robot.with_density_scale(1.1),
                             progress=False))
        assert ctrl.dt == 1e-3
    a, b = runs
    assert _rel(a.tau, b.tau) < 1e-9
    assert a.diagnostics.keys() == b.diagnostics.keys()
    for k in a.diagnostics:
        scale = 1e-300 if k in ("Lhat_min_eig", "Lhat_norm", "bregman", "riemannian_distance") else 1.0
        assert _rel(a.diagnostics[k], b.diagnostics[k], floor=scale) < 1e-9, k


# ------------------------------------------------------------------ state, views, inputs
def test_public_arrays_are_views_of_the_packed_buffers(rng):
    robot = random_chain(4, 5)
    ctrl = AMGC(robot, true_robot=robot.with_density_scale(1.1))
    before = {k: getattr(ctrl.state, k) for k in ("eta", "V_r", "A_r", "F_r", "dtheta_r")}
    diag = ctrl.diagnostics()
    tau = ctrl.step(0.0, *_trajectory(robot, rng, 1)[0])
    assert tau is ctrl.tau and np.shares_memory(tau, ctrl._S)
    for k, v in before.items():
        assert getattr(ctrl.state, k) is v and np.shares_memory(v, ctrl._S)
        assert v.flags.c_contiguous
    for k, v in diag.items():
        assert np.shares_memory(v, ctrl._S), k
    assert np.shares_memory(ctrl.L_hat, ctrl._S) and np.shares_memory(ctrl.M_hat, ctrl._S)
    assert np.shares_memory(ctrl.L0, ctrl._P) and np.shares_memory(ctrl.L_true, ctrl._P)
    assert np.allclose(ctrl.M_hat[2], p4.spatial_from_pseudo(ctrl.L_hat[2]), rtol=1e-13, atol=0)
    rows = ctrl.state.rows
    assert rows[1].dtheta_r == ctrl.state.dtheta_r[1] and np.shares_memory(rows[1].V_r, ctrl._S)
    with pytest.raises(ValueError):
        ctrl.Gamma[0, 0] = 1.0  # the packed gains are read-only views
    L_start = ctrl.L_hat0.copy()
    ctrl.reset()
    assert np.array_equal(ctrl.L_hat, L_start)


def test_scalar_parameters_follow_into_the_kernel(rng):
    """gamma, sigma, dt and update set after construction reach the compiled path."""
    robot = random_chain(3, 1)
    fast, ref = AMGC(robot), AMGC(robot)
    for c in (fast, ref):
        c.gamma, c.sigma, c.dt, c.update = 2e2, 0.7, 2e-3, "euler"
    for state in _trajectory(robot, rng, 3):
        ref.L_hat[:] = fast.L_hat
        ref.M_hat[:] = fast.M_hat
        fast.step(0.0, *state)
        ref.step_reference(0.0, *state)
        _assert_agree(_snapshot(fast), _snapshot(ref))
    with pytest.raises(InputError, match="update"):
        fast.update = "rk4"
    with pytest.raises(InputError, match="dt"):
        fast.dt = -1.0
    assert fast.gains()["update"] == "euler"


NAMES = ("q", "dq", "q_d", "dq_d", "ddq_d")


@pytest.mark.parametrize("cls", [MGC, AMGC])
def test_bad_input_raises_like_the_reference(cls):
    robot = amgc.robots.heavy_duty_4r()
    ctrl = cls(robot)
    z = np.zeros(4)
    for j, name in enumerate(NAMES):
        for bad, match in ((np.zeros(3), rf"{name}: expected shape \(4,\), got shape \(3,\)"),
                           (np.array([0.0, np.nan, 0.0, 0.0]),
                            rf"{name}: expected finite values, got nan at index \(1,\)"),
                           (np.zeros((4, 1)), rf"{name}: expected shape \(4,\), got shape \(4, 1\)")):
            args = [z] * 5
            args[j] = bad
            snapshot = _snapshot(ctrl)
            for method in (ctrl.step, ctrl.step_reference):
                with pytest.raises(InputError, match=match):
                    method(0.0, *args)
            _assert_agree(_snapshot(ctrl), snapshot)  # nothing was written
    with pytest.raises(InputTypeError, match="dq: expected a numeric array"):
        ctrl.step(0.0, z, ["a", "b", "c", "d"], z, z, z)
    # the first bad input is named, in the reference's order
    with pytest.raises(InputError, match="^q_d:"):
        ctrl.step(0.0, z, z, np.zeros(5), np.zeros(5), z)


def test_inputs_of_any_layout_are_accepted(rng):
    """Lists, read-only, strided, Fortran-ordered, float32 and integer arrays go through the
    validating fallback and give the reference results."""
    robot = random_chain(4, 5)
    q, dq, q_d, dq_d, ddq_d = (rng.normal(size=4) for _ in range(5))
    ro = q.copy()
    ro.setflags(write=False)
    strided = np.repeat(dq, 2)[::2]
    for args in (
        (q.tolist(), dq.tolist(), q_d.tolist(), dq_d.tolist(), ddq_d.tolist()),
        (ro, strided, np.asfortranarray(q_d), dq_d, ddq_d),
        (q.astype(np.float32), dq, np.round(q_d).astype(int), dq_d, ddq_d),
    ):
        fast, ref = AMGC(robot), AMGC(robot)
        fast.step(0.0, *args)
        ref.step_reference(0.0, *args)
        _assert_agree(_snapshot(fast), _snapshot(ref))


# ------------------------------------------------------------------ pickling, switch
@pytest.mark.parametrize("cls", [MGC, AMGC])
def test_pickle_and_copies_rebuild_the_views(cls, rng):
    robot = amgc.robots.heavy_duty_4r(armature=5.0)
    ctrl = cls(robot, k_a=1.0)
    if cls is AMGC:
        ctrl.attach_plant_model(robot.with_density_scale(0.9))
    traj = _trajectory(robot, rng, 6)
    for state in traj[:3]:
        ctrl.step(0.0, *state)
    state_dict = ctrl.__getstate__()
    assert "_kernel" not in state_dict and "_power_kernel" not in state_dict
    blob = pickle.dumps(ctrl)
    assert b"numba" not in blob
    for clone in (pickle.loads(blob), copy.deepcopy(ctrl)):
        assert clone._kernel is not None
        assert np.shares_memory(clone.tau, clone._S) and np.shares_memory(clone.state.V_r, clone._S)
        assert not np.shares_memory(clone._S, ctrl._S)
        assert clone.diagnostics().keys() == ctrl.diagnostics().keys()
        _assert_agree(_snapshot(clone), _snapshot(ctrl))
    clone = pickle.loads(blob)
    for state in traj[3:]:
        ctrl.step(0.0, *state)
        clone.step(0.0, *state)
        a, b = _snapshot(ctrl), _snapshot(clone)
        for k in a:
            assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_environment_variable_selects_the_reference_path(rng):
    """AMGC_DISABLE_JIT=1: plain arrays, the reference tick, numba never imported; the numbers
    are the compiled path's."""
    robot = amgc.robots.heavy_duty_4r()
    states = _trajectory(robot, rng, 3)
    src = Path(amgc.__file__).resolve().parents[1]
    code = (
        "import sys, pickle, numpy as np, amgc\n"
        "from amgc.control.mgc import MGC\n"
        "from amgc.control.amgc import AMGC\n"
        "states = pickle.loads(sys.stdin.buffer.read())\n"
        "r = amgc.robots.heavy_duty_4r()\n"
        "out = []\n"
        "for c in (MGC(r, k_a=1.0), AMGC(r, true_robot=r.with_density_scale(1.1))):\n"
        "    assert c._kernel is None and c._layout is None\n"
        "    for s in states:\n"
        "        c.step(0.0, *s)\n"
        "    out.append((c.tau.copy(), {k: v.copy() for k, v in c.diagnostics().items()}))\n"
        "    pickle.loads(pickle.dumps(c)).step(0.0, *states[0])\n"
        "assert 'numba' not in sys.modules and 'amgc.compiled.mgc' not in sys.modules\n"
        "sys.stdout.buffer.write(pickle.dumps(out))\n"
    )
    env = dict(os.environ, AMGC_DISABLE_JIT="1", PYTHONPATH=str(src) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    res = subprocess.run([sys.executable, "-c", code], env=env, input=pickle.dumps(states), capture_output=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr.decode()
    out = pickle.loads(res.stdout)
    for (tau, diag), c in zip(out, (MGC(robot, k_a=1.0), AMGC(robot, true_robot=robot.with_density_scale(1.1)))):
        assert c._kernel is not None
        for s in states:
            c.step(0.0, *s)
        assert _rel(c.tau, tau) < RTOL
        for k, v in diag.items():
            assert _rel(c.diagnostics()[k], v, floor=1e-300 if k.startswith("Lhat") else 1.0) < RTOL, k
