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

from amgc.errors import ResultFileError
from amgc.sim.metrics import METRIC_KEYS, tracking_metrics

__all__ = ["STATUSES", "ResultFileError", "SimulationResult"]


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
    feedforward_torque : (N, n) ``tau_ff``, the controller's model's inverse dynamics along the
        desired trajectory [N m] (``None`` for results saved before it was recorded); gives the
        feedback-effort metrics ``tau_fb_rms``, ``tau_fb_peak`` (docs/BENCHMARK.md §5)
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
    feedforward_torque: np.ndarray | None = None

    _ARRAYS = (
        "t", "q", "dq", "q_desired", "dq_desired", "tau", "T_tip", "T_tip_desired",
        "position_error", "orientation_error_deg", "gravity_torque",
    )
    #: Arrays a result may lack (older files): kept, sliced and saved when present.
    _OPTIONAL_ARRAYS = ("feedforward_torque",)

    def _present_arrays(self) -> tuple[str, ...]:
        return self._ARRAYS + tuple(k for k in self._OPTIONAL_ARRAYS if getattr(self, k) is not None)

    def select(self, idx, **meta) -> SimulationResult:
        """The samples ``idx`` (a slice or index array) of every array and diagnostic, with
        ``meta`` merged into a copy of the metadata."""
        kw = {name: getattr(self, name)[idx] for name in self._present_arrays()}
        return SimulationResult(**kw, diagnostics={k: v[idx] for k, v in self.diagnostics.items()},
                                meta=dict(self.meta, **meta))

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
            return {k: None for k in METRIC_KEYS} | {"tau_peak": None, "tau_feedback_rms": None, "tau_fb_rms": None,
                                                     "tau_fb_peak": None}
        unit = self.meta.get("torque_unit", "kN m")  # results saved before #11: the 4R's kN m
        m = tracking_metrics(self.t, self.position_error, self.orientation_error_deg, self.tau, self.gravity_torque,
                             torque_unit=unit, feedforward_torque=self.feedforward_torque)
        if "contact_task" in self.meta and "contact_normal_force" in self.diagnostics:
            m.update(self.contact_metrics())
        limit = self.meta.get("torque_limit")
        if limit is not None:  # fraction of ticks with at least one joint at its limit (#11)
            lim = np.array([np.inf if x is None else x for x in np.broadcast_to(np.asarray(limit, dtype=object),
                                                                                 (self.tau.shape[1],))], dtype=float)
            m["saturated_fraction"] = float(np.mean(np.any(np.abs(self.tau) >= lim * (1 - 1e-12), axis=1)))
        for name, (diag, reducer) in self.meta.get("summaries", {}).items():
            if diag in self.diagnostics and self.diagnostics[diag].size:
                m[name] = float(
                    {"min": np.nanmin, "max": np.nanmax, "mean": np.nanmean}[reducer](self.diagnostics[diag])
                )
        return m

    def desired_normal_force(self) -> np.ndarray:
        """``f_d(t)`` (N,) [N] of a contact run (from ``meta["contact_task"]``)."""
        from amgc.control.force import ForceProfile

        task = self.meta["contact_task"]
        return np.asarray(
            ForceProfile(task["force"], task["t_approach"], task["t_ramp_end"] - task["t_approach"])(self.t)
        )

    def contact_metrics(self) -> dict[str, float]:
        """The contact metrics of :func:`amgc.sim.metrics.contact_metrics` (contact runs only)."""
        from amgc.sim.metrics import contact_metrics

        task, d = self.meta["contact_task"], self.diagnostics
        return contact_metrics(self.t, d["contact_normal_force"], self.desired_normal_force(),
                               self.position_error, d["penetration"], np.asarray(task["normal"]),
                               task["t_approach"], task["t_ramp_end"])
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
        return self.select(idx, decimated_every=int(every))

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path, compress: bool = True) -> Path:
        """Write the result to ``path`` (``.npz``: arrays, diagnostics and JSON metadata),
        deflated unless ``compress=False`` (stored: ~1.5x the bytes, written ~15x faster; the
        float64 records compress little). :meth:`load` reads both."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: getattr(self, k) for k in self._present_arrays()}
        arrays.update({f"diag__{k}": v for k, v in self.diagnostics.items()})
        arrays["meta_json"] = np.array(json.dumps(self.meta, default=_json_default))
        _savez_fast(path, arrays, compress)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save`, checking what it reads: every member
        present, float arrays of the shapes ``t`` implies, ``t`` increasing, ``meta`` a JSON
        object whose ``status`` is one of :data:`STATUSES`. Anything else raises
        :class:`ResultFileError` naming the file and the member."""
        path = Path(path)
        try:
            z = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise ResultFileError(f"{path}: no such result file") from None
        except (OSError, ValueError, EOFError) as exc:
            raise ResultFileError(f"{path}: not a result file written by SimulationResult.save ({exc})") from None
        try:
            with z:
                if not hasattr(z, "files"):
                    raise ResultFileError(f"{path}: expected an .npz archive, got a single array")
                missing = [k for k in (*cls._ARRAYS, "meta_json") if k not in z.files]
                if missing:
                    raise ResultFileError(f"{path}: member {missing[0]!r} missing (expected"
                                          f" {', '.join(cls._ARRAYS)}, meta_json)")
                kw = {k: _member(path, z, k) for k in cls._ARRAYS}
                kw.update({k: _member(path, z, k) for k in cls._OPTIONAL_ARRAYS if k in z.files})
                diag = {k[len("diag__"):]: _member(path, z, k) for k in z.files if k.startswith("diag__")}
                meta_raw = z["meta_json"]
        except ResultFileError:
            raise
        except (OSError, ValueError, EOFError, KeyError) as exc:  # a damaged archive member
            raise ResultFileError(f"{path}: cannot read the archive ({exc})") from None
        try:
            meta = json.loads(str(meta_raw))
        except (json.JSONDecodeError, TypeError) as exc:
            raise ResultFileError(f"{path}: member 'meta_json': expected a JSON object, got invalid JSON"
                                  f" ({exc})") from None
        _check_layout(path, kw, diag, meta)
        return cls(**kw, diagnostics=diag, meta=meta)

    # ------------------------------------------------------------------ figures
    def plot(self, kind: str = "tracking", ax=None):
        """A matplotlib figure of the paper's panels.

        ``kind``: ``"tracking"`` (x, y, z and pitch against desired, Fig. ``Path_track``),
        ``"errors"`` (position components and orientation error, Fig. ``tracking_error``),
        ``"torques"`` (one panel per joint, Fig. ``torques``), or ``"diagnostics"``
        (controller diagnostics, one panel per signal), or ``"contact"`` (contact runs: normal
        force against desired, the path on the surface, the power through the tip port).
        """
        if kind == "contact":  # contact runs (docs/CONTACT.md)
            from amgc.sim.contact import plot_contact

            return plot_contact(self)
        from amgc.sim import plotting

        return plotting.plot_result(self, kind=kind)


#: The run statuses a result may carry: ``"ok"``, ``"diverged"`` (:func:`amgc.sim.closed_loop.simulate`),
#: and a hardware-style run's ``"tripped"`` (its safety layer stopped it) or ``"aborted"`` (the robot
#: stopped streaming; :func:`amgc.hardware.run_hil`).
STATUSES = ("ok", "diverged", "tripped", "aborted")


def _member(path: Path, z, key: str) -> np.ndarray:
    a = z[key]
    if a.dtype.kind not in "fiu":
        raise ResultFileError(f"{path}: member {key!r}: expected a float array, got dtype {a.dtype}")
    return a.astype(float, copy=False)


def _check_layout(path: Path, kw: dict, diag: dict, meta) -> None:
    """Shapes consistent with ``t`` and the joint count; ``meta`` an object with a known status."""
    t = kw["t"]
    if t.ndim != 1:
        raise ResultFileError(f"{path}: member 't': expected shape (N,), got {t.shape}")
    N = t.size
    if N > 1 and not np.all(np.diff(t) > 0):
        raise ResultFileError(f"{path}: member 't': expected increasing sample times")
    q = kw["q"]
    if q.ndim != 2 or q.shape[0] != N:
        raise ResultFileError(f"{path}: member 'q': expected shape ({N}, n) like t, got {q.shape}")
    n = q.shape[1]
    shapes = {"dq": (N, n), "q_desired": (N, n), "dq_desired": (N, n), "tau": (N, n), "gravity_torque": (N, n),
              "T_tip": (N, 4, 4), "T_tip_desired": (N, 4, 4), "position_error": (N, 3),
              "orientation_error_deg": (N,)}
    if "feedforward_torque" in kw:
        shapes["feedforward_torque"] = (N, n)
    for key, shape in shapes.items():
        if kw[key].shape != shape:
            raise ResultFileError(f"{path}: member {key!r}: expected shape {shape}, got {kw[key].shape}")
    for key, a in diag.items():
        if a.ndim < 1 or a.shape[0] != N:
            raise ResultFileError(f"{path}: member 'diag__{key}': expected {N} rows like t, got shape {a.shape}")
    if not isinstance(meta, dict):
        raise ResultFileError(f"{path}: member 'meta_json': expected a JSON object, got {type(meta).__name__}")
    status = meta.get("status", "ok")
    if status not in STATUSES:
        raise ResultFileError(f"{path}: member 'meta_json': status expected one of {list(STATUSES)},"
                              f" got {status!r}")
    summaries = meta.get("summaries", {})
    if not isinstance(summaries, dict) or any(
            not (isinstance(v, (list, tuple)) and len(v) == 2 and v[1] in ("min", "max", "mean"))
            for v in summaries.values()):
        raise ResultFileError(f"{path}: member 'meta_json': summaries expected name -> [diagnostic,"
                              f" min|max|mean], got {summaries!r}"[:300])


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _savez_fast(path: Path, arrays: dict, compress: bool = True) -> None:
    """``np.savez_compressed(path, **arrays)`` at zlib level 1 instead of numpy's 6 (or
    ``np.savez`` when not ``compress``): the same ``.npz`` format (``np.load`` reads it), ~4 %
    larger files of the float64 records, written 2.4x faster (the 40 decimated runs of ``amgc
    reproduce``: ~10 s of CPU at level 6, ~4 s at 1, 0.3 s stored)."""
    import zipfile

    mode = dict(compression=zipfile.ZIP_DEFLATED, compresslevel=1) if compress else dict(compression=zipfile.ZIP_STORED)
    with zipfile.ZipFile(path, "w", allowZip64=True, **mode) as zf:
        for name, value in arrays.items():
            with zf.open(name + ".npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
