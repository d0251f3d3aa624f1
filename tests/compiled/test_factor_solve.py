"""The plant's factor-and-solve (amgc.compiled.dynamics.factor_solve): for four joints it runs on
scalars, and must give the loops' Cholesky factor and solution (amgc.compiled.linalg.cholesky,
cholesky_solve) bit for bit, and refuse what they refuse."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amgc.compiled import jit_disabled_by_environment

pytestmark = pytest.mark.skipif(jit_disabled_by_environment(), reason="compiled path disabled")


def _loops(H, b):
    from amgc.compiled.linalg import cholesky, cholesky_solve

    L, x = np.zeros_like(H), b.copy()
    ok = bool(cholesky(H, L))
    if ok:
        cholesky_solve(L, x)
    return ok, L, x


def _fused(H, b, store=True):
    from amgc.compiled.dynamics import factor_solve

    L, x = np.zeros_like(H), b.copy()
    return bool(factor_solve(H, L, x, store)), L, x


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([1, 2, 3, 4, 5, 7]), scale=st.floats(1e-6, 1e6))
def test_factor_solve_equals_the_loops_bit_for_bit(seed, n, scale):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    H = scale * (A @ A.T + 1e-3 * np.eye(n))
    b = rng.normal(size=n)
    ok0, L0, x0 = _loops(H, b)
    ok1, L1, x1 = _fused(H, b)
    assert ok0 and ok1
    assert np.array_equal(L0, L1) and np.array_equal(x0, x1)
    np.testing.assert_allclose(H @ x1, b, rtol=1e-6, atol=1e-9 * np.abs(b).max() * max(scale, 1.0))
    ok2, L2, x2 = _fused(H, b, store=False)  # the plant's stages: the same solution, L not needed
    assert ok2 and np.array_equal(x2, x0)
    if n == 4:
        assert not L2.any()  # on scalars the factor is not written


@pytest.mark.parametrize("k", range(4))
@pytest.mark.parametrize("bad", ["zero", "negative", "nan"])
def test_factor_solve_refuses_what_the_loops_refuse_and_leaves_x(k, bad):
    rng = np.random.default_rng(k)
    A = rng.normal(size=(4, 4))
    H = A @ A.T + np.eye(4)
    if bad == "zero":  # row and column k zero: pivot k is exactly 0
        H[k, :] = H[:, k] = 0.0
    elif bad == "negative":  # the Schur complement at pivot k is -1
        H[k, k] = -1.0 + (H[k, :k] @ np.linalg.solve(H[:k, :k], H[:k, k]) if k else 0.0)
    else:
        H[k, k] = np.nan
    b = rng.normal(size=4)
    ok0, _, _ = _loops(H, b)
    ok1, _, x1 = _fused(H, b)
    assert not ok0 and not ok1
    assert np.array_equal(x1, b)  # unsolved
