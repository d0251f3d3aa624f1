"""``amgc`` command-line entry point: one sub-command per job."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from amgc.errors import AmgcError


def _load_robot(args: argparse.Namespace):
    import amgc

    if getattr(args, "urdf", None):
        if not args.tip:
            raise SystemExit("amgc: --urdf needs --tip LINK (the end of the serial chain)")
        return amgc.Robot.from_urdf(args.urdf, tip=args.tip)
    if args.robot in ("heavy4r", "heavy_duty_4r"):
        return amgc.robots.heavy_duty_4r(density_scale=getattr(args, "density_scale", 1.0))
    raise SystemExit(f"amgc: --robot: expected 'heavy4r', got {args.robot!r}")


def add_robot_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--robot", default="heavy4r", help="built-in robot: heavy4r (docs/BENCHMARK.md §3 benchmark)")
    g.add_argument("--urdf", help="URDF file of a serial-chain robot (use with --tip)")
    p.add_argument("--tip", help="tip link or frame of the URDF chain")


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
        print(f"  Pinocchio         {out['pinocchio_gravity_torques_Nm']} N m  (rel. diff {out['max_relative_difference']:.1e})")
    return 0


def build_run(args: argparse.Namespace):
    """Robot, controller, reference, plant robot and initial state from CLI arguments."""
    from amgc.control.registry import make_controller
    from amgc.experiments.scenarios import get_scenario
    from amgc.sim.references import default_home, make_reference

    robot = _load_robot(args)
    is_4r = robot.name.startswith("heavy_duty_4r")
    scenario_name = args.scenario or ("nominal" if is_4r else "tracking")
    scenario = get_scenario(scenario_name)
    ref_name = args.reference or ("circle" if is_4r else "pose-circle")
    ref_kwargs = {}
    if ref_name in ("pose-circle", "joint-sine"):
        ref_kwargs["q_home"] = np.deg2rad(np.array(args.home, dtype=float)) if args.home else default_home(robot)
    reference = make_reference(ref_name, robot, **ref_kwargs)
    gains = json.loads(args.gains) if args.gains else {}
    controller = make_controller(args.controller, robot, **gains)
    plant_robot = robot.with_density_scale(scenario.density_scale) if scenario.density_scale != 1.0 else robot
    q0, dq0 = scenario.initial_state(reference)
    duration = args.duration if args.duration is not None else scenario.duration
    return robot, controller, reference, plant_robot, q0, dq0, duration, scenario


def cmd_simulate(args: argparse.Namespace) -> int:
    """One closed-loop run; metrics as JSON or a table, results and figures to --out."""
    from amgc.errors import DivergenceError
    from amgc.sim.closed_loop import simulate

    if args.scenario in _CONTACT_SCENARIOS:  # issue 16: contact scenarios (docs/CONTACT.md)
        return _finish_simulate(args, *_contact_run(args))
    robot, controller, reference, plant_robot, q0, dq0, duration, scenario = build_run(args)
    try:
        result = simulate(controller, reference, duration=duration, plant=args.plant, plant_robot=plant_robot,
                          dt=args.dt, substeps=args.substeps, q0=q0, dq0=dq0,
                          progress=False if args.json else None,
                          meta={"scenario": scenario.name, "density_scale": scenario.density_scale})
    except DivergenceError as exc:
        result = exc.result
        print(f"amgc simulate: {exc}", file=sys.stderr)
    return _finish_simulate(args, result, robot, controller, reference, scenario.name, duration)


def _finish_simulate(args, result, robot, controller, reference, scenario_name, duration) -> int:
    """Metrics to stdout (JSON or a table), result and figures to ``--out``."""
    metrics = result.metrics()
    metrics["status"] = result.status
    if args.out:
        from pathlib import Path

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        result.save(out / "result.npz")
        kinds = ("tracking", "errors", "torques", "diagnostics")
        for kind in kinds + (("contact",) if "contact_task" in result.meta else ()):
            fig = result.plot(kind)
            fig.savefig(out / f"{kind}.png", dpi=110)
            import matplotlib.pyplot as plt

            plt.close(fig)
        from amgc.sim.plotting import animate

        animate(result, robot, out / "animation.gif")
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    if args.json:
        print(json.dumps(metrics))
    else:
        from amgc.sim.metrics import METRIC_UNITS

        print(f"{controller.name} on {args.plant} plant, reference {reference.name}, scenario {scenario_name},"
              f" {duration:g} s at {1 / args.dt:g} Hz ({result.meta['wall_time_s']:.1f} s wall)")
        for k, v in metrics.items():
            unit = METRIC_UNITS.get(k, "")
            val = ", ".join(f"{x:.4g}" for x in v) if isinstance(v, list) else (f"{v:.6g}" if isinstance(v, float) else v)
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
                             density_scale=args.contact_density, duration=args.duration, dt=args.dt,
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

    doc = reproduce(args.out, plant=args.plant, quick=args.quick, workers=args.workers)
    bad = [r["key"] for r in doc["runs"] if r["status"] != "ok"]
    print(f"amgc reproduce: {len(doc['runs'])} runs in {doc['wall_time_s']:.1f} s -> {args.out}/"
          f" (metrics.json, table.md, table.csv, report.html, figures){' [QUICK]' if args.quick else ''}")
    if bad:
        print(f"amgc reproduce: runs that diverged: {bad}", file=sys.stderr)
    print((Path(args.out) / "table.md").read_text())
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """Tune benchmark gains at matched effort and write them where the reproduction reads them."""
    from amgc.experiments.tune import tune, write_tuned

    records = []
    for name in args.controller:
        rec = tune(name, horizon=args.horizon, samples=args.samples, refine=args.refine, seed=args.seed,
                   plant=args.plant)
        records.append(rec)
        m, t = rec["metrics"], rec["mgc_effort"]
        print(f"{name}: e_rms_p {m['e_rms_p']:.4f} m (MGC {t['e_rms_p']:.4f}), tau_rms {m['tau_rms']:.2f} kN m"
              f" (MGC {t['tau_rms']:.2f}), peaks {[round(x, 1) for x in m['tau_peak']]} (MGC"
              f" {[round(x, 1) for x in t['tau_peak']]}), feasible={rec['feasible']}, gains {rec['search_gains']}")
    path = write_tuned(records, Path(args.out))
    print(f"amgc tune: wrote {path}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Speed against Pinocchio in the same run."""
    from amgc.experiments.bench import bench, format_table

    doc = bench(quick=args.quick, reproduce=args.reproduce, repeats=args.repeats)
    if args.json:
        print(json.dumps(doc["summary"] | {"details": doc}))
    else:
        print(format_table(doc))
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    """Monte Carlo robustness study or gain sweep from a TOML file, locally or on a Dask cluster."""
    from amgc.experiments.study import describe_plan, load_spec, plan, run_study

    spec = load_spec(args.spec)
    if args.dry_run:
        print(describe_plan(spec, plan(spec)))
        return 0
    outcome = run_study(spec, args.out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    print(f"amgc study: {outcome.summary['runs']} runs ({outcome.ran} ran, {outcome.reused} reused) in"
          f" {outcome.wall_time_s:.1f} s -> {outcome.out}/ (table.parquet, table.csv, summary.md, summary.json,"
          " figures)")
    print((outcome.out / "summary.md").read_text())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="amgc", description="Adaptive Modular Geometric Control of robot manipulators")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="summarise a robot model and cross-check it against Pinocchio")
    add_robot_arguments(p)
    p.add_argument("--q", nargs="+", type=float, help="joint configuration [deg] (default: θ^d(0) of docs/BENCHMARK.md §3 for heavy4r, zeros otherwise)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("simulate", help="run one closed loop and print its docs/BENCHMARK.md §5 metrics")
    add_robot_arguments(p)
    p.add_argument("--controller", default="mgc", help="mgc | amgc | vdc | gic | ctc | ...")
    p.add_argument("--plant", default="native", choices=["native", "pinocchio", "mujoco"])
    p.add_argument("--reference", help="circle | paper-literal | joint-sine | pose-circle (default: circle for heavy4r, pose-circle for URDF robots)")
    p.add_argument("--scenario", help="nominal | adaptive-minus10 | adaptive-plus10 | tracking (default: nominal for heavy4r);"
                   " contact: plate-press (heavy4r) | table-press (any arm), see docs/CONTACT.md")
    p.add_argument("--duration", type=float, help="seconds (default: the scenario's, 60 s)")
    p.add_argument("--dt", type=float, default=1e-3, help="control period [s] (default 1e-3: 1 kHz)")
    p.add_argument("--substeps", type=int, default=1, help="RK4 steps of the plant per control tick")
    p.add_argument("--home", nargs="+", type=float, help="home configuration [deg] for joint-sine / pose-circle")
    p.add_argument("--gains", help="controller gains as a JSON object, e.g. '{\"Kv\": 1500}'")
    p.add_argument("--out", help="directory for result.npz, metrics.json and figures")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object on stdout")
    # contact scenarios (issue 16)
    p.add_argument("--contact-mode", choices=["hybrid", "impedance"], help="force mode of a contact scenario (default: hybrid for mgc/amgc/ctc, impedance for gic)")
    p.add_argument("--contact-density", type=float, default=1.0, help="plant density scale of a contact scenario (the controller keeps the nominal model)")
    p.add_argument("--force-gains", help="force-loop gains of a contact scenario as JSON, e.g. '{\"k_i\": 20}'")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("reproduce", help="reproduce the paper's study: table, figures, report")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--plant", default="native", choices=["native", "pinocchio", "mujoco"])
    p.add_argument("--quick", action="store_true", help="tenfold shorter horizons (for CI and a first look)")
    p.add_argument("--workers", type=int, help="parallel processes (default: all cores)")
    p.set_defaults(func=cmd_reproduce)

    from amgc.experiments.reproduce import tuned_gains_path

    p = sub.add_parser("tune", help="tune benchmark gains (VDC, GIC, CTC) on S1 at matched effort")
    p.add_argument("--controller", nargs="+", default=["vdc", "gic", "ctc"], choices=["vdc", "gic", "ctc"])
    p.add_argument("--horizon", type=float, default=20.0, help="S1 horizon of each evaluation [s] (default 20)")
    p.add_argument("--samples", type=int, default=32, help="Sobol samples of the bounded log-gain box")
    p.add_argument("--refine", type=int, default=40, help="Nelder-Mead evaluations after the sample")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--plant", default="native", choices=["native", "pinocchio", "mujoco"])
    p.add_argument("--out", default=str(tuned_gains_path()), help="gains file (default: the package's, read by reproduce)")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("bench", help="time dynamics, controller steps and simulations against Pinocchio")
    p.add_argument("--json", action="store_true", help="one JSON object: summary keys plus details")
    p.add_argument("--quick", action="store_true", help="10 s closed-loop runs instead of 60 s")
    p.add_argument("--reproduce", action="store_true", help="also time the full amgc reproduce")
    p.add_argument("--repeats", type=int, default=7)
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("study", help="Monte Carlo robustness study or gain sweep (TOML file; docs/STUDIES.md)")
    p.add_argument("spec", help="study file (TOML)")
    p.add_argument("--out", help="output directory (default: results/study-NAME); completed runs there are reused")
    p.add_argument("--workers", type=int, help="processes of the local Dask cluster (default: all cores; 0: no Dask, in this process)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--dry-run", action="store_true", help="print the plan (runs per controller, grid) and exit")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_study)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except AmgcError as exc:
        print(f"amgc {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
