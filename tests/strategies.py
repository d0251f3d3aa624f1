"""Shared hypothesis strategies: rotation vectors (generic, tiny, near pi), twists, poses,
SPD matrices, physically consistent bodies.

All magnitudes are bounded so that properties can be checked with fixed tolerances.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from amgc.lie import se3, so3

PI = float(np.pi)


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vectors(n: int, bound: float = 1.0) -> st.SearchStrategy[np.ndarray]:
    """Float vectors of shape ``(n,)`` with entries in ``[-bound, bound]``."""
    return hnp.arrays(np.float64, (n,), elements=_floats(-bound, bound))


@st.composite
def unit_vectors(draw: st.DrawFn) -> np.ndarray:
    """Unit vectors in R^3, uniform on the sphere (``z`` and azimuth uniform; no filtering)."""
    z = draw(_floats(-1.0, 1.0))
    a = draw(_floats(0.0, 2.0 * PI))
    r = float(np.sqrt(max(1.0 - z * z, 0.0)))
    x = np.array([r * np.cos(a), r * np.sin(a), z])
    return x / np.linalg.norm(x)


@st.composite
def rotation_vectors(
    draw: st.DrawFn, min_angle: float = 0.0, max_angle: float = PI - 1e-3
) -> np.ndarray:
    """Rotation vectors ``axis * angle`` with angle uniform in ``[min_angle, max_angle]``."""
    return draw(unit_vectors()) * draw(_floats(min_angle, max_angle))


@st.composite
def near_pi_rotation_vectors(draw: st.DrawFn, max_eps: float = 1e-6) -> np.ndarray:
    """``axis * (pi - eps)`` with ``eps`` in ``[0, max_eps]`` (includes ``eps = 0``)."""
    eps = draw(st.one_of(st.just(0.0), _floats(0.0, max_eps)))
    return draw(unit_vectors()) * (PI - eps)


@st.composite
def tiny_rotation_vectors(draw: st.DrawFn, max_angle: float = 1e-8) -> np.ndarray:
    """``axis * t`` with ``t`` in ``[0, max_angle]`` (includes exactly 0)."""
    t = draw(st.one_of(st.just(0.0), _floats(0.0, max_angle)))
    return draw(unit_vectors()) * t


def any_rotation_vectors() -> st.SearchStrategy[np.ndarray]:
    """Generic, tiny and near-pi rotation vectors, all with angle in ``[0, pi]``."""
    return st.one_of(
        rotation_vectors(max_angle=PI),
        tiny_rotation_vectors(),
        near_pi_rotation_vectors(),
        rotation_vectors(min_angle=0.5 * so3.SMALL_ANGLE, max_angle=2.0 * so3.SMALL_ANGLE),
        rotation_vectors(min_angle=PI - 2.0 * so3.NEAR_PI, max_angle=PI),
    )


@st.composite
def twists(
    draw: st.DrawFn,
    omegas: st.SearchStrategy[np.ndarray] | None = None,
    v_bound: float = 3.0,
) -> np.ndarray:
    """Twists ``(omega, v)`` with ``omega`` from ``omegas`` (default: generic, angle < pi)."""
    w = draw(omegas if omegas is not None else rotation_vectors())
    return np.concatenate([w, draw(vectors(3, v_bound))])


def any_twists() -> st.SearchStrategy[np.ndarray]:
    """Twists whose rotation part is generic, tiny or near pi."""
    return twists(any_rotation_vectors())


@st.composite
def poses(draw: st.DrawFn) -> np.ndarray:
    """Poses ``exp(xi^)`` with generic rotations (any angle up to 2 pi) and |p| bounded."""
    w = draw(rotation_vectors(max_angle=2.0 * PI))
    return se3.make_pose(so3.exp_so3(w), draw(vectors(3, 3.0)))


def generic_vectors6(bound: float = 3.0) -> st.SearchStrategy[np.ndarray]:
    """Vectors of shape ``(6,)`` (twists, wrenches, accelerations) with bounded entries."""
    return vectors(6, bound)


@st.composite
def rotations(draw: st.DrawFn) -> np.ndarray:
    """Rotation matrices ``exp(w^)``, angle up to 2 pi."""
    return so3.exp_so3(draw(rotation_vectors(max_angle=2.0 * PI)))


@st.composite
def orthogonal4(draw: st.DrawFn) -> np.ndarray:
    """Orthogonal 4x4 matrices ``expm(S)`` (``S`` skew, entries in ``[-pi, pi]``), with an
    optional reflection, so both components of O(4) occur."""
    x = draw(hnp.arrays(np.float64, (6,), elements=_floats(-PI, PI)))
    S = np.zeros((4, 4))
    S[np.triu_indices(4, 1)] = x
    Q = scipy.linalg.expm(S - S.T)
    if draw(st.booleans()):
        Q[:, 0] = -Q[:, 0]
    return Q


@st.composite
def spd4(draw: st.DrawFn, log10_range: float = 2.0) -> np.ndarray:
    """SPD 4x4 matrices ``Q diag(s) Q^T`` with ``s`` log-uniform in ``10^[-r, r]``."""
    Q = draw(orthogonal4())
    s = 10.0 ** draw(hnp.arrays(np.float64, (4,), elements=_floats(-log10_range, log10_range)))
    L = (Q * s) @ Q.T
    return 0.5 * (L + L.T)


@st.composite
def invertible4(draw: st.DrawFn) -> np.ndarray:
    """Invertible 4x4 matrices ``Q1 diag(s) Q2`` (condition number at most 1e2)."""
    Q1, Q2 = draw(orthogonal4()), draw(orthogonal4())
    s = 10.0 ** draw(hnp.arrays(np.float64, (4,), elements=_floats(-1.0, 1.0)))
    return (Q1 * s) @ Q2


@st.composite
def symmetric4(draw: st.DrawFn, bound: float = 1.0) -> np.ndarray:
    """Symmetric 4x4 matrices with bounded entries."""
    B = draw(hnp.arrays(np.float64, (4, 4), elements=_floats(-bound, bound)))
    return 0.5 * (B + B.T)


@st.composite
def bodies(draw: st.DrawFn) -> tuple[float, np.ndarray, np.ndarray]:
    """Strictly physically consistent rigid bodies ``(mass [kg], com [m], I_com [kg m^2])``.

    The inertia about the COM is ``tr(S) 1 - S`` for a random positive-definite second
    moment ``S = R diag(s) R^T`` scaled by the mass, so the triangle inequalities hold
    strictly.
    """
    m = draw(_floats(0.1, 100.0))
    c = draw(vectors(3, 1.0))
    R = draw(rotations())
    s = draw(hnp.arrays(np.float64, (3,), elements=_floats(0.01, 1.0)))
    S = m * (R * s) @ R.T
    Ic = np.trace(S) * np.eye(3) - S
    return m, c, 0.5 * (Ic + Ic.T)


def params_vectors(bound: float = 2.0) -> st.SearchStrategy[np.ndarray]:
    """Arbitrary (not necessarily consistent) parameter vectors (10,)."""
    return vectors(10, bound)


def smooth_trajectory(robot, rng: np.random.Generator, ticks: int, dt: float = 1e-3, error: float = 0.05) -> list:
    """Consecutive ``(q, dq, q_d, dq_d, ddq_d)`` controller inputs (n,) of a smooth motion with a
    tracking error (``rng`` draws the start; ``dt`` [s] apart)."""
    n = robot.dof
    q_d, dq_d, ddq_d = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    q, dq = q_d + error * rng.normal(size=n), dq_d + 0.1 * rng.normal(size=n)
    out = []
    for _ in range(ticks):
        out.append((q.copy(), dq.copy(), q_d.copy(), dq_d.copy(), ddq_d.copy()))
        q, q_d, dq_d = q + dt * dq, q_d + dt * dq_d, dq_d + dt * ddq_d
    return out
