"""``amgc tune``: every controller's gains by one documented search, at matched feedback effort.

The question the paper asks is *at the same effort, which controller tracks better?* This
module answers it with one procedure for every controller (docs/BENCHMARK.md §7):

- **Effort** is the feedback effort ``tau_fb = tau - tau_ff`` (``tau_ff`` the nominal model's
  inverse dynamics along the desired trajectory, docs/BENCHMARK.md §5): its RMS
  ``tau_fb_rms`` and every joint's peak ``max_t |tau_fb,j|`` (``tau_fb_peak``). A run is
  *feasible at level* ``c`` when ``tau_fb_rms <= c * tau_fb_rms(ref)`` and
  ``tau_fb_peak_j <= c * (1 + 10 %) * max(tau_fb_peak_j(ref), 1 % of ref's largest joint peak)``
  for every joint, ``ref`` being the
  paper-gain controller of the stage (MGC on S1, AMGC on S2) on the same reference and horizon;
  on S2 the RMS bound has a 2 % tolerance (:data:`EFFORT_TOLERANCE`).
- **Stages.** ``S1`` (nominal scenario, large initial error, exact model): MGC (``Gamma`` on the
  rotational and on the translational axes, ``Kv``), VDC, GIC, computed torque. ``S2`` (start on
  the reference, plant densities x0.9 and x1.1, both runs per evaluation): the adaptation gains
  ``gamma``, ``sigma`` of AMGC, Slotine-Li and Lee-Kwon-Park, their feedback gains kept at the
  defaults. On S2 errors are the mean over the two density cases and efforts the maximum.
- **Search** (the same for every controller): each gain in log10 space inside stated bounds;
  per restart ``r`` a scrambled Sobol sample of ``samples`` points (scipy.stats.qmc, seed
  ``seed + r``), then Nelder-Mead from the best point feasible at level 1, ``refine``
  evaluations, on ``e_rms_p`` plus a penalty on the constraint violation. ``restarts``
  restarts; the winner is the lowest ``e_rms_p`` feasible at level 1 over every evaluation of
  every restart (the paper-gain point counts as a candidate for MGC and AMGC), and the spread
  of the per-restart winners is reported.
- **Pareto fronts** (S1, references ``circle`` and ``paper-literal``): every Sobol point is
  evaluated on both references, and at every effort level ``c`` in :data:`EFFORT_LEVELS` other
  than 1 the search runs its own Nelder-Mead (``refine`` evaluations on ``circle``, from the
  best Sobol point feasible at ``c``, its winner scored on ``paper-literal``); the front holds,
  per level, the lowest ``e_rms_p``, ``e_rms_o``, ``e_iae_p`` over every evaluation feasible at
  ``c`` (each metric's own minimum), with the per-restart spread. The level-1 winner is chosen
  over every evaluation of the search, the per-level refinements included.
- **Executor**: one job per (controller, restart) on an embedded ``distributed.LocalCluster``
  (the executor of ``amgc study``), ``workers=0`` in this process. Every evaluation is appended
  to ``<out>/evals/<controller>-r<k>.jsonl`` as it finishes; a rerun with the same budget
  reuses them (the search is deterministic given its seeds), so a stopped search resumes.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from amgc.errors import InputError, UnknownNameError

#: Effort levels of the Pareto fronts, as multiples of the paper-gain feedback effort.
EFFORT_LEVELS = (0.5, 0.71, 1.0, 1.41, 2.0)
#: Per-joint peak feedback torque allowed above the paper-gain controller's (times the level).
PEAK_MARGIN = 0.10
#: Floor of every joint's peak bound, as a fraction of the paper-gain controller's largest joint
#: peak: a joint that carries almost no feedback torque under the paper gains (the tool joint on
#: S2: ~9 N m against ~100 kN m at the shoulder) would otherwise forbid any other distribution of
#: the feedback over the joints.
PEAK_FLOOR = 0.01
#: Tolerance of the RMS bound per stage. On S2 every controller's feedback effort is set by the
#: model error (the +-10 % density error costs ~6.2 kN m whatever the law), and the controllers
#: differ by < 1 %: an exact "at most" would decide feasibility on 0.1 % differences.
EFFORT_TOLERANCE = {"S1": 0.0, "S2": 0.02}
#: Scenario cases of each stage.
STAGE_CASES = {"S1": ("nominal",), "S2": ("adaptive-minus10", "adaptive-plus10")}
#: References each stage is evaluated on (the Sobol points; Nelder-Mead runs on the first).
STAGE_REFERENCES = {"S1": ("circle", "paper-literal"), "S2": ("circle",)}
#: The paper-gain controller that sets the effort targets of each stage.
STAGE_REFERENCE_CONTROLLER = {"S1": "mgc", "S2": "amgc"}
ERROR_KEYS = ("e_rms_p", "e_rms_o", "e_iae_p")


@dataclass(frozen=True)
class GainSpace:
    """Named gains, their log10 bounds, how they map to controller keyword arguments, and the
    stage they are tuned on."""

    names: tuple[str, ...]
    log10_bounds: tuple[tuple[float, float], ...]
    to_kwargs: Callable[[np.ndarray], dict]
    stage: str


def _mgc(x):
    g_rot, g_lin, kv = x
    return {"Gamma": [float(g_rot)] * 3 + [float(g_lin)] * 3, "Kv": float(kv)}


def _vdc(x):
    lam, k = x
    return {"lam": float(lam), "Kv": float(k)}


def _gic(x):
    kp, kr, kd_ang, kd_lin = x
    return {"K_p": (kp * np.eye(3)).tolist(), "K_R": (kr * np.eye(3)).tolist(),
            "K_d": np.diag([kd_ang] * 3 + [kd_lin] * 3).tolist()}


def _ctc(x):
    wn, zeta = x
    return {"kp": float(wn * wn), "kd": float(2.0 * zeta * wn)}


def _adaptation(x):
    gamma, sigma = x
    return {"gamma": float(gamma), "sigma": float(sigma)}


def _amgc_adaptation(x):
    return {**_adaptation(x), **PAPER_GAINS["amgc"]}


_ADAPT = ("gamma [-]", "sigma [1/s]")
SPACES: dict[str, GainSpace] = {
    "mgc": GainSpace(("Gamma_rot [1/s]", "Gamma_lin [1/s]", "Kv [-]"), ((0.0, 2.5), (-0.5, 2.5), (2.5, 4.5)),
                     _mgc, "S1"),
    "vdc": GainSpace(("lambda [1/s]", "K [N m s]"), ((-0.5, 1.5), (2.5, 5.0)), _vdc, "S1"),
    "gic": GainSpace(("Kp [N/m]", "KR [N m]", "Kd_ang [N m s]", "Kd_lin [N s]"),
                     ((3.0, 6.0), (3.0, 6.0), (3.0, 6.0), (3.0, 6.0)), _gic, "S1"),
    "ctc": GainSpace(("omega_n [rad/s]", "zeta [-]"), ((-0.5, 1.3), (-0.3, 0.5)), _ctc, "S1"),
    "amgc": GainSpace(_ADAPT, ((2.0, 6.0), (-3.0, 0.5)), _amgc_adaptation, "S2"),
    "slotine-li": GainSpace(_ADAPT, ((-6.0, -2.0), (-3.0, 0.5)), _adaptation, "S2"),
    "lee-natural": GainSpace(_ADAPT, ((2.0, 6.0), (-3.0, 0.5)), _adaptation, "S2"),
}
#: Controllers whose paper gains are a candidate of their own search (the controller defaults).
PAPER_GAIN_CONTROLLERS = ("mgc", "amgc")
#: Keyword arguments that make a controller the paper's beyond its defaults: AMGC runs the
#: paper's adaptation law on S2 (its default is the bounded law, docs/ADAPTATION.md).
PAPER_GAINS = {"amgc": {"law": "paper"}}


@dataclass(frozen=True)
class Budget:
    """The search budget, the same for every controller."""

    samples: int = 24
    refine: int = 16
    restarts: int = 3
    seed: int = 0
    horizon: float = 60.0
    plant: str = "native"

    def __post_init__(self):
        for k in ("samples", "refine", "restarts"):
            if not isinstance(getattr(self, k), int) or getattr(self, k) < (1 if k != "refine" else 0):
                raise InputError(f"{k}: expected a positive integer, got {getattr(self, k)!r}")
        if not self.horizon > 0:
            raise InputError(f"horizon: expected a positive duration [s], got {self.horizon!r}")


# ------------------------------------------------------------------------------ evaluation
_REFERENCES: dict = {}


def _reference(robot, name: str):
    """One reference object per (process, name): its sample grid and ``tau_ff`` are cached."""
    from amgc.sim.references import make_reference

    if name not in _REFERENCES:
        _REFERENCES[name] = make_reference(name, robot)
    return _REFERENCES[name]


_ROBOT = []


def _robot():
    import amgc

    if not _ROBOT:
        _ROBOT.append(amgc.robots.heavy_duty_4r())
    return _ROBOT[0]


def benchmark_robot():
    """The heavy-duty 4R (docs/BENCHMARK.md §3), one immutable instance per process."""
    return _robot()


def benchmark_reference(name: str):
    """Reference ``name`` of the 4R, one object per process (its samples and ``tau_ff`` are
    cached across runs)."""
    return _reference(_robot(), name)


def evaluate_case(name: str, kwargs: dict, case: str, reference: str = "circle", horizon: float = 60.0,
                  plant: str = "native") -> dict:
    """Metrics of controller ``name`` with ``kwargs`` in scenario ``case`` over ``horizon`` s."""
    from amgc.control.registry import make_controller
    from amgc.errors import DivergenceError
    from amgc.experiments.scenarios import get_scenario
    from amgc.sim.closed_loop import simulate

    robot = _robot()
    ref = _reference(robot, reference)
    scenario = get_scenario(case)
    q0, dq0 = scenario.initial_state(ref)
    try:
        ctrl = make_controller(name, robot, **kwargs)
        res = simulate(ctrl, ref, duration=horizon, plant=plant, plant_robot=robot.with_density_scale(
            scenario.density_scale), q0=q0, dq0=dq0, progress=False)
        m = res.metrics()
        m["status"] = "ok"
    except (DivergenceError, ValueError) as exc:
        m = {"status": "diverged", "message": str(exc)[:200]}
    return m


def evaluate(name: str, kwargs: dict, stage: str, reference: str = "circle", horizon: float = 60.0,
             plant: str = "native") -> dict:
    """Metrics of one evaluation on ``stage``: S1 one run; S2 the two density cases, errors
    averaged, efforts (``tau_fb_rms``, ``tau_peak``) and ``tau_rms`` their maximum, the
    consistency margin ``min_eig_Lhat`` their minimum, and ``cases`` holding each run's metrics."""
    runs = {c: evaluate_case(name, kwargs, c, reference, horizon, plant) for c in STAGE_CASES[stage]}
    if len(runs) == 1:
        return next(iter(runs.values()))
    if any(m["status"] != "ok" for m in runs.values()):
        bad = next(m for m in runs.values() if m["status"] != "ok")
        return {"status": "diverged", "message": bad["message"], "cases": runs}
    ms = list(runs.values())
    out = {k: float(np.mean([m[k] for m in ms])) for k in ("e_rms_p", "e_max_p", "e_ss_p", "e_iae_p", "e_rms_o",
                                                              "e_max_o")}
    for k in ("tau_rms", "tau_fb_rms", "tau_feedback_rms"):
        out[k] = float(max(m[k] for m in ms))
    for k in ("tau_peak", "tau_fb_peak"):
        out[k] = np.max([m[k] for m in ms], axis=0).tolist()
    if all("min_eig_Lhat" in m for m in ms):
        out["min_eig_Lhat"] = float(min(m["min_eig_Lhat"] for m in ms))
    out["status"] = "ok"
    out["cases"] = runs
    return out


def peak_bound(target: dict, level: float = 1.0) -> np.ndarray:
    """Per-joint bound (n,) [kN m] on ``tau_fb_peak`` at effort ``level``:
    ``level (1 + PEAK_MARGIN) max(peak_j, PEAK_FLOOR max_k peak_k)`` of the paper-gain ``target``."""
    ref = np.array(target["tau_fb_peak"], dtype=float)
    return level * (1 + PEAK_MARGIN) * np.maximum(ref, PEAK_FLOOR * ref.max())


def feasible(m: dict, target: dict, level: float = 1.0, tol: float = 0.0) -> bool:
    """Whether metrics ``m`` are feasible at effort ``level`` against the paper-gain ``target``
    (RMS bound widened by ``tol``, :data:`EFFORT_TOLERANCE`)."""
    if m.get("status") != "ok":
        return False
    bound = peak_bound(target, level)
    return bool(m["tau_fb_rms"] <= level * (1 + tol) * target["tau_fb_rms"] * (1 + 1e-9)
                and np.all(np.array(m["tau_fb_peak"]) <= bound * (1 + 1e-9)))


def _penalised(m: dict, target: dict, level: float = 1.0, tol: float = 0.0) -> float:
    if m.get("status") != "ok":
        return 1e6
    over = max(m["tau_fb_rms"] / (level * (1 + tol) * target["tau_fb_rms"]) - 1.0, 0.0)
    peaks = np.array(m["tau_fb_peak"]) / peak_bound(target, level) - 1.0
    return m["e_rms_p"] + 10.0 * (over + float(np.clip(peaks, 0.0, None).sum()))


# ------------------------------------------------------------------------------ one job
class _EvalLog:
    """Evaluations of one job, appended to a JSONL file as they finish (the resume point)."""

    def __init__(self, path: Path | None):
        self.path = path
        self.done: dict[str, dict] = {}
        if path is not None and path.is_file():
            for line in path.read_text().splitlines():
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:  # a line cut by a stop: evaluated again
                    continue
                self.done[rec["key"]] = rec
        self.reused = 0
        self.used: dict[str, dict] = {}  # this search's evaluations (a log may hold more, from a larger budget)

    @staticmethod
    def key(name: str, z: np.ndarray, stage: str, reference: str, horizon: float, plant: str) -> str:
        zs = ",".join(f"{v:.10f}" for v in z)
        return hashlib.sha1(f"{name}|{zs}|{stage}|{reference}|{horizon:g}|{plant}".encode()).hexdigest()[:16]

    def get_or_run(self, key: str, run: Callable[[], dict], extra: dict) -> dict:
        if key in self.done:
            self.reused += 1
            self.used[key] = self.done[key]
            return self.done[key]
        rec = {"key": key, **extra, "metrics": run()}
        self.done[key] = self.used[key] = rec
        if self.path is not None:
            with open(self.path, "a") as fh:
                fh.write(json.dumps(rec) + "\n")
        return rec


def paper_target(stage: str, reference: str, horizon: float, plant: str = "native") -> dict:
    """Metrics of the stage's paper-gain controller (MGC on S1, AMGC on S2) on ``reference``."""
    name = STAGE_REFERENCE_CONTROLLER[stage]
    return evaluate(name, dict(PAPER_GAINS.get(name, {})), stage, reference, horizon, plant)


def search_job(name: str, restart: int, budget: Budget, log_path: str | None = None) -> dict:
    """One restart of the search of ``name``: the Sobol sample on every reference of its stage,
    then Nelder-Mead on the first reference at level 1 and, on S1, at every other effort level
    (:func:`_refine_at_level`). Returns every evaluation."""
    from scipy.stats import qmc

    space = SPACES[name]
    stage = space.stage
    refs = STAGE_REFERENCES[stage]
    tol = EFFORT_TOLERANCE[stage]
    log = _EvalLog(Path(log_path) if log_path else None)
    t0 = time.perf_counter()
    targets = {r: paper_target(stage, r, budget.horizon, budget.plant) for r in refs}
    lo = np.array([b[0] for b in space.log10_bounds])
    hi = np.array([b[1] for b in space.log10_bounds])

    def run(z, ref, phase):
        z = np.clip(np.asarray(z, dtype=float), lo, hi)
        x = 10.0 ** z
        key = _EvalLog.key(name, z, stage, ref, budget.horizon, budget.plant)
        return log.get_or_run(key, lambda: evaluate(name, space.to_kwargs(x), stage, ref, budget.horizon,
                                                    budget.plant),
                              {"controller": name, "restart": restart, "reference": ref, "phase": phase,
                               "z": z.tolist(), "gains": dict(zip(space.names, x.tolist()))})

    sobol = qmc.Sobol(d=len(lo), scramble=True, seed=budget.seed + restart)
    pts = qmc.scale(sobol.random(budget.samples), lo, hi)
    sample = [[run(z, ref, "sobol") for ref in refs] for z in pts]
    first = [s[0] for s in sample]
    at_levels = {}
    # level 1 first (the tuned gains), then, on S1, every other effort level (the Pareto fronts)
    for level in (1.0, *(c for c in EFFORT_LEVELS if c != 1.0 and stage == "S1")):
        refined = _refine_at_level(run, first, pts, targets[refs[0]], level, tol, budget.refine, refs)
        if level != 1.0:
            at_levels[level] = refined
    # this restart's winner (over all its evaluations) on the other references too, so the tuned
    # gains are scored there
    pool = [r for r in log.used.values()
            if r["reference"] == refs[0] and feasible(r["metrics"], targets[refs[0]], 1.0, tol)]
    if pool:
        best = min(pool, key=lambda r: r["metrics"]["e_rms_p"])
        for ref in refs[1:]:
            run(best["z"], ref, "winner")
    return {"controller": name, "restart": restart, "evaluations": list(log.used.values()),
            "refined_at_levels": {f"{c:g}": [e["key"] for e in v] for c, v in at_levels.items()},
            "targets": targets, "reused": log.reused, "wall_time_s": time.perf_counter() - t0}


def _refine_at_level(run, first: list[dict], pts: np.ndarray, target: dict, level: float, tol: float,
                     maxfev: int, refs: tuple[str, ...]) -> list[dict]:
    """Nelder-Mead at effort ``level`` (``maxfev`` evaluations on ``refs[0]``, on ``e_rms_p``
    plus the constraint penalty), started from the best Sobol point feasible at that level (or
    the least-violating one). At a level other than 1 the level's winner is then scored on the
    other references, so every front point has all of its metrics (level 1's winner is chosen
    after every level has run, by :func:`search_job`). Returns the refinement's evaluations
    (on ``refs[0]``)."""
    from scipy.optimize import minimize

    if maxfev <= 0:
        return []
    phase = "refine" if level == 1.0 else f"refine@{level:g}"
    feas = [k for k, s in enumerate(first) if feasible(s["metrics"], target, level, tol)]
    if feas:
        start = pts[min(feas, key=lambda k: first[k]["metrics"]["e_rms_p"])]
    else:
        start = pts[int(np.argmin([_penalised(s["metrics"], target, level, tol) for s in first]))]
    refined: list[dict] = []

    def objective(z):
        rec = run(z, refs[0], phase)
        refined.append(rec)
        return _penalised(rec["metrics"], target, level, tol)

    minimize(objective, start, method="Nelder-Mead", options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-6})
    pool = [r for r in refined + first if feasible(r["metrics"], target, level, tol)]
    if pool and level != 1.0:
        best = min(pool, key=lambda r: r["metrics"]["e_rms_p"])
        for ref in refs[1:]:
            run(best["z"], ref, "winner@" + f"{level:g}")
    return refined


# ------------------------------------------------------------------------------ assembly
def _best(evals: list[dict], target: dict, level: float, key: str = "e_rms_p", tol: float = 0.0) -> dict | None:
    pool = [e for e in evals if feasible(e["metrics"], target, level, tol)]
    return min(pool, key=lambda e: e["metrics"][key]) if pool else None


def _spread(values: list[float | None]) -> dict:
    v = [x for x in values if x is not None]
    if not v:
        return {"min": None, "median": None, "max": None, "restarts_feasible": 0}
    return {"min": float(min(v)), "median": float(np.median(v)), "max": float(max(v)), "restarts_feasible": len(v)}


def _short(m: dict) -> dict:
    keep = ("e_rms_p", "e_max_p", "e_ss_p", "e_iae_p", "e_rms_o", "e_max_o", "tau_rms", "tau_peak",
            "tau_feedback_rms", "tau_fb_rms", "tau_fb_peak", "min_eig_Lhat", "status")
    out = {k: m[k] for k in keep if k in m}
    if "cases" in m:
        out["cases"] = {c: _short(v) for c, v in m["cases"].items()}
    return out


def assemble(name: str, jobs: list[dict], budget: Budget, command: str, levels=EFFORT_LEVELS) -> tuple[dict, dict]:
    """The tuning record (gains file entry) and the Pareto entry of controller ``name``."""
    space = SPACES[name]
    stage = space.stage
    refs = STAGE_REFERENCES[stage]
    tol = EFFORT_TOLERANCE[stage]
    targets = jobs[0]["targets"]
    by_ref = {r: [e for j in jobs for e in j["evaluations"] if e["reference"] == r] for r in refs}
    paper = None
    if name in PAPER_GAIN_CONTROLLERS:  # the paper's gains are a candidate of their own search
        paper = {r: {"gains": "paper", "z": None, "metrics": targets[r], "restart": None, "phase": "paper"}
                 for r in refs}
    r0 = refs[0]
    cands = by_ref[r0] + ([paper[r0]] if paper else [])
    winner = _best(cands, targets[r0], 1.0, tol=tol) or min(
        [e for e in cands if e["metrics"].get("status") == "ok"] or cands,
        key=lambda e: _penalised(e["metrics"], targets[r0], 1.0, tol))
    per_restart = [_best([e for e in by_ref[r0] if e["restart"] == j["restart"]], targets[r0], 1.0, tol=tol)
                   for j in jobs]
    if winner["phase"] == "paper":
        gains, search_gains = dict(PAPER_GAINS.get(name, {})), "paper gains (controller defaults)"
    else:
        gains, search_gains = space.to_kwargs(10.0 ** np.array(winner["z"])), winner["gains"]
    on_refs = {}
    for r in refs:
        if winner["phase"] == "paper":
            on_refs[r] = _short(targets[r])
        else:
            hit = [e for e in by_ref[r] if e["z"] == winner["z"]]
            on_refs[r] = _short(hit[0]["metrics"]) if hit else None
    record = {
        "controller": name, "stage": stage, "gains": gains, "search_gains": search_gains,
        "feasible": feasible(winner["metrics"], targets[r0], 1.0, tol),
        "metrics": _short(winner["metrics"]), "metrics_by_reference": on_refs,
        "paper_gain_effort": {r: {k: targets[r].get(k) for k in ("tau_rms", "tau_peak", "tau_fb_rms", "tau_fb_peak",
                                                                 "tau_feedback_rms", "e_rms_p")} for r in refs},
        "constraints": {"tau_fb_rms_at_most": f"{1 + tol:g} x paper-gain " + STAGE_REFERENCE_CONTROLLER[stage].upper(),
                        "tau_fb_peak_at_most": f"1.0 x (1 + {PEAK_MARGIN:g}) x paper-gain "
                                               + STAGE_REFERENCE_CONTROLLER[stage].upper()
                                               + f", per joint, floor {PEAK_FLOOR:g} x its largest joint peak",
                        "tau_fb_peak_bound": {r: peak_bound(targets[r]).tolist() for r in refs}},
        "restarts": {"e_rms_p": _spread([None if b is None else b["metrics"]["e_rms_p"] for b in per_restart]),
                     "winners": [None if b is None else b["gains"] for b in per_restart]},
        "search": {**asdict(budget), "log10_bounds": dict(zip(space.names, map(list, space.log10_bounds))),
                   "evaluations": sum(len(j["evaluations"]) for j in jobs),
                   "feasible_evaluations": sum(feasible(e["metrics"], targets[e["reference"]], 1.0, tol)
                                               for j in jobs for e in j["evaluations"]),
                   "job_wall_time_s": [j["wall_time_s"] for j in jobs]},
        "command": command,
    }
    front = {}
    if stage == "S1":
        for r in refs:
            rows = []
            for c in levels:
                row = {"level": c, "tau_fb_rms_bound": c * targets[r]["tau_fb_rms"]}
                for key in ERROR_KEYS:
                    b = _best(by_ref[r] + ([paper[r]] if paper else []), targets[r], c, key)
                    row[key] = None if b is None else b["metrics"][key]
                    per = [_best([e for e in by_ref[r] if e["restart"] == j["restart"]], targets[r], c, key)
                           for j in jobs]
                    row[key + "_restarts"] = _spread([None if p is None else p["metrics"][key] for p in per])
                    if key == "e_rms_p":
                        row["gains"] = None if b is None else b["gains"]
                        row["tau_fb_rms"] = None if b is None else b["metrics"]["tau_fb_rms"]
                rows.append(row)
            front[r] = rows
    return record, front


def _executor_map(fn, calls: list[tuple], workers: int):
    """``fn(*call)`` for every call: in this process (``workers == 0``) or on a LocalCluster."""
    if workers == 0:
        return [fn(*c) for c in calls]
    from distributed import Client, LocalCluster, as_completed

    cluster = LocalCluster(n_workers=max(1, min(workers, len(calls))), threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        futs = [client.submit(fn, *c, key=f"amgc-tune-{c[0]}-r{c[1]}", retries=0, pure=False) for c in calls]
        index = {f.key: k for k, f in enumerate(futs)}
        out = [None] * len(calls)
        for f in as_completed(futs):
            out[index[f.key]] = f.result()
            print(f"amgc tune: done {f.key}", file=sys.stderr, flush=True)
        return out
    finally:
        client.close()
        cluster.close()


def run_tuning(controllers: list[str], budget: Budget, out: str | Path, workers: int | None = None,
               command: str | None = None) -> dict:
    """Search every controller of ``controllers`` with ``budget``; evaluations under ``out``.

    Returns ``{"records": {name: tuning record}, "pareto": {name: {reference: rows}},
    "wall_time_s": ...}``."""
    for name in controllers:
        if name not in SPACES:
            raise UnknownNameError(f"controller: expected one of {list(SPACES)} to tune, got {name!r}")
    out = Path(out)
    (out / "evals").mkdir(parents=True, exist_ok=True)
    command = command or default_command(controllers, budget)
    t0 = time.perf_counter()
    calls = [
        (n, r, budget, str(out / "evals" / f"{n}-r{r}.jsonl")) for n in controllers for r in range(budget.restarts)
    ]
    jobs = _executor_map(search_job, calls, (os.cpu_count() or 1) if workers is None else workers)
    wall = time.perf_counter() - t0
    records, fronts = {}, {}
    for name in controllers:
        rec, front = assemble(name, [j for j in jobs if j["controller"] == name], budget, command)
        records[name] = rec
        if front:
            fronts[name] = front
    return {"records": records, "pareto": fronts, "targets": {j["controller"]: j["targets"] for j in jobs},
            "wall_time_s": wall, "command": command, "reused": sum(j["reused"] for j in jobs)}


def default_command(controllers, budget: Budget) -> str:
    if sys.argv and sys.argv[0].endswith("amgc") and len(sys.argv) > 1 and sys.argv[1] == "tune":
        return "amgc " + " ".join(sys.argv[1:])
    return (f"amgc tune --controller {' '.join(controllers)} --horizon {budget.horizon:g} --samples "
            f"{budget.samples} --refine {budget.refine} --restarts {budget.restarts} --seed {budget.seed}")


def write_tuned(doc: dict, path: Path, pareto_path: Path | None = None) -> Path:
    """Merge tuning records into the gains file the reproduction reads (and the fronts into
    ``pareto_path``)."""
    path = Path(path)
    old = json.loads(path.read_text()) if path.is_file() else {}
    gains = {"controllers": dict(old.get("controllers", {}))}
    gains["note"] = ("Gains from `amgc tune` (docs/BENCHMARK.md §7): lowest e_rms_p with the feedback effort "
                     "tau_fb_rms at most the paper-gain controller's (MGC on S1, AMGC on S2) and every joint's peak "
                     "feedback torque at most its + 10 %; the same search, budget and seeds for every controller.")
    for name, r in doc["records"].items():
        gains["controllers"][name] = r
    path.write_text(json.dumps(gains, indent=2))
    if pareto_path is not None and doc["pareto"]:
        pareto_path = Path(pareto_path)
        old = json.loads(pareto_path.read_text()) if pareto_path.is_file() else {}
        fronts = dict(old.get("fronts", {}))
        fronts.update(doc["pareto"])
        targets = dict(old.get("paper_gain_targets", {}))
        s1 = [t for name, t in doc["targets"].items() if SPACES[name].stage == "S1"]
        if s1:
            targets = {r: _short(m) for r, m in s1[0].items()}
        pareto_path.write_text(json.dumps({
            "note": ("Pareto fronts of `amgc tune` (docs/BENCHMARK.md §7): for each effort level c, the lowest "
                     "error of each metric over the evaluations with tau_fb_rms <= c x MGC-paper's and every joint's "
                     "peak feedback torque <= c x (MGC-paper's + 10 %)."),
            "command": doc["command"], "wall_time_s": doc["wall_time_s"], "levels": list(EFFORT_LEVELS),
            "paper_gain_targets": targets, "fronts": fronts}, indent=2))
    return path
