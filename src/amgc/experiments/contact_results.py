"""The measured contact results of docs/CONTACT.md and the report (``amgc reproduce``).

Contact runs go through the Python closed loop (a few ms per tick: the full ``plate-press`` is
64 s of simulated time), too slow for the default ``amgc reproduce``. They are measured once by

    python -m amgc.experiments.contact_results plate-press [--workers 2]
    python -m amgc.experiments.contact_results table-press --densities 1 [--workers 2]
    python -m amgc.experiments.contact_results plate-press --power-flows --controllers mgc,amgc \
        --densities 1,0.9 --duration 10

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


def power_flow_summary(result) -> tuple[dict, dict]:
    """eq. ``eq:vpf`` in a contact run with the power flows on: the summary (the work of each
    module's flow ``int p_i dt``, of the port's ``int p_{n+1} dt`` [J], and the largest
    ``|power_balance|`` against the largest flow [W]) and the thinned series (``p_i`` per
    module, ``p_port``, ``module_power``, ``power_residual``, ``power_balance``)."""
    d, t = result.diagnostics, result.t
    p = d["power_flow"]
    flows = np.column_stack([p, d["port_power_flow"], d["module_power"], d["power_residual"]])
    summary = {"module_work": [float(x) for x in np.trapezoid(p, t, axis=0)],
               "port_work": float(np.trapezoid(d["port_power_flow"][:, 0], t)),
               "max_abs_flow": float(np.nanmax(np.abs(flows))),
               "max_abs_balance": float(np.nanmax(np.abs(d["power_balance"])))}
    idx = thinned_indices(t, result.meta["contact_task"]["t_trace"] + 1.0)
    series = {"p_i": _round(p[idx].T), **{k: _round(d[name][idx, 0]) for k, name in (
        ("p_port", "port_power_flow"), ("module_power", "module_power"), ("power_residual", "power_residual"),
        ("power_balance", "power_balance"))}}
    return summary, series


def run_one(scenario: str, controller: str, density: float, arm: str | None = None,
            duration: float | None = None, plant: str = "mujoco", power_flows: bool = False) -> dict:
    """One row of the results file (with its figure series): status, the contact metrics, the
    tip port's energy balance [J] and the wall time [s]; with ``power_flows`` (MGC, AMGC) the
    virtual power flows of eq. ``eq:vpf`` too (:func:`power_flow_summary`)."""
    from amgc.errors import DivergenceError
    from amgc.experiments.contact_tasks import run_contact
    from amgc.sim.contact import energy_balance

    robot = _robot_for(scenario, arm)
    try:
        r = run_contact(scenario, controller, robot=robot, plant=plant, density_scale=density,
                        duration=duration, gains={"plant_wrench_diagnostics": True} if power_flows else None)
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
        if power_flows:
            row["power_flows"], more = power_flow_summary(r)
            row["series"].update(more)
    return row


def _run_args(args):
    return run_one(*args)


def measure(scenario: str, *, controllers=CONTROLLERS, densities=DENSITIES, arms=None,
            duration: float | None = None, workers: int = 1, out: str | Path | None = None,
            command: str | None = None, progress: bool = True, power_flows: bool = False) -> dict:
    """Run the scenario's grid and write its section into the results file ``out`` (default
    the package's; the section ``SCENARIO`` or, with ``power_flows``, ``SCENARIO power
    flows``); returns the section."""
    if scenario == "plate-press":
        jobs = [(scenario, c, d, None, duration, "mujoco", power_flows) for c in controllers for d in densities]
    elif scenario == "table-press":
        arms = arms or tuple(TABLE_ARMS)
        jobs = [(scenario, c, d, a, duration, "mujoco", power_flows) for a in arms for c in controllers
                for d in densities]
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
               "versions": _versions(), "duration_override_s": duration, "scenario": scenario,
               "power_flows": power_flows, "rows": rows}
    path = Path(out) if out is not None else results_path()
    doc = load_results(path)
    doc[f"{scenario} power flows" if power_flows else scenario] = section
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
    measure("plate-press", **POWER_FLOW_RUNS, workers=workers or 1, out=out, progress=progress,
            command=command, power_flows=True)
    return Path(out)


#: The power-flow section of the package's file: MGC and AMGC, nominal and x0.9, 10 s of plate-press.
POWER_FLOW_RUNS = {"controllers": ("mgc", "amgc"), "densities": (1.0, 0.9), "duration": 10.0}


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
    ap.add_argument("--power-flows", action="store_true",
                    help="MGC/AMGC with the virtual power flows of eq:vpf recorded (section 'SCENARIO power flows')")
    a = ap.parse_args(argv)
    if a.power_flows and not set(a.controllers.split(",")) <= {"mgc", "amgc"}:
        ap.error("--power-flows: the power flows are MGC's and AMGC's; give --controllers mgc,amgc")
    argv = sys.argv[1:] if argv is None else argv
    measure(a.scenario, controllers=tuple(a.controllers.split(",")),
            densities=tuple(float(x) for x in a.densities.split(",")), arms=tuple(a.arms.split(",")),
            duration=a.duration, workers=a.workers, out=a.out, power_flows=a.power_flows,
            command="python -m amgc.experiments.contact_results " + " ".join(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
