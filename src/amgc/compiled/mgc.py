"""Compiled (numba) fast path of MGC and AMGC (paper §3-§4): one small function per module law.

The pure-numpy controllers (:class:`~amgc.control.mgc.ModularGeometricController` with the
modules of :mod:`amgc.control.modules`, and
:class:`~amgc.control.amgc.AdaptiveModularGeometricController`) are the **reference path**;
their ``step_reference`` methods run it. This module mirrors them one-to-one, in the same
order, with the same equations and the same small-angle branches:

=================================  =====================================================
fast path                          reference
=================================  =====================================================
:func:`_pass_body`                ``Robot.forward_pass`` (eqs. ``Ti``, ``Vi``, ``Ai``)
:func:`_body_required_motion`      ``RigidBodyController.required_motion`` (``e``,
                                   ``eq:log_error``, ``Ve``, ``Vri``, ``A^r``)
:func:`_joint_required_velocity`   ``JointController.required_joint_velocity`` (``dthetar``)
:func:`_body_required_wrench`      ``RigidBodyController.required_wrench`` (``Fri``/``Fr_ad``)
:func:`_joint_torque`              ``JointController.torque`` (``tau_i``, ``Jri``)
:func:`_body_lyapunov`,            ``RigidBodyController.lyapunov`` (``v_i``),
:func:`_joint_lyapunov`            ``JointController.lyapunov`` (``Va``)
:func:`_diagnose`                  ``AMGC._adapt_diagnostics`` (``d_h``, ``d_R``, ``lambda_max``,
                                   the margin to ``B_c(L0)``: ``inertia_bounds.bound_margin``)
:func:`_adapt_body`                ``AMGC._adapt`` (``M_adapt``: ``adaptation_direction``,
                                   ``spd_exp_step`` or the Euler step, ``M_hat = f^{-1}(L_hat)``)
:func:`_project_body`              ``AMGC._adapt`` with law="bounded": the projection onto
                                   ``B_c(L0)`` (``inertia_bounds.project``; inside certified
                                   first by :func:`_inside_by_weyl`)
:func:`mgc_step_kernel`            ``ModularGeometricController.step_reference``
:func:`amgc_step_kernel`           ``AdaptiveModularGeometricController.step_reference``
:func:`power_flow_kernel`          ``ModularGeometricController.observe_plant_wrench`` (``eq:vpf``)
=================================  =====================================================

Layout (why: numba's dispatcher costs ~60-70 ns per array argument and a reshape inside a
kernel ~25 ns, so a step passes seven arrays and indexes flat buffers by offsets):

- ``P`` (n + 1, :data:`NP`) float64, the constants, built once by :func:`pack`: columns
  ``0 .. 58`` are :func:`amgc.compiled.layout.pack_constants` (``T0``, screw, nominal ``M``,
  armature per body; tip pose and ``A0`` in row ``n``), then per body the gains ``Gamma``
  (6), ``Kv`` (36, row-major), ``Kz`` (36), ``k_a``, ``xi^T xi``, AMGC's ``L0`` (16) and the
  true pseudo-inertia ``L`` (16, diagnostics), the effort limit, ``L0``'s Cholesky factor and its
  inverse transpose (16 each), and how ``Kv``, ``Kz`` are applied (:func:`gain_structure`: by the
  diagonal or the ten inertia parameters when they have that form); row ``n`` holds ``gamma``, ``sigma``, ``dt``,
  the update rule (1 = Euler), whether ``L`` is attached, the bound and law, and the period ``k`` of the
  distances to ``L`` (evaluated every ``k``-th tick, :func:`true_due`; the tail's ``true_countdown``).
- ``S`` (:func:`state_size` ``(n)``,) float64, the per-tick state: block ``b`` of width ``w``
  holds body ``i``'s ``w`` numbers at ``S[n * b + w * i : ... + w]`` (so every block is a
  C-contiguous ``(n, ...)`` array and the controller's public arrays are views of it:
  :data:`BODY_BLOCKS`), followed by a tail of tip poses and scalar diagnostics
  (:data:`TAIL_BLOCKS`). :func:`layout` gives ``name -> (offset, shape)``.

Numerics that differ from the reference by round-off only (agreement ~1e-13, tested to
1e-10): products with ``X_i = Ad_{T_{i-1,i}^{-1}}`` and ``Ad_{e^{-1}}`` use their structure
(``X V = (R^T w, R^T (v - p x w))``), ``J_r(eta)^{-1}`` and ``Q`` are applied to vectors by
cross products instead of forming the matrices; the affine-invariant exponential map
``L^{1/2} expm(dt L^{-1/2} D L^{-1/2}) L^{1/2}`` is evaluated with the Cholesky factor ``G``
of ``L`` (``L = G G^T``), ``G expm(dt G^{-1} D G^{-T}) G^T`` -- the same matrix, since
``G = L^{1/2} Q`` with ``Q`` orthogonal -- as the Gram matrix ``C C^T``, ``C = G expm(Y/2)``,
with ``expm`` of the symmetric ``Y = dt G^{-1} D G^{-T}`` by its Taylor series (used while
``|Y|_F <= 1``; larger steps, a non-SPD ``L_hat`` or non-finite numbers go back to the
reference ``_adapt``, which raises the same :class:`~amgc.lie.pseudo_inertia.InertiaError`
on overflow). The extreme eigenvalues of the diagnostics (``lambda_min(L_hat)``, those of the
whitened ``G0^{-1} L_hat G0^{-T}`` for the bound's margin) are warm-started from the previous
tick's eigenvectors (``S``'s ``eig_vectors`` block) and certified by an ``L D L^T`` factorisation
(the value lies within ``max(1e-12 |lambda|, 32 eps tr)`` of the true one): ``lambda_min(L_hat)``
by one inverse-iteration step with ``L_hat``'s Cholesky factor ``G`` (the one the exponential step
uses; :func:`amgc.compiled.linalg.min_eig_factored`), the others by the warm vector's own
quotient or Rayleigh-quotient iteration (:func:`amgc.compiled.linalg.extremal_eig4_from`), the
cyclic Jacobi solver where no certificate holds; the eigenvalues of ``L_hat^{-1} L`` (through
``G^{-1} L G^{-T}``) from the Jacobi solver.

The kernels inline the shared helpers of :mod:`amgc.compiled.spatial` and bake in constants
of :mod:`amgc.lie`; the package's one fingerprint (:mod:`amgc.compiled.cache`) keeps their
disk cache consistent with all of them.

Kernels return an integer status and never raise: ``OK`` (0), ``NON_FINITE`` (1) or
``BAD_SHAPE`` (2) for inputs (nothing written), ``ADAPT_FALLBACK`` (4, AMGC only): the MGC
part of the tick is done but the adaptation must run on the reference path (``L_hat`` and
``M_hat`` untouched), :data:`TORQUE_NOT_FINITE` (10): the tick is done but a torque is NaN
or infinite (so that ``step`` needs no finiteness check of its own on the common path: the
caller traces it to its input, as after a non-finite torque of the reference). Kernels carry
explicit signatures (the dispatcher is the type check), compile on first use and are cached on
disk (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from amgc.compiled.core import (ADAPT_FALLBACK, BAD_SHAPE, HELPER_NP, JIT_ENABLED, KERNEL, KERNEL_NP,
                                NON_FINITE, OK, TICK, helper, kernel, view)
from amgc.compiled.dynamics import axis_add, axis_cross, finite, joint_dot, joint_rates
from amgc.compiled.inertia import (EXP_OK, congruence_upper, lcal_entries, rate_from_entries, relative_summary,
                                   same4, spatial_store, spd_exp_step)
from amgc.compiled.layout import A0, AXIS, IM, NCOL, TIP, XI, Z6, pack_constants
from amgc.compiled.linalg import (cholesky4, eigh4, extremal_eig4_from, min_eig_factored, mm4, pd_shifted4, rayleigh4,
                                  seed_extremal, shifted_pd4)
from amgc.compiled.spatial import (ad_inv_apply, ad_inv_T_apply, ad_T, bracket, cross, inertia_params,
                                   params_apply, screw_exp)
from amgc.lie.inertia_bounds import INSIDE_RTOL
from amgc.lie.se3 import Q_SERIES_ANGLE, Q_SERIES_COEFFS
from amgc.lie.so3 import NEAR_PI, SMALL_ANGLE

_Q_A, _Q_B, _Q_C = Q_SERIES_COEFFS
# cos_t beyond which _log_so3 evaluates acos: safely inside [cos(1.05 SMALL_ANGLE), 1] and
# [-1, cos(pi - 2 NEAR_PI)], where its branch thresholds theta < SMALL_ANGLE, pi - theta <= NEAR_PI lie
# (5 % of SMALL_ANGLE is ~1e-6 rad, the rounding of cos_t moves theta near it by ~1e-12); below
# 0.95 SMALL_ANGLE (cos_t > _COS_TINY) the small-angle branch surely applies, with theta^2 from
# 2 (1 - cos_t) (the difference to acos(cos_t)^2 is O(theta^4) ~ 1e-16 theta^2)
_COS_SMALL = math.cos(1.05 * SMALL_ANGLE)
_COS_TINY = math.cos(0.95 * SMALL_ANGLE)
_COS_NEAR_PI = math.cos(math.pi - 2.0 * NEAR_PI)
_jit = KERNEL

__all__ = [
    "JIT_ENABLED", "OK", "NON_FINITE", "BAD_SHAPE", "ADAPT_FALLBACK", "TORQUE_NOT_FINITE", "NP", "BODY_BLOCKS",
    "TAIL_BLOCKS", "state_size", "layout", "pack", "mgc_step_kernel", "amgc_step_kernel",
    "power_flow_kernel",
]

# ADAPT_FALLBACK (amgc.compiled.core): finish the tick's adaptation on the reference path.
#: Status of a tick that completed with a non-finite torque (``tau`` written, diagnostics too).
TORQUE_NOT_FINITE = 10

#: ``|Y|_F`` up to which the exponential map uses the Taylor series of ``expm(Y/2)``.
TAYLOR_MAX_NORM = 1.0

# ----------------------------------------------------------------------------- layout of P
_GAM = NCOL        # P[i, _GAM + k] = Gamma_i[k]
_KV = _GAM + 6      # P[i, _KV + 6 r + c] = Kv_i[r, c]
_KZ = _KV + 36      # P[i, _KZ + 6 r + c] = Kz_i[r, c]
_KA = _KZ + 36      # P[i, _KA] = k_a,i
_XX = _KA + 1       # P[i, _XX] = xi_i^T xi_i
_L0 = _XX + 1       # P[i, _L0 + 4 r + c] = L0_i[r, c]
_LT = _L0 + 16      # P[i, _LT + 4 r + c] = L_i[r, c] (true pseudo-inertia, diagnostics)
_TLIM = _LT + 16    # P[i, _TLIM] = effort limit of joint i for AMGC's anti-windup (#11); 0: none
_G0 = _TLIM + 1     # P[i, _G0 + 4 r + c] = G0_i[r, c], the Cholesky factor L0_i = G0_i G0_i^T
_G0IT = _G0 + 16    # P[i, _G0IT + 4 r + c] = (G0_i^{-T})[r, c] (set_nominal)
_KVS = _G0IT + 16   # P[i, _KVS] = how Kv_i is applied (GAIN_FULL, GAIN_DIAGONAL, GAIN_INERTIA)
_KZS = _KVS + 1     # P[i, _KZS] = the same for Kz_i
#: Number of columns of ``P``.
NP = _KZS + 1

#: How a 6x6 gain of ``P`` is applied (:func:`gain_structure`): every entry (``GAIN_FULL``), only
#: its diagonal (``GAIN_DIAGONAL``: every other entry is zero, the same numbers), or its ten
#: parameters (``GAIN_INERTIA``: the gain has a spatial inertia's form ``[[I, hat(h)], [hat(h)^T,
#: m 1]]``, e.g. ``Kv_per_inertia``; the same products of its nonzero entries, summed in
#: :func:`amgc.compiled.spatial.params_apply`'s order).
GAIN_FULL, GAIN_DIAGONAL, GAIN_INERTIA = 0.0, 1.0, 2.0
# row n (after fast.pack_constants' tip pose, A0 and zeros):
_GAMMA = NCOL      # P[n, _GAMMA] = gamma
_SIGMA = NCOL + 1  # P[n, _SIGMA] = sigma [1/s]
_DT = NCOL + 2     # P[n, _DT] = dt [s]
_EULER = NCOL + 3  # P[n, _EULER] = 1.0 for update="euler", 0.0 for "exp"
_HAS_TRUE = NCOL + 4  # P[n, _HAS_TRUE] = 1.0 when the true pseudo-inertias are attached
_BOUND = NCOL + 5  # P[n, _BOUND] = bound factor c of B_c(L0) (amgc.lie.inertia_bounds)
_PROJECT = NCOL + 6  # P[n, _PROJECT] = 1.0 for law="bounded" (project onto B_c(L0)), 0.0 "paper"
#: P[n, _TRUE_EVERY] = k: AMGC's distance diagnostics against the true model on every k-th tick
#: (``true_countdown`` in ``S``: ticks until the next one, 0: this tick), held in between
_TRUE_EVERY = NCOL + 7

# ----------------------------------------------------------------------------- layout of S
_PASS = (("q", 1), ("dq", 1), ("ddq", 1), ("T_local", 16), ("X", 36), ("T_world", 16), ("V", 6), ("A", 6))

#: Per-body blocks of ``S``: (name, numbers per body). ``a_*``: the actual pass (measured
#: state, zero base acceleration), ``d_*``: the desired pass (gravity as base acceleration),
#: then the module state, the inertia the body module uses (``M``: nominal for MGC,
#: ``M_hat`` for AMGC), AMGC's ``L_hat``, the per-body diagnostics and the next estimate, and
#: AMGC's warm starts (``eig_vectors``: rows 0, 1, 2 the eigenvectors of ``lambda_min(L_hat)``,
#: ``z_min``, ``z_max``; zeros: none yet).
BODY_BLOCKS = (
    tuple(("a_" + k, w) for k, w in _PASS) + tuple(("d_" + k, w) for k, w in _PASS) + (
        ("eta", 6), ("eta_dot", 6), ("V_e", 6), ("V_r", 6), ("A_r", 6), ("F_r", 6), ("residual", 6),
        ("dtheta_r", 1), ("ddtheta_r", 1), ("tau", 1), ("M", 36), ("L_hat", 16),
        ("eta_norm", 1), ("twist_error_norm", 1), ("lyapunov_body", 1), ("lyapunov_joint", 1),
        ("dthetar_residual", 1), ("power_flow", 1), ("Lhat_norm", 1), ("Lhat_min_eig", 1),
        ("bregman", 1), ("riemannian_distance", 1), ("lambda_max_ratio", 1),
        ("L_new", 16), ("projection_distance", 1), ("bound_margin", 1),
        ("projection_active", 1), ("eig_vectors", 16),
    )
)
#: Blocks after the per-body ones: (name, numbers).
TAIL_BLOCKS = (("a_T_world_tip", 16), ("d_T_world_tip", 16), ("lyapunov_total", 1),
               ("power_residual", 1), ("lyapunov_adaptive_total", 1), ("work4", 136), ("true_countdown", 1))

def _offsets(blocks) -> tuple[dict[str, int], int]:
    """``name -> offset`` of consecutive ``(name, width)`` blocks, and their total width."""
    offsets, w = {}, 0
    for name, width in blocks:
        offsets[name] = w
        w += width
    return offsets, w


_B, _BODY_WIDTH = _offsets(BODY_BLOCKS)
_T, _TAIL_WIDTH = _offsets(TAIL_BLOCKS)

# block starts (multiplied by n at run time) as plain ints for numba
_ACT = _B["a_q"]                 # first block of the actual pass
_DES = _B["d_q"]                 # first block of the desired pass
_PQ, _PDQ, _PDDQ = 0, 1, 2       # offsets of the pass blocks from its first block
_PTL, _PX, _PTW, _PV, _PA = 3, 19, 55, 71, 77
assert _B["a_T_local"] - _ACT == _PTL and _B["a_X"] - _ACT == _PX and _B["a_T_world"] - _ACT == _PTW
assert _B["a_V"] - _ACT == _PV and _B["a_A"] - _ACT == _PA and _B["d_A"] - _DES == _PA
_ETA, _ETAD, _VE, _VR, _AR, _FR, _RES = (_B[k] for k in ("eta", "eta_dot", "V_e", "V_r", "A_r", "F_r", "residual"))
_DTHR, _DDTHR, _TAU, _M, _LH = (_B[k] for k in ("dtheta_r", "ddtheta_r", "tau", "M", "L_hat"))
_D_ETA, _D_TWE, _D_LYB, _D_LYJ, _D_RES, _D_PF = (
    _B[k] for k in ("eta_norm", "twist_error_norm", "lyapunov_body", "lyapunov_joint", "dthetar_residual",
                    "power_flow"))
_D_LN, _D_LMIN, _D_BREG, _D_DR, _D_LMAX = (
    _B[k] for k in ("Lhat_norm", "Lhat_min_eig", "bregman", "riemannian_distance", "lambda_max_ratio"))
_LN = _B["L_new"]
_D_PROJ, _D_MARGIN, _D_PACT = _B["projection_distance"], _B["bound_margin"], _B["projection_active"]
_EIGV = _B["eig_vectors"]  # AMGC: rows 0, 1, 2 the eigenvectors of lambda_min(L_hat), z_min, z_max (warm starts)
_T_ATIP, _T_DTIP, _T_LYT, _T_PRES, _T_LYA, _T_W4, _T_TCD = (_T[k] for k, _ in TAIL_BLOCKS)


def state_size(n: int) -> int:
    """Length of the state buffer ``S`` of an ``n``-joint controller."""
    return n * _BODY_WIDTH + _TAIL_WIDTH


def layout(n: int) -> dict[str, dict]:
    """Where everything lives, as plain data (the controllers keep it to rebuild their views,
    e.g. after unpickling, without importing this module):

    - ``"S"``: ``name -> (offset, shape)`` of every block of ``S``; per-body blocks have shape
      ``(n,)`` (width 1), ``(n, 6)``, ``(n, 4, 4)`` or ``(n, 6, 6)``, tail blocks ``(4, 4)``
      or ``(1,)``;
    - ``"P"``: ``name -> (column, shape)`` of the per-body constants in rows ``0 .. n-1`` of
      ``P`` (``Gamma`` (6,), ``Kv``, ``Kz`` (6, 6), ``k_a`` (), ``L0``, ``L_true`` (4, 4), how ``Kv``
      and ``Kz`` are applied (:func:`gain_structure`));
    - ``"P_row_n"``: ``name -> column`` of the scalars in row ``n`` (``gamma``, ``sigma``,
      ``dt``, ``euler``, ``has_true``).
    """
    shapes = {1: (), 6: (6,), 16: (4, 4), 36: (6, 6)}
    S = {name: (n * _B[name], (n,) + shapes[w]) for name, w in BODY_BLOCKS}
    base = n * _BODY_WIDTH
    S.update({name: (base + _T[name], (4, 4) if w == 16 else (w,)) for name, w in TAIL_BLOCKS})
    P = {"Gamma": (_GAM, (6,)), "Kv": (_KV, (6, 6)), "Kz": (_KZ, (6, 6)), "k_a": (_KA, ()),
         "L0": (_L0, (4, 4)), "L_true": (_LT, (4, 4)), "effort_limit": (_TLIM, ()),
         "L0_factor": (_G0, (4, 4)), "L0_factor_inv_T": (_G0IT, (4, 4)),
         "Kv_structure": (_KVS, ()), "Kz_structure": (_KZS, ())}
    row_n = {"gamma": _GAMMA, "sigma": _SIGMA, "dt": _DT, "euler": _EULER, "has_true": _HAS_TRUE,
             "bound": _BOUND, "project": _PROJECT, "true_diagnostics_every": _TRUE_EVERY}
    return {"S": S, "P": P, "P_row_n": row_n}


def gain_structure(K) -> float:
    """:data:`GAIN_DIAGONAL` if the 6x6 ``K`` is diagonal, else :data:`GAIN_INERTIA` if it equals
    the spatial inertia built from its ten parameters (``m = K[3, 3]``, ``h`` from the upper-right
    block, ``I`` the upper-left; exactly), else :data:`GAIN_FULL`."""
    K = np.asarray(K, dtype=float)
    if np.array_equal(K, np.diag(np.diag(K))):
        return GAIN_DIAGONAL
    m, (h0, h1, h2) = K[3, 3], (K[2, 4], K[0, 5], K[1, 3])
    hat = np.array([[0.0, -h2, h1], [h2, 0.0, -h0], [-h1, h0, 0.0]])
    I = np.triu(K[:3, :3]) + np.triu(K[:3, :3], 1).T
    form = np.block([[I, hat], [hat.T, m * np.eye(3)]])
    return GAIN_INERTIA if np.array_equal(K, form) else GAIN_FULL


def pack(robot, Gamma, Kv, Kz, k_a) -> tuple[np.ndarray, np.ndarray]:
    """The constants ``P`` (n + 1, :data:`NP`) and a fresh state ``S`` of an MGC of ``robot``
    with gains ``Gamma`` (n, 6), ``Kv``, ``Kz`` (n, 6, 6), ``k_a`` (n,) (already validated).

    ``S`` starts as the reference does: zeros, identity poses, ``X = I``, the module inertias
    ``M`` = the robot's nominal ones, and NaN power flows (not observed yet)."""
    n = robot.dof
    P = np.zeros((n + 1, NP))
    P[:, :NCOL] = pack_constants(robot)
    P[:n, _GAM:_GAM + 6] = Gamma
    P[:n, _KV:_KV + 36] = np.reshape(Kv, (n, 36))
    P[:n, _KZ:_KZ + 36] = np.reshape(Kz, (n, 36))
    P[:n, _KVS] = [gain_structure(K) for K in np.reshape(Kv, (n, 6, 6))]
    P[:n, _KZS] = [gain_structure(K) for K in np.reshape(Kz, (n, 6, 6))]
    P[:n, _KA] = k_a
    P[:n, _XX] = [float(xi @ xi) for xi in robot.screws]  # as JointController._screw_norm2
    P[n, _TRUE_EVERY] = 1.0  # AMGC: the true model's distances on every tick
    S = np.zeros(state_size(n))
    views = {name: S[o:o + int(np.prod(shape))].reshape(shape) for name, (o, shape) in layout(n)["S"].items()}
    for pre in ("a_", "d_"):
        views[pre + "T_local"][:] = np.eye(4)
        views[pre + "T_world"][:] = np.eye(4)
        views[pre + "T_world_tip"][:] = np.eye(4)
        views[pre + "X"][:] = np.eye(6)
    views["M"][:] = robot.spatial_inertias
    views["power_flow"][:] = np.nan
    views["power_residual"][:] = np.nan
    return P, S


def set_nominal(P, L0) -> None:
    """AMGC's nominal pseudo-inertias ``L0`` (n, 4, 4) (SPD, validated) into ``P``, with their
    Cholesky factors ``G0`` (``L0 = G0 G0^T``) and ``G0^{-T}``: the whitening of the bound
    ``B_c(L0)`` (:func:`_whitened`), computed once instead of per body and tick."""
    n = P.shape[0] - 1
    L0 = np.asarray(L0, dtype=float).reshape(n, 4, 4)
    G0 = np.linalg.cholesky(L0)
    P[:n, _L0:_L0 + 16] = L0.reshape(n, 16)
    P[:n, _G0:_G0 + 16] = G0.reshape(n, 16)
    # upper triangular exactly (the whitening skips its zeros: inertia.congruence_upper)
    P[:n, _G0IT:_G0IT + 16] = np.triu(np.linalg.inv(G0).transpose(0, 2, 1)).reshape(n, 16)


# ----------------------------------------------------------------------------- signatures
# Kernels: explicit signatures (compiled at import, the dispatcher is the type check) and
# ``cache=True``. Helpers: compiled only while a kernel compiles and inlined into it at the
# LLVM level (``forceinline``, :data:`amgc.compiled.core.HELPER`), not cached themselves (a kernel
# loaded from the cache needs none of them; caching them would only cost time and files).
#: The adaptation's helpers: numpy's error model too (as the MGC tick's, below; a division by zero
#: shows as a non-finite number, which sends the tick to the reference path).
_helper = HELPER_NP
#: The MGC tick's helpers: numpy's error model (a float division by zero gives inf/nan instead of
#: raising; every divisor of the tick is nonzero by its branch), so no exception path keeps numba
#: from pruning the reference counts of the arrays it passes.
_tick = HELPER_NP
_tick_ir = dict(fastmath=False, error_model="numpy")
_f8 = types.float64
_i8 = types.int64
_v = types.Array(_f8, 1, "C")
_m = types.Array(_f8, 2, "C")
_vin = types.Array(_f8, 1, "C", readonly=True)
_min = types.Array(_f8, 2, "C", readonly=True)

# Taylor coefficients, highest order first (Horner), as in se3._horner
_Q_A_R = tuple(reversed(_Q_A))
_Q_B_R = tuple(reversed(_Q_B))
_Q_C_R = tuple(reversed(_Q_C))


# ----------------------------------------------------------------------------- small algebra
@helper(**_tick)
def _horner(coeffs, x):
    """``sum_k c_k x^k`` with ``coeffs`` highest order first."""
    out = 0.0
    for ck in coeffs:
        out = out * x + ck
    return out


@helper(**_tick)
def _jl_inv_coeff(theta):
    """``d`` of ``J_l^{SO3}(w)^{-1} = I - w^/2 + d w^2`` (so3.left_jacobian_inv_so3)."""
    if theta < SMALL_ANGLE:
        t2 = theta * theta
        return 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    return 1.0 / (theta * theta) - 0.5 / (theta * math.tan(0.5 * theta))


@helper(**_tick)
def _jl_inv_apply(d, w0, w1, w2, x0, x1, x2):
    """``J_l^{SO3}(w)^{-1} x = x - w x x / 2 + d w x (w x x)``."""
    c0, c1, c2 = cross(w0, w1, w2, x0, x1, x2)
    cc0, cc1, cc2 = cross(w0, w1, w2, c0, c1, c2)
    return x0 - 0.5 * c0 + d * cc0, x1 - 0.5 * c1 + d * cc1, x2 - 0.5 * c2 + d * cc2


@helper(**_tick)
def _q_apply(w0, w1, w2, v0, v1, v2, y0, y1, y2):
    """``Q(v, w) y`` (se3._q_matrix, Barfoot eq. 7.86b) by cross products:
    ``Q = V/2 + a (WV + VW + WVW) + b (W^2 V + V W^2 - 3 WVW) + c (WVW^2 + W^2 VW)``."""
    theta = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if theta < Q_SERIES_ANGLE:
        t2 = theta * theta
        a = _horner(_Q_A_R, t2)
        b = _horner(_Q_B_R, t2)
        c = _horner(_Q_C_R, t2)
    else:
        s, co = math.sin(theta), math.cos(theta)
        a = (theta - s) / theta**3
        b = (theta * theta + 2.0 * co - 2.0) / (2.0 * theta**4)
        c = (2.0 * theta - 3.0 * s + theta * co) / (2.0 * theta**5)
    # the terms that start with W collected: Q y = V y / 2 + a V W y + b V W W y
    #   + W (a V y + (a - 3 b) V W y + b W V y + c (V W W y + W V W y))   (8 cross products, not 10)
    vy0, vy1, vy2 = cross(v0, v1, v2, y0, y1, y2)            # V y
    wy0, wy1, wy2 = cross(w0, w1, w2, y0, y1, y2)            # W y
    vwy0, vwy1, vwy2 = cross(v0, v1, v2, wy0, wy1, wy2)      # V W y
    wwy0, wwy1, wwy2 = cross(w0, w1, w2, wy0, wy1, wy2)      # W W y
    vwwy0, vwwy1, vwwy2 = cross(v0, v1, v2, wwy0, wwy1, wwy2)  # V W W y
    wvy0, wvy1, wvy2 = cross(w0, w1, w2, vy0, vy1, vy2)      # W V y
    wvwy0, wvwy1, wvwy2 = cross(w0, w1, w2, vwy0, vwy1, vwy2)  # W V W y
    am3b = a - 3.0 * b
    u0 = a * vy0 + am3b * vwy0 + b * wvy0 + c * (vwwy0 + wvwy0)
    u1 = a * vy1 + am3b * vwy1 + b * wvy1 + c * (vwwy1 + wvwy1)
    u2 = a * vy2 + am3b * vwy2 + b * wvy2 + c * (vwwy2 + wvwy2)
    k0, k1, k2 = cross(w0, w1, w2, u0, u1, u2)
    return (0.5 * vy0 + a * vwy0 + b * vwwy0 + k0, 0.5 * vy1 + a * vwy1 + b * vwwy1 + k1,
            0.5 * vy2 + a * vwy2 + b * vwwy2 + k2)


@helper(**_tick)
def _log_so3_jl(e00, e01, e02, e10, e11, e12, e20, e21, e22):
    """:func:`_log_so3` of ``R = (e_rc)`` and :func:`_jl_inv_coeff` of its angle, the latter
    from the log's own ``sin``, ``cos`` on the general branch: ``1 / tan(theta / 2) = (1 + cos) /
    sin`` (``cos >= 0``) or ``sin / (1 - cos)`` (no cancellation either way), instead of a
    ``tan``."""
    cos_t = min(max(0.5 * ((e00 + e11 + e22) - 1.0), -1.0), 1.0)
    if _COS_NEAR_PI < cos_t < _COS_SMALL:  # the general branch of _log_so3, surely
        s0, s1, s2 = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
        sin_t = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        theta = math.atan2(sin_t, cos_t)
        f = theta / sin_t
        cot = (1.0 + cos_t) / sin_t if cos_t >= 0.0 else sin_t / (1.0 - cos_t)
        return f * s0, f * s1, f * s2, 1.0 / (theta * theta) - 0.5 * cot / theta
    w0, w1, w2 = _log_so3(e00, e01, e02, e10, e11, e12, e20, e21, e22)
    return w0, w1, w2, _jl_inv_coeff(math.sqrt(w0 * w0 + w1 * w1 + w2 * w2))


@helper(**_tick)
def _log_so3(e00, e01, e02, e10, e11, e12, e20, e21, e22):
    """Rotation vector of ``R = (e_rc)``, angle in ``[0, pi]`` (so3.log_so3 with its
    small-angle and near-pi branches)."""
    cos_t = 0.5 * ((e00 + e11 + e22) - 1.0)
    cos_t = min(max(cos_t, -1.0), 1.0)
    s0, s1, s2 = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
    if cos_t > _COS_TINY:  # theta < SMALL_ANGLE surely: the small-angle branch without acos
        f = 1.0 + (2.0 * (1.0 - cos_t)) / 6.0
        return f * s0, f * s1, f * s2
    # theta = acos(cos_t) decides the branch; the general branch takes theta from atan2, so
    # acos is evaluated only where cos_t is near a threshold (the same decisions, the same numbers)
    theta = math.acos(cos_t) if (cos_t > _COS_SMALL or cos_t < _COS_NEAR_PI) else 0.5 * math.pi
    if theta < SMALL_ANGLE:
        f = 1.0 + theta * theta / 6.0
        return f * s0, f * s1, f * s2
    if math.pi - theta > NEAR_PI:
        sin_t = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        theta = math.atan2(sin_t, cos_t)
        f = theta / sin_t
        return f * s0, f * s1, f * s2
    # near pi: the axis from the symmetric part, a a^T = (sym(R) - cos 1) / (1 - cos)
    den = 1.0 - cos_t
    d0, d1, d2 = (e00 - cos_t) / den, (e11 - cos_t) / den, (e22 - cos_t) / den
    if d0 >= d1 and d0 >= d2:
        kk = d0
        a0, a1, a2 = d0, 0.5 * (e01 + e10) / den, 0.5 * (e02 + e20) / den
    elif d1 >= d2:
        kk = d1
        a0, a1, a2 = 0.5 * (e10 + e01) / den, d1, 0.5 * (e12 + e21) / den
    else:
        kk = d2
        a0, a1, a2 = 0.5 * (e20 + e02) / den, 0.5 * (e21 + e12) / den, d2
    r = math.sqrt(max(kk, 1e-300))
    a0, a1, a2 = a0 / r, a1 / r, a2 / r
    nrm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    a0, a1, a2 = a0 / nrm, a1 / nrm, a2 / nrm
    if a0 * s0 + a1 * s1 + a2 * s2 < 0.0:
        a0, a1, a2 = -a0, -a1, -a2
    theta = math.atan2(math.sqrt(s0 * s0 + s1 * s1 + s2 * s2), cos_t)
    return theta * a0, theta * a1, theta * a2


@helper(**_tick)
def _pass_body(P, S, n, g, i, accel, qi, d, dd, t00, t01, t02, t10, t11, t12, t20, t21, t22, tp0, tp1, tp2,
               pw0, pw1, pw2, pv0, pv1, pv2, aw0, aw1, aw2, av0, av1, av2):
    """Body ``i`` of one pass (``Robot.forward_pass``; eqs. ``Ti``, ``Vi``, ``Ai``) whose blocks
    start at ``S[g]`` (``g = n * _ACT`` or ``n * _DES``), from joint ``i``'s ``(q, dq, ddq) = (qi,
    d, dd)`` and the parent's world pose ``(t, tp)``, twist ``(pw, pv)`` and acceleration ``(aw,
    av)`` (for ``i = 0``: the identity, zero, the base acceleration): stores ``T_local``, ``X``,
    ``T_world``, ``V``, ``A`` of the body and returns ``T_local``'s ``(R, p)``, ``T_world``'s
    ``(R, p)``, ``V`` and ``A`` (36 scalars); ``accel`` (a constant at each call) ``False`` when
    ``dd`` is zero (its terms left out, :func:`amgc.compiled.dynamics.motion`). The same helpers as
    :func:`amgc.compiled.dynamics.fk` and :func:`amgc.compiled.dynamics.motion`."""
    r00, r01, r02, p0, r10, r11, r12, p1, r20, r21, r22, p2 = screw_exp(P, i, qi)
    tl = g + n * _PTL + 16 * i
    S[tl], S[tl + 1], S[tl + 2], S[tl + 3] = r00, r01, r02, p0
    S[tl + 4], S[tl + 5], S[tl + 6], S[tl + 7] = r10, r11, r12, p1
    S[tl + 8], S[tl + 9], S[tl + 10], S[tl + 11] = r20, r21, r22, p2
    S[tl + 12], S[tl + 13], S[tl + 14], S[tl + 15] = 0.0, 0.0, 0.0, 1.0
    # X = Ad_{T^{-1}} = [[R^T, 0], [-R^T p^, R^T]]; (-R^T p^)[r, k] = (p x R[:, r])_k
    xo = g + n * _PX + 36 * i
    c00, c01, c02 = cross(p0, p1, p2, r00, r10, r20)
    c10, c11, c12 = cross(p0, p1, p2, r01, r11, r21)
    c20, c21, c22 = cross(p0, p1, p2, r02, r12, r22)
    S[xo], S[xo + 1], S[xo + 2], S[xo + 3], S[xo + 4], S[xo + 5] = r00, r10, r20, 0.0, 0.0, 0.0
    S[xo + 6], S[xo + 7], S[xo + 8], S[xo + 9], S[xo + 10], S[xo + 11] = r01, r11, r21, 0.0, 0.0, 0.0
    S[xo + 12], S[xo + 13], S[xo + 14], S[xo + 15], S[xo + 16], S[xo + 17] = r02, r12, r22, 0.0, 0.0, 0.0
    S[xo + 18], S[xo + 19], S[xo + 20], S[xo + 21], S[xo + 22], S[xo + 23] = c00, c01, c02, r00, r10, r20
    S[xo + 24], S[xo + 25], S[xo + 26], S[xo + 27], S[xo + 28], S[xo + 29] = c10, c11, c12, r01, r11, r21
    S[xo + 30], S[xo + 31], S[xo + 32], S[xo + 33], S[xo + 34], S[xo + 35] = c20, c21, c22, r02, r12, r22
    # T_world = T_world_parent T_local
    w00 = t00 * r00 + t01 * r10 + t02 * r20
    w01 = t00 * r01 + t01 * r11 + t02 * r21
    w02 = t00 * r02 + t01 * r12 + t02 * r22
    w10 = t10 * r00 + t11 * r10 + t12 * r20
    w11 = t10 * r01 + t11 * r11 + t12 * r21
    w12 = t10 * r02 + t11 * r12 + t12 * r22
    w20 = t20 * r00 + t21 * r10 + t22 * r20
    w21 = t20 * r01 + t21 * r11 + t22 * r21
    w22 = t20 * r02 + t21 * r12 + t22 * r22
    q0 = t00 * p0 + t01 * p1 + t02 * p2 + tp0
    q1 = t10 * p0 + t11 * p1 + t12 * p2 + tp1
    q2 = t20 * p0 + t21 * p1 + t22 * p2 + tp2
    tw = g + n * _PTW + 16 * i
    S[tw], S[tw + 1], S[tw + 2], S[tw + 3] = w00, w01, w02, q0
    S[tw + 4], S[tw + 5], S[tw + 6], S[tw + 7] = w10, w11, w12, q1
    S[tw + 8], S[tw + 9], S[tw + 10], S[tw + 11] = w20, w21, w22, q2
    S[tw + 12], S[tw + 13], S[tw + 14], S[tw + 15] = 0.0, 0.0, 0.0, 1.0
    # V_i = X V_{i-1} + xi dq, A_i = X A_{i-1} - [xi dq, X V_{i-1}] + xi ddq (eqs. Vi, Ai)
    o0, o1, o2, o3, o4, o5 = ad_inv_apply(r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                                          pw0, pw1, pw2, pv0, pv1, pv2)
    e0, e1, e2, e3, e4, e5 = ad_inv_apply(r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                                          aw0, aw1, aw2, av0, av1, av2)
    # (joint_rates: a joint with xi = (e_k, 0) skips the products with xi's zeros and ones)
    v0, v1, v2, v3, v4, v5, a0, a1, a2, a3, a4, a5 = joint_rates(P, i, d, dd, accel, o0, o1, o2, o3, o4, o5,
                                                                 e0, e1, e2, e3, e4, e5)
    vo = g + n * _PV + 6 * i
    ao = g + n * _PA + 6 * i
    S[vo], S[vo + 1], S[vo + 2], S[vo + 3], S[vo + 4], S[vo + 5] = v0, v1, v2, v3, v4, v5
    S[ao], S[ao + 1], S[ao + 2], S[ao + 3], S[ao + 4], S[ao + 5] = a0, a1, a2, a3, a4, a5
    return (r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
            w00, w01, w02, w10, w11, w12, w20, w21, w22, q0, q1, q2,
            v0, v1, v2, v3, v4, v5, a0, a1, a2, a3, a4, a5)


@helper(**_tick)
def _tip_pose(P, S, n, tip, t00, t01, t02, t10, t11, t12, t20, t21, t22, tp0, tp1, tp2):
    """``T_world[n-1] T_tip`` (the last body's world pose ``(t, tp)``) into ``S[tip:tip+16]``.
    ``T_tip``'s last row is ``(0, 0, 0, 1)`` (a pose, :class:`amgc.model.robot.Robot` checks it):
    its products with those zeros and that one are left out (the general sums' numbers up to the
    sign of a zero); any other last row takes the general sums."""
    if P[n, TIP + 12] == 0.0 and P[n, TIP + 13] == 0.0 and P[n, TIP + 14] == 0.0 and P[n, TIP + 15] == 1.0:
        for r in range(3):
            if r == 0:
                a, b, c, e = t00, t01, t02, tp0
            elif r == 1:
                a, b, c, e = t10, t11, t12, tp1
            else:
                a, b, c, e = t20, t21, t22, tp2
            for k in range(3):
                S[tip + 4 * r + k] = a * P[n, TIP + k] + b * P[n, TIP + 4 + k] + c * P[n, TIP + 8 + k]
            S[tip + 4 * r + 3] = a * P[n, TIP + 3] + b * P[n, TIP + 7] + c * P[n, TIP + 11] + e
        S[tip + 12], S[tip + 13], S[tip + 14], S[tip + 15] = 0.0, 0.0, 0.0, 1.0
    else:
        for r in range(4):
            if r == 0:
                a, b, c, e = t00, t01, t02, tp0
            elif r == 1:
                a, b, c, e = t10, t11, t12, tp1
            elif r == 2:
                a, b, c, e = t20, t21, t22, tp2
            else:
                a, b, c, e = 0.0, 0.0, 0.0, 1.0
            for k in range(4):
                S[tip + 4 * r + k] = (a * P[n, TIP + k] + b * P[n, TIP + 4 + k] + c * P[n, TIP + 8 + k]
                                      + e * P[n, TIP + 12 + k])


# ----------------------------------------------------------------------------- module laws
@helper(**_tick)
def _relative_pose(d00, d01, d02, d10, d11, d12, d20, d21, d22, q0, q1, q2,
                   a00, a01, a02, a10, a11, a12, a20, a21, a22, p0, p1, p2):
    """``e = T_d^{-1} T`` for ``T_d = (R_d, q)``, ``T = (R_a, p)``: ``R_e = R_d^T R_a``, ``p_e = R_d^T p
    - R_d^T q`` (as ``se3.inverse(T_d) @ T``): the nine entries of ``R_e`` row by row, then ``p_e``."""
    return (d00 * a00 + d10 * a10 + d20 * a20, d00 * a01 + d10 * a11 + d20 * a21, d00 * a02 + d10 * a12 + d20 * a22,
            d01 * a00 + d11 * a10 + d21 * a20, d01 * a01 + d11 * a11 + d21 * a21, d01 * a02 + d11 * a12 + d21 * a22,
            d02 * a00 + d12 * a10 + d22 * a20, d02 * a01 + d12 * a11 + d22 * a21, d02 * a02 + d12 * a12 + d22 * a22,
            (d00 * p0 + d10 * p1 + d20 * p2) - (d00 * q0 + d10 * q1 + d20 * q2),
            (d01 * p0 + d11 * p1 + d21 * p2) - (d01 * q0 + d11 * q1 + d21 * q2),
            (d02 * p0 + d12 * p1 + d22 * p2) - (d02 * q0 + d12 * q1 + d22 * q2))


@helper(**_tick)
def _body_required_motion(P, S, n, i, e00, e01, e02, e10, e11, e12, e20, e21, e22, pe0, pe1, pe2,
                          hd0, hd1, hd2, hd3, hd4, hd5, ad0, ad1, ad2, ad3, ad4, ad5,
                          va0, va1, va2, va3, va4, va5):
    """Body ``i``'s configuration error and required twist/acceleration
    (``RigidBodyController.required_motion``) from ``e_i = (T^d_i)^{-1} T_i`` (eq. ``e``,
    :func:`_relative_pose`), the desired twist ``V^d_i = hd`` and acceleration ``A^d_i = ad``
    and the actual twist ``V_i = va``:

    - ``eta_i = log(e_i)^vee`` (eq. ``eq:log_error``)
    - ``V^e_i = Ad_{e^{-1}} V^d_i - V_i`` (eq. ``Ve``)
    - ``V^r_i = Ad_{e^{-1}} V^d_i - Gamma eta_i`` (eq. ``Vri``)
    - ``A^r_i = Ad_{e^{-1}} A^d_i + [V^e_i, Ad_{e^{-1}} V^d_i] - Gamma eta_dot_i`` with
      ``eta_dot = -J_r(eta)^{-1} V^e`` (docs/BENCHMARK.md §2).

    Stores ``eta``, ``V^e``, ``V^r``, ``A^r``, ``eta_dot``; returns ``eta``, ``V^r``, ``A^r``.
    """
    # eta = log(e) = (w, J_l^{SO3}(w)^{-1} p_e) (se3.log)
    w0, w1, w2, dl = _log_so3_jl(e00, e01, e02, e10, e11, e12, e20, e21, e22)
    v0, v1, v2 = _jl_inv_apply(dl, w0, w1, w2, pe0, pe1, pe2)
    # Ad_{e^{-1}} V_d = (R_e^T w_d, R_e^T (v_d - p_e x w_d)), likewise A_d
    h0, h1, h2, h3, h4, h5 = ad_inv_apply(e00, e01, e02, e10, e11, e12, e20, e21, e22, pe0, pe1, pe2,
                                          hd0, hd1, hd2, hd3, hd4, hd5)
    g0, g1, g2, g3, g4, g5 = ad_inv_apply(e00, e01, e02, e10, e11, e12, e20, e21, e22, pe0, pe1, pe2,
                                          ad0, ad1, ad2, ad3, ad4, ad5)
    # V^e = Ad_{e^{-1}} V_d - V
    u0, u1, u2 = h0 - va0, h1 - va1, h2 - va2
    u3, u4, u5 = h3 - va3, h4 - va4, h5 - va5
    # eta_dot = -J_r(eta)^{-1} V^e, J_r(eta)^{-1} = J_l(-eta)^{-1} = [[J, 0], [-J Q J, J]]
    # with J = J_l^{SO3}(-w)^{-1}, Q = Q(-v, -w): eta_dot = (-J u_w, J (Q J u_w - u_v))
    # (J_l^{SO3}(-w)^{-1}'s coefficient is that of J_l^{SO3}(w)^{-1}: d depends on |w| only)
    j0, j1, j2 = _jl_inv_apply(dl, -w0, -w1, -w2, u0, u1, u2)
    q0, q1, q2 = _q_apply(-w0, -w1, -w2, -v0, -v1, -v2, j0, j1, j2)
    k0, k1, k2 = _jl_inv_apply(dl, -w0, -w1, -w2, q0 - u3, q1 - u4, q2 - u5)
    ed0, ed1, ed2, ed3, ed4, ed5 = -j0, -j1, -j2, k0, k1, k2
    # [V^e, Ad_{e^{-1}} V_d]
    b0, b1, b2, b3, b4, b5 = bracket(u0, u1, u2, u3, u4, u5, h0, h1, h2, h3, h4, h5)
    G = _GAM
    r0, r1, r2 = h0 - P[i, G] * w0, h1 - P[i, G + 1] * w1, h2 - P[i, G + 2] * w2
    r3, r4, r5 = h3 - P[i, G + 3] * v0, h4 - P[i, G + 4] * v1, h5 - P[i, G + 5] * v2
    s0 = g0 + b0 - P[i, G] * ed0
    s1 = g1 + b1 - P[i, G + 1] * ed1
    s2 = g2 + b2 - P[i, G + 2] * ed2
    s3 = g3 + b3 - P[i, G + 3] * ed3
    s4 = g4 + b4 - P[i, G + 4] * ed4
    s5 = g5 + b5 - P[i, G + 5] * ed5
    o = 6 * i
    eta, ve, vr, ar, etd = n * _ETA + o, n * _VE + o, n * _VR + o, n * _AR + o, n * _ETAD + o
    S[eta], S[eta + 1], S[eta + 2], S[eta + 3], S[eta + 4], S[eta + 5] = w0, w1, w2, v0, v1, v2
    S[ve], S[ve + 1], S[ve + 2], S[ve + 3], S[ve + 4], S[ve + 5] = u0, u1, u2, u3, u4, u5
    S[vr], S[vr + 1], S[vr + 2], S[vr + 3], S[vr + 4], S[vr + 5] = r0, r1, r2, r3, r4, r5
    S[ar], S[ar + 1], S[ar + 2], S[ar + 3], S[ar + 4], S[ar + 5] = s0, s1, s2, s3, s4, s5
    S[etd], S[etd + 1], S[etd + 2], S[etd + 3], S[etd + 4], S[etd + 5] = ed0, ed1, ed2, ed3, ed4, ed5
    return w0, w1, w2, v0, v1, v2, r0, r1, r2, r3, r4, r5, s0, s1, s2, s3, s4, s5


@helper(**_tick)
def _joint_required_velocity(P, S, n, i, d, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                             pv0, pv1, pv2, pv3, pv4, pv5, pa0, pa1, pa2, pa3, pa4, pa5,
                             vr0, vr1, vr2, vr3, vr4, vr5, ar0, ar1, ar2, ar3, ar4, ar5):
    """Joint ``i``'s required velocity and its exact derivative
    (``JointController.required_joint_velocity``, eq. ``dthetar``, docs/BENCHMARK.md §2):

    ``xi_i dtheta^r_i = V^r_i - X_i V^r_{i-1}`` by least squares, ``dtheta^r = xi^T w / xi^T xi``,
    residual ``w - xi dtheta^r``; ``ddtheta^r = xi^T (A^r_i - X_i A^r_{i-1}
    + [xi dtheta_i, X_i V^r_{i-1}]) / xi^T xi``, with ``V^r_0 = 0``, ``A^r_0 = A_0`` and ``X_i`` of
    the actual joint (``T_local = (R, p)``, joint speed ``d``); the parent's required twist and
    acceleration are ``pv``, ``pa``, the body's ``vr``, ``ar``. Stores ``dtheta^r``,
    ``ddtheta^r`` and the residual; returns ``dtheta^r``, ``ddtheta^r`` and ``|residual|^2``.
    """
    xv0, xv1, xv2, xv3, xv4, xv5 = ad_inv_apply(r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                                                pv0, pv1, pv2, pv3, pv4, pv5)
    xa0, xa1, xa2, xa3, xa4, xa5 = ad_inv_apply(r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
                                                pa0, pa1, pa2, pa3, pa4, pa5)
    w0, w1, w2 = vr0 - xv0, vr1 - xv1, vr2 - xv2
    w3, w4, w5 = vr3 - xv3, vr4 - xv4, vr5 - xv5
    k = P[i, AXIS]
    if k == 0.0 or k == 1.0 or k == 2.0:
        # xi = (e_k, 0), xi^T xi = 1: the general products' numbers up to the sign of a zero
        # (amgc.compiled.dynamics.joint_dot, axis_cross, axis_add)
        dth_r = joint_dot(P, i, w0, w1, w2, w3, w4, w5)
        b0, b1, b2 = axis_cross(k, d, xv0, xv1, xv2)
        b3, b4, b5 = axis_cross(k, d, xv3, xv4, xv5)
        z0, z1, z2 = ar0 - xa0 + b0, ar1 - xa1 + b1, ar2 - xa2 + b2
        ddth_r = joint_dot(P, i, z0, z1, z2, 0.0, 0.0, 0.0)
        e0, e1, e2 = axis_add(k, -dth_r, w0, w1, w2)
        e3, e4, e5 = w3, w4, w5
    else:
        x0, x1, x2 = P[i, XI], P[i, XI + 1], P[i, XI + 2]
        x3, x4, x5 = P[i, XI + 3], P[i, XI + 4], P[i, XI + 5]
        xx = P[i, _XX]
        dth_r = (x0 * w0 + x1 * w1 + x2 * w2 + x3 * w3 + x4 * w4 + x5 * w5) / xx
        b0, b1, b2, b3, b4, b5 = bracket(x0 * d, x1 * d, x2 * d, x3 * d, x4 * d, x5 * d,
                                          xv0, xv1, xv2, xv3, xv4, xv5)
        z0, z1, z2 = ar0 - xa0 + b0, ar1 - xa1 + b1, ar2 - xa2 + b2
        z3, z4, z5 = ar3 - xa3 + b3, ar4 - xa4 + b4, ar5 - xa5 + b5
        ddth_r = (x0 * z0 + x1 * z1 + x2 * z2 + x3 * z3 + x4 * z4 + x5 * z5) / xx
        e0, e1, e2 = w0 - x0 * dth_r, w1 - x1 * dth_r, w2 - x2 * dth_r
        e3, e4, e5 = w3 - x3 * dth_r, w4 - x4 * dth_r, w5 - x5 * dth_r
    S[n * _DTHR + i] = dth_r
    S[n * _DDTHR + i] = ddth_r
    re = n * _RES + 6 * i
    S[re], S[re + 1], S[re + 2], S[re + 3], S[re + 4], S[re + 5] = e0, e1, e2, e3, e4, e5
    return dth_r, ddth_r, e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3 + e4 * e4 + e5 * e5


@helper(**_tick)
def _body_lyapunov(P, S, n, i, u0, u1, u2, u3, u4, u5, w0, w1, w2, v0, v1, v2):
    """``V_i = 1/2 ||V^r_i - V_i||^2_M + 1/2 eta_i^T K_z eta_i`` (``RigidBodyController.lyapunov``,
    eq. ``v_i``) with the module inertia ``M`` (its ten parameters), for ``V^r_i - V_i = u`` and
    ``eta_i = (w, v)``."""
    m, h0, h1, h2, I00, I01, I02, I11, I12, I22 = inertia_params(S, n * _M + 36 * i)
    t0, t1, t2, f0, f1, f2 = params_apply(m, h0, h1, h2, I00, I01, I02, I11, I12, I22, u0, u1, u2, u3, u4, u5)
    ks = u0 * t0 + u1 * t1 + u2 * t2 + u3 * f0 + u4 * f1 + u5 * f2
    k0, k1, k2, k3, k4, k5 = _gain_apply(P, i, _KZ, P[i, _KZS], w0, w1, w2, v0, v1, v2)
    ke = w0 * k0 + w1 * k1 + w2 * k2 + v0 * k3 + v1 * k4 + v2 * k5
    return 0.5 * ks + 0.5 * ke


@helper(**_tick)
def _gain_row(P, i, k, e0, e1, e2, e3, e4, e5):
    """Row ``P[i, k:k + 6]`` of a 6x6 gain (row-major in ``P``) times ``e``."""
    return (P[i, k] * e0 + P[i, k + 1] * e1 + P[i, k + 2] * e2 + P[i, k + 3] * e3 + P[i, k + 4] * e4
            + P[i, k + 5] * e5)


@helper(**_tick)
def _gain_apply(P, i, k, structure, e0, e1, e2, e3, e4, e5):
    """``K e`` for the 6x6 gain ``K`` at ``P[i, k:k + 36]`` (row-major) applied as its
    ``structure`` says (:data:`GAIN_DIAGONAL`: the diagonal, :data:`GAIN_INERTIA`: the ten
    parameters, else every row by :func:`_gain_row`)."""
    if structure == GAIN_DIAGONAL:
        return (P[i, k] * e0, P[i, k + 7] * e1, P[i, k + 14] * e2, P[i, k + 21] * e3, P[i, k + 28] * e4,
                P[i, k + 35] * e5)
    if structure == GAIN_INERTIA:
        return params_apply(P[i, k + 21], P[i, k + 16], P[i, k + 5], P[i, k + 9], P[i, k], P[i, k + 1],
                            P[i, k + 2], P[i, k + 7], P[i, k + 8], P[i, k + 14], e0, e1, e2, e3, e4, e5)
    return (_gain_row(P, i, k, e0, e1, e2, e3, e4, e5), _gain_row(P, i, k + 6, e0, e1, e2, e3, e4, e5),
            _gain_row(P, i, k + 12, e0, e1, e2, e3, e4, e5), _gain_row(P, i, k + 18, e0, e1, e2, e3, e4, e5),
            _gain_row(P, i, k + 24, e0, e1, e2, e3, e4, e5), _gain_row(P, i, k + 30, e0, e1, e2, e3, e4, e5))


@helper(**_tick)
def _body_required_wrench(P, S, n, i, c0, c1, c2, c3, c4, c5):
    """Body ``i``'s required wrench (``RigidBodyController.required_wrench``; eq. ``Fri``, or
    ``Fr_ad`` when the module inertia ``M`` is AMGC's estimate ``M_hat_i``):

    ``F^r_i = M A^r_i - ad_{V_i}^T (M V^r_i) + K_v (V^r_i - V_i) + X_{i+1}^T F^r_{i+1}``, ``M`` on
    its ten parameters; the child's required wrench ``c`` (zero for the last body) is the only
    thing the body hears from another module. Stores and returns ``F^r_i``.
    """
    va = n * (_ACT + _PV) + 6 * i
    vr = n * _VR + 6 * i
    ar = n * _AR + 6 * i
    w0, w1, w2, v0, v1, v2 = S[va], S[va + 1], S[va + 2], S[va + 3], S[va + 4], S[va + 5]
    y0, y1, y2, y3, y4, y5 = S[vr], S[vr + 1], S[vr + 2], S[vr + 3], S[vr + 4], S[vr + 5]
    m, h0, h1, h2, I00, I01, I02, I11, I12, I22 = inertia_params(S, n * _M + 36 * i)
    # (t, f) = M V^r and g = M A^r
    t0, t1, t2, f0, f1, f2 = params_apply(m, h0, h1, h2, I00, I01, I02, I11, I12, I22, y0, y1, y2, y3, y4, y5)
    g0, g1, g2, g3, g4, g5 = params_apply(m, h0, h1, h2, I00, I01, I02, I11, I12, I22,
                                          S[ar], S[ar + 1], S[ar + 2], S[ar + 3], S[ar + 4], S[ar + 5])
    # - ad_V^T (t, f)
    a0, a1, a2, a3, a4, a5 = ad_T(w0, w1, w2, v0, v1, v2, t0, t1, t2, f0, f1, f2)
    # + K_v (V^r - V)
    e0, e1, e2, e3, e4, e5 = y0 - w0, y1 - w1, y2 - w2, y3 - v0, y4 - v1, y5 - v2
    k0, k1, k2, k3, k4, k5 = _gain_apply(P, i, _KV, P[i, _KVS], e0, e1, e2, e3, e4, e5)
    F0, F1, F2 = k0 + (g0 - a0), k1 + (g1 - a1), k2 + (g2 - a2)
    F3, F4, F5 = k3 + (g3 - a3), k4 + (g4 - a4), k5 + (g5 - a5)
    if i + 1 < n:
        # + X_{i+1}^T F^r_{i+1} = (R t + p x (R f), R f), (R, p) = T_local[i+1] (actual)
        tl = n * (_ACT + _PTL) + 16 * (i + 1)
        k0, k1, k2, k3, k4, k5 = ad_inv_T_apply(S[tl], S[tl + 1], S[tl + 2], S[tl + 4], S[tl + 5], S[tl + 6],
                                                S[tl + 8], S[tl + 9], S[tl + 10], S[tl + 3], S[tl + 7], S[tl + 11],
                                                c0, c1, c2, c3, c4, c5)
        F0, F1, F2, F3, F4, F5 = F0 + k0, F1 + k1, F2 + k2, F3 + k3, F4 + k4, F5 + k5
    fo = n * _FR + 6 * i
    S[fo], S[fo + 1], S[fo + 2], S[fo + 3], S[fo + 4], S[fo + 5] = F0, F1, F2, F3, F4, F5
    return F0, F1, F2, F3, F4, F5


@helper(**_tick)
def _joint_torque(P, S, n, i, F0, F1, F2, F3, F4, F5):
    """``tau_i = xi_i^T F^r_i + J^r_i``, ``J^r_i = I_m ddtheta^r + k_a (dtheta^r - dtheta)``
    (``JointController.torque``; eqs. ``tau_i``, ``Jri``)."""
    xf = joint_dot(P, i, F0, F1, F2, F3, F4, F5)
    dth_r = S[n * _DTHR + i]
    J_r = P[i, IM] * S[n * _DDTHR + i] + P[i, _KA] * (dth_r - S[n * (_ACT + _PDQ) + i])
    S[n * _TAU + i] = xf + J_r


@njit(inline="always", **_tick_ir)  # numba-IR inlined: its arrays are the kernel's (no reference counts)
def _mgc_tick(P, S, q, dq, q_d, dq_d, ddq_d):
    """One MGC tick in the order of ``ModularGeometricController.step_reference``
    (:func:`_mgc_sweeps`) after the input checks; one exit, so that numba prunes the reference
    counts of the arrays."""
    n = q.shape[0]
    if (P.shape[0] != n + 1 or P.shape[1] != NP or S.shape[0] != n * _BODY_WIDTH + _TAIL_WIDTH
            or dq.shape[0] != n or q_d.shape[0] != n or dq_d.shape[0] != n or ddq_d.shape[0] != n):
        status = BAD_SHAPE
    elif not (finite(q) and finite(dq) and finite(q_d) and finite(dq_d) and finite(ddq_d)):
        status = NON_FINITE
    else:
        status = _mgc_sweeps(P, S, q, dq, q_d, dq_d, ddq_d)
    # every array's last use after the branches join (dynamics.fd)
    live = P.shape[0] + S.shape[0] + q.shape[0] + dq.shape[0] + q_d.shape[0] + dq_d.shape[0] + ddq_d.shape[0]
    return status if live > 0 else BAD_SHAPE


@helper(**_tick)
def _parent_required(P, S, n, i):
    """The parent's required twist and acceleration for joint ``i``'s module: ``V^r_0 = 0``,
    ``A^r_0 = A_0`` for ``i = 0``, else body ``i - 1``'s, read back from ``S`` where its body
    module stored them (the same numbers; carried in registers across the whole body loop
    they only spill)."""
    if i == 0:
        out = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
               P[n, A0], P[n, A0 + 1], P[n, A0 + 2], P[n, A0 + 3], P[n, A0 + 4], P[n, A0 + 5])
    else:
        vr = n * _VR + 6 * (i - 1)
        ar = n * _AR + 6 * (i - 1)
        out = (S[vr], S[vr + 1], S[vr + 2], S[vr + 3], S[vr + 4], S[vr + 5],
               S[ar], S[ar + 1], S[ar + 2], S[ar + 3], S[ar + 4], S[ar + 5])
    return out


@helper(**_tick)
def _mgc_sweeps(P, S, q, dq, q_d, dq_d, ddq_d):
    """One MGC tick in the order of ``ModularGeometricController.step_reference``, body by body:
    for ``i = 0 .. n-1`` the actual pass (measured state, zero base acceleration, ``ddq = 0``)
    and the desired pass (gravity as base acceleration, ``ddq_d``) of body ``i``, its body module
    (``V^r``, ``A^r``), its joint module (``dtheta^r``, from the parent's ``V^r``, ``A^r``) and its
    diagnostics (``ModularGeometricController._update_diagnostics``: ``|eta_i|``, ``|V^r_i -
    V_i|``, the module Lyapunov functions and their sum, ``|w_i - xi_i dtheta^r_i|``); then the
    required wrenches and torques tip to base. The parent's pose, twist and acceleration of
    both passes and the child's wrench travel in registers, the parent's required twist and
    acceleration are read back from ``S`` (:func:`_parent_required`)."""
    n = q.shape[0]
    for k in range(n):
        S[n * (_ACT + _PQ) + k] = q[k]
        S[n * (_ACT + _PDQ) + k] = dq[k]
        S[n * (_ACT + _PDDQ) + k] = 0.0
        S[n * (_DES + _PQ) + k] = q_d[k]
        S[n * (_DES + _PDQ) + k] = dq_d[k]
        S[n * (_DES + _PDDQ) + k] = ddq_d[k]
    # the parents of body 0: identity poses, zero twists, the base accelerations (0 and A_0)
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    ap0 = ap1 = ap2 = 0.0
    av0 = av1 = av2 = av3 = av4 = av5 = 0.0
    aa0, aa1, aa2 = P[n, Z6], P[n, Z6 + 1], P[n, Z6 + 2]
    aa3, aa4, aa5 = P[n, Z6 + 3], P[n, Z6 + 4], P[n, Z6 + 5]
    d00, d01, d02, d10, d11, d12, d20, d21, d22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    dp0 = dp1 = dp2 = 0.0
    dv0 = dv1 = dv2 = dv3 = dv4 = dv5 = 0.0
    da0, da1, da2 = P[n, A0], P[n, A0 + 1], P[n, A0 + 2]
    da3, da4, da5 = P[n, A0 + 3], P[n, A0 + 4], P[n, A0 + 5]
    tot_b = 0.0
    tot_j = 0.0
    for i in range(n):
        # 1-2. actual and desired pass of body i
        (r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
         a00, a01, a02, a10, a11, a12, a20, a21, a22, ap0, ap1, ap2,
         av0, av1, av2, av3, av4, av5, aa0, aa1, aa2, aa3, aa4, aa5) = _pass_body(
            P, S, n, n * _ACT, i, False, q[i], dq[i], 0.0, a00, a01, a02, a10, a11, a12, a20, a21, a22, ap0, ap1, ap2,
            av0, av1, av2, av3, av4, av5, aa0, aa1, aa2, aa3, aa4, aa5)
        (_, _, _, _, _, _, _, _, _, _, _, _,
         d00, d01, d02, d10, d11, d12, d20, d21, d22, dp0, dp1, dp2,
         dv0, dv1, dv2, dv3, dv4, dv5, da0, da1, da2, da3, da4, da5) = _pass_body(
            P, S, n, n * _DES, i, True, q_d[i], dq_d[i], ddq_d[i], d00, d01, d02, d10, d11, d12, d20, d21, d22,
            dp0, dp1, dp2, dv0, dv1, dv2, dv3, dv4, dv5, da0, da1, da2, da3, da4, da5)
        # 3. body module: e = T_d^{-1} T (eq. e), required twist and acceleration
        e00, e01, e02, e10, e11, e12, e20, e21, e22, pe0, pe1, pe2 = _relative_pose(
            d00, d01, d02, d10, d11, d12, d20, d21, d22, dp0, dp1, dp2,
            a00, a01, a02, a10, a11, a12, a20, a21, a22, ap0, ap1, ap2)
        (w0, w1, w2, v0, v1, v2, vr0, vr1, vr2, vr3, vr4, vr5, ar0, ar1, ar2, ar3, ar4, ar5) = _body_required_motion(
            P, S, n, i, e00, e01, e02, e10, e11, e12, e20, e21, e22, pe0, pe1, pe2,
            dv0, dv1, dv2, dv3, dv4, dv5, da0, da1, da2, da3, da4, da5, av0, av1, av2, av3, av4, av5)
        # 4. joint module: required joint velocity from the adjacent required twists
        pv0, pv1, pv2, pv3, pv4, pv5, pa0, pa1, pa2, pa3, pa4, pa5 = _parent_required(P, S, n, i)
        dth_r, _, res2 = _joint_required_velocity(
            P, S, n, i, dq[i], r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2,
            pv0, pv1, pv2, pv3, pv4, pv5, pa0, pa1, pa2, pa3, pa4, pa5,
            vr0, vr1, vr2, vr3, vr4, vr5, ar0, ar1, ar2, ar3, ar4, ar5)
        # diagnostics of body i and joint i
        u0, u1, u2, u3, u4, u5 = vr0 - av0, vr1 - av1, vr2 - av2, vr3 - av3, vr4 - av4, vr5 - av5
        lb = _body_lyapunov(P, S, n, i, u0, u1, u2, u3, u4, u5, w0, w1, w2, v0, v1, v2)
        ej = dth_r - dq[i]
        lj = 0.5 * P[i, IM] * ej * ej  # JointController.lyapunov (eq. Va)
        S[n * _D_ETA + i] = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2 + v0 * v0 + v1 * v1 + v2 * v2)
        S[n * _D_TWE + i] = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2 + u3 * u3 + u4 * u4 + u5 * u5)
        S[n * _D_LYB + i] = lb
        S[n * _D_LYJ + i] = lj
        S[n * _D_RES + i] = math.sqrt(res2)
        tot_b += lb
        tot_j += lj
    S[n * _BODY_WIDTH + _T_LYT] = tot_b + tot_j
    _tip_pose(P, S, n, n * _BODY_WIDTH + _T_ATIP, a00, a01, a02, a10, a11, a12, a20, a21, a22, ap0, ap1, ap2)
    _tip_pose(P, S, n, n * _BODY_WIDTH + _T_DTIP, d00, d01, d02, d10, d11, d12, d20, d21, d22, dp0, dp1, dp2)
    # 5-6. required wrenches and joint torques, tip to base
    c0 = c1 = c2 = c3 = c4 = c5 = 0.0
    for i in range(n - 1, -1, -1):
        c0, c1, c2, c3, c4, c5 = _body_required_wrench(P, S, n, i, c0, c1, c2, c3, c4, c5)
        _joint_torque(P, S, n, i, c0, c1, c2, c3, c4, c5)
    # the joint vectors' last use: numba releases every array of the tick together and prunes
    # their reference counts (dynamics.fd)
    live = q.shape[0] + dq.shape[0] + q_d.shape[0] + dq_d.shape[0] + ddq_d.shape[0]
    return OK if live > 0 else BAD_SHAPE


# ----------------------------------------------------------------------------- adaptation
# AMGC's step of eq. ``M_adapt`` on the pseudo-inertia algebra shared with Lee-Kwon-Park
# (amgc.compiled.inertia); 4x4 matrices are views of ``S`` (``L_hat``, ``L_new``, the scratch
# block ``work4``) and of ``P`` (``L0``, ``L_true``). ``amgc_step_kernel`` is compiled without
# numba's runtime (``_nrt=False``, as ``mgc_step_kernel``: no meminfo per array argument at
# dispatch), and numba refuses a function without the runtime that returns an array it was not
# given, so the views are made by :func:`amgc.compiled.core.view`, an intrinsic expanded in place
# (no function boundary): a C-ordered view of the buffer's data without a meminfo. The
# scratch views ``W`` are made once per tick (:func:`_work4`: a tuple of views, which numba
# accepts) and handed to every helper.
@helper(**_helper)
def _work4(S, n):
    """The scratch of the adaptation in ``S``'s ``work4`` block: ``S4`` (4, 4, 4), ``G``,
    ``Git``, ``D``, ``A`` (4, 4), ``mu`` and ``nu`` (4,)."""
    o = n * _BODY_WIDTH + _T_W4
    return (view(S, o, (4, 4, 4)), view(S, o + 64, (4, 4)), view(S, o + 80, (4, 4)), view(S, o + 96, (4, 4)),
            view(S, o + 112, (4, 4)), view(S, o + 128, (4,)), view(S, o + 132, (4,)))


@helper(**_helper)
def _extremal(A, sign, S, o, U, w, quotient):
    """The smallest (``sign = 1``) or largest (``-1``) eigenvalue of the symmetric ``A``, warm
    started from the eigenvector at ``S[o:o+4]`` (:func:`~amgc.compiled.linalg.extremal_eig4_from`,
    certified, first from that vector's own Rayleigh quotient, ``quotient`` when the caller has
    computed it, else NaN: ``L_hat`` moves little per tick);
    without a certificate (first tick, a crossing of eigenvalues) the cyclic Jacobi solver
    :func:`~amgc.compiled.linalg.eigh4` (``U``, ``w``: scratch) decides and seeds the vector."""
    v, certified = extremal_eig4_from(A, sign, S, o, True, quotient)
    if not certified:
        eigh4(A, w, U, True)
        v = seed_extremal(w, U, sign, S, o)
    return v


@helper(**_helper)
def _whitened_extremes(Z, S, o, U, w):
    """``(z_lo, z_hi)``: ``z_lo <= z_min`` and ``z_hi = z_max`` of the whitened ``Z`` when the
    largest eigenvalue decides the margin (``z_min >= 1 / z_max``, certified by one ``L D L^T`` of
    ``Z - I / z_max``: then ``max_j |log z_j| = log z_max`` and ``z_lo = 1 / z_max``), or
    ``z_lo = z_min`` and ``z_hi >= z_max`` the other way round; both extremes (:func:`_extremal`)
    when neither is certified. Which one to try first: the Rayleigh quotients of the warm vectors
    ``S[o:o+4]`` (smallest) and ``S[o+4:o+8]`` (largest). The margin of :func:`_margin` is the same
    either way; the bounds serve :func:`_inside_by_weyl`."""
    a00, a11, a22, a33 = Z[0, 0], Z[1, 1], Z[2, 2], Z[3, 3]
    a01, a02, a03, a12, a13, a23 = Z[0, 1], Z[0, 2], Z[0, 3], Z[1, 2], Z[1, 3], Z[2, 3]
    lo = rayleigh4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, S[o], S[o + 1], S[o + 2], S[o + 3])
    hi = rayleigh4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, S[o + 4], S[o + 5], S[o + 6], S[o + 7])
    if lo * hi >= 1.0:  # also False for NaN: both
        z3 = _extremal(Z, -1.0, S, o + 4, U, w, hi)
        z0 = (1.0 + _EXTREME_SLACK) / z3
        if not (z3 > 0.0 and pd_shifted4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, z0)):
            z0 = _extremal(Z, 1.0, S, o, U, w, lo)
    else:
        z0 = _extremal(Z, 1.0, S, o, U, w, lo)
        z3 = (1.0 - _EXTREME_SLACK) / z0
        if not (z0 > 0.0 and pd_shifted4(-a00, -a11, -a22, -a33, -a01, -a02, -a03, -a12, -a13, -a23, -z3)):
            z3 = _extremal(Z, -1.0, S, o + 4, U, w, hi)
    return z0, z3  # one exit (numba then pairs the reference counts of the arrays)


@helper(**_helper)
def _diagnose(P, S, n, i, W, log_c, true_now):
    """Body ``i``'s part of ``AMGC._adapt_diagnostics`` on the current ``L_hat_i``: ``|L_hat|_F``,
    ``lambda_min(L_hat)``, the margin to the bound (:func:`_margin` of the extreme eigenvalues
    ``z_min``, ``z_max`` of the whitened ``Z = G0^{-1} L_hat G0^{-T}``; the three extremal
    eigenvalues warm started from the previous tick's eigenvectors in ``S``'s ``eig_vectors``
    block: ``lambda_min`` by one inverse-iteration step with the Cholesky factor ``G`` of
    ``L_hat``, :func:`~amgc.compiled.linalg.min_eig_factored`, the others and any uncertified one
    by :func:`_extremal`), no projection yet (``projection_distance`` and
    ``projection_active`` 0) and, with the true ``L_i`` attached and ``true_now`` (:func:`true_due`: this
    tick evaluates them; else they keep their values), the Bregman divergence
    ``d_h = gamma sum_j (lambda_j - 1 - log lambda_j)`` (eqs. ``Bregman``, ``d_h lam``),
    ``d_R = sqrt(sum_j log^2 lambda_j)`` (eq. ``d_R lam``) and ``lambda_max`` (eq.
    ``eq:lambda_max_final``) over the eigenvalues ``lambda_j`` of ``L_hat^{-1} L``
    (as :func:`~amgc.compiled.inertia.relative_eigvals`, with ``G``). ``G`` and ``G^{-T}`` are
    left in ``W``'s ``G``, ``Git`` for the step.

    Returns ``(ok, z_min, z_max, factored)``: ``ok = False`` when the reference must decide (not
    finite, or, with the true ``L_i``, ``lambda_min > 0`` but the Cholesky factorisation fails);
    ``factored`` when ``G``, ``Git`` hold ``L_hat``'s factor."""
    lh = n * _LH + 16 * i
    ss = 0.0
    for k in range(16):
        x = S[lh + k]
        ss += x * x
    ok = False
    factored = False
    z0 = z3 = 0.0
    if math.isfinite(ss):
        S4, G, Git, D, A, mu, nu = W
        L = view(S, lh, (4, 4))
        for r in range(4):
            for c in range(4):
                A[r, c] = 0.5 * (L[r, c] + L[c, r])
        # L_hat's Cholesky factor (the exponential step's too; first, so that the whitened extremes,
        # which do not need it, overlap its chain of square roots and divisions): lambda_min by one
        # inverse-iteration step with it, certified; else (not SPD, no warm vector yet) the general route
        factored = cholesky4(L, G, Git)
        Z = S4[3]  # (not D: the tick computes the rate before the diagnostics)
        _whitened(P, i, L, Z, G)
        ov = n * _EIGV + 16 * i
        U = S4[0]
        z0, z3 = _whitened_extremes(Z, S, ov + 4, U, mu)
        l0 = math.nan
        certified = False
        if factored:
            l0, certified = min_eig_factored(A, Git, S, ov)
        if not certified:
            l0 = _extremal(A, 1.0, S, ov, U, mu, math.nan)
        # not finite: overflow in the rotations, let the reference decide
        ok = math.isfinite(l0 + z0 + z3)
        if ok:
            S[n * _D_LN + i] = math.sqrt(ss)
            S[n * _D_LMIN + i] = l0
            S[n * _D_MARGIN + i] = _margin(log_c, z0, z3)
            S[n * _D_PROJ + i] = 0.0
            S[n * _D_PACT + i] = 0.0
            if true_now:
                if not l0 > 0.0:
                    S[n * _D_BREG + i] = math.inf
                    S[n * _D_DR + i] = math.inf
                    S[n * _D_LMAX + i] = math.inf
                elif factored:
                    Lt = view(P, i * P.shape[1] + _LT, (4, 4))
                    R = S4[1]
                    # G^{-1} sym(L) G^{-T}: the eigenvalues of L_hat^{-1} L (relative_eigvals)
                    congruence_upper(Git, Lt, R)
                    eigh4(R, mu, U, False)
                    d_h, d_R, l_max = relative_summary(P[n, _GAMMA], mu)
                    # exactly 0.0 when L_hat = L (as bregman_logdet)
                    S[n * _D_BREG + i] = 0.0 if same4(Lt, L) else d_h
                    S[n * _D_DR + i] = d_R
                    S[n * _D_LMAX + i] = l_max
                else:
                    ok = False
    if not ok:
        z0 = z3 = 0.0
    return ok, z0, z3, factored  # one exit (numba then pairs the reference counts of the arrays)


@helper(**_helper)
def true_due(P, S, n):
    """Whether this tick evaluates the distance diagnostics against the true model (attached, and
    the ``true_countdown`` at 0: every ``P[n, _TRUE_EVERY]``-th tick; in between they hold their
    values)."""
    return P[n, _HAS_TRUE] != 0.0 and S[n * _BODY_WIDTH + _T_TCD] <= 0.0


@helper(**_helper)
def count_tick(P, S, n):
    """Advance the ``true_countdown`` by one tick (back to ``P[n, _TRUE_EVERY] - 1`` after a tick
    that evaluated the distances)."""
    o = n * _BODY_WIDTH + _T_TCD
    S[o] = P[n, _TRUE_EVERY] - 1.0 if S[o] <= 0.0 else S[o] - 1.0


@helper(**_helper)
def _adapt_diagnostics_w(P, S, n, i, W):
    """:func:`_diagnose`'s ``ok`` (the port tick's diagnostics)."""
    return _diagnose(P, S, n, i, W, math.log(P[n, _BOUND]), true_due(P, S, n))[0]


@helper(**_helper)
def _adapt_rate(P, S, n, i, W):
    """Body ``i``'s rate of eq. ``M_adapt`` into ``W``'s ``D``:
    ``D = L_hat Lcal_hat L_hat / gamma - sigma (L_hat - L0)``
    (:func:`~amgc.compiled.inertia.rate_from_entries` of the ten entries of ``Lcal_hat``,
    :func:`~amgc.compiled.inertia.lcal_entries`). It needs neither the diagnostics nor the
    Cholesky factor: the tick computes it first, so that the CPU overlaps it with the
    factorisation's chain of square roots and divisions."""
    lc = lcal_entries(S, n * (_ACT + _PV) + 6 * i, S, n * _VR + 6 * i, S, n * _AR + 6 * i)
    rate_from_entries(view(S, n * _LH + 16 * i, (4, 4)), lc, view(P, i * P.shape[1] + _L0, (4, 4)), P[n, _GAMMA],
                      P[n, _SIGMA], W[3])


@helper(**_helper)
def _adapt_body(P, S, n, i, W, factored, cap):
    """Body ``i``'s step of eq. ``M_adapt`` (``AMGC._adapt``), the new estimate into the
    ``L_new`` block (committed by :func:`_commit_estimate` once every body succeeded), from the
    rate ``D`` in ``W`` (:func:`_adapt_rate`): ``"exp"``:
    ``L_new = Exp_{L_hat}(dt D)`` by :func:`~amgc.compiled.inertia.spd_exp_step` with the
    Cholesky factor ``L_hat = G G^T`` (already in ``W`` when ``factored``: the diagnostics
    computed it) and its series while ``|X|_F <= cap`` (:data:`TAYLOR_MAX_NORM`; law="bounded"
    (#12): at most ``2 log c``, no step longer than the bound's diameter: the reference takes
    it), or
    ``"euler"``: ``L_new = L_hat + dt sym(D)``. ``False``: the reference must take this step
    (Cholesky failure, a large or non-finite step)."""
    lh = n * _LH + 16 * i
    L = view(S, lh, (4, 4))
    L_new = view(S, n * _LN + 16 * i, (4, 4))
    S4, G, Git, D, A, mu, nu = W
    dt = P[n, _DT]
    if P[n, _EULER] != 0.0:
        for r in range(4):
            for c in range(4):
                L_new[r, c] = L[r, c] + dt * (0.5 * (D[r, c] + D[c, r]))
        ok = True
    else:
        ok = ((factored or cholesky4(L, G, Git))
              and spd_exp_step(G, Git, D, dt, cap, False, S4, mu, L_new) == EXP_OK)
    return ok  # one exit (numba then pairs the reference counts of the arrays)


@helper(**_helper)
def _commit_estimate(S, n, i):
    """``L_hat_i <- L_new`` and ``M_hat_i = f^{-1}(L_hat_i)``
    (:func:`~amgc.compiled.inertia.spatial_store`; paper §4)."""
    lh = n * _LH + 16 * i
    ln = n * _LN + 16 * i
    for k in range(16):
        S[lh + k] = S[ln + k]
    spatial_store(view(S, lh, (4, 4)), S, n * _M + 36 * i)


#: Relative slack of the one-sided certificates of :func:`_whitened_extremes` (far above the
#: backward error of the 4x4 ``L D L^T`` of the well-conditioned ``Z``, a few eps).
_EXTREME_SLACK = 1e-12


# ----------------------------------------------------------------------------- bounded law (#12)
# The bound B_c(L0) = {L0/c <= L <= c L0} of amgc.lie.inertia_bounds: the margin of the current
# estimates (diagnostics) and the projection of the new ones (law="bounded"), in whitened
# coordinates Z = G0^{-1} L G0^{-T} with the Cholesky factor L0 = G0 G0^T (in P: set_nominal).
@helper(**_helper)
def _whitened(P, i, L, Z, T):
    """``Z = G0^{-1} sym(L) G0^{-T}`` (exactly symmetric: :func:`~amgc.compiled.inertia.congruence_upper`,
    ``G0^{-T}`` is upper triangular) for the 4x4 ``L`` and body ``i``'s factor ``G0`` (``T``: unused)."""
    congruence_upper(view(P, i * P.shape[1] + _G0IT, (4, 4)), L, Z)


@helper(**_helper)
def _margin(log_c, z0, z3):
    """``log c - max_j |log z_j|`` for the extreme eigenvalues ``z0 <= z3`` of the whitened
    ``L_hat`` (``inertia_bounds.bound_margin``), with one logarithm (``|log z| = log max(z, 1/z)``);
    ``-inf`` unless ``z0 > 0``."""
    if not z0 > 0.0:
        return -math.inf
    return log_c - math.log(max(z3, 1.0 / z0))


@helper(**_helper)
def _inside_by_weyl(P, S, n, i, z0, z3, T):
    """Whether ``L_new_i`` is certified inside ``B_c(L0)`` (with the tolerance of
    ``inertia_bounds``) from bounds ``z0 <= z_min``, ``z3 >= z_max`` of the whitened ``L_hat_i``
    (:func:`_diagnose`, this tick): ``Z(L_new) = Z(L_hat) + dZ``, ``dZ = G0^{-1} (L_new - L_hat)
    G0^{-T}``, so by Weyl's inequality its eigenvalues lie within ``|dZ|_2`` of ``[z0, z3]``.
    First the cheap bound ``|dZ|_2 <= |G0^{-1}|_F^2 |dL|_F``, then ``|dZ|_F`` itself (``T``: 4x4
    scratch). The margin ``1e-12 (4 z3 + z0)`` covers the round-off of both whitenings and the
    certificates of ``z0``, ``z3``."""
    lh = n * _LH + 16 * i
    ln = n * _LN + 16 * i
    c = P[n, _BOUND]
    lo = (1.0 - INSIDE_RTOL) / c + 1e-12 * (4.0 * abs(z3) + abs(z0))
    hi = (1.0 + INSIDE_RTOL) * c - 1e-12 * (4.0 * abs(z3) + abs(z0))
    Gi = view(P, i * P.shape[1] + _G0IT, (4, 4))  # G0^{-T}
    d2 = 0.0
    g2 = 0.0
    for r in range(4):
        for q in range(4):
            v = S[ln + 4 * r + q] - S[lh + 4 * r + q]
            T[r, q] = v
            d2 += v * v
            g2 += Gi[r, q] * Gi[r, q]
    f = g2 * math.sqrt(d2)
    inside = z0 - f >= lo and z3 + f <= hi
    if not inside:
        f2 = 0.0  # dZ = Gi^T dL Gi on scalars, column by column
        for q in range(4):
            g0, g1, g2, g3 = Gi[0, q], Gi[1, q], Gi[2, q], Gi[3, q]
            m0 = T[0, 0] * g0 + T[0, 1] * g1 + T[0, 2] * g2 + T[0, 3] * g3
            m1 = T[1, 0] * g0 + T[1, 1] * g1 + T[1, 2] * g2 + T[1, 3] * g3
            m2 = T[2, 0] * g0 + T[2, 1] * g1 + T[2, 2] * g2 + T[2, 3] * g3
            m3 = T[3, 0] * g0 + T[3, 1] * g1 + T[3, 2] * g2 + T[3, 3] * g3
            for r in range(4):
                v = Gi[0, r] * m0 + Gi[1, r] * m1 + Gi[2, r] * m2 + Gi[3, r] * m3
                f2 += v * v
        f = math.sqrt(f2)
        inside = z0 - f >= lo and z3 + f <= hi
    return inside  # one exit (numba then pairs the reference counts of the arrays)


@helper(**_helper)
def _project_body(P, S, n, i, W):
    """``L_new_i <- P(L_new_i)``: clip the eigenvalues of ``Z`` to ``[1/c, c]``
    (``inertia_bounds.project`` for ``"exp"``, ``project_euclidean`` for ``"euler"``); the
    distance moved into the ``projection_distance`` block (the common case, inside, is
    certified before by :func:`_inside_by_weyl`). ``False``: non-finite numbers."""
    ln = n * _LN + 16 * i
    c = P[n, _BOUND]
    S4, G, Git, D, A, mu, nu = W
    _whitened(P, i, view(S, ln, (4, 4)), A, D)
    lo, hi = 1.0 / c, c
    # near the bound: certified by two 4x4 Cholesky factorisations of shifted Z
    # (margin 1e-12 tr Z beyond the tolerance, far above their round-off), no eigensolver
    slack = 1e-12 * abs(A[0, 0] + A[1, 1] + A[2, 2] + A[3, 3])
    ok = True
    if not (shifted_pd4(A, 1.0, -((1.0 - INSIDE_RTOL) * lo + slack))
            and shifted_pd4(A, -1.0, (1.0 + INSIDE_RTOL) * hi - slack)):
        U = S4[0]
        eigh4(A, mu, U, True)
        z0 = min(min(mu[0], mu[1]), min(mu[2], mu[3]))
        z3 = max(max(mu[0], mu[1]), max(mu[2], mu[3]))
        euler = P[n, _EULER] != 0.0
        if not math.isfinite(z0 + z3):
            ok = False
        elif z0 >= (1.0 - INSIDE_RTOL) * lo and z3 <= (1.0 + INSIDE_RTOL) * hi:
            pass  # inside after all
        elif not (euler or z0 > 0.0):
            ok = False  # an exp step is SPD: let the reference decide
        else:
            dist = 0.0
            for k in range(4):
                wc = min(max(mu[k], lo), hi)
                dist += (mu[k] - wc) ** 2 if euler else math.log(mu[k] / wc) ** 2
                for r in range(4):
                    U[r, k] *= math.sqrt(wc)
            # C = G0 U sqrt(clip(w)), P(L) = C C^T
            C = S4[1]
            mm4(view(P, i * P.shape[1] + _G0, (4, 4)), U, C)
            L_new = view(S, ln, (4, 4))
            for r in range(4):
                for q in range(4):
                    L_new[r, q] = C[r, 0] * C[q, 0] + C[r, 1] * C[q, 1] + C[r, 2] * C[q, 2] + C[r, 3] * C[q, 3]
            S[n * _D_PROJ + i] = math.sqrt(dist)  # d_R moved ("exp"), |.|_0 moved ("euler")
            S[n * _D_PACT + i] = 1.0
    return ok  # one exit (numba then pairs the reference counts of the arrays)


@helper(**_helper)
def _adapt_diagnostics_body(P, S, n, i):
    """:func:`_adapt_diagnostics_w` with its own scratch views (for AMGC's port tick)."""
    return _adapt_diagnostics_w(P, S, n, i, _work4(S, n))


# ----------------------------------------------------------------------------- kernels
@helper(**_helper)
def _done(S, n):
    """The status of a completed tick: ``OK``, or :data:`TORQUE_NOT_FINITE` when a torque is
    NaN or infinite."""
    status = OK
    for i in range(n):
        if not math.isfinite(S[n * _TAU + i]):
            status = TORQUE_NOT_FINITE
    return status


@kernel(TICK, **KERNEL_NP, _nrt=False)
def mgc_step_kernel(P, S, q, dq, q_d, dq_d, ddq_d):
    """One MGC tick (``ModularGeometricController.step_reference``): actual pass, desired
    pass with gravity as base acceleration, body modules (``V^r``, ``A^r``), joint modules
    (``dtheta^r``), required wrenches tip to base, torques (``S``'s ``tau`` block), diagnostics."""
    status = _mgc_tick(P, S, q, dq, q_d, dq_d, ddq_d)
    return _done(S, q.shape[0]) if status == OK else status


@helper(**_helper)
def _hold_if_saturated(P, S, n):
    """#11, AMGC's anti-windup (``AMGC._saturation_gate``): ``True`` when a commanded torque
    ``tau_i`` exceeds its effort limit ``P[i, _TLIM] > 0`` (0: no limit), i.e. the actuators
    will not apply this tick's torque; the tick then keeps ``L_hat`` (its diagnostics, margin
    included and no projection, are those of :func:`_adapt_diagnostics_w`, as in the reference)."""
    hold = False
    for i in range(n):
        lim = P[i, _TLIM]
        if lim > 0.0 and abs(S[n * _TAU + i]) > lim:
            hold = True
    return hold


@kernel(TICK, **KERNEL_NP, _nrt=False)
def amgc_step_kernel(P, S, q, dq, q_d, dq_d, ddq_d):
    """One AMGC tick (``AdaptiveModularGeometricController.step_reference``): the MGC tick with
    the module inertias ``M = M_hat`` (eq. ``Fr_ad``), then body by body the adaptation
    diagnostics on the current estimate (:func:`_diagnose`), its step of eq. ``M_adapt``
    (:func:`_adapt_body`, sharing the diagnostics' Cholesky factor of ``L_hat``) and, for
    law="bounded", the projection (:func:`_project_body`, certified inside from the
    diagnostics' eigenvalues). The new estimates are committed only when every body's step
    succeeded; else ``ADAPT_FALLBACK`` (``L_hat``, ``M_hat`` untouched; also when a torque is
    not finite: the adaptation then refuses the non-finite step). :data:`TORQUE_NOT_FINITE`
    when the tick completed with one."""
    status = _mgc_tick(P, S, q, dq, q_d, dq_d, ddq_d)
    n = q.shape[0]
    if status == OK:
        status = _adapt_tick(P, S, n)
    # every array's last use after the branches join (numba then pairs their reference counts)
    live = P.shape[0] + S.shape[0] + n + dq.shape[0] + q_d.shape[0] + dq_d.shape[0] + ddq_d.shape[0]
    return status if live > 0 else BAD_SHAPE


@helper(**_helper)
def _adapt_tick(P, S, n):
    """:func:`amgc_step_kernel` after the MGC tick: the adaptation of every body and the
    commit of the new estimates; the tick's status (one exit: numba then pairs the reference
    counts of ``P``, ``S``)."""
    W = _work4(S, n)
    hold = _hold_if_saturated(P, S, n)  # #11 anti-windup: hold the estimates on a saturated tick
    project = P[n, _PROJECT] != 0.0
    log_c = math.log(P[n, _BOUND])
    cap = min(TAYLOR_MAX_NORM, 2.0 * log_c) if project else TAYLOR_MAX_NORM
    true_now = true_due(P, S, n)
    breg = 0.0
    ok = True
    for i in range(n):
        if not hold:
            _adapt_rate(P, S, n, i, W)
        ok, z0, z3, factored = _diagnose(P, S, n, i, W, log_c, true_now)
        if not ok:
            break
        breg += S[n * _D_BREG + i]
        if hold:
            continue
        ok = _adapt_body(P, S, n, i, W, factored, cap) and not (
            project and not (_inside_by_weyl(P, S, n, i, z0, z3, W[4]) or _project_body(P, S, n, i, W)))
        if not ok:
            break
    status = ADAPT_FALLBACK
    if ok:
        if P[n, _HAS_TRUE] != 0.0:
            S[n * _BODY_WIDTH + _T_LYA] = S[n * _BODY_WIDTH + _T_LYT] + breg
        count_tick(P, S, n)
        if not hold:
            for i in range(n):
                _commit_estimate(S, n, i)
        status = _done(S, n)
    return status


@kernel(_i8(_v, _min), **KERNEL, _nrt=False)
def power_flow_kernel(S, F):
    """Virtual power flows (``observe_plant_wrench``, eq. ``eq:vpf``):
    ``p_i = <F^r_i - F_i, V^r_i - V_i>`` and ``sum_i <F^r_i - F_i, w_i - xi_i dtheta^r_i>``
    for the plant's joint wrenches ``F`` (n, 6)."""
    n = F.shape[0]
    if F.shape[1] != 6 or S.shape[0] != n * _BODY_WIDTH + _TAIL_WIDTH:
        return BAD_SHAPE
    res = 0.0
    for i in range(n):
        fo = n * _FR + 6 * i
        vr = n * _VR + 6 * i
        va = n * (_ACT + _PV) + 6 * i
        ro = n * _RES + 6 * i
        p = 0.0
        for k in range(6):
            d = S[fo + k] - F[i, k]
            p += d * (S[vr + k] - S[va + k])
            res += d * S[ro + k]
        S[n * _D_PF + i] = p
    S[n * _BODY_WIDTH + _T_PRES] = res
    return OK


#: Body ``i``'s adaptation diagnostics (bound margin included), called from Python by AMGC's port
#: tick (:meth:`amgc.control.amgc.AdaptiveModularGeometricController._after_port_tick`).
adapt_diagnostics_body = _adapt_diagnostics_body
