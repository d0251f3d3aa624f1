"""The 4x4 symmetric algebra of AMGC's compiled tick (:mod:`amgc.compiled.linalg`,
:mod:`amgc.compiled.inertia`) against numpy, and the kernel statuses the speed work added
(issue 15): the parallel-order Jacobi solver ``eigh4``, the interleaved pair ``eigvals4_pair``,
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


@given(_MATRICES, _MATRICES)
def test_eigvals4_pair_is_two_solves(a, b):
    from amgc.compiled.linalg import eigh4, eigvals4_pair

    A, B = a[0], b[0]
    wa, wb, ra, rb, U = np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4), np.zeros((4, 4))
    eigvals4_pair(A, B, wa, wb)
    eigh4(A, ra, U, False)
    eigh4(B, rb, U, False)
    assert np.array_equal(wa, ra) and np.array_equal(wb, rb)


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
