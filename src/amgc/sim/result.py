"""The result of one closed-loop run: time series, metrics, figures, save/load.

Modelled on python-control's response objects: the arrays are attributes, and
``.metrics()``, ``.plot()`` and ``.save()`` give the numbers, the figures and a file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from amgc.sim.metrics import METRIC_KEYS, tracking_metrics


@dataclass
class SimulationResult:
    """Time series of a run sampled at the control rate (N samples, n joints).

    Attributes
    ----------
    t : (N,) [s]
    q, dq : (N, n) measured joint state [rad, rad/s]
    q_desired, dq_desired : (N, n) desired joint trajectory
    tau : (N, n) applied torques (after saturation) [N m]
    T_tip, T_tip_desired : (N, 4, 4) actual and desired tip poses
    position_error : (N, 3) ``P^d - P`` [m]
    orientation_error_deg : (N,) ``zeta_d - zeta`` for pitch references, else the geodesic
        rotation error angle [deg]
    gravity_torque : (N, n) ``G(q)`` of the controller's model along the run [N m]
    diagnostics : name -> (N, ...) controller diagnostics per tick
    meta : controller, gains, plant, reference, scenario, dt, status, message, wall time
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_desired: np.ndarray
    dq_desired: np.ndarray
    tau: np.ndarray
    T_tip: np.ndarray
    T_tip_desired: np.ndarray
    position_error: np.ndarray
    orientation_error_deg: np.ndarray
    gravity_torque: np.ndarray
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    _ARRAYS = (
        "t", "q", "dq", "q_desired", "dq_desired", "tau", "T_tip", "T_tip_desired",
        "position_error", "orientation_error_deg", "gravity_torque",
    )

    # ------------------------------------------------------------------ numbers
    @property
    def status(self) -> str:
        """``"ok"`` or ``"diverged"``."""
        return self.meta.get("status", "ok")

    def metrics(self) -> dict[str, Any]:
        """docs/BENCHMARK.md §5 metrics (``e_rms_p`` ... ``tau_rms``, units in :data:`METRIC_UNITS`), plus
        per-joint peak torque, feedback-torque RMS and any scalar summaries the controller
        declares (e.g. ``min_eig_Lhat``). Torque entries are in ``meta["torque_unit"]``: kN m for
        the benchmark 4R, N m for every other robot."""
        if len(self.t) == 0:  # stopped before its first sample was recorded
            return {k: None for k in METRIC_KEYS} | {"tau_peak": None, "tau_feedback_rms": None}
        unit = self.meta.get("torque_unit", "kN m")  # results saved before #11: the 4R's kN m
        m = tracking_metrics(self.t, self.position_error, self.orientation_error_deg, self.tau, self.gravity_torque,
                             torque_unit=unit)
        limit = self.meta.get("torque_limit")
        if limit is not None:  # fraction of ticks with at least one joint at its limit (#11)
            lim = np.array([np.inf if x is None else x for x in np.broadcast_to(np.asarray(limit, dtype=object),
                                                                                 (self.tau.shape[1],))], dtype=float)
            m["saturated_fraction"] = float(np.mean(np.any(np.abs(self.tau) >= lim * (1 - 1e-12), axis=1)))
        for name, (diag, reducer) in self.meta.get("summaries", {}).items():
            if diag in self.diagnostics and self.diagnostics[diag].size:
                m[name] = float({"min": np.nanmin, "max": np.nanmax, "mean": np.nanmean}[reducer](self.diagnostics[diag]))
        return m

    def to_pandas(self):
        """The run as a ``pandas.DataFrame``, one row per sample (N rows, index ``t`` [s]).

        Columns (``J`` = joint name, from ``meta["joint_names"]``, else ``joint1`` ..):
        ``q[J]``, ``dq[J]``, ``q_desired[J]``, ``dq_desired[J]`` [rad, rad/s or m, m/s],
        ``tau[J]`` [N m or N], ``gravity_torque[J]`` [N m], ``tip_x``, ``tip_y``, ``tip_z`` and
        ``tip_desired_x`` .. [m], ``position_error_x`` .. [m], ``position_error_norm`` [m],
        ``orientation_error_deg`` [deg], and every diagnostic: ``name`` for a scalar,
        ``name[i]`` per entry otherwise (flattened). ``df.attrs`` holds ``meta``.
        """
        import pandas as pd

        n = self.q.shape[1]
        names = list(self.meta.get("joint_names") or [f"joint{i + 1}" for i in range(n)])
        cols: dict[str, np.ndarray] = {}
        for key in ("q", "dq", "q_desired", "dq_desired", "tau", "gravity_torque"):
            arr = getattr(self, key)
            for i, name in enumerate(names):
                cols[f"{key}[{name}]"] = arr[:, i]
        for prefix, P in (("tip", self.tip_position), ("tip_desired", self.tip_position_desired),
                          ("position_error", self.position_error)):
            for i, axis in enumerate("xyz"):
                cols[f"{prefix}_{axis}"] = P[:, i]
        cols["position_error_norm"] = np.linalg.norm(self.position_error, axis=1)
        cols["orientation_error_deg"] = self.orientation_error_deg
        for key, value in self.diagnostics.items():
            flat = np.asarray(value).reshape(len(self.t), -1)
            if flat.shape[1] == 1:
                cols[key] = flat[:, 0]
            else:
                for i in range(flat.shape[1]):
                    cols[f"{key}[{i}]"] = flat[:, i]
        df = pd.DataFrame(cols, index=pd.Index(self.t, name="t"))
        df.attrs.update(self.meta)
        return df

    @property
    def tip_position(self) -> np.ndarray:
        return self.T_tip[:, :3, 3]

    @property
    def tip_position_desired(self) -> np.ndarray:
        return self.T_tip_desired[:, :3, 3]

    def pitch_deg(self) -> tuple[np.ndarray, np.ndarray]:
        """Actual and desired end-effector pitch ``zeta`` [deg] (the 4R's orientation task):
        for ``R = R_z(theta_1) R_y(zeta)``, ``zeta = atan2(-R_20, R_22)``."""
        def pitch(T):
            return np.rad2deg(np.arctan2(-T[:, 2, 0], T[:, 2, 2]))
        return pitch(self.T_tip), pitch(self.T_tip_desired)

    def decimated(self, every: int) -> "SimulationResult":
        """Every ``every``-th sample (the last one always kept): for figures and compact files.
        Metrics should be taken on the full-rate result."""
        if every <= 1:
            return self
        idx = np.unique(np.r_[np.arange(0, len(self.t), int(every)), len(self.t) - 1])
        kw = {name: getattr(self, name)[idx] for name in self._ARRAYS}
        meta = dict(self.meta, decimated_every=int(every))
        return SimulationResult(**kw, diagnostics={k: v[idx] for k, v in self.diagnostics.items()}, meta=meta)

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write the result to ``path`` (``.npz``: arrays, diagnostics and JSON metadata)."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        arrays.update({f"diag__{k}": v for k, v in self.diagnostics.items()})
        arrays["meta_json"] = np.array(json.dumps(self.meta, default=_json_default))
        np.savez_compressed(path, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "SimulationResult":
        """Read a result written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as z:
            kw = {k: z[k] for k in cls._ARRAYS}
            diag = {k[len("diag__"):]: z[k] for k in z.files if k.startswith("diag__")}
            meta = json.loads(str(z["meta_json"]))
        return cls(**kw, diagnostics=diag, meta=meta)

    # ------------------------------------------------------------------ figures
    def plot(self, kind: str = "tracking", ax=None):
        """A matplotlib figure of the paper's panels.

        ``kind``: ``"tracking"`` (x, y, z and pitch against desired, Fig. ``Path_track``),
        ``"errors"`` (position components and orientation error, Fig. ``tracking_error``),
        ``"torques"`` (one panel per joint, Fig. ``torques``), or ``"diagnostics"``
        (controller diagnostics, one panel per signal).
        """
        from amgc.sim import plotting

        return plotting.plot_result(self, kind=kind)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
