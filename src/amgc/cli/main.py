"""``amgc`` command-line entry point: one sub-command per job."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from amgc.errors import AmgcError, InputError, InputTypeError


# ----------------------------------------------------------------------------- user errors (#14)
# Every error a user can cause ends as one line ``amgc CMD: error: ...`` and exit status 2; an
# unexpected failure as one line and status 1 (``AMGC_DEBUG=1`` shows its traceback).
class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _number_type(kind: type, test, what: str):
    def parse(text: str):
        try:
            x = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not test(x):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text}")
        return x

    parse.__name__ = what
    return parse


positive_int = _number_type(int, lambda x: x > 0, "a positive integer")
nonnegative_int = _number_type(int, lambda x: x >= 0, "a non-negative integer")
positive_float = _number_type(float, lambda x: np.isfinite(x) and x > 0, "a positive finite number")
nonnegative_float = _number_type(float, lambda x: np.isfinite(x) and x >= 0, "a non-negative finite number")


def parse_gains(text: str | None) -> dict:
    """``--gains`` JSON as a dict, or :class:`InputError` saying what is wrong with it."""
    if not text:
        return {}
    try:
        gains = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"--gains: expected a JSON object, got invalid JSON ({exc.msg} at character"
                         f" {exc.pos}): {text[:80]!r}") from None
    except RecursionError:
        raise InputError("--gains: expected a JSON object, got JSON nested too deeply") from None
    if not isinstance(gains, dict):
        raise InputTypeError(f"--gains: expected a JSON object like '{{\"Kv\": 1500}}', got a JSON"
                             f" {type(gains).__name__}: {text[:80]!r}")
    return gains


def check_out_dir(path: str | None, option: str = "--out") -> Path | None:
    """Create the output directory ``path`` now (before any run) and check it is writable,
    else :class:`InputError` naming ``option``."""
    if path is None:
        return None
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{option}: expected a directory, got the existing file {str(out)!r}")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".amgc-write-check"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"{option}: cannot write to the directory {str(out)!r}: {exc.strerror or exc}") from None
    return out


def check_out_file(path: str, option: str = "--out") -> Path:
    """Check the output file ``path`` can be written (its directory exists or can be made,
    it is not a directory), else :class:`InputError` naming ``option``."""
    out = Path(path)
    if out.is_dir():
        raise InputError(f"{option}: expected a file, got the directory {str(out)!r}")
    check_out_dir(str(out.parent) if str(out.parent) else ".", option)
    return out


def _json_safe(x):
    """``x`` with non-finite floats as ``null`` (strict JSON)."""
    if isinstance(x, float):
        return x if np.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def _load_robot(args: argparse.Namespace):
    import amgc

    for flag, loader in (("urdf", amgc.Robot.from_urdf), ("mjcf", amgc.Robot.from_mjcf)):
        if getattr(args, flag, None):
            if not args.tip:
                raise InputError(f"--{flag} needs --tip LINK (the end of the serial chain)")
            return loader(getattr(args, flag), tip=args.tip)
    if args.robot in ("heavy4r", "heavy_duty_4r"):
        return amgc.robots.heavy_duty_4r(density_scale=getattr(args, "density_scale", 1.0))
    return amgc.robots.load(args.robot)


def add_robot_arguments(p: argparse.ArgumentParser) -> None:
    from amgc.model.robots import EXAMPLE_ROBOTS

    g = p.add_mutually_exclusive_group()
    g.add_argument("--robot", default="heavy4r",
                   help="robot by name: heavy4r (docs/BENCHMARK.md §3 benchmark) or an arm of example-robot-data"
                        f" (the test extra): {', '.join(EXAMPLE_ROBOTS)}")
    g.add_argument("--urdf", help="URDF file of a serial-chain robot (use with --tip)")
    g.add_argument("--mjcf", help="MJCF file (MuJoCo XML) of a serial-chain robot (use with --tip BODY)")
    p.add_argument("--tip", help="tip link, frame or body of the URDF/MJCF chain")


def cmd_info(args: argparse.Namespace) -> int:
    """Print the robot's chain and check it against Pinocchio at a configuration."""
    import pinocchio as pin

    from amgc.model.pinocchio_bridge import to_pinocchio

    robot = _load_robot(args)
    q = np.zeros(robot.dof)
    if robot.name.startswith("heavy_duty_4r"):
        q = np.deg2rad([2.60, 55.81, -80.19, -65.62])
    if args.q is not None:
        q = np.deg2rad(np.array(args.q, dtype=float))
    model = to_pinocchio(robot)
    tau_ours = robot.gravity_torques(q)
    tau_pin = pin.computeGeneralizedGravity(model, model.createData(), q)
    tip = robot.forward_kinematics(q).T_world_tip[:3, 3]
    out = {
        "robot": robot.name,
        "dof": robot.dof,
        "total_mass_kg": robot.total_mass,
        "q_deg": np.rad2deg(q).round(4).tolist(),
        "tip_position_m": tip.round(6).tolist(),
        "gravity_torques_Nm": tau_ours.round(3).tolist(),
        "pinocchio_gravity_torques_Nm": np.asarray(tau_pin).round(3).tolist(),
        "max_relative_difference": float(np.abs(tau_ours - tau_pin).max() / max(np.abs(tau_pin).max(), 1e-12)),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(robot.summary())
        print(f"\nat q = {out['q_deg']} deg:")
        print(f"  tip position      {out['tip_position_m']} m")
        print(f"  gravity torques   {out['gravity_torques_Nm']} N m  (amgc recursions)")
        print(
            f"  Pinocchio         {out['pinocchio_gravity_torques_Nm']} N m"
            f"  (rel. diff {out['max_relative_difference']:.1e})"
        )
    return 0


def build_run(args: argparse.Namespace):
    """Robot, controller, reference, plant robot and initial state from CLI arguments."""
    from amgc.control.registry import make_controller
    from amgc.experiments.scenarios import get_scenario
    from amgc.model.home import is_benchmark_4r
    from amgc.sim.references import default_home, default_reference_name, make_reference

    robot = _load_robot(args)
    is_4r = is_benchmark_4r(robot)
    scenario_name = args.scenario or ("nominal" if is_4r else "tracking")
    scenario = get_scenario(scenario_name)
    ref_name = args.reference or default_reference_name(robot)
    ref_kwargs = {}
    if ref_name in ("pose-circle", "position-circle", "joint-sine"):
        ref_kwargs["q_home"] = np.deg2rad(np.array(args.home, dtype=float)) if args.home else default_home(robot)
    reference = make_reference(ref_name, robot, **ref_kwargs)
    gains = parse_gains(args.gains)
    controller = make_controller(args.controller, robot, dt=args.dt, **gains)
    scenario = _with_plant_density(scenario, getattr(args, "plant_density", None))
    plant_robot = robot.with_density_scale(scenario.density_scale) if scenario.density_scale != 1.0 else robot
    q0, dq0 = scenario.initial_state(reference)
    duration = args.duration if args.duration is not None else scenario.duration
    return robot, controller, reference, plant_robot, q0, dq0, duration, scenario


# -- --plant-density (#12) -----------------------------------------------------------------------
def _with_plant_density(scenario, density):
    """``scenario`` with its plant density scale replaced by ``--plant-density`` (when given)."""
    if density is None:
        return scenario
    from amgc.experiments.scenarios import with_plant_density

    return with_plant_density(scenario, density)


def cmd_simulate(args: argparse.Namespace) -> int:
    """One closed-loop run; metrics as JSON or a table, results and figures to --out."""
    from amgc.errors import DivergenceError
    from amgc.sim.closed_loop import simulate

    out = check_out_dir(args.out)  # before the run: a bad --out must not cost the result
    if args.scenario in _CONTACT_SCENARIOS:  # issue 16: contact scenarios (docs/CONTACT.md)
        return _finish_simulate(args, out, *_contact_run(args))
    _compile_loop_ahead(args)
    robot, controller, reference, plant_robot, q0, dq0, duration, scenario = build_run(args)
    plant = args.plant
    if getattr(args, "plant_model", None):  # the user's MuJoCo scene as the plant (#11)
        from amgc.sim.plants import make_plant

        if args.plant != "mujoco":
            raise InputError("--plant-model needs --plant mujoco")
        plant = make_plant("mujoco", plant_robot, dt=args.dt, substeps=args.substeps, plant_model=args.plant_model)
        plant_robot = None
    try:
        result = simulate(controller, reference, duration=duration, plant=plant, plant_robot=plant_robot,
                          effort_limits=not getattr(args, "no_effort_limits", False),
                          dt=args.dt, substeps=args.substeps, q0=q0, dq0=dq0,
                          progress=False if args.json else None,
                          meta={"scenario": scenario.name, "density_scale": scenario.density_scale})
    except DivergenceError as exc:
        result = exc.result
        print(f"amgc simulate: {exc}", file=sys.stderr)
    return _finish_simulate(args, out, result, robot, controller, reference, scenario.name, duration)


def _compile_loop_ahead(args: argparse.Namespace) -> None:
    """A run on the native plant takes the compiled loop: on a first run, have it compiled in
    a second process while this one compiles the controller's tick (``sim.fast_loop.compile_ahead``;
    docs/PERFORMANCE.md, "First run")."""
    from amgc.compiled import jit_disabled_by_environment

    if args.plant == "native" and not getattr(args, "plant_model", None) and not jit_disabled_by_environment():
        from amgc.sim.fast_loop import compile_ahead

        compile_ahead()


def _finish_simulate(args, out, result, robot, controller, reference, scenario_name, duration) -> int:
    """Metrics to stdout (JSON or a table), result and figures to ``--out``."""
    metrics = result.metrics()
    metrics["torque_unit"] = result.meta.get("torque_unit", "kN m")  # of the tau_* entries (#11)
    metrics["status"] = result.status
    if result.status != "ok":  # when and why, and over how many samples the metrics are
        metrics.update(diverged_at_s=result.meta.get("diverged_at_s"), cause=result.meta.get("cause"),
                       samples=len(result.t))
    metrics = _json_safe(metrics)
    if out is not None:
        result.save(out / "result.npz")
        if len(result.t):
            import matplotlib.pyplot as plt

            kinds = ("tracking", "errors", "torques", "diagnostics")
            for kind in kinds + (("contact",) if "contact_task" in result.meta else ()):
                fig = result.plot(kind)
                fig.savefig(out / f"{kind}.png", dpi=110)
                plt.close(fig)
            from amgc.sim.plotting import animate

            animate(result, robot, out / "animation.gif")
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    if args.json:
        print(json.dumps(metrics, allow_nan=False))
    else:
        from amgc.sim.metrics import metric_unit

        print(f"{controller.name} on {args.plant} plant, reference {reference.name}, scenario {scenario_name},"
              f" {duration:g} s at {1 / args.dt:g} Hz ({result.meta['wall_time_s']:.1f} s wall)")
        for k, v in metrics.items():
            unit = metric_unit(k, metrics.get("torque_unit", "kN m"))
            val = (", ".join("-" if x is None else f"{x:.4g}" for x in v) if isinstance(v, list)
                   else (f"{v:.6g}" if isinstance(v, float) else v))
            print(f"  {k:<18} {val} {unit}")
    return 0 if result.status == "ok" else 3


# ------------------------------------------------------------------ contact scenarios (issue 16)
_CONTACT_SCENARIOS = ("plate-press", "table-press")


def _contact_run(args: argparse.Namespace):
    """``amgc simulate --scenario plate-press|table-press``: the contact run of
    :func:`amgc.experiments.contact_tasks.run_contact` (MuJoCo or native plant)."""
    from amgc.errors import DivergenceError
    from amgc.experiments.contact_tasks import make_setup, run_contact

    robot = _load_robot(args)
    if args.scenario == "plate-press" and not robot.name.startswith("heavy_duty_4r"):
        raise SystemExit("amgc: --scenario plate-press is defined for the heavy 4R (--robot heavy4r)")
    q_home = np.deg2rad(np.array(args.home, dtype=float)) if args.home else None
    setup = make_setup(args.scenario, robot, **({"q_home": q_home} if args.scenario == "table-press" else {}))
    gains = json.loads(args.gains) if args.gains else {}
    force_gains = json.loads(args.force_gains) if args.force_gains else None
    try:
        result = run_contact(args.scenario, args.controller, plant=args.plant, setup=setup,
                             density_scale=args.plant_density or 1.0, duration=args.duration, dt=args.dt,
                             substeps=args.substeps, gains=gains, mode=args.contact_mode,
                             force_gains=force_gains, progress=False if args.json else None)
    except DivergenceError as exc:
        result = exc.result
        print(f"amgc simulate: {exc}", file=sys.stderr)
    from types import SimpleNamespace

    return result, robot, SimpleNamespace(name=result.meta["controller"]), setup.reference, args.scenario, \
        result.meta["duration"]


def cmd_reproduce(args: argparse.Namespace) -> int:
    """The paper's study: table, figures and report in --out."""
    from amgc.experiments.reproduce import reproduce

    check_out_dir(args.out)
    doc = reproduce(args.out, plant=args.plant, quick=args.quick, workers=args.workers,
                    contact=getattr(args, "contact", False))
    bad = [r["key"] for r in doc["runs"] if r["status"] != "ok"]
    print(f"amgc reproduce: {len(doc['runs'])} runs in {doc['wall_time_s']:.1f} s -> {args.out}/"
          f" (metrics.json, table.md, table.csv, report.html, figures){' [QUICK]' if args.quick else ''}")
    if bad:
        print(f"amgc reproduce: runs that diverged: {bad}", file=sys.stderr)
    print((Path(args.out) / "table.md").read_text())
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """Tune every controller alike at matched feedback effort (docs/BENCHMARK.md §7); write the
    gains where the reproduction reads them and the Pareto fronts beside them."""
    from amgc.experiments.tune import Budget, run_tuning, write_tuned

    check_out_file(args.out)
    budget = Budget(samples=args.samples, refine=args.refine, restarts=args.restarts, seed=args.seed,
                    horizon=args.horizon, plant=args.plant)
    doc = run_tuning(args.controller, budget, args.evals, workers=args.workers)
    for name, rec in doc["records"].items():
        m, t = rec["metrics"], next(iter(rec["paper_gain_effort"].values()))
        spread = rec["restarts"]["e_rms_p"]
        print(
            f"{name}: e_rms_p {m['e_rms_p']:.4f} m (paper-gain reference {t['e_rms_p']:.4f}), tau_fb_rms"
            f" {m.get('tau_fb_rms', float('nan')):.3f} kN m (bound {t['tau_fb_rms']:.3f}), feasible={rec['feasible']},"
            f" restarts e_rms_p min/median/max {spread['min']}/{spread['median']}/{spread['max']},"
            f" gains {rec['search_gains']}"
        )
    path = write_tuned(doc, Path(args.out), Path(args.pareto) if args.pareto else None)
    print(f"amgc tune: {doc['wall_time_s']:.0f} s wall ({doc['reused']} evaluations reused); wrote {path}"
          + (f" and {args.pareto}" if args.pareto else ""))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Speed against Pinocchio in the same run."""
    from amgc.experiments.bench import bench, format_table

    doc = bench(quick=args.quick, reproduce=args.reproduce, repeats=args.repeats, hil_seconds=args.hil)
    if args.json:
        print(json.dumps(doc["summary"] | {"details": doc}))
    else:
        print(format_table(doc))
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    """Monte Carlo robustness study or gain sweep from a TOML file, locally or on a Dask cluster."""
    from amgc.experiments.study import (
        build_robot,
        check_controllers_and_reference,
        describe_plan,
        load_spec,
        run_study,
    )

    spec = load_spec(args.spec)
    if args.out is not None and not args.dry_run:
        check_out_dir(args.out)
    if args.dry_run:  # the same checks as a run, then the counts (cheap for any size)
        check_controllers_and_reference(spec, build_robot(spec.robot))
        print(describe_plan(spec))
        return 0
    outcome = run_study(spec, args.out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    print(f"amgc study: {outcome.summary['runs']} runs ({outcome.ran} ran, {outcome.reused} reused) in"
          f" {outcome.wall_time_s:.1f} s -> {outcome.out}/ (table.parquet, table.csv, summary.md, summary.json,"
          " figures)")
    print((outcome.out / "summary.md").read_text())
    return 0


# ---------------------------------------------------------------------------- amgc hil (issue 17)
def cmd_hil(args: argparse.Namespace) -> int:
    """The controller against a simulated robot in its own process at 1 kHz (UDP on loopback),
    through the safety layer; tracking metrics plus timing figures (docs/HARDWARE.md)."""
    from amgc.hardware import Fault, SafetyConfig, SimulatedRobot, run_hil

    if args.duration is None:
        args.duration = 10.0
    check_out_dir(args.out)  # before the run: a bad --out must not cost the result
    robot, controller, reference, plant_robot, q0, dq0, duration, scenario = build_run(args)
    faults = [Fault.parse(f) for f in args.fault or []]
    safety = SafetyConfig(
        torque_limit=args.torque_limit, velocity_limit=args.velocity_limit,
        velocity_filter_hz=args.velocity_filter_hz, stale_ticks=args.stale_ticks,
        frozen_ticks=args.frozen_ticks, max_consecutive_misses=args.max_misses)
    prio = args.rt_priority or None
    with SimulatedRobot(plant_robot, duration=duration, plant=args.plant, dt=args.dt, substeps=args.substeps,
                        q0=q0, dq0=dq0, faults=faults, seed=args.seed, rt_priority=prio,
                        cpu=args.robot_cpu) as sim:
        result = run_hil(controller, reference, sim, duration=duration, q0=q0, dq0=dq0, safety=safety,
                         faults=faults, seed=args.seed, rt_priority=prio, cpu=args.cpu,
                         lock_memory=not args.no_mlock, warmup_ticks=args.warmup_ticks, plant_robot=plant_robot,
                         meta={"scenario": scenario.name, "density_scale": scenario.density_scale})
    hil = result.meta["hil"]
    out_doc = result.metrics()
    out_doc["status"] = result.status
    out_doc.update({k: hil[k] for k in (
        "ticks", "ticks_run", "ticks_stopped", "ticks_missed", "period_p50_us", "period_p99_us",
        "period_max_us", "deadline_misses", "misses_per_1e5_ticks", "latency_p50_us", "latency_p99_us",
        "latency_max_us", "state_delivery_p99_us", "safety_trips")})
    out_doc.update({k: hil[k] for k in ("robot_commands_not_on_time", "round_trip_p99_us") if k in hil})
    out_doc["trips"] = result.meta["safety"]["trips"]
    out_doc["robot_counts"] = result.meta["robot"].get("counts", {})
    out_doc["realtime_not_set"] = result.meta["realtime"]["runner"]["not_set"]
    if args.out:
        import matplotlib.pyplot as plt

        from amgc.hardware.figures import plot_timing
        from amgc.sim.plotting import animate

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        result.save(out / "result.npz")
        for kind in ("tracking", "errors", "torques"):
            fig = result.plot(kind)
            fig.savefig(out / f"{kind}.png", dpi=110)
            plt.close(fig)
        fig = plot_timing(result)
        fig.savefig(out / "timing.png", dpi=110)
        plt.close(fig)
        animate(result, robot, out / "animation.gif")
        (out / "metrics.json").write_text(json.dumps(out_doc, indent=2))
    if args.json:
        print(json.dumps(out_doc))
    else:
        print(f"{controller.name} against a {args.plant} robot process, reference {reference.name}, scenario"
              f" {scenario.name}, {duration:g} s at {1 / args.dt:g} Hz: {result.status}"
              + (f" ({result.meta['message']})" if result.meta["message"] else ""))
        for k, v in out_doc.items():
            if k in ("trips", "robot_counts", "realtime_not_set"):
                continue
            val = (
                ", ".join(f"{x:.4g}" for x in v) if isinstance(v, list) else (f"{v:.6g}" if isinstance(v, float) else v)
            )
            print(f"  {k:<22} {val}")
        for tr in out_doc["trips"]:
            print(f"  trip at t = {tr['t']:.4f} s (tick {tr['seq']}): {tr['cause']} {tr['detail']}")
        print(f"  robot: {out_doc['robot_counts']}")
        print(f"  real-time set-up not set: {out_doc['realtime_not_set']}")
    return 0 if result.status == "ok" else 3


def add_hil_parser(sub) -> None:
    """The ``amgc hil`` sub-command (issue 17)."""
    from amgc.hardware.faults import FAULT_KINDS

    p = sub.add_parser("hil", help="hardware-in-the-loop: the controller against a simulated robot process at 1 kHz")
    add_robot_arguments(p)
    p.add_argument("--controller", default="mgc", help="mgc | amgc | vdc | gic | ctc | ...")
    p.add_argument("--plant", default="native", choices=["native", "mujoco", "pinocchio"],
                   help="the robot process' plant")
    p.add_argument("--reference", help="circle | paper-literal | joint-sine | pose-circle")
    p.add_argument("--scenario", help="nominal | adaptive-minus10 | adaptive-plus10 | tracking")
    p.add_argument("--duration", type=positive_float, help="seconds of streaming (default 10)")
    p.add_argument("--dt", type=positive_float, default=1e-3, help="control period [s] (default 1e-3: 1 kHz)")
    p.add_argument("--substeps", type=positive_int, default=1, help="RK4 steps of the plant per tick")
    p.add_argument("--home", nargs="+", type=float, help="home configuration [deg] for joint-sine / pose-circle")
    p.add_argument("--gains", help="controller gains as a JSON object")
    p.add_argument("--fault", action="append", metavar="KIND[:RATE][@START[-STOP]][/TICKS]",
                   help=f"inject a fault (repeatable); KIND one of {', '.join(FAULT_KINDS)}")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault draws")
    p.add_argument(
        "--torque-limit",
        type=float,
        nargs="+",
        help="|tau| limits [N m] (default: effort limits or 3x the reference's inverse dynamics)",
    )
    p.add_argument("--velocity-limit", type=float, nargs="+", help="|dq| limits [rad/s] (default none)")
    p.add_argument("--velocity-filter-hz", type=float, help="low-pass the measured velocity (default off)")
    p.add_argument(
        "--stale-ticks", type=positive_int, default=5, help="trip after this many ticks without a fresh state"
    )
    p.add_argument("--frozen-ticks", type=int, default=20, help="trip after this many bit-identical states (0: off)")
    p.add_argument("--max-misses", type=positive_int, default=5, help="trip after this many deadline misses in a row")
    p.add_argument(
        "--rt-priority", type=int, default=50, help="SCHED_FIFO priority of both processes (0: normal scheduling)"
    )
    p.add_argument("--cpu", type=int, help="pin the runner to this CPU")
    p.add_argument("--robot-cpu", type=int, help="pin the robot process to this CPU")
    p.add_argument("--no-mlock", action="store_true", help="do not lock the runner's memory")
    p.add_argument(
        "--warmup-ticks", type=int, default=200, help="controller steps before the run (compilation, caches)"
    )
    p.add_argument("--out", help="directory for result.npz, metrics.json, figures and timing.png")
    p.add_argument("--json", action="store_true", help="print metrics and timing as one JSON object")
    p.set_defaults(func=cmd_hil)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="amgc", description="Adaptive Modular Geometric Control of robot manipulators")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("info", help="summarise a robot model and cross-check it against Pinocchio")
    add_robot_arguments(p)
    p.add_argument(
        "--q",
        nargs="+",
        type=float,
        help="joint configuration [deg] (default: θ^d(0) of docs/BENCHMARK.md §3 for heavy4r, zeros otherwise)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("simulate", help="run one closed loop and print its docs/BENCHMARK.md §5 metrics")
    add_robot_arguments(p)
    p.add_argument("--controller", default="mgc", help="mgc | amgc | vdc | gic | ctc | ...")
    p.add_argument("--plant", default="native", choices=["native", "pinocchio", "mujoco"])
    p.add_argument("--reference", help="circle | paper-literal | joint-sine | pose-circle | position-circle (default:"
                   " circle for heavy4r, pose-circle for 6+ joints, position-circle for 3-5, joint-sine for 1-2)")
    p.add_argument("--scenario", help="nominal | adaptive-minus10 | adaptive-plus10 | tracking | nominal-minus10 |"
                   " nominal-plus10 (default: nominal for heavy4r); contact: plate-press (heavy4r) |"
                   " table-press (any arm), see docs/CONTACT.md")
    p.add_argument("--duration", type=positive_float, help="seconds (default: the scenario's, 60 s)")
    p.add_argument("--plant-density", type=float, metavar="SCALE",
                   help="scale every link's density in the plant only (the controller keeps the nominal "
                        "model); replaces the scenario's (e.g. --scenario nominal --plant-density 0.9)")
    p.add_argument("--dt", type=positive_float, default=1e-3, help="control period [s] (default 1e-3: 1 kHz)")
    p.add_argument("--substeps", type=positive_int, default=1, help="RK4 steps of the plant per control tick")
    p.add_argument("--home", nargs="+", type=float, help="home configuration [deg] for joint-sine / pose-circle /"
                   " position-circle (default: a well-conditioned configuration inside the joint limits)")
    p.add_argument("--gains", help="controller gains as a JSON object, e.g. '{\"Kv\": 1500}'")
    p.add_argument("--plant-model", help="your own MJCF scene as the MuJoCo plant (joints matched by name)")
    p.add_argument("--no-effort-limits", action="store_true",
                   help="do not saturate the torques at the URDF/MJCF effort limits")
    p.add_argument("--out", help="directory for result.npz, metrics.json and figures")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object on stdout")
    # contact scenarios (issue 16)
    p.add_argument(
        "--contact-mode",
        choices=["hybrid", "impedance"],
        help="force mode of a contact scenario (default: hybrid for mgc/amgc/ctc, impedance for gic)",
    )
    p.add_argument("--force-gains", help="force-loop gains of a contact scenario as JSON, e.g. '{\"k_i\": 20}'")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("reproduce", help="reproduce the paper's study: table, figures, report")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--plant", default="native", choices=["native", "pinocchio", "mujoco"])
    p.add_argument("--quick", action="store_true", help="tenfold shorter horizons (for CI and a first look)")
    p.add_argument("--workers", type=positive_int, help="parallel processes (default: all cores)")
    p.add_argument("--contact", action="store_true",
                   help="also re-measure the contact results (plate-press, table-press on MuJoCo; ~30 min)"
                        " for the report's contact section (default: the package's measured file)")
    p.set_defaults(func=cmd_reproduce)

    from amgc.experiments.reproduce import tuned_gains_path
    from amgc.experiments.tune import SPACES

    p = sub.add_parser("tune", help="tune every controller alike at matched feedback effort (docs/BENCHMARK.md §7)")
    p.add_argument("--controller", nargs="+", default=list(SPACES), choices=list(SPACES),
                   help="controllers to search (default: all; MGC and the benchmarks on S1, the adaptation gains"
                        " of AMGC, Slotine-Li and Lee-Kwon-Park on S2)")
    p.add_argument("--horizon", type=positive_float, default=60.0, help="horizon of each evaluation [s] (default 60)")
    p.add_argument("--samples", type=positive_int, default=16, help="Sobol samples of the log-gain box per restart")
    p.add_argument(
        "--refine", type=nonnegative_int, default=8, help="Nelder-Mead evaluations per restart after the sample"
    )
    p.add_argument("--restarts", type=positive_int, default=2, help="independent restarts (seeds seed, seed + 1, ...)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--plant", default="native", choices=["native", "pinocchio", "mujoco"])
    p.add_argument("--workers", type=int, help="processes of the local Dask cluster (default: all cores; 0: in this"
                                               " process)")
    p.add_argument("--evals", default="results/tune", help="directory of the evaluation logs; a rerun reuses them"
                                                           " (resume)")
    p.add_argument(
        "--out", default=str(tuned_gains_path()), help="gains file (default: the package's, read by reproduce)"
    )
    p.add_argument("--pareto", default=str(tuned_gains_path().with_name("pareto.json")),
                   help="Pareto-front file (default: the package's, drawn by reproduce); '' to skip")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("bench", help="time dynamics, controller steps and simulations against Pinocchio")
    p.add_argument("--json", action="store_true", help="one JSON object: summary keys plus details")
    p.add_argument("--quick", action="store_true", help="10 s closed-loop runs instead of 60 s")
    p.add_argument("--reproduce", action="store_true", help="also time the full amgc reproduce")
    p.add_argument("--repeats", type=positive_int, default=7, help="timing repeats (> 0)")
    p.add_argument("--hil", type=float, default=0.0, metavar="SECONDS",
                   help="also time amgc hil runs of SECONDS (MGC, AMGC on the 4R and Panda; docs/HARDWARE.md)")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("study", help="Monte Carlo robustness study or gain sweep (TOML file; docs/STUDIES.md)")
    p.add_argument("spec", help="study file (TOML)")
    p.add_argument("--out", help="output directory (default: results/study-NAME); completed runs there are reused")
    p.add_argument(
        "--workers",
        type=nonnegative_int,
        help="processes of the local Dask cluster (default: all cores; 0: no Dask, in this process)",
    )
    p.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--dry-run", action="store_true", help="print the plan (runs per controller, grid) and exit")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_study)

    add_hil_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except AmgcError as exc:
        print(f"amgc {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # files the user named: missing, unreadable, unwritable
        print(f"amgc {args.command}: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"amgc {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not the user's mistake: one line, unless debugging
        if os.environ.get("AMGC_DEBUG"):
            raise
        print(f"amgc {args.command}: internal error: {type(exc).__name__}: {_one_line(exc)}"
              " (AMGC_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 1


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
