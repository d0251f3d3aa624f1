"""Compiled robot passes: kinematics, RNEA, CRBA, forward dynamics, RK4, and their kernels.

The same recursions as :class:`amgc.model.robot.Robot`'s pure-numpy reference methods
(``inverse_dynamics_reference``, ``mass_matrix_reference``, ``forward_dynamics_reference``),
written as explicit scalar loops so that a pass allocates nothing:

- ``T_{i-1,i}(q_i) = T_{i-1,i}(0) exp(xi_i^ q_i)`` (eq. ``Ti``;
  :func:`amgc.compiled.spatial.screw_exp`), ``X_i = Ad_{T_{i-1,i}^{-1}}``;
- ``V_i = X_i V_{i-1} + xi_i dq_i``, ``A_i = X_i A_{i-1} - [xi_i dq_i, X_i V_{i-1}] + xi_i ddq_i``
  (eqs. ``Vi``, ``Ai``), ``A_0 = (0, -g)``;
- ``F_i = M_i A_i - ad_{V_i}^T (M_i V_i) + X_{i+1}^T F_{i+1}`` (eq. ``Fi``),
  ``tau_i = xi_i^T F_i + I_m ddq_i``;
- composite rigid bodies ``Ic_i = M_i + X_{i+1}^T Ic_{i+1} X_{i+1}`` for ``M(q)``;
- forward dynamics ``M(q) ddq = tau - h(q, dq)`` by :func:`amgc.compiled.linalg.cholesky`;
- classic RK4 on ``(q, dq)`` with ``tau`` held and a generalized damping force ``-d dq``
  (:func:`rk4`, also the plant step of the compiled loop).

A joint whose screw is the unit rotation ``(e_k, 0)`` (``C[i, AXIS] = k``: every joint of the
benchmark 4R and the Panda) takes ``xi^T F = F[k]``, ``M xi`` = the ``k``-th column of ``M`` and a
sparse bracket (:func:`joint_dot`, :func:`inertia_screw`, :func:`joint_rates`): the general
products' numbers for finite operands, bit for bit up to the sign of a zero.

Products with ``X_i`` use its structure: ``X V = (R^T w, R^T (v - p x w))`` and
``X^T F = (R t + p x (R f), R f)`` for ``T_{i-1,i} = (R, p)``; the 6x6 ``X_i`` is still written
into the workspace, as the reference path does. The recursions carry the parent's (child's)
quantities in scalars and store each output once; inertia products and the composite inertias
work on the inertia's ten parameters (:func:`amgc.compiled.spatial.params_apply`,
``params_to_parent``); the plant's bias sweep and CRBA are one sweep (:func:`bias_and_mass`);
and :func:`fd`, :func:`rnea`, :func:`rk4` keep every array they receive alive to their last
statement, so that numba prunes its reference counting (docs/DECISIONS.md, "The robot passes and
the MGC tick").

Kernels (``*_kernel``) return a status (:mod:`amgc.compiled.core`: ``OK``, ``NON_FINITE``,
``BAD_SHAPE``, ``NOT_POSITIVE_DEFINITE``) and never raise; nothing is written unless the
inputs pass the shape and finiteness checks. :class:`amgc.dynamics.fast.FastDynamics` binds
them to a robot and turns a status into the reference path's exceptions.
Thread safety: the kernels hold the GIL (no ``nogil``).
"""

from __future__ import annotations

import math

import numpy as np

from amgc._validation import MAX_JOINT_EFFORT, MAX_JOINT_STATE
from amgc.compiled.core import (  # noqa: F401  (JIT_ENABLED and the status codes re-exported)
    BAD_SHAPE,
    HELPER,
    HELPER_NP,
    JIT_ENABLED,
    KERNEL,
    NON_FINITE,
    NOT_POSITIVE_DEFINITE,
    OK,
    OUT_OF_RANGE,
    b1,
    f8,
    helper,
    i8,
    kernel,
    mat,
    row,
    ten,
    vec,
    view,
    vin,
)
from amgc.compiled.layout import A0, AXIS, BOUNDED, IM, MI, NCOL, ROT, TIP, WITH_GRAVITY, XI, Z6
from amgc.compiled.linalg import cholesky, cholesky_solve, eigh4, factor4_entries
from amgc.compiled.spatial import (ad_inv_apply_k, ad_inv_T_apply_k, ad_T, bracket, inertia_params, params_apply,
                                   params_store, params_to_parent_k, screw_exp)

_f8, _i8, _b1, _v, _m, _t, _vin = f8, i8, b1, vec, mat, ten, vin


# ----------------------------------------------------------------------------- helpers
# Helpers that receive arrays have one exit and use every array last after their branches join
# (``live``): numba then pairs the reference counts it takes on them and prunes both (an atomic
# runtime call each; docs/DECISIONS.md, "The robot passes and the MGC tick").

@helper(**HELPER)
def finite(x):
    """Every entry of ``x`` is finite (``sum_k 0 x_k`` is 0 unless some ``x_k`` is a NaN or an
    infinity: no early exit, so that the loop has one)."""
    s = 0.0
    for k in range(x.shape[0]):
        s += 0.0 * x[k]
    return s == 0.0


@helper(**HELPER)
def screened(x, bound):
    """``NON_FINITE`` if ``x`` holds a NaN or inf, else ``OUT_OF_RANGE`` if some ``|x_k| > bound``,
    else ``OK``: the magnitude screen of the public dynamics
    (:func:`amgc._validation.screen_joint_inputs`), done in the kernel so the common path costs
    no Python; the caller builds the error message only when it fails."""
    status = OK
    for k in range(x.shape[0]):  # the first refused entry decides (no early exit: one exit)
        if status == OK and not abs(x[k]) <= bound:
            status = OUT_OF_RANGE if math.isfinite(x[k]) else NON_FINITE
    return status


@helper(**HELPER)
def screened3(bounded, x, bx, y, by, z, bz):
    """The screen of three input vectors: :func:`screened` of each against its bound when
    ``bounded`` (the first refusal's status), else ``NON_FINITE`` unless all are finite."""
    if bounded:
        status = max(screened(x, bx), screened(y, by), screened(z, bz))
    else:
        status = OK if finite(x) and finite(y) and finite(z) else NON_FINITE
    live = x.shape[0] + y.shape[0] + z.shape[0]
    return status if live >= 0 else BAD_SHAPE


# ----------------------------------------------------------------------------- joint axes
# A joint whose screw is the unit rotation ``(e_k, 0)`` about its body's ``k``-th axis
# (``C[i, AXIS] = k``, :func:`amgc.compiled.layout.screw_axis`; every joint of the benchmark 4R
# and the Panda) needs none of the general products with ``xi_i``: for finite operands they give
# ``F[k]`` and the ``k``-th column of ``M`` exactly (their other terms are ``+-0``), up to the sign
# of a zero. Other screws take the general products.

@helper(**HELPER)
def joint_dot(C, i, t0, t1, t2, f0, f1, f2):
    """``xi_i^T F`` for ``F = (t, f)``: ``F[k]`` when ``xi_i = (e_k, 0)``."""
    k = C[i, AXIS]
    if k == 0.0:
        s = t0
    elif k == 1.0:
        s = t1
    elif k == 2.0:
        s = t2
    else:
        s = (C[i, XI] * t0 + C[i, XI + 1] * t1 + C[i, XI + 2] * t2 + C[i, XI + 3] * f0
             + C[i, XI + 4] * f1 + C[i, XI + 5] * f2)
    return s


@helper(**HELPER)
def inertia_screw(C, i, m, h0, h1, h2, I00, I01, I02, I11, I12, I22):
    """``M xi_i`` (:func:`~amgc.compiled.spatial.params_apply` of the inertia ``(m, h, I_O)``):
    ``(I_O e_k, -h x e_k)`` when ``xi_i = (e_k, 0)``."""
    k = C[i, AXIS]
    if k == 0.0:
        out = I00, I01, I02, 0.0, -h2, h1
    elif k == 1.0:
        out = I01, I11, I12, h2, 0.0, -h0
    elif k == 2.0:
        out = I02, I12, I22, -h1, h0, 0.0
    else:
        out = params_apply(m, h0, h1, h2, I00, I01, I02, I11, I12, I22,
                           C[i, XI], C[i, XI + 1], C[i, XI + 2], C[i, XI + 3], C[i, XI + 4], C[i, XI + 5])
    return out


@helper(**HELPER)
def axis_cross(k, d, x0, x1, x2):
    """``(d e_k) x x`` (``k`` = 0, 1, 2): what :func:`~amgc.compiled.spatial.cross` gives for
    ``(e_k d, x)``, its ``+-0`` terms left out."""
    if k == 0.0:
        out = 0.0, -(d * x2), d * x1
    elif k == 1.0:
        out = d * x2, 0.0, -(d * x0)
    else:
        out = -(d * x1), d * x0, 0.0
    return out


@helper(**HELPER)
def axis_add(k, d, x0, x1, x2):
    """``x + d e_k`` (``k`` = 0, 1, 2)."""
    if k == 0.0:
        out = x0 + d, x1, x2
    elif k == 1.0:
        out = x0, x1 + d, x2
    else:
        out = x0, x1, x2 + d
    return out


@helper(**HELPER)
def joint_rates(C, i, d, dd, accel, o0, o1, o2, o3, o4, o5, g0, g1, g2, g3, g4, g5):
    """Body ``i``'s twist and acceleration from the parent's, ``O = X_i V_{i-1}`` and ``G = X_i
    A_{i-1}``: ``V_i = O + xi_i d``, ``A_i = G - [xi_i d, O] + xi_i dd`` (eqs. ``Vi``, ``Ai``;
    :func:`~amgc.compiled.spatial.bracket`), 12 scalars; ``accel`` ``False``: ``dd`` is zero and
    its term left out. When ``xi_i = (e_k, 0)``: ``[xi d, O] = ((d e_k) x o_w, (d e_k) x o_v)``
    (:func:`axis_cross`, :func:`axis_add`)."""
    k = C[i, AXIS]
    if k == 0.0 or k == 1.0 or k == 2.0:
        a0, a1, a2 = axis_cross(k, d, o0, o1, o2)
        b0, b1, b2 = axis_cross(k, d, o3, o4, o5)
        w0, w1, w2 = axis_add(k, d, o0, o1, o2)
        e0, e1, e2 = g0 - a0, g1 - a1, g2 - a2
        if accel:
            e0, e1, e2 = axis_add(k, dd, e0, e1, e2)
        out = w0, w1, w2, o3, o4, o5, e0, e1, e2, g3 - b0, g4 - b1, g5 - b2
    else:
        x0, x1, x2, x3, x4, x5 = C[i, XI], C[i, XI + 1], C[i, XI + 2], C[i, XI + 3], C[i, XI + 4], C[i, XI + 5]
        s0, s1, s2, s3, s4, s5 = x0 * d, x1 * d, x2 * d, x3 * d, x4 * d, x5 * d
        b0, b1, b2, b3, b4, b5 = bracket(s0, s1, s2, s3, s4, s5, o0, o1, o2, o3, o4, o5)
        if accel:
            e0, e1, e2 = g0 - b0 + x0 * dd, g1 - b1 + x1 * dd, g2 - b2 + x2 * dd
            e3, e4, e5 = g3 - b3 + x3 * dd, g4 - b4 + x4 * dd, g5 - b5 + x5 * dd
        else:  # ddq = 0 (the bias pass): the same numbers but for the sign of a zero
            e0, e1, e2, e3, e4, e5 = g0 - b0, g1 - b1, g2 - b2, g3 - b3, g4 - b4, g5 - b5
        out = o0 + s0, o1 + s1, o2 + s2, o3 + s3, o4 + s4, o5 + s5, e0, e1, e2, e3, e4, e5
    return out


# ----------------------------------------------------------------------------- passes
@helper(**HELPER)
def fk(C, q, T_local, X, T_world, T_world_tip):
    """``T_local[i] = T0_i exp(xi_i q_i)`` (:func:`fk_local`), ``X[i] = Ad_inv(T_local[i])``
    (:func:`adjoint_inverses`), ``T_world``, tip (:func:`world_poses`)."""
    fk_local(C, q, T_local)
    adjoint_inverses(T_local, X)
    world_poses(C, T_local, T_world, T_world_tip)


@helper(**HELPER)
def fk_local(C, q, T_local):
    """``T_local[i] = T0_i exp(xi_i q_i)`` (:func:`~amgc.compiled.spatial.screw_exp`): all the
    dynamics passes read (the plant's RK4 stages stop here)."""
    for i in range(q.shape[0]):
        (T_local[i, 0, 0], T_local[i, 0, 1], T_local[i, 0, 2], T_local[i, 0, 3],
         T_local[i, 1, 0], T_local[i, 1, 1], T_local[i, 1, 2], T_local[i, 1, 3],
         T_local[i, 2, 0], T_local[i, 2, 1], T_local[i, 2, 2], T_local[i, 2, 3]) = screw_exp(C, i, q[i])
        T_local[i, 3, 0] = 0.0
        T_local[i, 3, 1] = 0.0
        T_local[i, 3, 2] = 0.0
        T_local[i, 3, 3] = 1.0


@helper(**HELPER)
def adjoint_inverses(T_local, X):
    """``X[i] = Ad_{T_local[i]^{-1}} = [[R^T, 0], [-R^T p^, R^T]]`` (6x6) for every body."""
    for i in range(T_local.shape[0]):
        # (-R^T p^)[r, k] = (p x R[:, r])_k
        p0, p1, p2 = T_local[i, 0, 3], T_local[i, 1, 3], T_local[i, 2, 3]
        for r in range(3):
            c0, c1, c2 = T_local[i, 0, r], T_local[i, 1, r], T_local[i, 2, r]
            for k in range(3):
                X[i, r, k] = T_local[i, k, r]
                X[i, r, 3 + k] = 0.0
                X[i, 3 + r, 3 + k] = T_local[i, k, r]
            X[i, 3 + r, 0] = p1 * c2 - p2 * c1
            X[i, 3 + r, 1] = p2 * c0 - p0 * c2
            X[i, 3 + r, 2] = p0 * c1 - p1 * c0


@helper(**HELPER)
def world_poses(C, T_local, T_world, T_world_tip):
    """``T_world[i] = T_world[i-1] T_local[i]`` and the tip pose ``T_world[n-1] T_last_tip``."""
    n = T_local.shape[0]
    for r in range(4):
        for k in range(4):
            T_world[0, r, k] = T_local[0, r, k]
    for i in range(1, n):
        for r in range(4):
            for k in range(4):
                s4 = 0.0
                for m in range(4):
                    s4 += T_world[i - 1, r, m] * T_local[i, m, k]
                T_world[i, r, k] = s4
    for r in range(4):
        for k in range(4):
            s4 = 0.0
            for m in range(4):
                s4 += T_world[n - 1, r, m] * C[n, TIP + 4 * m + k]
            T_world_tip[r, k] = s4


@helper(**HELPER)
def motion(C, a0, dq, ddq, T_local, V, A, accel):
    """Twist and acceleration recursions (eqs. ``Vi``, ``Ai``) on the kinematics in ``T_local``,
    base acceleration ``C[n, a0:a0 + 6]``: ``V_i = X_i V_{i-1} + xi_i dq_i``, ``A_i = X_i A_{i-1}
    - [xi_i dq_i, X_i V_{i-1}] + xi_i ddq_i``. The parent's twist and acceleration travel in
    registers; each body's are stored once (numba cannot tell the workspace arrays apart, so a
    store between two reads of ``T_local`` would force the second to reload). ``accel`` (a
    constant at every call) ``False``: ``ddq`` is zero and its terms are left out (the bias pass
    of :func:`fd`; ``x + 0 xi`` is ``x`` up to the sign of a zero)."""
    n = dq.shape[0]
    pw0 = pw1 = pw2 = pv0 = pv1 = pv2 = 0.0
    aw0, aw1, aw2 = C[n, a0], C[n, a0 + 1], C[n, a0 + 2]
    av0, av1, av2 = C[n, a0 + 3], C[n, a0 + 4], C[n, a0 + 5]
    for i in range(n):
        r00, r01, r02, p0 = T_local[i, 0, 0], T_local[i, 0, 1], T_local[i, 0, 2], T_local[i, 0, 3]
        r10, r11, r12, p1 = T_local[i, 1, 0], T_local[i, 1, 1], T_local[i, 1, 2], T_local[i, 1, 3]
        r20, r21, r22, p2 = T_local[i, 2, 0], T_local[i, 2, 1], T_local[i, 2, 2], T_local[i, 2, 3]
        # X W = (R^T w, R^T (v - p x w)) of the parent's twist and acceleration
        kind = C[i, ROT]
        o0, o1, o2, o3, o4, o5 = ad_inv_apply_k(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                                                pw0, pw1, pw2, pv0, pv1, pv2)
        g0, g1, g2, g3, g4, g5 = ad_inv_apply_k(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                                                aw0, aw1, aw2, av0, av1, av2)
        (pw0, pw1, pw2, pv0, pv1, pv2, aw0, aw1, aw2, av0, av1, av2) = joint_rates(
            C, i, dq[i], ddq[i], accel, o0, o1, o2, o3, o4, o5, g0, g1, g2, g3, g4, g5)
        V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5] = pw0, pw1, pw2, pv0, pv1, pv2
        A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5] = aw0, aw1, aw2, av0, av1, av2


@helper(**HELPER)
def body_wrench(C, i, V, A):
    """``M_i A_i - ad_{V_i}^T (M_i V_i)`` (eq. ``Fi`` without the child's wrench), ``M_i`` on its
    ten parameters (:func:`~amgc.compiled.spatial.params_apply`)."""
    m, h0, h1, h2, I00, I01, I02, I11, I12, I22 = inertia_params(C[i], MI)
    w0, w1, w2, v0, v1, v2 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
    t0, t1, t2, f0, f1, f2 = params_apply(m, h0, h1, h2, I00, I01, I02, I11, I12, I22, w0, w1, w2, v0, v1, v2)
    g0, g1, g2, g3, g4, g5 = params_apply(m, h0, h1, h2, I00, I01, I02, I11, I12, I22,
                                          A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5])
    a0, a1, a2, a3, a4, a5 = ad_T(w0, w1, w2, v0, v1, v2, t0, t1, t2, f0, f1, f2)
    return g0 - a0, g1 - a1, g2 - a2, g3 - a3, g4 - a4, g5 - a5


@helper(**HELPER)
def local_pose(T_local, j):
    """``(R, p)`` of ``T_local[j]`` as twelve scalars (``R`` row by row, then ``p``)."""
    return (T_local[j, 0, 0], T_local[j, 0, 1], T_local[j, 0, 2], T_local[j, 1, 0], T_local[j, 1, 1],
            T_local[j, 1, 2], T_local[j, 2, 0], T_local[j, 2, 1], T_local[j, 2, 2],
            T_local[j, 0, 3], T_local[j, 1, 3], T_local[j, 2, 3])


@helper(**HELPER)
def rnea(C, a0, dq, ddq, T_local, V, A, F, tau):
    """Twist/acceleration recursions (:func:`motion`) and the wrench recursion ``F_i = M_i A_i -
    ad_{V_i}^T (M_i V_i) + X_{i+1}^T F_{i+1}``, ``tau_i = xi_i^T F_i + I_m ddq_i`` (eq. ``Fi``) on
    the kinematics in ``T_local``; the base acceleration is ``C[n, a0:a0 + 6]``. The child's
    wrench travels in registers."""
    n = dq.shape[0]
    motion(C, a0, dq, ddq, T_local, V, A, True)
    c0 = c1 = c2 = c3 = c4 = c5 = 0.0
    for i in range(n - 1, -1, -1):
        g0, g1, g2, g3, g4, g5 = body_wrench(C, i, V, A)
        if i + 1 < n:
            r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = local_pose(T_local, i + 1)
            kind = C[i + 1, ROT]
            k0, k1, k2, k3, k4, k5 = ad_inv_T_apply_k(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                                                      c0, c1, c2, c3, c4, c5)
            g0, g1, g2, g3, g4, g5 = g0 + k0, g1 + k1, g2 + k2, g3 + k3, g4 + k4, g5 + k5
        F[i, 0], F[i, 1], F[i, 2], F[i, 3], F[i, 4], F[i, 5] = g0, g1, g2, g3, g4, g5
        tau[i] = joint_dot(C, i, g0, g1, g2, g3, g4, g5) + C[i, IM] * ddq[i]
        c0, c1, c2, c3, c4, c5 = g0, g1, g2, g3, g4, g5
    return dq.shape[0]  # dq's last use: numba releases the arrays together (see fd)


@helper(**HELPER)
def mass_row(C, T_local, H, i, m, h0, h1, h2, I00, I01, I02, I11, I12, I22, upper):
    """Row ``i`` of ``H = M(q)`` up to the diagonal (and column ``i`` if ``upper``) from the
    composite inertia ``Ic_i`` (its parameters): ``H[i, i] = xi_i^T Ic_i xi_i + I_m,i``, ``H[i, j]
    = H[j, i] = xi_j^T X_{j+1}^T ... X_i^T Ic_i xi_i`` for ``j < i``."""
    t0, t1, t2, f0, f1, f2 = inertia_screw(C, i, m, h0, h1, h2, I00, I01, I02, I11, I12, I22)
    H[i, i] = joint_dot(C, i, t0, t1, t2, f0, f1, f2) + C[i, IM]
    for j in range(i - 1, -1, -1):
        r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = local_pose(T_local, j + 1)
        t0, t1, t2, f0, f1, f2 = ad_inv_T_apply_k(C[j + 1, ROT], r00, r01, r02, r10, r11, r12, r20, r21, r22,
                                                  p0, p1, p2, t0, t1, t2, f0, f1, f2)
        h = joint_dot(C, j, t0, t1, t2, f0, f1, f2)
        H[i, j] = h
        if upper:
            H[j, i] = h


@helper(**HELPER)
def crba(C, T_local, Ic, H):
    """Composite inertias ``Ic`` (n, 6, 6) and ``H = M(q)`` (n, n) from ``fk``'s ``T_local``.

    ``Ic_i = M_i + X_{i+1}^T Ic_{i+1} X_{i+1}``: the congruence is the rigid-body change of
    frame of a spatial inertia ``[[I_O, hat(h)], [hat(h)^T, m 1]]`` (the form every composite
    inertia has) by ``T_{i,i+1} = (R, p)`` (:func:`~amgc.compiled.spatial.params_to_parent`), on
    its ten parameters, which travel in registers from child to parent; ``H`` by
    :func:`mass_row`."""
    n = H.shape[0]
    cm = ch0 = ch1 = ch2 = cI00 = cI01 = cI02 = cI11 = cI12 = cI22 = 0.0
    for i in range(n - 1, -1, -1):
        m, h0, h1, h2, I00, I01, I02, I11, I12, I22 = inertia_params(C[i], MI)
        if i + 1 < n:
            r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = local_pose(T_local, i + 1)
            dm, d0, d1, d2, J00, J01, J02, J11, J12, J22 = params_to_parent_k(
                C[i + 1, ROT], r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                cm, ch0, ch1, ch2, cI00, cI01, cI02, cI11, cI12, cI22)
            m, h0, h1, h2 = m + dm, h0 + d0, h1 + d1, h2 + d2
            I00, I01, I02, I11, I12, I22 = I00 + J00, I01 + J01, I02 + J02, I11 + J11, I12 + J12, I22 + J22
        params_store(Ic, i, m, h0, h1, h2, I00, I01, I02, I11, I12, I22)
        mass_row(C, T_local, H, i, m, h0, h1, h2, I00, I01, I02, I11, I12, I22, True)
        cm, ch0, ch1, ch2, cI00, cI01, cI02, cI11, cI12, cI22 = m, h0, h1, h2, I00, I01, I02, I11, I12, I22


@helper(**HELPER)
def bias_and_mass(C, tau_in, T_local, V, A, F, tau, Ic, H, ddq_out, full):
    """The backward half of the bias pass fused with :func:`crba` (one sweep tip to base, the
    child's wrench and composite inertia in registers): ``F``, ``tau = h(q, dq)`` (``V``, ``A`` from
    :func:`motion` with ``ddq = 0``), ``H = M(q)``, ``ddq_out = tau_in - h``. Only if ``full`` (the
    public pass; the plant's RK4 stages read ``ddq_out`` and the lower triangle of ``H`` alone):
    ``F``, ``tau``, ``Ic`` and the upper triangle of ``H``."""
    n = H.shape[0]
    c0 = c1 = c2 = c3 = c4 = c5 = 0.0
    cm = ch0 = ch1 = ch2 = cI00 = cI01 = cI02 = cI11 = cI12 = cI22 = 0.0
    for i in range(n - 1, -1, -1):
        g0, g1, g2, g3, g4, g5 = body_wrench(C, i, V, A)
        m, h0, h1, h2, I00, I01, I02, I11, I12, I22 = inertia_params(C[i], MI)
        if i + 1 < n:
            r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = local_pose(T_local, i + 1)
            kind = C[i + 1, ROT]
            k0, k1, k2, k3, k4, k5 = ad_inv_T_apply_k(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                                                      c0, c1, c2, c3, c4, c5)
            g0, g1, g2, g3, g4, g5 = g0 + k0, g1 + k1, g2 + k2, g3 + k3, g4 + k4, g5 + k5
            dm, d0, d1, d2, J00, J01, J02, J11, J12, J22 = params_to_parent_k(
                kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                cm, ch0, ch1, ch2, cI00, cI01, cI02, cI11, cI12, cI22)
            m, h0, h1, h2 = m + dm, h0 + d0, h1 + d1, h2 + d2
            I00, I01, I02, I11, I12, I22 = I00 + J00, I01 + J01, I02 + J02, I11 + J11, I12 + J12, I22 + J22
        b = joint_dot(C, i, g0, g1, g2, g3, g4, g5)
        ddq_out[i] = tau_in[i] - b
        if full:
            F[i, 0], F[i, 1], F[i, 2], F[i, 3], F[i, 4], F[i, 5] = g0, g1, g2, g3, g4, g5
            tau[i] = b
            params_store(Ic, i, m, h0, h1, h2, I00, I01, I02, I11, I12, I22)
        mass_row(C, T_local, H, i, m, h0, h1, h2, I00, I01, I02, I11, I12, I22, full)
        c0, c1, c2, c3, c4, c5 = g0, g1, g2, g3, g4, g5
        cm, ch0, ch1, ch2, cI00, cI01, cI02, cI11, cI12, cI22 = m, h0, h1, h2, I00, I01, I02, I11, I12, I22


@helper(**HELPER_NP)
def factor_solve(H, L, x, store):
    """``H = L L^T`` (:func:`amgc.compiled.linalg.cholesky`) and ``x = H^{-1} x`` in place
    (:func:`~amgc.compiled.linalg.cholesky_solve`); ``False`` (``x`` unsolved) when ``H`` is not
    numerically positive definite. Four joints on scalars (:func:`_factor_solve4`: the same
    operations in the same order, without the loops' index arithmetic)."""
    if H.shape[0] == 4:
        ok = _factor_solve4(H, L, x, store)
    else:
        ok = cholesky(H, L)
        if ok:
            cholesky_solve(L, x)
    live = H.shape[0] + L.shape[0] + x.shape[0]
    return ok & (live > 0)


@helper(**HELPER_NP)
def _factor_solve4(H, L, x, store):
    """:func:`factor_solve` of a 4x4 ``H`` (lower triangle read): :func:`~amgc.compiled.linalg.cholesky`'s
    and :func:`~amgc.compiled.linalg.cholesky_solve`'s arithmetic, bit for bit; ``L`` written
    only when ``H`` is positive definite and ``store``."""
    ok, l00, l10, l11, l20, l21, l22, l30, l31, l32, l33 = factor4_entries(H)
    if ok and store:
        L[0, 0], L[0, 1], L[0, 2], L[0, 3] = l00, 0.0, 0.0, 0.0
        L[1, 0], L[1, 1], L[1, 2], L[1, 3] = l10, l11, 0.0, 0.0
        L[2, 0], L[2, 1], L[2, 2], L[2, 3] = l20, l21, l22, 0.0
        L[3, 0], L[3, 1], L[3, 2], L[3, 3] = l30, l31, l32, l33
    if ok:
        y0 = x[0] / l00
        y1 = (x[1] - l10 * y0) / l11
        y2 = (x[2] - l20 * y0 - l21 * y1) / l22
        y3 = (x[3] - l30 * y0 - l31 * y1 - l32 * y2) / l33
        z3 = y3 / l33
        z2 = (y2 - l32 * z3) / l22
        z1 = (y1 - l21 * z2 - l31 * z3) / l11
        x[0] = (y0 - l10 * z1 - l20 * z2 - l30 * z3) / l00
        x[1], x[2], x[3] = z1, z2, z3
    live = H.shape[0] + L.shape[0] + x.shape[0]  # every array's last use after the branches join
    return ok & (live > 0)


@helper(**HELPER_NP)
def fd(C, q, dq, tau_in, T_local, X, T_world, T_world_tip, V, A, F, tau, ddq, Ic, H, L, ddq_out, world):
    """``ddq_out = M(q)^{-1} (tau_in - h(q, dq))`` with gravity; ``ddq`` zeroed (the bias
    pass's); ``False`` if ``M(q)`` is not numerically positive definite. ``X``, the world
    poses ``T_world``, ``T_world_tip``, the composite inertias ``Ic``, the bias pass's wrenches
    ``F`` and torques ``tau``, the upper triangle of ``H`` and the factor ``L`` (which the
    acceleration does not read) are filled only if ``world`` (the public pass's workspace; the
    plant's RK4 stages skip them). The bias pass's
    backward sweep and CRBA are one sweep (:func:`bias_and_mass`).

    Every array's last use is the final statement (``live``): numba releases an array after its
    last use, and one released in the middle of a pass keeps it from pruning the reference counts
    of all the others (an atomic increment and decrement per array and call, ~0.15 us of a 0.63 us
    pass on four joints)."""
    n = q.shape[0]
    fk_local(C, q, T_local)
    if world:
        adjoint_inverses(T_local, X)
        world_poses(C, T_local, T_world, T_world_tip)
    for k in range(n):
        ddq[k] = 0.0
    motion(C, A0, dq, ddq, T_local, V, A, False)
    bias_and_mass(C, tau_in, T_local, V, A, F, tau, Ic, H, ddq_out, world)
    ok = factor_solve(H, L, ddq_out, world)
    live = (C.shape[0] + q.shape[0] + dq.shape[0] + tau_in.shape[0] + T_local.shape[0] + X.shape[0] + T_world.shape[0]
            + T_world_tip.shape[0] + V.shape[0] + A.shape[0] + F.shape[0] + tau.shape[0] + ddq.shape[0] + Ic.shape[0]
            + H.shape[0] + L.shape[0] + ddq_out.shape[0])
    return ok & (live > 0)


@helper(**HELPER_NP)
def rk4(C, q, dq, tau, visc, dt, substeps, T_local, X, T_world, T_world_tip, V, A, F, bias, zdd,
        Ic, H, L, qs, vs, kq, kv, tt, acc, have_stage0):
    """Classic RK4 on ``(q, dq)`` in place: ``substeps`` steps of ``dt / substeps`` with ``tau``
    held and the generalized damping force ``-visc * dq`` (the stage arithmetic of
    :class:`amgc.sim.plants._RK4Plant`); the very first stage's acceleration is taken from
    ``acc`` when ``have_stage0`` (the compiled loop evaluated it already). ``False`` when a
    stage's ``M(q)`` is not positive definite (``q``, ``dq`` then hold the state after the
    previous substep).

    Every stage is :func:`fd` on ``(qs, vs)`` (the first on a copy of ``(q, dq)``: one array per
    argument), the step has one exit and no early branch (a failed factorization only clears
    ``ok``; the remaining stages compute on and are discarded), so numba prunes all the reference
    counts of the 20 arrays (~0.6 us per step on four joints when they stay).
    """
    n = q.shape[0]
    h = dt / substeps
    ok = True
    for k in range(n):
        zdd[k] = 0.0
    for sub in range(substeps):
        for k in range(n):
            qs[k] = q[k]
            vs[k] = dq[k]
        for stage in range(4):
            if not (have_stage0 and sub == 0 and stage == 0):
                for k in range(n):
                    tt[k] = tau[k] - visc[k] * vs[k]
                if not fd(C, qs, vs, tt, T_local, X, T_world, T_world_tip, V, A, F, bias, zdd, Ic, H, L, acc, False):
                    ok = False
            if stage == 0:
                for k in range(n):
                    kq[k] = dq[k]
                    kv[k] = acc[k]
                    qs[k] = 0.5 * h * dq[k] + q[k]
                    vs[k] = 0.5 * h * acc[k] + dq[k]
            elif stage < 3:
                c = 0.5 * h if stage == 1 else h
                for k in range(n):
                    kq[k] += 2.0 * vs[k]
                    kv[k] += 2.0 * acc[k]
                    qs[k] = c * vs[k] + q[k]
                    vs[k] = c * acc[k] + dq[k]
            elif ok:
                for k in range(n):
                    kq[k] += vs[k]
                    kv[k] += acc[k]
                    q[k] += (h / 6.0) * kq[k]
                    dq[k] += (h / 6.0) * kv[k]
    return ok


@helper(**HELPER)
def block(work, o, n, r, c):
    """The ``(n, r, c)`` C-ordered view of ``work[o:o + n r c]``: :func:`amgc.compiled.core.view`,
    without a reference count (a slice or an ``as_strided`` view increfs ``work``, an atomic
    runtime call numba keeps unless it can pair it). The caller checks the size of ``work``."""
    return view(work, o, (n, r, c))


@helper(**HELPER)
def panel(work, o, r, c):
    """The ``(r, c)`` C-ordered view of ``work[o:o + r c]`` (as :func:`block`)."""
    return view(work, o, (r, c))


@helper(**HELPER)
def segment(work, o, n):
    """The ``(n,)`` view of ``work[o:o + n]`` (:func:`amgc.compiled.core.view`)."""
    return view(work, o, (n,))


@helper(**HELPER)
def kinematics_views(work, o, n):
    """``T_local`` (n, 4, 4), ``X`` (n, 6, 6), ``T_world`` (n, 4, 4), ``T_world_tip`` (4, 4)
    carved from the flat ``work`` buffer from offset ``o`` (``68 n + 16`` floats), and the
    offset after them."""
    T_local = block(work, o, n, 4, 4)
    X = block(work, o + 16 * n, n, 6, 6)
    T_world = block(work, o + 52 * n, n, 4, 4)
    T_world_tip = panel(work, o + 68 * n, 4, 4)
    return T_local, X, T_world, T_world_tip, o + 68 * n + 16


# A RobotData buffer ``W`` (:func:`amgc.compiled.layout.robot_data_layout`): ``q, dq, ddq``
# (3n) | kinematics (:func:`kinematics_views`, from 3n) | ``V, A, F`` (18n), ``tau`` (n) |
# ``H`` (n^2), ``Ic`` (36n), ``ddq_out`` (n), ``L`` (n^2). A kernel carves only the views its
# pass writes (each view costs ~20 ns).

@helper(**HELPER)
def record(W, o, x):
    """``W[o:o + len(x)] = x`` (the recorded joint vectors, without a view)."""
    for k in range(x.shape[0]):
        W[o + k] = x[k]


@helper(**HELPER)
def motion_views(W, n):
    """``V, A, F`` (n, 6) and ``tau`` (n,) of the buffer ``W``."""
    o = 71 * n + 16
    return panel(W, o, n, 6), panel(W, o + 6 * n, n, 6), panel(W, o + 12 * n, n, 6), segment(W, o + 18 * n, n)


@helper(**HELPER)
def mass_views(W, n):
    """``H`` (n, n), ``Ic`` (n, 6, 6), ``ddq_out`` (n,) and ``L`` (n, n) of the buffer ``W``."""
    o = 90 * n + 16
    H = panel(W, o, n, n)
    Ic = block(W, o + n * n, n, 6, 6)
    o += n * n + 36 * n
    return H, Ic, segment(W, o, n), panel(W, o + n, n, n)


@helper(**HELPER)
def data_shapes_ok(C, W, n):
    """``C`` is an ``(n + 1, NCOL)`` constants array and ``W`` the workspace buffer of ``n``
    joints (``2 n^2 + 127 n + 16`` floats)."""
    rows, cols, size = C.shape[0], C.shape[1], W.shape[0]
    return rows == n + 1 and cols == NCOL and size == 2 * n * n + 127 * n + 16


# ----------------------------------------------------------------------------- kernels
# Every kernel takes the constants ``C`` first and returns a status code (module docstring);
# nothing is written unless the inputs pass the shape and finiteness checks. ``W`` is the flat
# buffer of a RobotData (:func:`record`, :func:`kinematics_views`, :func:`motion_views`,
# :func:`mass_views`).

@kernel(_i8(_m, _vin, _v))
def fk_kernel(C, q, W):
    """Kinematics: ``T_local``, ``X``, ``T_world``, ``T_world_tip`` for ``q``; ``q`` recorded."""
    n = q.shape[0]
    status = BAD_SHAPE if not data_shapes_ok(C, W, n) else OK if finite(q) else NON_FINITE
    if status == OK:
        record(W, 0, q)
        T_local, X, T_world, T_world_tip, _ = kinematics_views(W, 3 * n, n)
        fk(C, q, T_local, X, T_world, T_world_tip)
    live = C.shape[0] + q.shape[0] + W.shape[0]  # every array's last use after the branches join
    return status if live > 0 else BAD_SHAPE


@kernel(_i8(_m, _i8, _vin, _vin, _vin, _v))
def rnea_kernel(C, flags, q, dq, ddq, W):
    """Inverse dynamics: kinematics, body ``V``, ``A``, ``F`` and joint ``tau`` (base
    acceleration ``A0`` if ``flags & WITH_GRAVITY`` else 0); ``(q, dq, ddq)`` recorded.
    ``flags & BOUNDED``: refuse (``OUT_OF_RANGE``) ``|q|, |dq| > MAX_JOINT_STATE`` or
    ``|ddq| > MAX_JOINT_EFFORT``."""
    n = q.shape[0]
    if dq.shape[0] != n or ddq.shape[0] != n or not data_shapes_ok(C, W, n):
        status = BAD_SHAPE
    else:
        status = screened3(flags & BOUNDED != 0, q, MAX_JOINT_STATE, dq, MAX_JOINT_STATE, ddq, MAX_JOINT_EFFORT)
    if status == OK:
        record(W, 0, q)
        record(W, n, dq)
        record(W, 2 * n, ddq)
        T_local, X, T_world, T_world_tip, _ = kinematics_views(W, 3 * n, n)
        V, A, F, tau = motion_views(W, n)
        fk(C, q, T_local, X, T_world, T_world_tip)
        rnea(C, A0 if flags & WITH_GRAVITY else Z6, dq, ddq, T_local, V, A, F, tau)
    live = C.shape[0] + q.shape[0] + dq.shape[0] + ddq.shape[0] + W.shape[0]
    return status if live > 0 else BAD_SHAPE


@kernel(_i8(_m, _b1, _m, _m, _m, _m))  # writable paths: fk/rnea as compiled for the loop's kernels
def rnea_batch_kernel(C, bounded, Q, DQ, DDQ, TAU):
    """``TAU[k] = rnea(Q[k], DQ[k], DDQ[k])`` with gravity for every row ``k`` (N, n): the same
    helpers as :func:`rnea_kernel`, one dispatch for a whole path (the feed-forward torques of
    a reference). Returns ``-1``, or the first row an input of which is refused (non-finite,
    or beyond the magnitude bound when ``bounded``; rows from it on are not written), or
    ``-2`` for mismatched shapes (nothing written)."""
    N, n = Q.shape
    if (C.shape[0] != n + 1 or C.shape[1] != NCOL or DQ.shape[0] != N or DQ.shape[1] != n
            or DDQ.shape[0] != N or DDQ.shape[1] != n or TAU.shape[0] != N or TAU.shape[1] != n):
        return -2
    T_local, X, T_world = np.zeros((n, 4, 4)), np.zeros((n, 6, 6)), np.zeros((n, 4, 4))
    T_tip, V, A, F = np.zeros((4, 4)), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    for k in range(N):
        if screened3(bounded, Q[k], MAX_JOINT_STATE, DQ[k], MAX_JOINT_STATE, DDQ[k], MAX_JOINT_EFFORT) != OK:
            return k
        fk(C, Q[k], T_local, X, T_world, T_tip)
        rnea(C, A0, DQ[k], DDQ[k], T_local, V, A, F, TAU[k])
    return -1


@kernel(_i8(_m, _m, _t, _t), **dict(KERNEL, nogil=True))
def tip_jacobian_batch_kernel(C, Q, T_tip, J):
    """For every row ``k`` of ``Q`` (N, n): the tip pose ``T_tip[k]`` (4, 4) and the tip body
    Jacobian ``J[k]`` (6, n), column ``j`` = ``Ad_{G_j} xi_j`` with ``G_j = T_tip^{-1} T_j``
    [MLS §3.4]: ``(R_G w_j, p_G x R_G w_j + R_G v_j)``, ``R_G = R_tip^T R_j``, ``p_G = R_tip^T
    (p_j - p_tip)``. Returns ``-1``, or the first row with a non-finite entry (rows from it on
    not written), or ``-2`` for mismatched shapes (nothing written). Releases the GIL (a
    reference samples the halves of a long grid in two threads); one exit and row views without
    reference counts (:func:`amgc.compiled.core.row`)."""
    N, n = Q.shape
    out = -1
    if (C.shape[0] != n + 1 or C.shape[1] != NCOL or T_tip.shape[0] != N or T_tip.shape[1] != 4
            or T_tip.shape[2] != 4 or J.shape[0] != N or J.shape[1] != 6 or J.shape[2] != n):
        out = -2
    T_local, T_world = np.zeros((n, 4, 4)), np.zeros((n, 4, 4))
    for k in range(N if out == -1 else 0):
        q = row(Q, k)
        if not finite(q):
            out = k
            break
        Tt = view(T_tip, 16 * k, (4, 4))
        fk_local(C, q, T_local)
        world_poses(C, T_local, T_world, Tt)
        for j in range(n):
            d0 = T_world[j, 0, 3] - Tt[0, 3]
            d1 = T_world[j, 1, 3] - Tt[1, 3]
            d2 = T_world[j, 2, 3] - Tt[2, 3]
            sw0, sw1, sw2 = C[j, XI], C[j, XI + 1], C[j, XI + 2]
            sv0, sv1, sv2 = C[j, XI + 3], C[j, XI + 4], C[j, XI + 5]
            # world directions of xi_j's parts: R_j w_j, R_j v_j
            a0 = T_world[j, 0, 0] * sw0 + T_world[j, 0, 1] * sw1 + T_world[j, 0, 2] * sw2
            a1 = T_world[j, 1, 0] * sw0 + T_world[j, 1, 1] * sw1 + T_world[j, 1, 2] * sw2
            a2 = T_world[j, 2, 0] * sw0 + T_world[j, 2, 1] * sw1 + T_world[j, 2, 2] * sw2
            b0 = T_world[j, 0, 0] * sv0 + T_world[j, 0, 1] * sv1 + T_world[j, 0, 2] * sv2
            b1 = T_world[j, 1, 0] * sv0 + T_world[j, 1, 1] * sv1 + T_world[j, 1, 2] * sv2
            b2 = T_world[j, 2, 0] * sv0 + T_world[j, 2, 1] * sv1 + T_world[j, 2, 2] * sv2
            w0 = Tt[0, 0] * a0 + Tt[1, 0] * a1 + Tt[2, 0] * a2              # R_tip^T R_j w_j
            w1 = Tt[0, 1] * a0 + Tt[1, 1] * a1 + Tt[2, 1] * a2
            w2 = Tt[0, 2] * a0 + Tt[1, 2] * a1 + Tt[2, 2] * a2
            g0 = Tt[0, 0] * d0 + Tt[1, 0] * d1 + Tt[2, 0] * d2          # p_G = R_tip^T (p_j - p_tip)
            g1 = Tt[0, 1] * d0 + Tt[1, 1] * d1 + Tt[2, 1] * d2
            g2 = Tt[0, 2] * d0 + Tt[1, 2] * d1 + Tt[2, 2] * d2
            J[k, 0, j], J[k, 1, j], J[k, 2, j] = w0, w1, w2
            J[k, 3, j] = Tt[0, 0] * b0 + Tt[1, 0] * b1 + Tt[2, 0] * b2 + (g1 * w2 - g2 * w1)
            J[k, 4, j] = Tt[0, 1] * b0 + Tt[1, 1] * b1 + Tt[2, 1] * b2 + (g2 * w0 - g0 * w2)
            J[k, 5, j] = Tt[0, 2] * b0 + Tt[1, 2] * b1 + Tt[2, 2] * b2 + (g0 * w1 - g1 * w0)
    live = C.shape[0] + Q.shape[0] + T_tip.shape[0] + J.shape[0]
    return out if live >= 0 else out


@helper(**HELPER)
def lu_solve_small(A, b):
    """Solve ``A x = b`` in place (``A`` (m, m) overwritten by its LU factors, ``b`` (m,) by
    ``x``) by Gaussian elimination with partial pivoting (LAPACK ``gesv``'s algorithm, which
    ``np.linalg.solve`` calls). ``False`` if a pivot is exactly zero."""
    m = b.shape[0]
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if A[p, c] == 0.0:
            return False
        if p != c:
            for k in range(m):
                A[c, k], A[p, k] = A[p, k], A[c, k]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, m):
            f = A[r, c] / A[c, c]
            A[r, c] = f
            for k in range(c + 1, m):
                A[r, k] -= f * A[c, k]
            b[r] -= f * b[c]
    for c in range(m - 1, -1, -1):
        x = b[c]
        for k in range(c + 1, m):
            x -= A[c, k] * b[k]
        b[c] = x / A[c, c]
    return True



#: The task Jacobian's singularity screen is decided by a shifted Cholesky factorization when it
#: succeeds: ``G - s I = L L^T`` with ``s = threshold^2 + SHIFT_MARGIN eps tr(G)`` certifies
#: ``lambda_min(G) > threshold^2`` (the factorization's backward error is below ``4 n eps
#: ||G||``, [Higham, Accuracy and Stability of Numerical Algorithms, Thm 10.3], and the
#: eigensolver's error is of the same order), so a row that passes it would pass the
#: eigenvalue test too; the eigensolver runs only on the rows it does not certify.
SHIFT_MARGIN = 128.0


@kernel(_i8(_t, _t, _m, _m, _m, _m, _v, _f8), **dict(KERNEL, nogil=True))
def task4_rates_batch_kernel(J, T_tip, dP, ddP, dQ, ddQ, sigma, threshold):
    """Joint rates of the benchmark 4R's task ``x = (p_tip, theta_2 + theta_3 + theta_4)`` for
    every row ``k`` (:class:`amgc.sim.references._Benchmark4RTaskReference`): the task Jacobian
    ``J_task = [R_tip J_v; (0, 1, 1, 1)]`` from the tip body Jacobian ``J[k]`` (6, 4) and pose
    ``T_tip[k]``, the screen ``sigma_min(J_task) >= threshold`` (``sigma_min = sqrt(lambda_min(
    J_task^T J_task))``, :func:`amgc.compiled.linalg.eigh4`, unless the shifted Cholesky
    factorization of :data:`SHIFT_MARGIN` certifies it: then ``sigma[k]`` is NaN, not computed),
    ``dQ[k] = J_task^{-1} (dP[k], 0)`` and ``ddQ[k] = J_task^{-1} (ddP[k] - R_tip (a_v + w x v),
    0)`` with ``(w, v) = J dQ`` and ``a = dJ/dt dQ`` (the tip bias acceleration,
    :func:`amgc.sim.references._tip_bias_acceleration`). Returns ``-1``, or the first row with
    ``sigma < threshold`` (its ``sigma`` written; rows from it on not solved), or ``-2`` for
    mismatched shapes (nothing written). Releases the GIL; one exit."""
    N = J.shape[0]
    out = -1
    if (J.shape[1] != 6 or J.shape[2] != 4 or T_tip.shape[0] != N or T_tip.shape[1] != 4 or T_tip.shape[2] != 4
            or dP.shape[0] != N or dP.shape[1] != 3 or ddP.shape[0] != N or ddP.shape[1] != 3
            or dQ.shape[0] != N or dQ.shape[1] != 4 or ddQ.shape[0] != N or ddQ.shape[1] != 4
            or sigma.shape[0] != N):
        out = -2
    Jt, LU, G, Gs, L = np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4))
    w4, U4, x = np.zeros(4), np.zeros((4, 4)), np.zeros(4)
    eps = 2.220446049250313e-16
    for k in range(N if out == -1 else 0):
        for c in range(4):
            for r in range(3):
                Jt[r, c] = T_tip[k, r, 0] * J[k, 3, c] + T_tip[k, r, 1] * J[k, 4, c] + T_tip[k, r, 2] * J[k, 5, c]
            Jt[3, c] = 0.0 if c == 0 else 1.0
        for r in range(4):
            for c in range(4):
                G[r, c] = Jt[0, r] * Jt[0, c] + Jt[1, r] * Jt[1, c] + Jt[2, r] * Jt[2, c] + Jt[3, r] * Jt[3, c]
        shift = threshold * threshold + SHIFT_MARGIN * eps * (G[0, 0] + G[1, 1] + G[2, 2] + G[3, 3])
        for r in range(4):
            for c in range(4):
                Gs[r, c] = G[r, c] - shift if r == c else G[r, c]
        if cholesky(Gs, L):
            sigma[k] = np.nan
        else:
            eigh4(G, w4, U4, False)
            sigma[k] = math.sqrt(max(min(w4[0], w4[1], w4[2], w4[3]), 0.0))
            if not sigma[k] >= threshold:
                out = k
                break
        for r in range(4):
            for c in range(4):
                LU[r, c] = Jt[r, c]
        x[0], x[1], x[2], x[3] = dP[k, 0], dP[k, 1], dP[k, 2], 0.0
        if not lu_solve_small(LU, x):
            out = k
            break
        for c in range(4):
            dQ[k, c] = x[c]
        # tip twist (w, v) = J dQ and bias a = sum_j dq_j [J_j, S_j], S_j = sum_{k>j} J_k dq_k
        s0 = s1 = s2 = s3 = s4 = s5 = 0.0  # S_j, then the tip twist
        o3 = o4 = o5 = 0.0                  # the linear part of the bias
        for j in range(3, -1, -1):
            d = x[j]
            a0, a1, a2 = J[k, 0, j], J[k, 1, j], J[k, 2, j]
            b0, b1, b2 = J[k, 3, j], J[k, 4, j], J[k, 5, j]
            o3 += d * ((a1 * s5 - a2 * s4) - (s1 * b2 - s2 * b1))
            o4 += d * ((a2 * s3 - a0 * s5) - (s2 * b0 - s0 * b2))
            o5 += d * ((a0 * s4 - a1 * s3) - (s0 * b1 - s1 * b0))
            s0 += a0 * d
            s1 += a1 * d
            s2 += a2 * d
            s3 += b0 * d
            s4 += b1 * d
            s5 += b2 * d
        w0, w1, w2, v0, v1, v2 = s0, s1, s2, s3, s4, s5
        c0 = o3 + (w1 * v2 - w2 * v1)
        c1 = o4 + (w2 * v0 - w0 * v2)
        c2 = o5 + (w0 * v1 - w1 * v0)
        for r in range(3):
            x[r] = ddP[k, r] - (T_tip[k, r, 0] * c0 + T_tip[k, r, 1] * c1 + T_tip[k, r, 2] * c2)
        x[3] = 0.0
        for r in range(4):
            for c in range(4):
                LU[r, c] = Jt[r, c]
        lu_solve_small(LU, x)
        for c in range(4):
            ddQ[k, c] = x[c]
    live = J.shape[0] + T_tip.shape[0] + dP.shape[0] + ddP.shape[0] + dQ.shape[0] + ddQ.shape[0] + sigma.shape[0]
    return out if live >= 0 else out


@kernel(_i8(_m, _vin, _v))
def crba_kernel(C, q, W):
    """Mass matrix ``H = M(q)`` (armature on the diagonal), composite inertias ``Ic``."""
    n = q.shape[0]
    status = BAD_SHAPE if not data_shapes_ok(C, W, n) else OK if finite(q) else NON_FINITE
    if status == OK:
        record(W, 0, q)
        T_local, X, T_world, T_world_tip, _ = kinematics_views(W, 3 * n, n)
        H, Ic, _, _ = mass_views(W, n)
        fk(C, q, T_local, X, T_world, T_world_tip)
        crba(C, T_local, Ic, H)
    live = C.shape[0] + q.shape[0] + W.shape[0]
    return status if live > 0 else BAD_SHAPE


@kernel(_i8(_m, _i8, _vin, _vin, _vin, _v))
def forward_dynamics_kernel(C, flags, q, dq, tau_in, W):
    """``ddq_out = M(q)^{-1} (tau_in - h(q, dq))``: ``h`` = RNEA at ``ddq = 0`` with gravity
    (left in ``tau``, ``V``, ``A``, ``F``; ``ddq`` zeroed), ``M(q)`` in ``H``, its Cholesky
    factor in ``L``. ``flags & BOUNDED``: refuse (``OUT_OF_RANGE``) ``|tau_in| >
    MAX_JOINT_EFFORT`` or ``|q|, |dq| > MAX_JOINT_STATE``."""
    # (the screen reads only the inputs, whatever their lengths)
    status = screened3(flags & BOUNDED != 0, tau_in, MAX_JOINT_EFFORT, q, MAX_JOINT_STATE, dq, MAX_JOINT_STATE)
    n = q.shape[0]
    if status == OK and (dq.shape[0] != n or tau_in.shape[0] != n or not data_shapes_ok(C, W, n)):
        status = BAD_SHAPE
    if status == OK:
        record(W, 0, q)
        record(W, n, dq)
        T_local, X, T_world, T_world_tip, _ = kinematics_views(W, 3 * n, n)
        V, A, F, tau = motion_views(W, n)
        H, Ic, ddq_out, L = mass_views(W, n)
        if not fd(C, q, dq, tau_in, T_local, X, T_world, T_world_tip, V, A, F, tau, segment(W, 2 * n, n),
                  Ic, H, L, ddq_out, True):
            status = NOT_POSITIVE_DEFINITE
    live = C.shape[0] + q.shape[0] + dq.shape[0] + tau_in.shape[0] + W.shape[0]
    return status if live > 0 else BAD_SHAPE


@kernel(_i8(_m, _v, _v, _v, _vin, _vin, _f8, _i8))
def rk4_step_kernel(C, work, q, dq, tau, damping, dt, substeps):
    """Advance ``(q, dq)`` in place by ``substeps`` classic RK4 steps of ``dt / substeps`` with
    ``tau`` held and the generalized damping force ``-damping * dq`` (per joint).

    ``work``: :func:`work_size` ``(n)`` floats. Same stage arithmetic as
    :class:`amgc.sim.plants._RK4Plant`. If a substep fails (NOT_POSITIVE_DEFINITE), ``q``,
    ``dq`` hold the state after the previous substep.
    """
    n = q.shape[0]
    if (dq.shape[0] != n or tau.shape[0] != n or damping.shape[0] != n
            or C.shape[0] != n + 1 or C.shape[1] != NCOL
            or work.shape[0] != 130 * n + 2 * n * n + 16):  # work_size(n)
        status = BAD_SHAPE
    elif not (finite(q) and finite(dq) and finite(tau) and finite(damping)) or not math.isfinite(dt):
        status = NON_FINITE
    else:
        status = OK
    if status == OK:
        T_local, X, T_world, T_world_tip, o = kinematics_views(work, 0, n)
        V, A, F = panel(work, o, n, 6), panel(work, o + 6 * n, n, 6), panel(work, o + 12 * n, n, 6)
        o += 18 * n
        Ic = block(work, o, n, 6, 6)
        o += 36 * n
        H, L = panel(work, o, n, n), panel(work, o + n * n, n, n)
        o += 2 * n * n
        bias, zdd = segment(work, o, n), segment(work, o + n, n)
        qs, vs = segment(work, o + 2 * n, n), segment(work, o + 3 * n, n)
        kq, kv = segment(work, o + 4 * n, n), segment(work, o + 5 * n, n)
        tt, acc = segment(work, o + 6 * n, n), segment(work, o + 7 * n, n)
        if not rk4(C, q, dq, tau, damping, dt, substeps, T_local, X, T_world, T_world_tip, V, A, F,
                   bias, zdd, Ic, H, L, qs, vs, kq, kv, tt, acc, False):
            status = NOT_POSITIVE_DEFINITE
    live = C.shape[0] + work.shape[0] + q.shape[0] + dq.shape[0] + tau.shape[0] + damping.shape[0]
    return status if live > 0 else BAD_SHAPE
