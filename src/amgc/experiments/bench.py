"""``amgc bench``: speed measured against Pinocchio in the same run (never asserted in tests).

For the benchmark 4R and Panda (7 joints, from example-robot-data when installed) it times,
with warm-up and repeats (median and spread over ``repeats`` rounds, µs per call):
Pinocchio's ``rnea`` and ``aba`` (the yardstick), our ``inverse_dynamics`` and
``forward_dynamics``, one control step of each controller, then the closed loop (S1 with MGC
for 60 s on each plant, as a real-time factor: the median of three runs on the native plant) and,
optionally, the full ``amgc reproduce``.
Ratios to ``pin.rnea`` are reported beside the absolute numbers: each round times one batch of
every call back to back, and a ratio is the median over the rounds of the round's ratio, so a
slower or faster minute of a shared machine moves both sides of it.
"""

from __future__ import annotations

import json
import re
import sys
import tempfile
import time
import timeit
import warnings
from pathlib import Path
from typing import Callable

import numpy as np

CONTROLLERS = ("mgc", "amgc", "vdc", "gic", "ctc", "slotine-li", "lee-natural")


def _calls_per_batch(fn: Callable[[], object], target_s: float, timer=timeit.timeit) -> int:
    """How many calls of ``fn`` (warmed up: compiled, caches filled) take about ``target_s``."""
    fn()
    return max(1, int(target_s / max(timer(fn, number=1), 1e-7)))


def time_rounds(fns: dict[str, Callable[[], object]], reference: str, repeats: int = 7,
                target_s: float = 0.05, timer=timeit.timeit) -> dict[str, dict]:
    """Per-call times [µs] of every callable of ``fns`` in ``repeats`` rounds; each round times
    one batch (~``target_s``) of each callable, back to back, so the ratio to ``reference``
    is taken within a round and a slower or faster minute of the machine moves both sides.
    Each entry: median, min, max over the rounds, calls per batch, and ``ratio``: the median
    over the rounds of the round's time over ``reference``'s. ``timer(fn, number=N)``: seconds
    for ``N`` calls (:func:`timeit.timeit`)."""
    if reference not in fns:
        raise ValueError(f"reference: expected one of {sorted(fns)}, got {reference!r}")
    calls = {name: _calls_per_batch(fn, target_s, timer) for name, fn in fns.items()}
    per = {name: np.empty(repeats) for name in fns}
    for r in range(repeats):
        for name, fn in fns.items():
            per[name][r] = timer(fn, number=calls[name]) / calls[name] * 1e6
    return {name: {"median_us": float(np.median(t)), "min_us": float(t.min()), "max_us": float(t.max()),
                   "calls": calls[name], "ratio": float(np.median(t / per[reference]))}
            for name, t in per.items()}


def _panda():
    import amgc

    try:
        import site
        import sys

        for root in [sys.prefix, *site.getsitepackages()]:
            p = Path(root) / "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
            if p.is_file():
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    return amgc.Robot.from_urdf(p, tip="panda_link8")
    except Exception:  # pragma: no cover
        return None
    return None


def _controller_gains(name: str, robot) -> dict:
    """Gains for the light Panda (the defaults are the 9.35 t 4R's)."""
    if robot.name.startswith("heavy_duty_4r"):
        return {}
    if name in ("mgc", "amgc"):
        return {"Gamma": [10.0] * 6, "Kv": 20.0 * robot.spatial_inertias}
    return {}


def bench_robot(robot, repeats: int = 7) -> dict:
    """Per-call timings for one robot."""
    import pinocchio as pin

    from amgc.control.registry import make_controller
    from amgc.model.pinocchio_bridge import to_pinocchio

    rng = np.random.default_rng(0)
    n = robot.dof
    q, dq, ddq, tau = (rng.normal(scale=0.3, size=n) for _ in range(4))
    model = to_pinocchio(robot)
    pdata = model.createData()
    data = robot.create_data()
    out: dict = {"robot": robot.name, "dof": n}
    fns: dict[str, Callable[[], object]] = {
        "pin_rnea": lambda: pin.rnea(model, pdata, q, dq, ddq),
        "pin_aba": lambda: pin.aba(model, pdata, q, dq, tau),
        "inverse_dynamics": lambda: robot.inverse_dynamics(q, dq, ddq, data),
        "forward_dynamics": lambda: robot.forward_dynamics(q, dq, tau, data),
    }
    # Small tracking errors keep the adaptive estimates bounded over thousands of repeated calls.
    q_d, dq_d = q + 1e-4, dq.copy()
    for name in CONTROLLERS:
        try:
            ctrl = make_controller(name, robot, **_controller_gains(name, robot))
        except Exception as exc:  # pragma: no cover - reported, not fatal
            out[f"{name}_step"] = {"error": str(exc)}
            continue
        ctrl.reset()
        fns[f"{name}_step"] = (lambda c: lambda: c.step(0.0, q, dq, q_d, dq_d, ddq))(ctrl)
    timed = time_rounds(fns, "pin_rnea", repeats)
    out.update((name, {k: v for k, v in t.items() if k != "ratio"}) for name, t in timed.items())
    out["ratios_to_pin_rnea"] = {name: t["ratio"] for name, t in timed.items()}
    return out


def bench_closed_loop(plants=("native", "pinocchio", "mujoco"), duration: float = 60.0, runs: int = 3) -> dict:
    """Real-time factors of S1 (MGC, paper gains, circle) for ``duration`` s on each plant: the
    median of ``runs`` runs on the native plant (a 60 s run takes ~0.3 s there, so one run is a
    noisy sample on a shared machine), one run on the others (~10 s each).

    ``rtf`` counts the closed loop (controller, plant, recording) as ``simulate`` reports it in
    ``meta["wall_time_s"]``; ``rtf_end_to_end`` also counts building the controller, sampling
    the reference on a fresh grid (its inverse kinematics) and the post-processing.
    """
    import amgc
    from amgc.control.registry import make_controller
    from amgc.experiments.scenarios import get_scenario
    from amgc.sim.closed_loop import simulate
    from amgc.sim.references import COMPILED_SAMPLING_MIN, make_reference

    robot = amgc.robots.heavy_duty_4r()
    q0, dq0 = get_scenario("nominal").initial_state(make_reference("circle", robot))
    # warm: the long-grid sampling kernels loaded too (the 0.05 s warm-up samples by numpy)
    make_reference("circle", robot).sample(np.arange(COMPILED_SAMPLING_MIN) * 1e-3)
    out = {}
    for plant in plants:
        warm = make_reference("circle", robot)
        simulate(make_controller("mgc", robot), warm, duration=0.05, plant=plant, q0=q0, dq0=dq0, progress=False)
        walls, loops = [], []
        for _ in range(runs if plant == "native" else 1):
            ref = make_reference("circle", robot)  # a fresh reference: no cached samples
            t0 = time.perf_counter()
            res = simulate(make_controller("mgc", robot), ref, duration=duration, plant=plant, q0=q0, dq0=dq0,
                           progress=False)
            walls.append(time.perf_counter() - t0)
            loops.append(res.meta["wall_time_s"])
        wall, loop = float(np.median(walls)), float(np.median(loops))
        out[plant] = {"duration_s": duration, "wall_s": wall, "loop_wall_s": loop, "rtf": duration / loop,
                      "rtf_end_to_end": duration / wall, "runs": len(walls),
                      "rtf_runs": [duration / t for t in loops], "rtf_end_to_end_runs": [duration / t for t in walls]}
    return out


def bench(quick: bool = False, reproduce: bool = False, repeats: int = 7, hil_seconds: float = 0.0) -> dict:
    """Everything ``amgc bench`` reports; ``quick`` shortens the closed-loop run to 10 s;
    ``hil_seconds`` > 0 adds the hardware-in-the-loop timings (:func:`bench_hil`)."""
    robots = [__import__("amgc").robots.heavy_duty_4r()]
    panda = _panda()
    if panda is not None:
        robots.append(panda)
    doc: dict = {"robots": [bench_robot(r, repeats) for r in robots]}
    horizon = 10.0 if quick else 60.0
    doc["closed_loop"] = bench_closed_loop(duration=horizon)
    r4 = doc["robots"][0]
    doc["summary"] = {
        "pin_rnea_us": r4["pin_rnea"]["median_us"],
        "pin_aba_us": r4["pin_aba"]["median_us"],
        "inverse_dynamics_us": r4["inverse_dynamics"]["median_us"],
        "forward_dynamics_us": r4["forward_dynamics"]["median_us"],
        **{f"{c.replace('-', '_')}_step_us": r4[f"{c}_step"].get("median_us") for c in CONTROLLERS},
        **{f"sim_rtf_{p}": v["rtf"] for p, v in doc["closed_loop"].items()},
        **{f"sim_rtf_{p}_end_to_end": v["rtf_end_to_end"] for p, v in doc["closed_loop"].items()},
        "sim_horizon_s": horizon,
    }
    if panda is not None:
        rp = doc["robots"][1]
        doc["summary"].update({
            "panda_pin_rnea_us": rp["pin_rnea"]["median_us"],
            "panda_inverse_dynamics_us": rp["inverse_dynamics"]["median_us"],
            "panda_mgc_step_us": rp["mgc_step"].get("median_us"),
            "panda_amgc_step_us": rp["amgc_step"].get("median_us"),
        })
    if reproduce:
        from amgc.experiments.reproduce import reproduce as run_reproduce

        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_reproduce(tmp, quick=quick, progress=False)
            doc["summary"]["reproduce_s"] = time.perf_counter() - t0
            doc["summary"]["reproduce_quick"] = quick
    else:
        doc["summary"]["reproduce_s"] = None
        doc["summary"]["reproduce_note"] = "not measured: pass --reproduce (runs the full study)"
    if quick:
        doc["summary"]["note"] = "--quick: closed loop over 10 s instead of 60 s"
    if hil_seconds:
        doc["hil"] = bench_hil(hil_seconds, robots=robots)
        for key, v in doc["hil"].items():
            if key == "machine_floor":
                continue
            for name in ("period_p50_us", "period_p99_us", "period_max_us", "latency_p50_us", "latency_p99_us",
                         "latency_max_us", "misses_per_1e5_ticks"):
                doc["summary"][f"hil_{key}_{name}"] = v.get(name)
    return doc


def format_table(doc: dict) -> str:
    """A readable table of ``bench``'s output."""
    lines = []
    for r in doc["robots"]:
        ratios = r["ratios_to_pin_rnea"]
        lines.append(f"{r['robot']} ({r['dof']} joints)")
        lines.append(f"  {'what':<22} {'median µs':>10} {'min':>8} {'max':>8} {'× pin.rnea':>11}")
        for k, v in r.items():
            if isinstance(v, dict) and "median_us" in v:
                lines.append(f"  {k:<22} {v['median_us']:>10.2f} {v['min_us']:>8.2f} {v['max_us']:>8.2f}"
                             f" {ratios[k]:>11.2f}")
    lines.append("closed loop, S1 with MGC (heavy 4R):")
    for p, v in doc["closed_loop"].items():
        lines.append(f"  {p:<10} {v['duration_s']:.0f} s simulated: loop {v['loop_wall_s']:.2f} s (real-time factor"
                     f" {v['rtf']:.1f}); end to end {v['wall_s']:.2f} s ({v['rtf_end_to_end']:.1f})")
    if doc.get("hil"):
        lines.append("hardware in the loop at 1 kHz (robot process over UDP; µs; misses per 1e5 ticks):")
        lines.append(f"  {'run':<14} {'ticks':>7} {'period p50':>10} {'p99':>8} {'max':>8} {'latency p50':>11}"
                     f" {'p99':>7} {'max':>8} {'misses/1e5':>10} {'trips':>5}")
        floor = doc["hil"].get("machine_floor")
        if floor:
            lines.append(f"  machine floor: 1 ms SCHED_FIFO sleeps oversleep p99 {floor['oversleep_p99_us']:.1f} µs,"
                         f" max {floor['oversleep_max_us']:.0f} µs,"
                         f" {floor['over_900us_per_1e5']:.1f} per 1e5 by > 900 µs")
        for key, v in doc["hil"].items():
            if key == "machine_floor":
                continue
            lines.append(f"  {key:<14} {v['ticks']:>7} {v['period_p50_us']:>10.1f} {v['period_p99_us']:>8.1f}"
                         f" {v['period_max_us']:>8.1f} {v['latency_p50_us']:>11.1f} {v['latency_p99_us']:>7.1f}"
                         f" {v['latency_max_us']:>8.1f} {v['misses_per_1e5_ticks']:>10.1f} {v['safety_trips']:>5}")
    s = doc["summary"]
    if s.get("reproduce_s") is not None:
        lines.append(f"amgc reproduce{' --quick' if s.get('reproduce_quick') else ''}: {s['reproduce_s']:.1f} s")
    else:
        lines.append(f"amgc reproduce: {s.get('reproduce_note')}")
    return "\n".join(lines)


def to_json(doc: dict) -> str:
    return json.dumps(doc)


# ---------------------------------------------------------------------------- hardware in the loop (issue 17)
def hil_case(robot, controller: str):
    """Controller, reference, initial state and plant robot of a ``bench_hil`` run: the 4R on
    S2 (``adaptive-minus10``, circle), other robots tracking ``joint-sine`` about the default
    home (closed form: long runs need no inverse kinematics)."""
    from amgc.control.registry import make_controller
    from amgc.experiments.scenarios import get_scenario
    from amgc.sim.references import default_home, make_reference

    if robot.name.startswith("heavy_duty_4r"):
        ref = make_reference("circle", robot)
        scenario = get_scenario("adaptive-minus10")
        plant_robot = robot.with_density_scale(scenario.density_scale)
    else:
        ref = make_reference("joint-sine", robot, q_home=default_home(robot))
        scenario = get_scenario("tracking")
        plant_robot = robot
    q0, dq0 = scenario.initial_state(ref)
    return make_controller(controller, robot, **_controller_gains(controller, robot)), ref, q0, dq0, plant_robot


def bench_hil(seconds: float = 10.0, robots=None, controllers=("mgc", "amgc"), plant: str = "native",
              compare: bool = True) -> dict:
    """Timing of :func:`amgc.hardware.run_hil` at 1 kHz against the simulated robot process,
    per robot and controller: period, latency, deadline misses per 1e5 ticks, trips; with
    ``compare`` also how far the run's tracking is from the same :func:`~amgc.sim.closed_loop.simulate`
    run (``e_rms_p`` both ways, the largest joint difference, the ticks whose command the robot
    did not get in time)."""
    from amgc.hardware import SimulatedRobot, run_hil
    from amgc.hardware.sim_robot import LOG_COMMAND_ON_TIME
    from amgc.sim.closed_loop import simulate

    if robots is None:
        robots = [__import__("amgc").robots.heavy_duty_4r()]
        panda = _panda()
        if panda is not None:
            robots.append(panda)
    from amgc.hardware.realtime import sleep_jitter

    out = {"machine_floor": sleep_jitter(min(seconds, 20.0))}
    for robot in robots:
        tag = ("4r" if robot.name.startswith("heavy_duty_4r")
               else re.split(r"[^a-z0-9]", robot.name.lower())[0] or "robot")
        for name in controllers:
            ctrl, ref, q0, dq0, plant_robot = hil_case(robot, name)
            ref.sample(np.arange(int(round(seconds / 1e-3)) + 1) * 1e-3)  # cached: before the robot starts
            with SimulatedRobot(plant_robot, duration=seconds, plant=plant, q0=q0, dq0=dq0) as sim:
                res = run_hil(ctrl, ref, sim, duration=seconds, q0=q0, dq0=dq0, plant_robot=plant_robot)
            rec = {k: v for k, v in res.meta["hil"].items()}
            trips = res.meta["safety"]["trips"]
            rec.update(status=res.status, message=res.meta["message"], e_rms_p=res.metrics()["e_rms_p"],
                       first_trip=f"{trips[0]['cause']} at {trips[0]['t']:.2f} s" if trips else "",
                       realtime_not_set=res.meta["realtime"]["runner"]["not_set"])
            if compare:
                ctrl2, ref2, *_ = hil_case(robot, name)
                sim_res = simulate(ctrl2, ref2, duration=seconds, plant_robot=plant_robot, q0=q0, dq0=dq0,
                                   progress=False)
                K = len(res.q)
                flags = res.diagnostics["robot_flags"].astype(int)[:-1]
                rec.update(simulate_e_rms_p=sim_res.metrics()["e_rms_p"],
                           max_abs_q_diff_vs_simulate=float(np.abs(res.q - sim_res.q[:K]).max()),
                           max_tip_diff_vs_simulate_m=float(np.linalg.norm(
                               res.T_tip[:, :3, 3] - sim_res.T_tip[:K, :3, 3], axis=1).max()),
                           commands_not_on_time=int((flags & LOG_COMMAND_ON_TIME == 0).sum()))
            out[f"{tag}_{name}"] = rec
            print(f"amgc bench --hil: {tag}_{name}: latency p99 {rec['latency_p99_us']:.1f} µs,"
                  f" {rec['deadline_misses']} deadline misses in {rec['ticks']} ticks", file=sys.stderr)
    return out
