"""SE(3) in the paper's ordering: twists ``V = (omega, v)``, wrenches ``F = (tau, f)``.

Shapes: twists/wrenches ``(6,)``; poses ``T`` ``(4, 4)`` homogeneous; adjoint matrices
``(6, 6)``. Body twists are left-trivialised, ``dT/dt = T V^`` (docs/BENCHMARK.md §1).

- ``Ad_T = [[R, 0], [p^ R, R]]`` maps body twists of a frame ``{b}`` to frame ``{a}`` when
  ``T = T_ab``; ``ad_V = [[w^, 0], [v^, w^]]`` is the Lie bracket ``ad_V W = [V, W]``.
- Dual maps are transposes (the paper's Definition ``def:dual_map``): wrenches transform by
  ``Ad_T^T`` and ``ad_V^T``.

References
----------
- [MLS] Murray, Li, Sastry, *A Mathematical Introduction to Robotic Manipulation*, 1994, §2.3-2.4.
- [Barfoot] T. D. Barfoot, *State Estimation for Robotics*, 2nd ed., 2024, §7.1.
  Barfoot orders twists ``(v, omega)``; every formula below is his, permuted to ``(omega, v)``.
- [Chirikjian] G. Chirikjian, *Stochastic Models, Information Theory, and Lie Groups*, vol. 2,
  2012, §10.6 (SE(3) Jacobians).
"""

from __future__ import annotations

import math

import numpy as np

from amgc.lie.so3 import (
    SMALL_ANGLE,  # noqa: F401  (re-exported: se3.SMALL_ANGLE)
    exp_so3,
    hat3,
    left_jacobian_inv_so3,
    left_jacobian_so3,
    log_so3,
    vee3,
)


def hat(xi: np.ndarray) -> np.ndarray:
    """Twist ``(omega, v)`` to the 4x4 matrix ``[[omega^, v], [0, 0]]`` of se(3). (6,) -> (4, 4)."""
    out = np.zeros((4, 4))
    out[:3, :3] = hat3(xi[:3])
    out[:3, 3] = xi[3:]
    return out


def vee(xi_hat: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat`. (4, 4) -> (6,)."""
    return np.concatenate([vee3(xi_hat[:3, :3]), xi_hat[:3, 3]])


def make_pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Homogeneous matrix from rotation ``R`` (3, 3) and translation ``p`` (3,) [m]."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def inverse(T: np.ndarray) -> np.ndarray:
    """``T^{-1} = [[R^T, -R^T p], [0, 1]]``. (4, 4) -> (4, 4)."""
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def exp(xi: np.ndarray) -> np.ndarray:
    """Exponential ``exp(xi^)`` [MLS Prop. 2.9]: ``R = exp(w^)``, ``p = J_l^{SO3}(w) v``.
    (6,) -> (4, 4)."""
    omega, v = xi[:3], xi[3:]
    return make_pose(exp_so3(omega), left_jacobian_so3(omega) @ v)


def log(T: np.ndarray) -> np.ndarray:
    """Logarithm, the inverse of :func:`exp` with rotation angle in ``[0, pi]``. (4, 4) -> (6,).

    ``omega = log(R)``, ``v = J_l^{SO3}(omega)^{-1} p`` [Barfoot eq. 7.95]. The SO(3) log
    carries the small-angle and near-pi branches; ``J_l^{-1}`` is finite up to ``2 pi``.
    """
    omega = log_so3(T[:3, :3])
    return np.concatenate([omega, left_jacobian_inv_so3(omega) @ T[:3, 3]])


def Ad(T: np.ndarray) -> np.ndarray:
    """Adjoint ``Ad_T = [[R, 0], [p^ R, R]]`` (docs/BENCHMARK.md §1). (4, 4) -> (6, 6).

    Satisfies ``T xi^ T^{-1} = (Ad_T xi)^``.
    """
    R, p = T[:3, :3], T[:3, 3]
    out = np.zeros((6, 6))
    out[:3, :3] = R
    out[3:, 3:] = R
    out[3:, :3] = hat3(p) @ R
    return out


def Ad_inv(T: np.ndarray) -> np.ndarray:
    """``Ad_{T^{-1}} = [[R^T, 0], [-R^T p^, R^T]]`` without forming ``T^{-1}``. (4, 4) -> (6, 6)."""
    R, p = T[:3, :3], T[:3, 3]
    out = np.zeros((6, 6))
    out[:3, :3] = R.T
    out[3:, 3:] = R.T
    out[3:, :3] = -R.T @ hat3(p)
    return out


def ad(V: np.ndarray) -> np.ndarray:
    """Small adjoint ``ad_V = [[w^, 0], [v^, w^]]``, so ``ad_V W = [V, W]``. (6,) -> (6, 6)."""
    out = np.zeros((6, 6))
    W = hat3(V[:3])
    out[:3, :3] = W
    out[3:, 3:] = W
    out[3:, :3] = hat3(V[3:])
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    # np.cross costs ~10 us on 3-vectors; the explicit formula a few hundred ns.
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def bracket(V: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Lie bracket ``[V, W] = ad_V W = (w1 x w2, w1 x v2 - w2 x v1)``. (6,), (6,) -> (6,)."""
    w1, v1, w2, v2 = V[:3], V[3:], W[:3], W[3:]
    a = _cross(w1, w2)
    b = _cross(w1, v2)
    c = _cross(w2, v1)
    return np.array([a[0], a[1], a[2], b[0] - c[0], b[1] - c[1], b[2] - c[2]])


def coAd(T: np.ndarray) -> np.ndarray:
    """Dual (co-)adjoint ``Ad_T^T``: maps wrenches in ``{a}`` to ``{b}`` for ``T = T_ab``."""
    return Ad(T).T


def coad(V: np.ndarray) -> np.ndarray:
    """Dual small adjoint ``ad_V^T`` (the co-adjoint operator of the Euler-Poincare equation)."""
    return ad(V).T


def coad_apply(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``ad_V^T F`` without forming the matrix: ``(tau x w + f x v, f x w)``. (6,), (6,) -> (6,)."""
    w, v, tau, f = V[:3], V[3:], F[:3], F[3:]
    a = _cross(tau, w)
    b = _cross(f, v)
    c = _cross(f, w)
    return np.array([a[0] + b[0], a[1] + b[1], a[2] + b[2], c[0], c[1], c[2]])


# --------------------------------------------------------------------------------------------
# Jacobians. Left Jacobian: exp((xi + d)^) ~ exp((J_l(xi) d)^) exp(xi^);
# right Jacobian: exp((xi + d)^) ~ exp(xi^) exp((J_r(xi) d)^), J_r(xi) = J_l(-xi).
# --------------------------------------------------------------------------------------------


#: Below this rotation angle (rad) the coefficients of :func:`_q_matrix` use their series.
Q_SERIES_ANGLE = 0.25

# Taylor coefficients in t^2 (6 terms each) of the _q_matrix coefficients:
# a = sum_n (-1)^n t^2n / (2n+3)!, b = sum_n (-1)^n t^2n / (2n+4)!,
# c = sum_n (-1)^n (n+1) t^2n / (2n+5)!.
_Q_A = tuple((-1.0) ** n / math.factorial(2 * n + 3) for n in range(6))
_Q_B = tuple((-1.0) ** n / math.factorial(2 * n + 4) for n in range(6))
_Q_C = tuple((-1.0) ** n * (n + 1) / math.factorial(2 * n + 5) for n in range(6))
#: The three Taylor coefficient tuples ``(a, b, c)`` of ``Q`` (public, for the compiled layer).
Q_SERIES_COEFFS = (_Q_A, _Q_B, _Q_C)


def _horner(coeffs: tuple[float, ...], x: float) -> float:
    """``sum_k coeffs[k] x^k`` by Horner's rule."""
    out = 0.0
    for ck in reversed(coeffs):
        out = out * x + ck
    return out


def _q_matrix(omega: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Barfoot's ``Q(v, omega)`` block of the SE(3) left Jacobian [Barfoot eq. 7.86b]:

    ``Q = 1/2 V + a (W V + V W + W V W) + b (W^2 V + V W^2 - 3 W V W)
    + c (W V W^2 + W^2 V W)``, with ``W = omega^``, ``V = v^``,
    ``a = (t - sin t)/t^3``, ``b = (t^2 + 2 cos t - 2)/(2 t^4)``,
    ``c = (2 t - 3 sin t + t cos t)/(2 t^5)``; Taylor series below ``Q_SERIES_ANGLE``.

    The closed forms of ``b`` and ``c`` cancel catastrophically for small ``t`` (the numerator
    of ``b`` is ``t^4/12`` computed from terms of size 2: absolute error ``~2e-16/t^2`` in
    ``Q``), so the series is used up to ``Q_SERIES_ANGLE = 0.25`` rad, where the closed forms
    are accurate to ~1e-15 and the 6-term series to ~1e-19.
    """
    theta = float(np.sqrt(omega @ omega))
    if theta < Q_SERIES_ANGLE:
        t2 = theta * theta
        a = _horner(_Q_A, t2)
        b = _horner(_Q_B, t2)
        c = _horner(_Q_C, t2)
    else:
        s, co = np.sin(theta), np.cos(theta)
        a = (theta - s) / theta**3
        b = (theta * theta + 2.0 * co - 2.0) / (2.0 * theta**4)
        c = (2.0 * theta - 3.0 * s + theta * co) / (2.0 * theta**5)
    W = hat3(omega)
    V = hat3(v)
    WV = W @ V
    VW = V @ W
    WVW = WV @ W
    WW = W @ W
    return (
        0.5 * V
        + a * (WV + VW + WVW)
        + b * (WW @ V + V @ WW - 3.0 * WVW)
        + c * (WVW @ W + W @ WVW)
    )


def left_jacobian(xi: np.ndarray) -> np.ndarray:
    """Left Jacobian of SE(3) in ``(omega, v)`` order [Barfoot eq. 7.86a, permuted]:
    ``J_l = [[J, 0], [Q, J]]`` with ``J = J_l^{SO3}(omega)``. (6,) -> (6, 6)."""
    omega, v = xi[:3], xi[3:]
    J = left_jacobian_so3(omega)
    out = np.zeros((6, 6))
    out[:3, :3] = J
    out[3:, 3:] = J
    out[3:, :3] = _q_matrix(omega, v)
    return out


def left_jacobian_inv(xi: np.ndarray) -> np.ndarray:
    """Inverse left Jacobian [Barfoot eq. 7.87, permuted]:
    ``J_l^{-1} = [[J^{-1}, 0], [-J^{-1} Q J^{-1}, J^{-1}]]``. (6,) -> (6, 6)."""
    omega, v = xi[:3], xi[3:]
    Jinv = left_jacobian_inv_so3(omega)
    out = np.zeros((6, 6))
    out[:3, :3] = Jinv
    out[3:, 3:] = Jinv
    out[3:, :3] = -Jinv @ _q_matrix(omega, v) @ Jinv
    return out


def right_jacobian(xi: np.ndarray) -> np.ndarray:
    """Right Jacobian ``J_r(xi) = J_l(-xi)`` [Barfoot eq. 7.88]. (6,) -> (6, 6)."""
    return left_jacobian(-np.asarray(xi))


def right_jacobian_inv(xi: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian ``J_r^{-1}(xi) = J_l^{-1}(-xi)``. (6,) -> (6, 6)."""
    return left_jacobian_inv(-np.asarray(xi))
