"""The measured contact results of docs/CONTACT.md and the report (``amgc reproduce``).

Contact runs go through the Python closed loop (a few ms per tick: the full ``plate-press`` is
64 s of simulated time), too slow for the default ``amgc reproduce``. They are measured once by

    python -m amgc.experiments.contact_results plate-press [--workers 2]
    python -m amgc.experiments.contact_results table-press [--workers 2]

which run every (controller, plant density) of the scenario on MuJoCo and write one section per
scenario into the package file ``amgc/data/contact_results.json`` (or ``--out``): the command
and the date it ran, the library versions, one row per run (status, the contact metrics,
the tip port's energy balance, wall time) and, for the figures, the normal force, the path in
the surface and the tip-port power of every run on a thinned time grid (every 10th sample
until 1 s into the circle, every 200th after). The report renders its contact
section from that file (:func:`amgc.experiments.report.write_contact_section`);
``amgc reproduce --contact`` re-measures it first.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from amgc.experiments.contact_tasks import REPORT_KEYS

#: The runs of each scenario: controllers x plant density scales (docs/CONTACT.md).
CONTROLLERS = ("mgc", "amgc", "gic", "ctc")
DENSITIES = (1.0, 0.9, 1.1)
#: The arms of ``table-press`` (example-robot-data URDF name, tip frame).
TABLE_ARMS = {"panda": ("panda", "panda_hand"), "ur5": ("ur5", "tool0")}


def results_path() -> Path:
    """The package's measured contact results (``amgc/data/contact_results.json``)."""
    return Path(__file__).resolve().parent.parent / "data" / "contact_results.json"


def load_results(path: str | Path | None = None) -> dict:
    """The stored results (``{}`` when the file does not exist)."""
    p = Path(path) if path is not None else results_path()
    if not p.is_file():
        return {}
    return json.loads(p.read_text())


def _round(a, digits: int = 6) -> list:
    """A float array as a JSON list with ``digits`` significant digits (NaN as None)."""
    a = np.asarray(a, dtype=float)
    out = [float(f"{x:.{digits}g}") if np.isfinite(x) else None for x in a.ravel()]
    return np.array(out, dtype=object).reshape(a.shape).tolist()


def thinned_indices(t: np.ndarray, t_fine_end: float, fine: int = 10, coarse: int = 200) -> np.ndarray:
    """Every ``fine``-th sample before ``t_fine_end`` [s], every ``coarse``-th after, and the last."""
    k = np.arange(len(t))
    keep = ((t < t_fine_end) & (k % fine == 0)) | ((t >= t_fine_end) & (k % coarse == 0))
    keep[-1] = True
    return k[keep]


def series_of(result) -> dict:
    """The figure signals of a contact run on the thinned grid: ``t``, ``f_n``, ``f_d`` [N],
    the actual and desired tip centre in the surface frame ``u, w, u_d, w_d`` [m], the
    tip-port power ``port_power`` [W] (``-<F_ext, V_tip>``)."""
    from amgc.sim.contact import port_power, surface_axes

    task = result.meta["contact_task"]
    idx = thinned_indices(result.t, task["t_trace"] + 1.0)
    u, w = surface_axes(task["normal"])
    p, pd = result.tip_position[idx], result.tip_position_desired[idx]
    return {"t": _round(result.t[idx]), "f_n": _round(result.diagnostics["contact_normal_force"][idx]),
            "f_d": _round(result.desired_normal_force()[idx]), "u": _round(p @ u), "w": _round(p @ w),
            "u_d": _round(pd @ u), "w_d": _round(pd @ w), "port_power": _round(port_power(result)[idx]),
            "t_trace": task["t_trace"]}


def _robot_for(scenario: str, arm: str | None):
    if scenario == "plate-press":
        return None
    import warnings

    from amgc.model.robot import Robot
    from amgc.model.robots import EXAMPLE_ROBOTS, example_robot_data_dir

    name, tip = TABLE_ARMS[arm]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Panda's locked fingers
        return Robot.from_urdf(example_robot_data_dir() / EXAMPLE_ROBOTS[name][0], tip, name=arm)


def run_one(scenario: str, controller: str, density: float, arm: str | None = None,
            duration: float | None = None, plant: str = "mujoco") -> dict:
    """One row of the results file (with its figure series): status, the contact metrics, the
    tip port's energy balance [J] and the wall time [s]."""
    from amgc.errors import DivergenceError
    from amgc.experiments.contact_tasks import run_contact
    from amgc.sim.contact import energy_balance

    robot = _robot_for(scenario, arm)
    try:
        r = run_contact(scenario, controller, robot=robot, plant=plant, density_scale=density,
                        duration=duration)
    except DivergenceError as exc:
        if exc.result is None:
            raise
        r = exc.result
    m = r.metrics() if r.status == "ok" else {}
    row = {"scenario": scenario, "arm": arm or "heavy4r", "controller": controller, "label": r.meta["label"],
           "density": density, "plant": plant, "status": r.status, "message": r.meta.get("message", ""),
           "duration_s": float(r.t[-1]) if len(r.t) else 0.0,
           **{k: m.get(k) for k in REPORT_KEYS}, "wall_s": r.meta["wall_time_s"]}
    if r.status == "ok":
        from amgc.experiments.contact_tasks import make_setup

        base = make_setup(scenario, robot).robot if robot is None else robot
        plant_robot = base.with_density_scale(density) if density != 1.0 else base
        row["energy"] = energy_balance(r, plant_robot)
        row["series"] = series_of(r)
    return row


def _run_args(args):
    return run_one(*args)


def measure(scenario: str, *, controllers=CONTROLLERS, densities=DENSITIES, arms=None,
            duration: float | None = None, workers: int = 1, out: str | Path | None = None,
            command: str | None = None, progress: bool = True) -> dict:
    """Run the scenario's grid and write its section into the results file ``out`` (default
    the package's); returns the section."""
    if scenario == "plate-press":
        jobs = [(scenario, c, d, None, duration) for c in controllers for d in densities]
    elif scenario == "table-press":
        arms = arms or tuple(TABLE_ARMS)
        jobs = [(scenario, c, d, a, duration) for a in arms for c in controllers for d in densities]
    else:
        from amgc.errors import UnknownNameError

        raise UnknownNameError(f"scenario: expected plate-press or table-press, got {scenario!r}")
    rows = []
    if workers <= 1:
        for job in jobs:
            rows.append(run_one(*job))
            if progress:
                _print_row(rows[-1])
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            for row in pool.map(_run_args, jobs):
                rows.append(row)
                if progress:
                    _print_row(row)
    from amgc.experiments.reproduce import _versions

    section = {"command": command or f"python -m amgc.experiments.contact_results {scenario}",
               "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
               "versions": _versions(), "duration_override_s": duration, "rows": rows}
    path = Path(out) if out is not None else results_path()
    doc = load_results(path)
    doc[scenario] = section
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dump_results(doc))
    return section


#: The grids of the package's file: plate-press at three densities, table-press at the nominal one.
GRIDS = {"plate-press": {"densities": DENSITIES}, "table-press": {"densities": (1.0,)}}


def measure_all(out: str | Path, *, workers: int | None = 1, command: str | None = None,
                progress: bool = True) -> Path:
    """Both scenarios on their :data:`GRIDS` into the results file ``out``; returns its path."""
    for scenario, grid in GRIDS.items():
        measure(scenario, densities=grid["densities"], workers=workers or 1, out=out, progress=progress,
                command=command)
    return Path(out)


def dump_results(doc: dict) -> str:
    """The results file's text: one line per row (its figure series on the row's line)."""
    lines = ["{"]
    for i, (scenario, section) in enumerate(doc.items()):
        head = {k: v for k, v in section.items() if k != "rows"}
        lines.append(f"{json.dumps(scenario)}: {json.dumps(head, default=float)[:-1]}, \"rows\": [")
        rows = [json.dumps(r, default=float) for r in section["rows"]]
        lines.append(",\n".join(rows))
        lines.append("]}" + ("," if i < len(doc) - 1 else ""))
    lines.append("}")
    return "\n".join(lines) + "\n"


def _print_row(row: dict) -> None:
    short = {k: v for k, v in row.items() if k not in ("series",)}
    print(json.dumps(short, default=float), flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m amgc.experiments.contact_results", description=__doc__.split("\n")[0])
    ap.add_argument("scenario", choices=["plate-press", "table-press"])
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--densities", default=",".join(f"{d:g}" for d in DENSITIES))
    ap.add_argument("--arms", default=",".join(TABLE_ARMS), help="table-press: arms of the catalogue")
    ap.add_argument("--duration", type=float, help="shorter runs (s; for a first look)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", help="results file (default: the package's)")
    a = ap.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    measure(a.scenario, controllers=tuple(a.controllers.split(",")),
            densities=tuple(float(x) for x in a.densities.split(",")), arms=tuple(a.arms.split(",")),
            duration=a.duration, workers=a.workers, out=a.out,
            command="python -m amgc.experiments.contact_results " + " ".join(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
