"""One run (the Dask task :func:`execute_run`, which never raises) and running many of them,
locally or on a Dask cluster.

Part of :mod:`amgc.experiments.study` (see its docstring for the whole pipeline).
"""

from __future__ import annotations

import logging
import math
import os
import time
from typing import Any

import numpy as np

from amgc.errors import InputError
from amgc.experiments.study.plan import cached_robot, contact_setup, run_reference
from amgc.experiments.study.spec import DEFAULT_TIMEOUT_S, STATUSES
from amgc.experiments.study.store import error_result


class RunTimeoutError(RuntimeError):
    """A study run exceeded its ``run.timeout`` (becomes an ``error`` row)."""


def build_plant_robot(robot, scenario_density: float, plant: dict):
    """The plant's robot: the scenario's density, then the perturbations in their canonical order."""
    from amgc.experiments import perturbations as pert

    r = robot.with_density_scale(scenario_density) if scenario_density != 1.0 else robot
    if "density" in plant:
        r = pert.scale_density(r, plant["density"])
    if "inertia" in plant:
        r = pert.scale_inertia(r, plant["inertia"])
    if "com" in plant:
        r = pert.shift_com(r, plant["com"])
    if "congruence" in plant:
        r = pert.congruence(r, [None if A is None else np.asarray(A) for A in plant["congruence"]])
    if "payload" in plant:
        p = plant["payload"]
        r = pert.add_tip_payload(r, p["mass"], p["radius"], p["offset"])
    return r


def _metric_columns(result, joint_names: list[str]) -> dict[str, float]:
    from amgc.sim.metrics import METRIC_KEYS

    from amgc.sim.metrics import CONTACT_METRIC_KEYS as CONTACT_KEYS

    cols = {k: math.nan for k in (*METRIC_KEYS, "tau_feedback_rms")}
    if result is not None and "contact_task" in result.meta:  # issue 16: the contact metrics too
        cols.update({k: math.nan for k in CONTACT_KEYS})
    cols.update({f"tau_peak.{j}": math.nan for j in joint_names})
    if result is None or len(result.t) < 1:
        return cols
    for k, v in result.metrics().items():
        if isinstance(v, (list, tuple, np.ndarray)):
            for j, x in zip(joint_names, v):
                cols[f"{k}.{j}"] = math.nan if x is None else float(x)
        else:
            cols[k] = math.nan if v is None else float(v)
    return cols


def _make_controller(name: str, robot, gains: dict, plant_wrench_diagnostics: bool):
    """The controller, without the plant-wrench (power-flow) diagnostics unless asked for:
    they are not metrics and cost one plant dynamics pass per tick."""
    from amgc.control.registry import controller_class, make_controller

    if not plant_wrench_diagnostics and "plant_wrench_diagnostics" not in gains:
        declared = getattr(controller_class(name), "GAINS", None)
        if declared is not None and "plant_wrench_diagnostics" in declared.names:
            return make_controller(name, robot, plant_wrench_diagnostics=False, **gains)
        controller = make_controller(name, robot, **gains)  # a controller without the option
        controller.wants_plant_wrench = False  # what simulate() reads
        return controller
    return make_controller(name, robot, **gains)


def execute_run(params: dict) -> dict:
    """Run one study sample (the Dask task): build everything from ``params``, simulate, and
    return the result columns (status, message, metrics, plant masses, timing). Never raises."""
    t0 = time.perf_counter()
    out: dict[str, Any] = {"run_id": params.get("run_id"), "status": "error", "message": "", "t_end": math.nan}
    result = None
    joint_names: list[str] = []
    try:
        from amgc.errors import DivergenceError
        from amgc.experiments.scenarios import get_scenario
        from amgc.sim.closed_loop import simulate
        from amgc.sim.measurement import Measurement
        from amgc.sim.plants import make_plant

        run, pl = params["run"], params["plant"]
        robot = cached_robot(params["robot"])
        joint_names = robot.joint_names
        setup = contact_setup(robot, params["robot"], run)  # issue 16: None in free space
        scenario = get_scenario(run["scenario"] if setup is None else "tracking")
        if "plant_density" in run:  # #12
            from amgc.experiments.scenarios import with_plant_density

            scenario = with_plant_density(scenario, run["plant_density"])
        reference = run_reference(robot, params["robot"], run)
        plant_robot = build_plant_robot(robot, scenario.density_scale, pl)
        out["plant.total_mass"] = plant_robot.total_mass
        for b in plant_robot.bodies:
            out[f"plant.mass.{b.name}"] = b.mass
        if setup is None:
            controller = _make_controller(params["controller"], robot, params["gains"],
                                          run["plant_wrench_diagnostics"])
            plant = make_plant(run["plant"], plant_robot, dt=run["dt"], substeps=run["substeps"],
                               friction_viscous=pl.get("friction_viscous", 0.0),
                               friction_coulomb=pl.get("friction_coulomb", 0.0))
        q0, dq0 = scenario.initial_state(reference)
        if "q0_offset_deg" in pl:  # #12: perturbations.initial
            q0 = q0 + np.deg2rad(np.asarray(pl["q0_offset_deg"], dtype=float))
        m = params.get("measurement")
        measurement = None if m is None else Measurement(
            noise_q=tuple(m["noise_q"]) if isinstance(m["noise_q"], list) else m["noise_q"],
            noise_dq=tuple(m["noise_dq"]) if isinstance(m["noise_dq"], list) else m["noise_dq"],
            delay_ticks=m["delay_ticks"], seed=m["seed"])
        limit = float(run.get("timeout", DEFAULT_TIMEOUT_S))

        def watchdog(done: int, total: int) -> None:  # called by simulate every 500 ticks
            if time.perf_counter() - t0 > limit:
                raise RunTimeoutError(f"run.timeout: the run took longer than {limit:g} s (tick {done} of"
                                      f" {total}); raise run.timeout if it is just slow")

        try:
            if setup is not None:  # issue 16: a contact scenario, its port and its surface
                from amgc.experiments.contact_tasks import run_contact

                result = run_contact(
                    setup.name, params["controller"], setup=setup, plant=run["plant"], plant_robot=plant_robot,
                    duration=run["duration"], dt=run["dt"], substeps=run["substeps"], gains=params["gains"],
                    plant_options={k: pl.get(k, 0.0) for k in ("friction_viscous", "friction_coulomb")},
                    simulate_options=dict(q0=q0, dq0=dq0, torque_limit=pl.get("torque_limit"),
                                          velocity_bound=run["velocity_bound"], measurement=measurement,
                                          label=params["label"], progress_callback=watchdog))
            else:
                result = simulate(controller, reference, duration=run["duration"], plant=plant, dt=run["dt"],
                                  q0=q0, dq0=dq0, torque_limit=pl.get("torque_limit"),
                                  velocity_bound=run["velocity_bound"], progress=False, measurement=measurement,
                                  label=params["label"], progress_callback=watchdog)
            out["status"] = "ok"
        except DivergenceError as exc:
            result = exc.result
            out["status"], out["message"] = "diverged", str(exc)
        if result is not None and len(result.t):
            out["t_end"] = float(result.t[-1])
    except Exception as exc:  # a row, never a crashed study
        out["status"], out["message"] = "error", f"{type(exc).__name__}: {exc}"
    try:
        out.update(_metric_columns(result, joint_names))
    except Exception as exc:
        out.update(_metric_columns(None, joint_names))
        if out["status"] == "ok":
            out["status"], out["message"] = "error", f"metrics failed: {type(exc).__name__}: {exc}"
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def _execute(todo: list[dict], workers: int | None, scheduler: str | None, on_result, progress: bool) -> None:
    """Run ``todo`` (``{"run_id", "params"}``) and call ``on_result(run, result)`` as each finishes."""
    from tqdm.auto import tqdm

    bar = tqdm(total=len(todo), desc="amgc study", unit="run", disable=not progress, dynamic_ncols=True)
    counts = {s: 0 for s in STATUSES}

    def done(run, res):
        on_result(run, res)
        counts[res.get("status", "error")] = counts.get(res.get("status", "error"), 0) + 1
        bar.update(1)
        bar.set_postfix(ok=counts["ok"], diverged=counts["diverged"], error=counts["error"], refresh=False)

    try:
        if not todo:
            return
        if workers == 0 and scheduler is None:  # in this process (debugging)
            for run in todo:
                done(run, execute_run(run["params"]))
            return
        from distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="30s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"scheduler: cannot connect to the Dask scheduler at {scheduler!r}: {exc}") from None
        else:
            n = max(1, min(workers or os.cpu_count() or 1, len(todo)))
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR)
            client = Client(cluster)
        try:
            futures = {}
            for run in todo:
                fut = client.submit(execute_run, run["params"], key=f"amgc-study-{run['run_id']}", retries=0)
                futures[fut.key] = (fut, run)
            for fut in as_completed([f for f, _ in futures.values()]):
                run = futures[fut.key][1]
                try:
                    res = fut.result()
                except Exception as exc:  # e.g. a worker that died
                    res = error_result(run["run_id"], exc)
                done(run, res)
                fut.release()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    finally:
        bar.close()

