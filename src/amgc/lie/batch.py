"""Batched SE(3) maps: the functions of :mod:`amgc.lie.so3` / :mod:`amgc.lie.se3` vectorised
over a leading axis of N samples (reference sampling evaluates them on whole trajectories),
with the SAME branches and thresholds (:data:`amgc.lie.so3.SMALL_ANGLE`,
:data:`amgc.lie.so3.NEAR_PI`); rows in a branch without a vectorised form go to the
single-sample function.
"""

from __future__ import annotations

import numpy as np

from amgc.lie import se3
from amgc.lie.so3 import NEAR_PI, SMALL_ANGLE

#: ``max |eta_k|`` below which :func:`right_jacobian_inv_apply` uses the series
#: ``xi + [eta, xi]/2 + [eta, [eta, xi]]/12``: the first neglected term is
#: ``-[eta, [eta, [eta, [eta, xi]]]]/720``, below ``1e-15 |xi|`` here (rounding).
JR_SERIES_MAX = 1e-3


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product along the last axis (broadcasting), without ``np.cross``'s overhead."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def bracket(V: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Lie bracket ``[V, W] = (w1 x w2, w1 x v2 - w2 x v1)`` along the last axis (..., 6)
    (:func:`amgc.lie.se3.bracket`)."""
    w1, v1, w2, v2 = V[..., :3], V[..., 3:], W[..., :3], W[..., 3:]
    return np.concatenate([cross(w1, w2), cross(w1, v2) - cross(w2, v1)], axis=-1)


def make_poses(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Poses (..., 4, 4) from rotations (..., 3, 3) and positions (..., 3)."""
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def log_se3(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """SE(3) logarithm (N, 6) of poses ``(R, p)`` (N, 3, 3), (N, 3): :func:`amgc.lie.se3.log`
    row by row. ``w = log_so3(R)`` (:func:`amgc.lie.so3.log_so3`: the series below
    ``SMALL_ANGLE``, ``theta = atan2(|s|, cos)`` elsewhere; rows within ``NEAR_PI`` of pi go
    to :func:`se3.log`), ``v = J_l^{-1}(w) p = p - w x p / 2 + d w x (w x p)``
    (:func:`amgc.lie.so3.left_jacobian_inv_so3`, its series below ``SMALL_ANGLE``)."""
    s = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=-1)
    c = np.clip(0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0), -1.0, 1.0)
    th_acos = np.arccos(c)
    small = th_acos < SMALL_ANGLE
    sn = np.sqrt(np.einsum("ni,ni->n", s, s))
    safe_sn = np.where(small | (sn == 0.0), 1.0, sn)
    ratio = np.where(small, 1.0 + th_acos * th_acos / 6.0, np.arctan2(sn, c) / safe_sn)
    w = ratio[:, None] * s
    th = np.sqrt(np.einsum("ni,ni->n", w, w))
    t2 = th * th
    tiny = th < SMALL_ANGLE
    safe_th = np.where(tiny, 1.0, th)
    d = np.where(tiny, 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0,
                 1.0 / (safe_th * safe_th) - 0.5 / (safe_th * np.tan(0.5 * safe_th)))
    wxp = cross(w, p)
    v = p - 0.5 * wxp + d[:, None] * cross(w, wxp)
    out = np.concatenate([w, v], axis=-1)
    for k in np.flatnonzero(~small & (np.pi - th_acos <= NEAR_PI)):
        out[k] = se3.log(make_poses(R[k], p[k]))
    return out


def right_jacobian_inv_apply(eta: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """``J_r^{-1}(eta) xi`` (N, 6): the series ``xi + [eta, xi]/2 + [eta, [eta, xi]]/12`` for rows
    with ``max |eta_k| < JR_SERIES_MAX``, :func:`amgc.lie.se3.right_jacobian_inv` otherwise."""
    b1 = bracket(eta, xi)
    out = xi + 0.5 * b1 + bracket(eta, b1) / 12.0
    for k in np.flatnonzero(np.max(np.abs(eta), axis=1) >= JR_SERIES_MAX):
        out[k] = se3.right_jacobian_inv(eta[k]) @ xi[k]
    return out
