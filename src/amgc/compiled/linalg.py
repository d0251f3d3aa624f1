"""Small linear algebra of the compiled layer (helpers: no signatures, inlined).

- :func:`cholesky` (``H = L L^T``) and :func:`cholesky_solve` (``L L^T x = b``): the one
  Cholesky of the package (forward dynamics ``M(q) ddq = tau - h``, the Lee-Kwon-Park metric);
- :func:`lower_inverse_T`;
- symmetric 4x4 matrices (pseudo-inertias, paper §4): :func:`eigh4` (cyclic Jacobi, high
  relative accuracy), :func:`mm4`, :func:`mm4_tn`, :func:`spectral4` (``L^{1/2}``, ``L^{-1/2}``).
"""

from __future__ import annotations

import math

from numba import njit

from amgc.compiled.core import HELPER

#: Jacobi iterations: a rotation is skipped when the off-diagonal entry (or the column inner
#: product) is below ``JACOBI_TOL`` times the geometric mean of the diagonal entries (column
#: norms), the criterion that keeps Jacobi's high relative accuracy; sweeps are capped.
JACOBI_TOL = 2.220446049250313e-16
JACOBI_SWEEPS = 60


@njit(**HELPER)
def jacobi_rotation(theta):
    """``(t, c, s)`` of the Jacobi rotation for ``theta = (a_qq - a_pp) / (2 a_pq)`` (Golub &
    Van Loan's smaller angle: ``t = sgn(theta) / (|theta| + sqrt(theta^2 + 1))``, ``1 / (2 theta)``
    beyond 1e150 where ``theta^2`` would overflow), ``c = 1 / sqrt(t^2 + 1)``, ``s = t c``."""
    if abs(theta) > 1e150:
        t = 0.5 / theta
    else:
        t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
    c = 1.0 / math.sqrt(t * t + 1.0)
    return t, c, t * c


@njit(**HELPER)
def cholesky(H, L):
    """``H = L L^T`` (``L`` lower triangular, zeros above); ``False`` when ``H`` is not
    numerically positive definite (``np.linalg.cholesky`` would raise)."""
    n = H.shape[0]
    for j in range(n):
        s = H[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = H[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
            L[j, i] = 0.0
    return True


@njit(**HELPER)
def cholesky_solve(L, b, x):
    """Solve ``L L^T x = b`` for the factor of :func:`cholesky` (``b`` and ``x`` may be the
    same array)."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@njit(**HELPER)
def lower_inverse_T(L, Lit):
    """``Lit = L^{-T}`` (upper triangular) for a lower-triangular ``L`` by forward
    substitution on the columns of ``L^{-1}`` (``Lit[j, i] = (L^{-1})[i, j]``)."""
    n = L.shape[0]
    for j in range(n):
        for i in range(j):
            Lit[j, i] = 0.0
        Lit[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, n):
            s = 0.0
            for k in range(j, i):
                s += L[i, k] * Lit[j, k]
            Lit[j, i] = -s / L[i, i]


@njit(**HELPER)
def eigh4(A, w, U, vectors):
    """Eigen-decomposition of the symmetric 4x4 ``A`` (destroyed) by cyclic Jacobi
    rotations: ``A = U diag(w) U^T``, eigenvalues ``w`` (4,) unsorted, eigenvectors the
    columns of ``U`` (accumulated only if ``vectors``). Backward stable like LAPACK's
    ``syevd`` (what ``np.linalg.eigh`` calls) and more accurate for small eigenvalues of
    graded matrices; the results differ from numpy's by rounding, except for the order and
    signs of the eigenvectors, which no caller depends on."""
    if vectors:
        for r in range(4):
            for c in range(4):
                U[r, c] = 1.0 if r == c else 0.0
    for _ in range(JACOBI_SWEEPS):
        rotated = False
        for p in range(3):
            for q in range(p + 1, 4):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                app, aqq = A[p, p], A[q, q]
                if abs(apq) <= JACOBI_TOL * math.sqrt(abs(app * aqq)):
                    A[p, q] = 0.0
                    A[q, p] = 0.0
                    continue
                rotated = True
                t, c, s = jacobi_rotation((aqq - app) / (2.0 * apq))
                for k in range(4):
                    if k != p and k != q:
                        akp, akq = A[k, p], A[k, q]
                        A[k, p] = c * akp - s * akq
                        A[p, k] = A[k, p]
                        A[k, q] = s * akp + c * akq
                        A[q, k] = A[k, q]
                A[p, p] = app - t * apq
                A[q, q] = aqq + t * apq
                A[p, q] = 0.0
                A[q, p] = 0.0
                if not vectors:
                    continue
                for k in range(4):
                    ukp, ukq = U[k, p], U[k, q]
                    U[k, p] = c * ukp - s * ukq
                    U[k, q] = s * ukp + c * ukq
        if not rotated:
            break
    for k in range(4):
        w[k] = A[k, k]


@njit(**HELPER)
def mm4(A, B, out):
    """``out = A B`` (4x4)."""
    for r in range(4):
        a0, a1, a2, a3 = A[r, 0], A[r, 1], A[r, 2], A[r, 3]
        for c in range(4):
            out[r, c] = a0 * B[0, c] + a1 * B[1, c] + a2 * B[2, c] + a3 * B[3, c]


@njit(**HELPER)
def mm4_tn(A, B, out):
    """``out = A^T B`` (4x4)."""
    for r in range(4):
        a0, a1, a2, a3 = A[0, r], A[1, r], A[2, r], A[3, r]
        for c in range(4):
            out[r, c] = a0 * B[0, c] + a1 * B[1, c] + a2 * B[2, c] + a3 * B[3, c]


@njit(**HELPER)
def spectral4(U, w, inverse, out):
    """``out = U diag(r) U^T`` with ``r = sqrt(w)`` (``L^{1/2}``) or, if ``inverse``,
    ``U diag(1/r) U^T`` (``L^{-1/2}``), as :func:`amgc.lie.pseudo_inertia.spd_exp_step` forms
    ``(U * r) @ U.T`` and ``(U / r) @ U.T``."""
    r0, r1, r2, r3 = math.sqrt(w[0]), math.sqrt(w[1]), math.sqrt(w[2]), math.sqrt(w[3])
    for r in range(4):
        if inverse:
            a0, a1, a2, a3 = U[r, 0] / r0, U[r, 1] / r1, U[r, 2] / r2, U[r, 3] / r3
        else:
            a0, a1, a2, a3 = U[r, 0] * r0, U[r, 1] * r1, U[r, 2] * r2, U[r, 3] * r3
        for c in range(4):
            out[r, c] = a0 * U[c, 0] + a1 * U[c, 1] + a2 * U[c, 2] + a3 * U[c, 3]
