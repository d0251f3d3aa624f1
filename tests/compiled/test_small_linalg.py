"""The 4x4 symmetric algebra of AMGC's compiled tick (:mod:`amgc.compiled.linalg`,
:mod:`amgc.compiled.inertia`) against numpy, and the kernel statuses the speed work added
(issue 15): the parallel-order Jacobi solver ``eigh4``,
the congruence ``G^{-1} sym(A) G^{-T}``, ``L0``'s factor in the constants, and the
``TORQUE_NOT_FINITE`` status of a completed tick."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import amgc
from amgc.compiled import jit_disabled_by_environment

pytestmark = pytest.mark.skipif(jit_disabled_by_environment(), reason="compiled path disabled")


def _symmetric(seed: int, log_lo: float, log_hi: float, signs: bool, degenerate: bool) -> tuple:
    """A symmetric 4x4 ``Q diag(lam) Q^T`` with eigenvalues of magnitudes in
    ``[10^log_lo, 10^log_hi]`` (graded), optionally of both signs or with a near-double pair."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    lam = 10.0 ** rng.uniform(log_lo, log_hi, size=4)
    if signs:
        lam *= rng.choice([-1.0, 1.0], size=4)
    if degenerate:
        lam[1] = lam[0] * (1.0 + 1e-9)
    A = (Q * lam) @ Q.T
    return 0.5 * (A + A.T), lam


_MATRICES = st.builds(_symmetric, st.integers(0, 2**32 - 1), st.floats(-8, 0), st.floats(0, 4), st.booleans(),
                      st.booleans())


@given(_MATRICES)
def test_eigh4_agrees_with_numpy(case):
    from amgc.compiled.linalg import eigh4

    A, _ = case
    w, U = np.zeros(4), np.zeros((4, 4))
    eigh4(A, w, U, True)
    ref = np.linalg.eigvalsh(A)
    scale = np.abs(ref).max()
    assert np.abs(np.sort(w) - ref).max() <= 1e-13 * scale
    assert np.abs(A @ U - U * w).max() <= 1e-13 * scale  # eigenvectors
    assert np.abs(U.T @ U - np.eye(4)).max() <= 1e-13  # orthonormal
    w2 = np.zeros(4)
    eigh4(A, w2, U, False)
    assert np.array_equal(w, w2)  # the values do not depend on accumulating vectors


def test_eigh4_keeps_the_relative_accuracy_of_small_eigenvalues():
    """A graded pseudo-inertia (eigenvalues 1e-6 .. 1e2): the smallest eigenvalue to high
    relative accuracy, as Jacobi gives (numpy's absolute accuracy is eps * |A|)."""
    from amgc.compiled.linalg import eigh4

    d = np.array([1e-3, 1e-1, 1.0, 10.0])
    H = np.array([[1.0, 0.3, 0.1, 0.2], [0.3, 1.0, 0.2, 0.1], [0.1, 0.2, 1.0, 0.3], [0.2, 0.1, 0.3, 1.0]])
    A = d[:, None] * H * d[None, :]
    w, U = np.zeros(4), np.zeros((4, 4))
    eigh4(A, w, U, False)
    # the smallest eigenvalue of D H D from the well-conditioned factorisation: 1 / lambda_max(D^-1 H^-1 D^-1)
    Hi = np.linalg.inv(H)
    small = 1.0 / np.linalg.eigvalsh(Hi / d[:, None] / d[None, :]).max()
    assert abs(w.min() - small) <= 1e-12 * small


@given(st.integers(0, 2**32 - 1))
def test_congruence_is_exactly_symmetric_and_agrees_with_numpy(seed):
    from amgc.compiled.inertia import congruence_sym

    rng = np.random.default_rng(seed)
    A = rng.normal(size=(4, 4))
    Git = np.triu(rng.normal(size=(4, 4))) + 3.0 * np.eye(4)
    T1, T2 = np.zeros((4, 4)), np.zeros((4, 4))
    congruence_sym(Git, A, T1, T2)
    ref = Git.T @ (0.5 * (A + A.T)) @ Git
    assert np.array_equal(T1, T1.T)
    assert np.abs(T1 - ref).max() <= 1e-13 * np.abs(ref).max()


def test_the_nominal_factor_is_in_the_constants():
    from amgc.control.amgc import AdaptiveModularGeometricController as AMGC

    robot = amgc.robots.heavy_duty_4r()
    c = AMGC(robot)
    L0 = c.L0
    G0, G0it = c._constant("L0_factor"), c._constant("L0_factor_inv_T")
    for i in range(robot.dof):
        np.testing.assert_allclose(G0[i] @ G0[i].T, L0[i], rtol=1e-13, atol=1e-13 * np.abs(L0[i]).max())
        assert np.allclose(np.tril(G0[i]), G0[i], rtol=0, atol=0)  # lower triangular
        np.testing.assert_allclose(G0[i].T @ G0it[i], np.eye(4), atol=1e-12)


@pytest.mark.parametrize("name", ["mgc", "amgc"])
def test_a_tick_with_a_non_finite_torque_says_so_and_step_traces_it(name):
    """Finite inputs whose torque overflows: the kernel completes the tick and returns
    ``TORQUE_NOT_FINITE``; ``step`` then names the input as ``step_reference`` does."""
    from amgc.compiled.mgc import TORQUE_NOT_FINITE
    from amgc.control.registry import make_controller
    from amgc.errors import InputError

    robot = amgc.robots.heavy_duty_4r()
    c = make_controller(name, robot)
    n = robot.dof
    q, dq, ddq = np.zeros(n), np.zeros(n), np.zeros(n)
    dq_d = np.full(n, 1e200)  # finite, but V^d (x) V^d overflows
    status = c._kernel(c._P, c._S, q, dq, q, dq_d, ddq)
    if name == "mgc":
        assert status == TORQUE_NOT_FINITE
    else:  # the adaptation refuses the non-finite step first: the reference finishes it
        assert status != 0
    assert not np.all(np.isfinite(c.tau))
    with pytest.raises(InputError) as fast:
        c.step(0.0, q, dq, q, dq_d, ddq)
    with pytest.raises(InputError) as ref:
        c.step_reference(0.0, q, dq, q, dq_d, ddq)
    assert str(fast.value) == str(ref.value)


# ------------------------------------------------------------------ warm extremal eigenvalues (issue 15, 4th round)
def _perturbed(A: np.ndarray, size: float, seed: int) -> np.ndarray:
    E = np.random.default_rng(seed).normal(size=(4, 4))
    return A + size * np.abs(A).max() * 0.5 * (E + E.T)


@given(_MATRICES, st.floats(-12, -1), st.integers(0, 2**32 - 1))
def test_extremal_eig4_from_a_warm_vector_agrees_with_numpy_or_refuses(case, log_size, seed):
    """The previous matrix's eigenvector, the matrix then perturbed by 10^log_size of its size:
    when certified, the smallest and largest eigenvalues lie in the certificate's interval
    (``[value - e, value]`` for the smallest, ``e = max(1e-12 |value|, 32 eps sum |a_ii|)``, up to
    numpy's own accuracy); refusals leave NaN."""
    from amgc.compiled.linalg import CERTIFICATE_EPS, CERTIFICATE_RTOL, eigh4, extremal_eig4, seed_extremal

    A0, _ = case
    w, U, x = np.zeros(4), np.zeros((4, 4)), np.zeros(8)
    eigh4(A0, w, U, True)
    seed_extremal(w, U, 1.0, x, 0)
    seed_extremal(w, U, -1.0, x, 4)
    A = _perturbed(A0, 10.0 ** log_size, seed)
    ref = np.linalg.eigvalsh(A)
    scale = np.abs(ref).max()
    for sign, o, exact in ((1.0, 0, ref[0]), (-1.0, 4, ref[-1])):
        value, certified = extremal_eig4(A, sign, x, o)
        if certified:
            e = max(CERTIFICATE_RTOL * abs(value), CERTIFICATE_EPS * 2.2e-16 * np.abs(np.diag(A)).sum())
            slack = 8 * 2.2e-16 * scale
            assert -slack <= sign * (value - exact) <= e + slack
            assert abs(np.linalg.norm(x[o:o + 4], np.inf) - 1.0) < 1e-15  # the refined vector, scaled
        else:
            assert np.isnan(value)


@pytest.mark.parametrize("log_size", [-10, -7, -5])
def test_extremal_eig4_is_certified_from_the_previous_ticks_vector(log_size):
    """The common case the tick relies on: a small change of a pseudo-inertia-like SPD matrix
    (graded, cond 1e4), its new extremal eigenvalues certified from the old eigenvectors."""
    from amgc.compiled.linalg import eigh4, extremal_eig4, seed_extremal

    A0, _ = _symmetric(3, -2, 2, False, False)
    w, U, x = np.zeros(4), np.zeros((4, 4)), np.zeros(8)
    eigh4(A0, w, U, True)
    seed_extremal(w, U, 1.0, x, 0)
    seed_extremal(w, U, -1.0, x, 4)
    for k in range(20):  # a drifting matrix, the vector carried from step to step
        A = _perturbed(A0, 10.0 ** log_size * (k + 1), k)
        ref = np.linalg.eigvalsh(A)
        lo, ok_lo = extremal_eig4(A, 1.0, x, 0)
        hi, ok_hi = extremal_eig4(A, -1.0, x, 4)
        assert ok_lo and ok_hi
        assert abs(lo - ref[0]) <= 1e-12 * abs(ref[0]) and abs(hi - ref[-1]) <= 1e-14 * ref[-1]


@pytest.mark.parametrize("log_size", [-10, -7, -5])
def test_extremal_eig4_warm_certifies_the_vectors_own_quotient(log_size):
    """``warm`` (the tick's use): the warm vector's quotient is tried first; every value is
    certified, within the certificate's interval of numpy's (an upper bound of the smallest, a
    lower bound of the largest), and the stored vector keeps ``max |x_i| = 1``; without ``warm``
    the same values to within that interval."""
    from amgc.compiled.linalg import CERTIFICATE_EPS, CERTIFICATE_RTOL, eigh4, extremal_eig4, seed_extremal

    A0, _ = _symmetric(3, -2, 2, False, False)
    w, U, x = np.zeros(4), np.zeros((4, 4)), np.zeros(8)
    eigh4(A0, w, U, True)
    seed_extremal(w, U, 1.0, x, 0)
    seed_extremal(w, U, -1.0, x, 4)
    for k in range(20):
        A = _perturbed(A0, 10.0 ** log_size * (k + 1), k)
        ref = np.linalg.eigvalsh(A)
        slack = 8 * 2.2e-16 * np.abs(ref).max()
        floor = CERTIFICATE_EPS * 2.2e-16 * np.abs(np.diag(A)).sum()
        cold = x.copy()
        for sign, o, exact in ((1.0, 0, ref[0]), (-1.0, 4, ref[-1])):
            value, certified = extremal_eig4(A, sign, x, o, True)
            assert certified
            e = max(CERTIFICATE_RTOL * abs(value), floor)
            assert -slack <= sign * (value - exact) <= e + slack
            assert abs(np.linalg.norm(x[o:o + 4], np.inf) - 1.0) < 1e-15
            refined, ok = extremal_eig4(A, sign, cold, o)
            assert ok and abs(refined - value) <= e + slack


@given(_MATRICES, st.floats(-12, -1), st.integers(0, 2**32 - 1))
def test_min_eig_factored_from_a_warm_vector_agrees_with_numpy_or_refuses(case, log_size, seed):
    """The tick's lambda_min(L_hat) (issue 15, 6th round): one inverse-iteration step with the
    Cholesky factor from the previous matrix's eigenvector; when certified, the value lies in the
    certificate's interval ``[value - e, value]`` of numpy's (up to numpy's own accuracy) and the
    stored vector is scaled to ``max |x_i| = 1``; refusals leave NaN and the vector untouched
    (matrices that are not SPD have no factor: only the SPD cases are drawn)."""
    from amgc.compiled.linalg import (CERTIFICATE_EPS, CERTIFICATE_RTOL, cholesky4, eigh4, min_eig_factored,
                                      seed_extremal)

    A0, lam = case
    w, U, x = np.zeros(4), np.zeros((4, 4)), np.zeros(4)
    eigh4(A0, w, U, True)
    seed_extremal(w, U, 1.0, x, 0)
    A = _perturbed(A0, 10.0 ** log_size, seed)
    G, Git = np.zeros((4, 4)), np.zeros((4, 4))
    if not cholesky4(A, G, Git):
        return
    ref = np.linalg.eigvalsh(A)
    before = x.copy()
    value, certified = min_eig_factored(A, Git, x, 0)
    if certified:
        e = max(CERTIFICATE_RTOL * abs(value), CERTIFICATE_EPS * 2.2e-16 * np.abs(np.diag(A)).sum())
        slack = 8 * 2.2e-16 * np.abs(ref).max()
        assert -slack <= value - ref[0] <= e + slack
        assert abs(np.linalg.norm(x, np.inf) - 1.0) < 1e-15
    else:
        assert np.isnan(value) and np.array_equal(x, before)


@pytest.mark.parametrize("log_size", [-12, -10, -8])  # up to 20 x 1e-8 |A|: still SPD (lambda_min 1e-6)
def test_min_eig_factored_follows_a_drifting_ill_conditioned_matrix(log_size):
    """The Panda's case: a drifting graded SPD matrix (cond ~1e6, lambda_min << lambda_2), the
    vector carried from step to step; every value certified and within 1e-12 of numpy's relative to
    the largest eigenvalue (numpy's accuracy), and agreeing with ``extremal_eig4``'s
    Rayleigh-quotient iteration to its certificate; a zero vector (a fresh controller) is refused."""
    from amgc.compiled.linalg import (CERTIFICATE_EPS, CERTIFICATE_RTOL, cholesky4, eigh4, extremal_eig4,
                                      min_eig_factored, seed_extremal)

    rng = np.random.default_rng(5)
    Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    A0 = (Q * np.array([1e-6, 3e-3, 3e-2, 0.7])) @ Q.T
    A0 = 0.5 * (A0 + A0.T)
    w, U, x = np.zeros(4), np.zeros((4, 4)), np.zeros(4)
    G, Git = np.zeros((4, 4)), np.zeros((4, 4))
    assert cholesky4(A0, G, Git)
    assert min_eig_factored(A0, Git, x, 0) == (pytest.approx(np.nan, nan_ok=True), False)
    eigh4(A0, w, U, True)
    seed_extremal(w, U, 1.0, x, 0)
    for k in range(20):
        A = _perturbed(A0, 10.0 ** log_size * (k + 1), k)
        assert cholesky4(A, G, Git)
        ref = np.linalg.eigvalsh(A)
        cold = x.copy()
        value, certified = min_eig_factored(A, Git, x, 0)
        assert certified and abs(value - ref[0]) <= 1e-12 * ref[-1]
        refined, ok = extremal_eig4(A, 1.0, cold, 0)
        e = max(CERTIFICATE_RTOL * abs(value), CERTIFICATE_EPS * 2.2e-16 * np.abs(np.diag(A)).sum())
        assert ok and abs(refined - value) <= e


def test_extremal_eig4_refuses_without_a_vector_or_at_another_eigenvalue():
    """A zero vector (a fresh controller), NaN entries, and a vector of an interior eigenvalue
    (the iteration converges there; no certificate can prove it extremal)."""
    from amgc.compiled.linalg import extremal_eig4

    A = np.diag([1.0, 2.0, 3.0, 4.0])
    for x in (np.zeros(4), np.array([1.0, np.nan, 0.0, 0.0]), np.array([0.0, 1.0, 0.0, 0.0])):
        value, certified = extremal_eig4(A, 1.0, x.copy(), 0)
        assert not certified and np.isnan(value)
    B = A.copy()
    B[0, 0] = np.nan
    assert not extremal_eig4(B, 1.0, np.array([1.0, 0.0, 0.0, 0.0]), 0)[1]


@pytest.mark.parametrize("gap", [0.0, 1e-14, 1e-9, 1e-5])
def test_extremal_eig4_near_repeated_extreme_eigenvalues(gap):
    """A (near-)double smallest eigenvalue (Z = G0^-1 L_hat G0^-T is ~I on a controller's first
    ticks): from the smallest eigenvalue's vector (or near it) the value is certified; from the
    second's, it is certified only when the gap is within the certificate (1e-12), else refused."""
    from amgc.compiled.linalg import extremal_eig4

    rng = np.random.default_rng(7)
    Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    lam = np.array([1.0, 1.0 + gap, 1.3, 2.0])
    A = (Q * lam) @ Q.T
    A = 0.5 * (A + A.T)
    exact = np.linalg.eigvalsh(A)[0]
    for x0, must in ((Q[:, 0], True), (Q[:, 0] + 1e-3 * Q[:, 2], True), (Q[:, 0] + 1e-3 * Q[:, 1], True),
                     (Q[:, 1], gap <= 1e-12), ((Q[:, 0] + Q[:, 1]) / np.sqrt(2), gap <= 1e-12)):
        value, certified = extremal_eig4(A, 1.0, x0.copy(), 0)
        if must:
            assert certified
        if certified:
            assert -1e-15 <= value - exact <= 1e-12 + 1e-15
        else:
            assert gap > 1e-12


@given(st.integers(0, 2**32 - 1), st.floats(-9, -1))
def test_spd_exp_step_series_agrees_with_the_reference(seed, log_step):
    """The compiled exponential map (symmetric series, upper-triangle Gram) against
    ``pseudo_inertia.spd_exp_step`` (eigen-decompositions), symmetric to the bit."""
    from amgc.compiled.inertia import EXP_OK, spd_exp_step
    from amgc.compiled.linalg import cholesky4
    from amgc.lie import pseudo_inertia as p4

    rng = np.random.default_rng(seed)
    B = rng.normal(size=(4, 4))
    L = B @ B.T + 0.1 * np.eye(4)
    D = rng.normal(size=(4, 4))
    D = 0.5 * (D + D.T)
    G, Git, S4, mu, out = np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4, 4)), np.zeros(4), np.zeros((4, 4))
    assert cholesky4(L, G, Git)
    Y = np.linalg.solve(G, np.linalg.solve(G, D).T)  # G^-1 D G^-T
    dt = 10.0 ** log_step / np.linalg.norm(Y)  # |dt Y|_F = 10^log_step: the series
    assert spd_exp_step(G, Git, D, dt, 1.0, False, S4, mu, out) == EXP_OK
    ref = p4.spd_exp_step(L, D, dt)
    assert np.array_equal(out, out.T)
    assert np.abs(out - ref).max() <= 1e-13 * np.abs(ref).max()


@given(st.lists(st.floats(1e-3, 1e3), min_size=4, max_size=4), st.floats(1e-3, 1e6))
def test_relative_summary_agrees_with_the_reference_formulas(lam, gamma):
    """d_h, d_R and lambda_max from one logarithm per eigenvalue, against ``pseudo_inertia``'s
    bregman_logdet / affine_invariant_distance / lambda_max_ratio formulas on the same values."""
    from amgc.compiled.inertia import relative_summary
    from amgc.lie.pseudo_inertia import _lambda_minus_log_minus_one

    lam = np.array(lam)
    d_h, d_R, l_max = relative_summary(gamma, lam)
    ref_h = gamma * float(np.sum(_lambda_minus_log_minus_one(lam)))
    ref_R = float(np.sqrt(np.sum(np.log(lam) ** 2)))
    assert abs(d_h - ref_h) <= 1e-13 * ref_h + 1e-300
    assert abs(d_R - ref_R) <= 1e-14 * ref_R + 1e-300
    assert l_max == lam.max()


def _amgc_run(c, ticks: int, rng_seed: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(rng_seed)
    n = c.robot.dof
    q_d, dq_d, ddq_d = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    q, dq = q_d + 0.05 * rng.normal(size=n), dq_d + 0.1 * rng.normal(size=n)
    out = []
    for _ in range(ticks):
        c.step(0.0, q, dq, q_d, dq_d, ddq_d)
        out.append(np.concatenate([c.tau, c.L_hat.ravel()] + [np.ravel(v) for v in c.diagnostics().values()]))
        q, q_d, dq_d = q + 1e-3 * dq, q_d + 1e-3 * dq_d, dq_d + 1e-3 * ddq_d
    return out


def test_amgc_reset_clears_the_warm_starts():
    """After ``reset()`` the compiled tick starts without warm eigenvectors, as a new controller:
    the same numbers to the bit."""
    from amgc.control.amgc import AdaptiveModularGeometricController as AMGC

    robot = amgc.robots.heavy_duty_4r()
    kw = dict(true_robot=robot.with_density_scale(1.1))
    used = AMGC(robot, **kw)
    _amgc_run(used, 5, rng_seed=9)
    assert np.any(used._view("eig_vectors") != 0.0)
    used.reset()
    assert np.array_equal(used._view("eig_vectors"), np.zeros_like(used._view("eig_vectors")))
    for a, b in zip(_amgc_run(used, 5), _amgc_run(AMGC(robot, **kw), 5)):
        assert np.array_equal(a, b, equal_nan=True)  # (the power flows are NaN: not observed)


@pytest.mark.parametrize("garbage", ["random", "nan", "interior"])
def test_amgc_tick_with_bad_warm_vectors_still_matches_the_reference(garbage):
    """Whatever the warm eigenvectors hold (random directions, NaN, an interior eigenvector), the
    diagnostics are the reference's: the certificate refuses what it cannot prove and the Jacobi
    solver decides."""
    from amgc.control.amgc import AdaptiveModularGeometricController as AMGC

    robot = amgc.robots.heavy_duty_4r()
    kw = dict(true_robot=robot.with_density_scale(1.1))
    fast, ref = AMGC(robot, **kw), AMGC(robot, **kw)
    _amgc_run(fast, 3)
    ref.L_hat[:] = fast.L_hat
    ref.M_hat[:] = fast.M_hat
    V = fast._view("eig_vectors")
    if garbage == "random":
        V[:] = np.random.default_rng(0).normal(size=V.shape)
    elif garbage == "nan":
        V[:] = np.nan
    else:  # the middle eigenvector of L_hat for lambda_min's slot
        for i, L in enumerate(fast.L_hat):
            V[i, 0] = np.linalg.eigh(L)[1][:, 1]
    rng = np.random.default_rng(1)
    state = tuple(rng.normal(size=robot.dof) for _ in range(5))
    fast.step(0.0, *state)
    ref.step_reference(0.0, *state)
    for k in ("Lhat_min_eig", "bound_margin", "bregman", "riemannian_distance", "lambda_max_ratio"):
        a, b = fast.diagnostics()[k], ref.diagnostics()[k]
        assert np.abs(a - b).max() <= 1e-10 * max(np.abs(b).max(), 1e-300), k
    assert np.abs(fast.L_hat - ref.L_hat).max() <= 1e-10 * np.abs(ref.L_hat).max()


@given(st.integers(0, 2**32 - 1))
def test_congruence_upper_is_congruence_sym_for_a_triangular_factor(seed):
    from amgc.compiled.inertia import congruence_sym, congruence_upper

    rng = np.random.default_rng(seed)
    A = rng.normal(size=(4, 4))
    Git = np.triu(rng.normal(size=(4, 4))) + 3.0 * np.eye(4)
    T1, T2, T3 = np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4))
    congruence_sym(Git, A, T1, T2)
    congruence_upper(Git, A, T3)
    assert np.array_equal(T3, T3.T)
    assert np.abs(T3 - T1).max() <= 1e-14 * np.abs(T1).max()
