"""Tracking metrics of docs/BENCHMARK.md §5 (the paper's §Quantitative Analysis).

``e^p(t) = P^d(t) - P(t)`` [m], ``e^o(t) = zeta_d - zeta(t)`` [deg], sampled at the control
rate on ``[0, T]`` (both ends included):

- ``e_rms_p = sqrt(mean ||e^p||^2)``, ``e_max_p = max ||e^p||``, ``e_ss_p = ||e^p(T)||`` [m]
- ``e_iae_p = integral ||e^p|| dt`` [m s] (trapezoidal rule on the control grid)
- ``e_rms_o``, ``e_max_o`` of ``|e^o|`` [deg]
- ``tau_rms = sqrt(mean over samples and joints of tau^2)`` [kN m]

Extras (for matched-effort comparisons, issue "fair benchmark gains"): per-joint peak
``|tau|`` [kN m] and the RMS of the feedback part ``tau - G(q)`` [kN m].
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
    "tau_peak": "kN m", "tau_feedback_rms": "kN m", "saturated_fraction": "",
}


def tracking_metrics(
    t: np.ndarray,
    position_error: np.ndarray,
    orientation_error_deg: np.ndarray,
    tau: np.ndarray,
    gravity_torque: np.ndarray | None = None,
    torque_unit: str = "kN m",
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
    return out


def metric_unit(key: str, torque_unit: str = "kN m") -> str:
    """The unit of metric ``key`` when torques are in ``torque_unit``."""
    unit = METRIC_UNITS.get(key, "")
    return torque_unit if unit == "kN m" else unit
