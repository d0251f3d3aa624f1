"""``amgc tune``: benchmark gains tuned fairly, by a documented bounded search.

The paper tuned its benchmarks "for competitive tracking at comparable effort". Here that is
a procedure (docs/BENCHMARK.md §4, issue "fair benchmark gains"):

    minimise  e_rms_p  on S1 (nominal scenario, circle reference, horizon ``H``)
    subject to  |tau_rms / tau_rms(MGC) - 1| <= 2 %            (matched overall effort)
                max|tau_j| <= max|tau_j|(MGC) * 1.10 for every joint j (no larger peaks)

``tau_rms`` alone is a weak match on this arm (gravity dominates it), hence the peak constraint.
Search: each gain is searched in log-space inside stated bounds; a Sobol sample of
``samples`` points (scipy.stats.qmc) is evaluated, then Nelder-Mead (scipy.optimize) refines
the best point with the constraints as a penalty, for at most ``refine`` evaluations. MGC runs
with the paper's gains on the same horizon to set the effort targets. The winner is written to
a JSON file with the command, the horizon, the effort figures and the seed.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from amgc.errors import UnknownNameError

TAU_RMS_BAND = 0.02
PEAK_MARGIN = 0.10


@dataclass(frozen=True)
class GainSpace:
    """Named gains, their log10 bounds, and how they map to controller keyword arguments."""

    names: tuple[str, ...]
    log10_bounds: tuple[tuple[float, float], ...]
    to_kwargs: Callable[[np.ndarray], dict]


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


SPACES: dict[str, GainSpace] = {
    "vdc": GainSpace(("lambda [1/s]", "K [N m s]"), ((-0.5, 1.5), (2.5, 5.0)), _vdc),
    "gic": GainSpace(("Kp [N/m]", "KR [N m]", "Kd_ang [N m s]", "Kd_lin [N s]"),
                     ((3.0, 6.0), (3.0, 6.0), (3.0, 6.0), (3.0, 6.0)), _gic),
    "ctc": GainSpace(("omega_n [rad/s]", "zeta [-]"), ((-0.5, 1.3), (-0.3, 0.5)), _ctc),
}


def evaluate(name: str, kwargs: dict, horizon: float, plant: str = "native") -> dict:
    """S1 metrics of controller ``name`` with ``kwargs`` over ``horizon`` seconds."""
    import amgc
    from amgc.control.registry import make_controller
    from amgc.errors import DivergenceError
    from amgc.experiments.scenarios import get_scenario
    from amgc.sim.closed_loop import simulate
    from amgc.sim.references import make_reference

    robot = amgc.robots.heavy_duty_4r()
    ref = make_reference("circle", robot)
    q0, dq0 = get_scenario("nominal").initial_state(ref)
    try:
        ctrl = make_controller(name, robot, **kwargs)
        res = simulate(ctrl, ref, duration=horizon, plant=plant, q0=q0, dq0=dq0, progress=False)
        m = res.metrics()
        m["status"] = "ok"
    except (DivergenceError, ValueError) as exc:
        m = {"status": "diverged", "message": str(exc)[:200]}
    return m


def _penalised(m: dict, target: dict) -> float:
    if m["status"] != "ok":
        return 1e6
    band = abs(m["tau_rms"] / target["tau_rms"] - 1.0) - TAU_RMS_BAND
    peaks = np.array(m["tau_peak"]) / (np.array(target["tau_peak"]) * (1 + PEAK_MARGIN)) - 1.0
    violation = max(band, 0.0) + float(np.clip(peaks, 0.0, None).sum())
    return m["e_rms_p"] + 10.0 * violation


def feasible(m: dict, target: dict) -> bool:
    """Whether metrics ``m`` meet the matched-effort constraints against MGC's ``target``."""
    if m.get("status") != "ok":
        return False
    band_ok = abs(m["tau_rms"] / target["tau_rms"] - 1.0) <= TAU_RMS_BAND
    peaks_ok = np.all(np.array(m["tau_peak"]) <= np.array(target["tau_peak"]) * (1 + PEAK_MARGIN))
    return bool(band_ok and peaks_ok)


def tune(name: str, horizon: float = 20.0, samples: int = 32, refine: int = 40, seed: int = 0,
         plant: str = "native", progress: bool = True) -> dict:
    """Search the gains of ``name`` (``vdc``, ``gic``, ``ctc``); returns the tuning record."""
    from scipy.optimize import minimize
    from scipy.stats import qmc
    from tqdm.auto import tqdm

    if name not in SPACES:
        raise UnknownNameError(f"controller: expected one of {list(SPACES)} to tune, got {name!r}")
    space = SPACES[name]
    t0 = time.perf_counter()
    target = evaluate("mgc", {}, horizon, plant)
    lo = np.array([b[0] for b in space.log10_bounds])
    hi = np.array([b[1] for b in space.log10_bounds])
    history = []
    bar = tqdm(total=samples + refine, desc=f"tune {name}", disable=not progress)

    def run(z):
        z = np.clip(z, lo, hi)
        x = 10.0 ** z
        m = evaluate(name, space.to_kwargs(x), horizon, plant)
        history.append({"gains": dict(zip(space.names, x.tolist())), "metrics": m,
                        "feasible": feasible(m, target)})
        bar.update(1)
        return _penalised(m, target)

    sobol = qmc.Sobol(d=len(lo), scramble=True, seed=seed)
    pts = qmc.scale(sobol.random(samples), lo, hi)
    scores = [run(z) for z in pts]
    best = pts[int(np.argmin(scores))]
    minimize(run, best, method="Nelder-Mead",
             options={"maxfev": refine, "xatol": 1e-3, "fatol": 1e-6, "initial_simplex": None})
    bar.close()
    feasible_runs = [h for h in history if h["feasible"]]
    pool = feasible_runs or [h for h in history if h["metrics"]["status"] == "ok"]
    winner = min(pool, key=lambda h: h["metrics"]["e_rms_p"])
    z = np.log10([winner["gains"][k] for k in space.names])
    return {
        "controller": name,
        "gains": space.to_kwargs(10.0 ** z),
        "search_gains": winner["gains"],
        "feasible": winner["feasible"],
        "metrics": winner["metrics"],
        "mgc_effort": {"tau_rms": target["tau_rms"], "tau_peak": target["tau_peak"],
                       "tau_feedback_rms": target.get("tau_feedback_rms"), "e_rms_p": target["e_rms_p"]},
        "constraints": {"tau_rms_band": TAU_RMS_BAND, "peak_margin": PEAK_MARGIN},
        "search": {"horizon_s": horizon, "samples": samples, "refine": refine, "seed": seed, "plant": plant,
                   "log10_bounds": dict(zip(space.names, map(list, space.log10_bounds))),
                   "evaluations": len(history), "feasible_evaluations": len(feasible_runs),
                   "wall_time_s": time.perf_counter() - t0},
        "command": "amgc " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith("amgc") else
                   f"amgc tune --controller {name} --horizon {horizon:g} --samples {samples} --refine {refine} --seed {seed}",
    }


def write_tuned(records: list[dict], path: Path) -> Path:
    """Merge tuning records into the gains file the reproduction reads."""
    path = Path(path)
    doc = json.loads(path.read_text()) if path.is_file() else {"controllers": {}}
    doc["note"] = ("Benchmark gains from `amgc tune`: lowest e_rms_p on S1 with tau_rms within ±2 % of MGC's "
                   "and every joint's peak |tau| at most MGC's + 10 %.")
    for r in records:
        doc["controllers"][r["controller"]] = r
    path.write_text(json.dumps(doc, indent=2))
    return path
