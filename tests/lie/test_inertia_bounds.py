"""The bound B_c(L0) = {L0/c <= L <= c L0} and its projections (amgc.lie.inertia_bounds)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import spd4, symmetric4

from amgc.errors import InputError, InputTypeError
from amgc.lie import inertia_bounds as ib
from amgc.lie import pseudo_inertia as p4

factors = st.floats(1.05, 10.0)


@settings(max_examples=120, deadline=None)
@given(L=spd4(log10_range=3.0), L0=spd4(log10_range=2.0), c=factors)
def test_projection_lands_in_the_set_is_idempotent_and_a_bregman_projection(L, L0, c):
    P, d = ib.project(L, L0, c)
    assert ib.in_bounds(P, L0, c)
    assert p4.is_physically_consistent(P)
    P2, d2 = ib.project(P, L0, c)
    assert np.array_equal(P2, P) and d2 == 0.0  # idempotent (bit for bit)
    # the distance moved is d_R(L, P(L)) (eq. d_R lam)
    assert d == pytest.approx(p4.affine_invariant_distance(L, P), rel=1e-6, abs=1e-9)
    # Bregman projection: d_h(X || L) >= d_h(P || L) for points X of the set (here: the
    # boundary points, the centre and random convex combinations), and the generalised
    # Pythagorean inequality d_h(X || P) <= d_h(X || L) - d_h(P || L).
    rng = np.random.default_rng(int(1e6 * c) % 2**32)
    dP = p4.bregman_logdet(P, L)
    for X in (L0, L0 / c, c * L0, *(_inside(L0, c, rng) for _ in range(3))):
        dX = p4.bregman_logdet(X, L)
        tol = 1e-7 * (1.0 + dX)
        assert dX >= dP - tol
        assert p4.bregman_logdet(X, P) <= dX - dP + tol


def _inside(L0, c, rng):
    """A random point of B_c(L0): G0 Q diag(z) Q^T G0^T with z in [1/c, c]."""
    G0 = np.linalg.cholesky(L0)
    Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    z = np.exp(rng.uniform(-math.log(c), math.log(c), 4))
    X = G0 @ (Q * z) @ Q.T @ G0.T
    return 0.5 * (X + X.T)


@settings(max_examples=100, deadline=None)
@given(L0=spd4(log10_range=2.0), c=factors, seed=st.integers(0, 2**31))
def test_points_inside_are_left_unchanged(L0, c, seed):
    X = _inside(L0, c, np.random.default_rng(seed))
    for project in (ib.project, ib.project_euclidean):
        P, d = project(X, L0, c)
        assert P is not None and np.array_equal(P, 0.5 * (X + X.T)) and d == 0.0
    assert ib.bound_margin(X, L0, c) >= -1e-9


@settings(max_examples=100, deadline=None)
@given(L=symmetric4(bound=50.0), L0=spd4(log10_range=1.0), c=factors)
def test_euclidean_projection_of_any_symmetric_matrix(L, L0, c):
    """Slotine-Li's estimates need not be SPD: the Euclidean projection (constant metric
    tr(L0^-1 X L0^-1 Y)) still lands in the set, idempotently, and no other point of the set
    is closer in that metric."""
    P, d = ib.project_euclidean(L, L0, c)
    assert ib.in_bounds(P, L0, c)
    assert np.array_equal(ib.project_euclidean(P, L0, c)[0], P)
    Li = np.linalg.inv(L0)

    def dist(A, B):
        E = Li @ (A - B)
        return math.sqrt(max(np.trace(E @ E), 0.0))

    assert d == pytest.approx(dist(L, P), rel=1e-6, abs=1e-9 * (1 + d))
    rng = np.random.default_rng(0)
    for _ in range(3):
        assert dist(L, _inside(L0, c, rng)) >= d - 1e-7 * (1 + d)


def test_margin_and_membership_on_scaled_nominals():
    L0 = np.diag([1.0, 2.0, 3.0, 10.0])
    assert ib.bound_margin(1.5 * L0, L0, 2.0) == pytest.approx(math.log(2.0) - math.log(1.5))
    assert ib.in_bounds(2.0 * L0, L0, 2.0) and not ib.in_bounds(2.01 * L0, L0, 2.0)
    assert ib.bound_margin(-L0, L0, 2.0) == -math.inf
    P, d = ib.project(3.0 * L0, L0, 2.0)
    assert np.allclose(P, 2.0 * L0) and d == pytest.approx(2.0 * math.log(1.5))


def test_bad_bounds_and_matrices():
    L0 = np.eye(4)
    for bad in (1.0, 0.5, -2.0, math.inf, math.nan, "two"):
        with pytest.raises((InputError, InputTypeError), match="c: expected"):
            ib.project(L0, L0, bad)
    with pytest.raises(InputError, match="L0"):
        ib.project(L0, -L0, 2.0)
    with pytest.raises(InputError, match="L"):
        ib.project(np.ones((3, 3)), L0, 2.0)
    assert ib.bound_factor("bound", 3) == 3.0
