"""Tracking metrics of docs/BENCHMARK.md §5 (the paper's §Quantitative Analysis).

``e^p(t) = P^d(t) - P(t)`` [m], ``e^o(t) = zeta_d - zeta(t)`` [deg], sampled at the control
rate on ``[0, T]`` (both ends included):

- ``e_rms_p = sqrt(mean ||e^p||^2)``, ``e_max_p = max ||e^p||``, ``e_ss_p = ||e^p(T)||`` [m]
- ``e_iae_p = integral ||e^p|| dt`` [m s] (trapezoidal rule on the control grid)
- ``e_rms_o``, ``e_max_o`` of ``|e^o|`` [deg]
- ``tau_rms = sqrt(mean over samples and joints of tau^2)`` [kN m]

Extras for matched-effort comparisons (docs/BENCHMARK.md §5, "Effort"): per-joint peak
``|tau|`` [kN m]; the RMS of ``tau - G(q)`` [kN m] (``tau_feedback_rms``); and the feedback
effort proper, ``tau_fb = tau - tau_ff`` with ``tau_ff = M(q_d) ddq_d + C(q_d, dq_d) dq_d +
G(q_d)`` the nominal model's inverse dynamics along the desired trajectory, as RMS
(``tau_fb_rms``) and per-joint peak (``tau_fb_peak``) [kN m]. ``tau_ff`` is the same signal for
every controller tracking the same reference, so ``tau_fb`` is where controllers differ.
"""

from __future__ import annotations

import numpy as np

from amgc._validation import as_array
from amgc.errors import InputError

METRIC_KEYS = ("e_rms_p", "e_max_p", "e_ss_p", "e_iae_p", "e_rms_o", "e_max_o", "tau_rms")

#: Torque units of the ``tau_*`` metrics and their size in N m: kN m for the 9.35 t benchmark
#: arm (the paper's), N m for every other robot (``SimulationResult.meta["torque_unit"]``).
TORQUE_SCALE = {"kN m": 1e3, "N m": 1.0}

#: Units of each metric key (as printed in tables; ``tau_*`` for the benchmark 4R, see
#: :func:`metric_unit`).
METRIC_UNITS = {
    "e_rms_p": "m", "e_max_p": "m", "e_ss_p": "m", "e_iae_p": "m s",
    "e_rms_o": "deg", "e_max_o": "deg", "tau_rms": "kN m",
    "tau_peak": "kN m", "tau_feedback_rms": "kN m", "tau_fb_rms": "kN m", "tau_fb_peak": "kN m",
    "saturated_fraction": "",
}


def tracking_metrics(
    t: np.ndarray,
    position_error: np.ndarray,
    orientation_error_deg: np.ndarray,
    tau: np.ndarray,
    gravity_torque: np.ndarray | None = None,
    torque_unit: str = "kN m",
    feedforward_torque: np.ndarray | None = None,
) -> dict[str, float | list[float]]:
    """docs/BENCHMARK.md §5 metrics from sampled signals.

    Parameters
    ----------
    t : (N,) sample times [s], increasing, N >= 1 (one sample: a run that stopped in its
        first tick; ``e_iae_p`` is then 0)
    position_error : (N, 3) ``P^d - P`` [m]
    orientation_error_deg : (N,) ``zeta_d - zeta`` (or a geodesic angle) [deg]
    tau : (N, n) applied joint torques [N m]
    gravity_torque : (N, n) ``G(q)`` along the run [N m] (optional; gives ``tau_feedback_rms``)
    torque_unit : ``"kN m"`` (the benchmark 4R's, default) or ``"N m"``: the unit of the
        ``tau_*`` entries
    feedforward_torque : (N, n) ``tau_ff`` [N m], the nominal inverse dynamics along the desired
        trajectory (optional; gives ``tau_fb_rms`` and ``tau_fb_peak``)
    """
    if torque_unit not in TORQUE_SCALE:
        raise InputError(f"torque_unit: expected one of {list(TORQUE_SCALE)}, got {torque_unit!r}")
    ts = TORQUE_SCALE[torque_unit]
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 1 or np.any(np.diff(t) <= 0):
        raise InputError(f"t: expected an increasing (N,) time grid with N >= 1, got shape {t.shape}")
    N = t.size
    ep = as_array("position_error", position_error, (N, 3))
    eo = as_array("orientation_error_deg", orientation_error_deg, (N,))
    tau = np.asarray(tau, dtype=float)
    if tau.ndim != 2 or tau.shape[0] != N:
        raise InputError(f"tau: expected shape ({N}, n), got {tau.shape}")
    tau = as_array("tau", tau, tau.shape)
    norm_p = np.linalg.norm(ep, axis=1)
    abs_o = np.abs(eo)
    out: dict[str, float | list[float]] = {
        "e_rms_p": float(np.sqrt(np.mean(norm_p**2))),
        "e_max_p": float(norm_p.max()),
        "e_ss_p": float(norm_p[-1]),
        "e_iae_p": float(np.trapezoid(norm_p, t)),
        "e_rms_o": float(np.sqrt(np.mean(abs_o**2))),
        "e_max_o": float(abs_o.max()),
        "tau_rms": float(np.sqrt(np.mean(tau**2)) / ts),
        "tau_peak": (np.abs(tau).max(axis=0) / ts).tolist(),
    }
    if gravity_torque is not None:
        G = as_array("gravity_torque", gravity_torque, tau.shape)
        out["tau_feedback_rms"] = float(np.sqrt(np.mean((tau - G) ** 2)) / ts)
    if feedforward_torque is not None:
        fb = tau - as_array("feedforward_torque", feedforward_torque, tau.shape)
        out["tau_fb_rms"] = float(np.sqrt(np.mean(fb**2)) / ts)
        out["tau_fb_peak"] = (np.abs(fb).max(axis=0) / ts).tolist()
    return out


# ------------------------------------------------------------------ contact (docs/CONTACT.md)
CONTACT_METRIC_KEYS = ("f_rms_err", "f_max", "contact_loss_fraction", "e_rms_p_tangential", "penetration_max")
METRIC_UNITS.update({"f_rms_err": "N", "f_max": "N", "contact_loss_fraction": "-",
                     "e_rms_p_tangential": "m", "penetration_max": "m"})


def contact_metrics(
    t: np.ndarray,
    normal_force: np.ndarray,
    desired_force: np.ndarray,
    position_error: np.ndarray,
    penetration: np.ndarray,
    normal: np.ndarray,
    t_approach: float,
    t_ramp_end: float,
    loss_level: float = 0.05,
) -> dict[str, float]:
    """Contact metrics of a run (docs/CONTACT.md), on the control grid:

    - ``f_rms_err`` [N]: RMS of ``f_n - f_d`` for ``t >= t_ramp_end`` (after the ramp);
    - ``f_max`` [N]: the largest normal force of the run (the impact peak);
    - ``contact_loss_fraction``: the fraction of the samples after the approach with a desired
      force above ``loss_level`` times its final value at which the normal force is zero;
    - ``e_rms_p_tangential`` [m]: RMS of the position error's component in the surface
      (``e - n (n . e)``) for ``t >= t_ramp_end``;
    - ``penetration_max`` [m]: the largest penetration of the tip sphere.

    ``t`` (N,) [s]; ``normal_force``, ``desired_force``, ``penetration`` (N,); ``position_error``
    (N, 3) [m]; ``normal`` (3,) the surface's unit normal.
    """
    t = np.asarray(t, dtype=float)
    N = t.size
    f = as_array("normal_force", normal_force, (N,))
    fd = as_array("desired_force", desired_force, (N,))
    ep = as_array("position_error", position_error, (N, 3))
    pen = as_array("penetration", penetration, (N,))
    n = as_array("normal", normal, (3,))
    after = t >= t_ramp_end
    if not np.any(after):
        raise InputError(f"t: the run ends at {t[-1]:g} s, before the force ramp ends at {t_ramp_end:g} s")
    e_t = ep - np.outer(ep @ n, n)
    pressing = (t >= t_approach) & (fd > loss_level * max(float(fd.max()), 0.0))
    return {
        "f_rms_err": float(np.sqrt(np.mean((f[after] - fd[after]) ** 2))),
        "f_max": float(f.max()),
        "contact_loss_fraction": float(np.mean(f[pressing] <= 0.0)) if np.any(pressing) else 0.0,
        "e_rms_p_tangential": float(np.sqrt(np.mean(np.sum(e_t[after] ** 2, axis=1)))),
        "penetration_max": float(max(pen.max(), 0.0)),
    }


def metric_unit(key: str, torque_unit: str = "kN m") -> str:
    """The unit of metric ``key`` when torques are in ``torque_unit``."""
    unit = METRIC_UNITS.get(key, "")
    return torque_unit if unit == "kN m" else unit
