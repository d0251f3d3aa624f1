"""Argument checks shared by the public API (clear messages, no NaN downstream)."""

from __future__ import annotations

import numpy as np

from amgc.errors import InputError, InputTypeError


def as_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``value`` as a finite float64 array of exactly ``shape``.

    Raises :class:`InputError` naming ``name``, the expected shape and what came, or
    :class:`InputTypeError` when the value is not numeric.
    """
    if np.iscomplexobj(value):
        raise InputTypeError(f"{name}: expected a real numeric array of shape {shape}, got complex values")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputTypeError(
            f"{name}: expected a numeric array of shape {shape}, got {type(value).__name__}"
        ) from exc
    if arr.shape != shape:
        raise InputError(f"{name}: expected shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InputError(
            f"{name}: expected finite values, got {arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    return arr


def check_pose(name: str, T, tol: float = 1e-6) -> np.ndarray:
    """Return ``T`` as a valid (4, 4) homogeneous transform, or raise :class:`InputError`."""
    T = as_array(name, T, (4, 4))
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > tol or np.linalg.det(R) < 0.0:
        raise InputError(
            f"{name}: expected a rotation block in SO(3), got R^T R - I of size {err:.2e}"
            f" and det {np.linalg.det(R):.3f}"
        )
    if np.abs(T[3] - np.array([0.0, 0.0, 0.0, 1.0])).max() > tol:
        raise InputError(f"{name}: expected last row [0, 0, 0, 1], got {T[3].tolist()}")
    return T


def positive_scalar(name: str, value) -> float:
    """Return ``value`` as a positive finite float, or raise :class:`InputError`."""
    if isinstance(value, (bool, np.bool_, complex, np.complexfloating)):
        raise InputTypeError(f"{name}: expected a positive number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputTypeError(f"{name}: expected a positive number, got {value!r}") from exc
    if not np.isfinite(x) or x <= 0.0:
        raise InputError(f"{name}: expected a positive finite number, got {x}")
    return x


def nonnegative_scalar(name: str, value) -> float:
    """Return ``value`` as a non-negative finite float, or raise :class:`InputError`."""
    if isinstance(value, (bool, np.bool_, complex, np.complexfloating)):
        raise InputTypeError(f"{name}: expected a non-negative number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputTypeError(f"{name}: expected a non-negative number, got {value!r}") from exc
    if not np.isfinite(x) or x < 0.0:
        raise InputError(f"{name}: expected a non-negative finite number, got {x}")
    return x


#: Largest ``|q|``, ``|dq|`` [rad, m, rad/s, m/s] the dynamics accept: beyond it a product of a
#: few such numbers (``dq^2``, lever arms times rates) overflows and the result would be NaN.
#: Far outside anything physical; a simulation reaching it has diverged long before.
MAX_JOINT_STATE = 1e50
#: Largest ``|ddq|``, ``|tau|`` accepted (they enter the recursions linearly).
MAX_JOINT_EFFORT = 1e150


def joint_vector(name: str, value, n: int, bound: float = MAX_JOINT_STATE) -> np.ndarray:
    """``value`` as a finite real (n,) float64 array with ``|entries| <= bound``, else
    :class:`InputError` / :class:`InputTypeError` naming ``name``."""
    arr = as_array(name, value, (n,))
    m = np.abs(arr)
    if m.size and float(m.max()) > bound:
        i = int(np.argmax(m))
        raise InputError(f"{name}: expected magnitudes <= {bound:.0e} (beyond it the dynamics overflow),"
                         f" got {arr[i]:.6g} at index ({i},)")
    return arr


def screen_joint_inputs(n: int, items) -> None:
    """Check ``(name, value, bound)`` triples in order: a cheap screen for float64 (n,) arrays
    within bounds, else :func:`joint_vector` (which raises naming the first bad one)."""
    for name, value, bound in items:
        if type(value) is np.ndarray and value.shape == (n,) and value.dtype == np.float64:
            # Python floats of a short vector: ~0.5 us where numpy's abs().max() costs ~3 us.
            # A NaN makes the sum NaN (fails ``s == s``); an inf fails the min/max bounds.
            xs = value.tolist()
            if n == 0:
                continue
            s = sum(xs)
            if s == s and -bound <= min(xs) and max(xs) <= bound:
                continue
        joint_vector(name, value, n, bound)
