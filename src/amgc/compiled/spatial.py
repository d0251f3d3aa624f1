"""Scalar spatial algebra of the compiled layer (helpers: no signatures, inlined).

Twists ``(w, v)`` and wrenches ``(t, f)`` travel as six scalars, poses ``T = (R, p)`` are read
from where the caller keeps them (a ``(n, 4, 4)`` array or a flat row-major buffer) and
passed on as twelve scalars, so nothing allocates. Each operation is written once here:

- :func:`cross`, :func:`bracket` (``[V, W] = ad_V W``, :func:`amgc.lie.se3.bracket`),
  :func:`ad_T` (``ad_V^T F``);
- :func:`rotate`, :func:`rotate_T` (``R x``, ``R^T x``; on four entries when ``R`` is an
  elementary rotation about ``e_k``, ``kind = k``: the general sums' values);
- :func:`ad_inv_apply` (``Ad_{T^{-1}} W = (R^T w, R^T (v - p x w))``) and
  :func:`ad_inv_T_apply` (``Ad_{T^{-1}}^T F = (R t + p x (R f), R f)``), their ``_k`` forms for a
  rotation of ``kind``, with the array-storage forms :func:`X`, :func:`XT`;
- :func:`screw_exp`: ``T_{i-1,i}(q) = T_{i-1,i}(0) exp(xi^ q)`` in closed form (eq. ``Ti``)
  for the zero-pitch joint screws, from products precomputed in the constants.
- a spatial inertia on its ten parameters ``(m, h, I_O)``: :func:`inertia_params` (read from
  a 6x6), :func:`params_apply` (``M x``), :func:`params_to_parent` (the change of frame of
  composite rigid bodies; :func:`params_to_parent_k`), :func:`params_store`.
"""

from __future__ import annotations

import math
import sys


from amgc.compiled.core import HELPER, helper
from amgc.compiled.layout import AXIS, E1, E2, OMEGA, T0


@helper(**HELPER)
def cross(a0, a1, a2, b0, b1, b2):
    """``a x b`` as three scalars."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@helper(**HELPER)
def bracket(w0, w1, w2, v0, v1, v2, x0, x1, x2, y0, y1, y2):
    """``[V, W] = ad_V W = (w x x, w x y - x x v)`` for ``V = (w, v)``, ``W = (x, y)``
    (:func:`amgc.lie.se3.bracket`)."""
    a0, a1, a2 = cross(w0, w1, w2, x0, x1, x2)
    b0, b1, b2 = cross(w0, w1, w2, y0, y1, y2)
    c0, c1, c2 = cross(x0, x1, x2, v0, v1, v2)
    return a0, a1, a2, b0 - c0, b1 - c1, b2 - c2


@helper(**HELPER)
def ad_T(w0, w1, w2, v0, v1, v2, t0, t1, t2, f0, f1, f2):
    """``ad_V^T F = (t x w + f x v, f x w)`` for ``V = (w, v)``, ``F = (t, f)``."""
    a0, a1, a2 = cross(t0, t1, t2, w0, w1, w2)
    b0, b1, b2 = cross(f0, f1, f2, v0, v1, v2)
    c0, c1, c2 = cross(f0, f1, f2, w0, w1, w2)
    return a0 + b0, a1 + b1, a2 + b2, c0, c1, c2


@helper(**HELPER)
def rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, x0, x1, x2):
    """``R x``. ``kind`` ``k`` (0, 1, 2): ``R`` is an elementary rotation about ``e_k`` (row and
    column ``k`` exactly ``e_k``: :func:`amgc.compiled.layout.rotation_axis`), applied on its four
    other entries, the general sums' values up to the sign of a zero; ``-1``: general."""
    if kind == 0.0:
        out = x0, r11 * x1 + r12 * x2, r21 * x1 + r22 * x2
    elif kind == 1.0:
        out = r00 * x0 + r02 * x2, x1, r20 * x0 + r22 * x2
    elif kind == 2.0:
        out = r00 * x0 + r01 * x1, r10 * x0 + r11 * x1, x2
    else:
        out = (r00 * x0 + r01 * x1 + r02 * x2, r10 * x0 + r11 * x1 + r12 * x2, r20 * x0 + r21 * x1 + r22 * x2)
    return out


@helper(**HELPER)
def rotate_T(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, x0, x1, x2):
    """``R^T x`` (``kind`` as in :func:`rotate`)."""
    return rotate(kind, r00, r10, r20, r01, r11, r21, r02, r12, r22, x0, x1, x2)


@helper(**HELPER)
def ad_inv_apply(r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2, w0, w1, w2, v0, v1, v2):
    """``Ad_{T^{-1}} W = (R^T w, R^T (v - p x w))`` for ``T = (R, p)``, ``W = (w, v)``."""
    return ad_inv_apply_k(-1.0, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2, w0, w1, w2, v0, v1, v2)


@helper(**HELPER)
def ad_inv_apply_k(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2, w0, w1, w2, v0, v1, v2):
    """:func:`ad_inv_apply` with ``R`` of ``kind`` (:func:`rotate`)."""
    y0 = v0 - (p1 * w2 - p2 * w1)
    y1 = v1 - (p2 * w0 - p0 * w2)
    y2 = v2 - (p0 * w1 - p1 * w0)
    a0, a1, a2 = rotate_T(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, w0, w1, w2)
    b0, b1, b2 = rotate_T(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, y0, y1, y2)
    return a0, a1, a2, b0, b1, b2


@helper(**HELPER)
def ad_inv_T_apply(r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2, t0, t1, t2, f0, f1, f2):
    """``Ad_{T^{-1}}^T F = (R t + p x (R f), R f)`` for ``T = (R, p)``: a child's wrench
    ``F = (t, f)`` expressed in the parent's frame."""
    return ad_inv_T_apply_k(-1.0, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2, t0, t1, t2, f0, f1, f2)


@helper(**HELPER)
def ad_inv_T_apply_k(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2, t0, t1, t2, f0, f1, f2):
    """:func:`ad_inv_T_apply` with ``R`` of ``kind`` (:func:`rotate`)."""
    rf0, rf1, rf2 = rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, f0, f1, f2)
    rt0, rt1, rt2 = rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2)
    return (rt0 + (p1 * rf2 - p2 * rf1), rt1 + (p2 * rf0 - p0 * rf2), rt2 + (p0 * rf1 - p1 * rf0),
            rf0, rf1, rf2)


@helper(**HELPER)
def X(T, i, w0, w1, w2, v0, v1, v2):
    """``X_i W = Ad_{T_i^{-1}} W`` for ``(R, p) = T[i]`` (``T``: (n, 4, 4))."""
    return ad_inv_apply(T[i, 0, 0], T[i, 0, 1], T[i, 0, 2], T[i, 1, 0], T[i, 1, 1], T[i, 1, 2],
                        T[i, 2, 0], T[i, 2, 1], T[i, 2, 2], T[i, 0, 3], T[i, 1, 3], T[i, 2, 3],
                        w0, w1, w2, v0, v1, v2)


@helper(**HELPER)
def XT(T, i, t0, t1, t2, f0, f1, f2):
    """``X_i^T F`` for ``(R, p) = T[i]`` (a child wrench in the parent's frame)."""
    return ad_inv_T_apply(T[i, 0, 0], T[i, 0, 1], T[i, 0, 2], T[i, 1, 0], T[i, 1, 1], T[i, 1, 2],
                          T[i, 2, 0], T[i, 2, 1], T[i, 2, 2], T[i, 0, 3], T[i, 1, 3], T[i, 2, 3],
                          t0, t1, t2, f0, f1, f2)


#: ``|omega q|`` beyond which ``|omega q|^2`` overflows (``sqrt(DBL_MAX)``): :func:`screw_exp`'s NaN.
EXP_OVERFLOW = math.sqrt(sys.float_info.max)


@helper(**HELPER)
def screw_exp(C, i, qi):
    """``T_{i-1,i}(q_i) = T_{i-1,i}(0) exp(xi_i^ q_i)`` (eq. ``Ti``) from the packed constants
    ``C`` (:mod:`amgc.compiled.layout`), as its top three rows (12 scalars, row-major).

    A joint screw has zero pitch (:func:`amgc.model.modules.screw_kind`), so ``xi^3 = -omega^2
    xi^`` with ``omega = |w|`` and ``T0 exp(xi^ q) = T0 + sin(omega q) E1 + (1 - cos(omega q))
    E2`` with ``E1 = T0 xi^ / omega``, ``E2 = T0 xi^2 / omega^2`` precomputed
    (:func:`amgc.compiled.layout.exponential_columns`) [MLS §2.4]; a prismatic joint
    (``omega = 0``) gives ``T0 + q E1``. (The same map as :func:`amgc.lie.se3.exp`, which
    handles general twists.) A revolute angle with ``|omega q| > sqrt(DBL_MAX)`` gives a NaN
    pose, as the general formula does (its ``|omega q|^2`` overflows): a pass on such a state
    is non-finite, and the caller's screen names the input. A joint with ``xi = (e_k, 0)``
    (``C[i, AXIS] = k``) keeps ``T0``'s column ``k`` and translation, the general sums' values
    (their other terms are ``+-0``) up to the sign of a zero."""
    omega = C[i, OMEGA]
    if omega > 0.0 and not omega * abs(qi) <= EXP_OVERFLOW:
        a = b = math.nan
    elif omega > 0.0:
        a = math.sin(omega * qi)
        b = 1.0 - math.cos(omega * qi)
    else:
        a = qi
        b = 0.0
    k = C[i, AXIS]
    if (k == 0.0 or k == 1.0 or k == 2.0) and math.isfinite(a):
        # xi = (e_k, 0): E1, E2 are zero in column k and in the translation column (T0 xi^ and
        # T0 xi^2 have (xi^)[:, k] = (xi^)[:, 3] = 0), where the pose is T0's
        if k == 0.0:
            out = (C[i, T0], _exp_entry(C, i, 1, a, b), _exp_entry(C, i, 2, a, b), C[i, T0 + 3],
                   C[i, T0 + 4], _exp_entry(C, i, 5, a, b), _exp_entry(C, i, 6, a, b), C[i, T0 + 7],
                   C[i, T0 + 8], _exp_entry(C, i, 9, a, b), _exp_entry(C, i, 10, a, b), C[i, T0 + 11])
        elif k == 1.0:
            out = (_exp_entry(C, i, 0, a, b), C[i, T0 + 1], _exp_entry(C, i, 2, a, b), C[i, T0 + 3],
                   _exp_entry(C, i, 4, a, b), C[i, T0 + 5], _exp_entry(C, i, 6, a, b), C[i, T0 + 7],
                   _exp_entry(C, i, 8, a, b), C[i, T0 + 9], _exp_entry(C, i, 10, a, b), C[i, T0 + 11])
        else:
            out = (_exp_entry(C, i, 0, a, b), _exp_entry(C, i, 1, a, b), C[i, T0 + 2], C[i, T0 + 3],
                   _exp_entry(C, i, 4, a, b), _exp_entry(C, i, 5, a, b), C[i, T0 + 6], C[i, T0 + 7],
                   _exp_entry(C, i, 8, a, b), _exp_entry(C, i, 9, a, b), C[i, T0 + 10], C[i, T0 + 11])
    else:
        out = (_exp_entry(C, i, 0, a, b), _exp_entry(C, i, 1, a, b), _exp_entry(C, i, 2, a, b),
               _exp_entry(C, i, 3, a, b), _exp_entry(C, i, 4, a, b), _exp_entry(C, i, 5, a, b),
               _exp_entry(C, i, 6, a, b), _exp_entry(C, i, 7, a, b), _exp_entry(C, i, 8, a, b),
               _exp_entry(C, i, 9, a, b), _exp_entry(C, i, 10, a, b), _exp_entry(C, i, 11, a, b))
    return out


@helper(**HELPER)
def _exp_entry(C, i, j, a, b):
    """Entry ``j`` (row-major, top three rows) of ``T0 + a E1 + b E2`` of joint ``i``."""
    return C[i, T0 + j] + a * C[i, E1 + j] + b * C[i, E2 + j]


@helper(**HELPER)
def add_child_wrench(T, F, i, g0, g1, g2, g3, g4, g5):
    """``G + X_{i+1}^T F_{i+1}`` when body ``i`` has a child (``i + 1 < n``, ``F``: (n, 6)
    wrenches, ``T``: (n, 4, 4) local poses), else ``G``: the wrench recursion's (eq. ``Fi``)
    only message from the child."""
    if i + 1 < F.shape[0]:
        j = i + 1
        k0, k1, k2, k3, k4, k5 = XT(T, j, F[j, 0], F[j, 1], F[j, 2], F[j, 3], F[j, 4], F[j, 5])
        return g0 + k0, g1 + k1, g2 + k2, g3 + k3, g4 + k4, g5 + k5
    return g0, g1, g2, g3, g4, g5


# ----------------------------------------------------------------------------- inertia parameters
# A spatial inertia ``[[I_O, hat(h)], [hat(h)^T, m 1]]`` (about the body-frame origin, twist
# order ``(w, v)``) is ten numbers ``(m, h, I_O)``; the passes work on them instead of its 6x6
# (docs/DECISIONS.md, "Compiled layer": every inertia of the model has that form).

@helper(**HELPER)
def inertia_params(B, o):
    """``(m, h0, h1, h2, I00, I01, I02, I11, I12, I22)`` of the 6x6 spatial inertia stored
    row-major at ``B[o:o+36]`` (1-D): ``m = M[3, 3]``, ``h`` from ``hat(h)`` (upper-right
    block), ``I_O``'s upper triangle."""
    return (B[o + 21], B[o + 16], B[o + 5], B[o + 9],
            B[o], B[o + 1], B[o + 2], B[o + 7], B[o + 8], B[o + 14])


@helper(**HELPER)
def params_apply(m, h0, h1, h2, I00, I01, I02, I11, I12, I22, w0, w1, w2, v0, v1, v2):
    """``M x = (I_O w + h x v, m v - h x w)`` for ``x = (w, v)`` (6 scalars)."""
    a0, a1, a2 = cross(h0, h1, h2, v0, v1, v2)
    b0, b1, b2 = cross(h0, h1, h2, w0, w1, w2)
    return (I00 * w0 + I01 * w1 + I02 * w2 + a0, I01 * w0 + I11 * w1 + I12 * w2 + a1,
            I02 * w0 + I12 * w1 + I22 * w2 + a2, m * v0 - b0, m * v1 - b1, m * v2 - b2)


@helper(**HELPER)
def params_to_parent(r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                     m, h0, h1, h2, I00, I01, I02, I11, I12, I22):
    """The parameters ``(m, h', I_O')`` of the inertia ``(m, h, I_O)`` of a frame at ``T = (R, p)``
    expressed in the parent's frame, ``Ad_{T^{-1}}^T M Ad_{T^{-1}}`` [Featherstone, RBDA §2.13]:
    ``h' = R h + m p``, ``I_O' = R I_O R^T - (p g^T + g p^T) + (2 g.p + m |p|^2) 1 - m p p^T``
    with ``g = R h``."""
    return params_to_parent_k(-1.0, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                              m, h0, h1, h2, I00, I01, I02, I11, I12, I22)


@helper(**HELPER)
def params_to_parent_k(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                       m, h0, h1, h2, I00, I01, I02, I11, I12, I22):
    """:func:`params_to_parent` with ``R`` of ``kind`` (:func:`rotate`): ``B = R I_O`` by columns,
    then ``(R I_O R^T)[r, c] = (R B[r])[c]``."""
    g0, g1, g2 = rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, h0, h1, h2)
    diag = 2.0 * (g0 * p0 + g1 * p1 + g2 * p2) + m * (p0 * p0 + p1 * p1 + p2 * p2)
    b00, b10, b20 = rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, I00, I01, I02)
    b01, b11, b21 = rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, I01, I11, I12)
    b02, b12, b22 = rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, I02, I12, I22)
    c00, c01, c02 = rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, b00, b01, b02)
    _, c11, c12 = rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, b10, b11, b12)
    _, _, c22 = rotate(kind, r00, r01, r02, r10, r11, r12, r20, r21, r22, b20, b21, b22)
    J00 = c00 - (p0 * g0 + g0 * p0 + m * (p0 * p0)) + diag
    J01 = c01 - (p0 * g1 + g0 * p1 + m * (p0 * p1))
    J02 = c02 - (p0 * g2 + g0 * p2 + m * (p0 * p2))
    J11 = c11 - (p1 * g1 + g1 * p1 + m * (p1 * p1)) + diag
    J12 = c12 - (p1 * g2 + g1 * p2 + m * (p1 * p2))
    J22 = c22 - (p2 * g2 + g2 * p2 + m * (p2 * p2)) + diag
    return m, g0 + m * p0, g1 + m * p1, g2 + m * p2, J00, J01, J02, J11, J12, J22


@helper(**HELPER)
def params_store(Ic, i, m, h0, h1, h2, I00, I01, I02, I11, I12, I22):
    """The 6x6 ``[[I_O, hat(h)], [hat(h)^T, m 1]]`` into ``Ic[i]`` (``Ic``: (n, 6, 6))."""
    Ic[i, 0, 0], Ic[i, 0, 1], Ic[i, 0, 2], Ic[i, 0, 3], Ic[i, 0, 4], Ic[i, 0, 5] = I00, I01, I02, 0.0, -h2, h1
    Ic[i, 1, 0], Ic[i, 1, 1], Ic[i, 1, 2], Ic[i, 1, 3], Ic[i, 1, 4], Ic[i, 1, 5] = I01, I11, I12, h2, 0.0, -h0
    Ic[i, 2, 0], Ic[i, 2, 1], Ic[i, 2, 2], Ic[i, 2, 3], Ic[i, 2, 4], Ic[i, 2, 5] = I02, I12, I22, -h1, h0, 0.0
    Ic[i, 3, 0], Ic[i, 3, 1], Ic[i, 3, 2], Ic[i, 3, 3], Ic[i, 3, 4], Ic[i, 3, 5] = 0.0, h2, -h1, m, 0.0, 0.0
    Ic[i, 4, 0], Ic[i, 4, 1], Ic[i, 4, 2], Ic[i, 4, 3], Ic[i, 4, 4], Ic[i, 4, 5] = -h2, 0.0, h0, 0.0, m, 0.0
    Ic[i, 5, 0], Ic[i, 5, 1], Ic[i, 5, 2], Ic[i, 5, 3], Ic[i, 5, 4], Ic[i, 5, 5] = h1, -h0, 0.0, 0.0, 0.0, m
