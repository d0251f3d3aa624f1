"""Contact scenarios (docs/CONTACT.md): ``plate-press`` (heavy 4R) and ``table-press`` (any arm).

Both follow one tip path of three phases on a flat surface with outward normal ``n``; the
tip sphere's centre is kept ``r`` (the sphere radius) above the surface, so the sphere's
contact point traces the path on the surface:

1. approach ``[0, t_a]``: from ``standoff`` [m] off the surface along ``n`` to touching it
   (quintic blend, at rest at both ends);
2. press ``[t_a, t_a + t_r]``: the desired normal force ramps from 0 to ``F`` (quintic), the tip
   stays;
3. trace ``[t_a + t_r, t_a + t_r + T]``: one loop of a circle of radius ``R`` in the surface
   with the cycloidal phase ``phi(tau) = 2 pi (tau/T - sin(2 pi tau/T)/(2 pi))`` (at rest at
   both ends, C2), holding ``F``.

- ``plate-press``: the benchmark 4R; the plate's surface contains the paper's circle
  (``R_x(pi/6)`` of the circle about ``(5, 0, -0.5)``, radius 0.5 m, docs/BENCHMARK.md §4), tip
  sphere r = 5 cm, ``standoff = 5 cm``, ``t_a = 2 s``, ramp 2 s to 5 kN, ``T = 60 s``,
  ``mu = 0.3``. The path starts on the circle's ``t = 0`` point, pitch held at ``-pi/2``
  (closed-form IK, :class:`PlatePressReference`).
- ``table-press``: any arm with >= 6 joints: a horizontal table (normal against gravity)
  ``standoff + r`` below the home tip; r = 1 cm, approach 5 cm in 2 s, ramp 2 s to 10 N, a
  circle of radius 5 cm (10 cm across) in 20 s, ``mu = 0.5``; orientation held at home
  (differential IK, :class:`TablePressReference`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from amgc.control.force import ForceLoopController, ForceProfile, TipForceTask, smoothstep
from amgc.errors import InputError, UnknownNameError
from amgc.model.robot import Robot
from amgc.sim.contact import ContactSurface, ForceTorqueSensor
from amgc.sim.metrics import CONTACT_METRIC_KEYS
from amgc.lie.batch import make_poses
from amgc.sim.references import Benchmark4RTaskReference
from amgc.sim.references import PoseCircleReference
from amgc.sim.references import rot_x


@dataclass(frozen=True)
class ContactPath:
    """The three-phase tip-centre path of the module docstring (world frame, metres)."""

    start: np.ndarray  # (3,) touch point on the surface (the circle's phase-0 point)
    normal: np.ndarray  # (3,) outward unit normal
    u: np.ndarray  # (3,) in-plane unit vector from the circle's centre to ``start``
    w: np.ndarray  # (3,) in-plane unit vector, the circle's direction of travel at ``start``
    radius: float
    tip_radius: float
    standoff: float
    t_approach: float
    t_ramp: float
    period: float

    @property
    def t_trace(self) -> float:
        """Start of the circle [s]."""
        return self.t_approach + self.t_ramp

    @property
    def duration(self) -> float:
        return self.t_trace + self.period

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tip-centre position, velocity, acceleration (N, 3) at times ``t`` (N,) [s]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        N = t.shape[0]
        n, r = self.normal, self.tip_radius
        p = np.empty((N, 3))
        v = np.zeros((N, 3))
        a = np.zeros((N, 3))
        # 1. approach (and constant before t = 0 is never asked: the references start at 0)
        s, ds, dds = smoothstep(t / self.t_approach)
        h = self.standoff * (1.0 - s)
        p[:] = self.start + (r + h)[:, None] * n
        approach = t < self.t_approach
        v[approach] = (-self.standoff * ds[approach] / self.t_approach)[:, None] * n
        a[approach] = (-self.standoff * dds[approach] / self.t_approach**2)[:, None] * n
        # 3. trace: centre + R (cos phi u + sin phi w)
        trace = t > self.t_trace
        if np.any(trace):
            tau = np.minimum(t[trace] - self.t_trace, self.period)
            k = 2.0 * np.pi / self.period
            phi = k * tau - np.sin(k * tau)
            dphi = k * (1.0 - np.cos(k * tau))
            ddphi = k * k * np.sin(k * tau)
            done = (t[trace] - self.t_trace) >= self.period
            dphi[done] = ddphi[done] = 0.0
            c, sn = np.cos(phi)[:, None], np.sin(phi)[:, None]
            R = self.radius
            centre = self.start - R * self.u
            p[trace] = centre + R * (c * self.u + sn * self.w) + r * n
            v[trace] = R * dphi[:, None] * (-sn * self.u + c * self.w)
            a[trace] = (R * ddphi[:, None] * (-sn * self.u + c * self.w)
                        - R * (dphi**2)[:, None] * (c * self.u + sn * self.w))
        return p, v, a

    def as_dict(self) -> dict:
        return {"start": self.start.tolist(), "normal": self.normal.tolist(), "radius": self.radius,
                "tip_radius": self.tip_radius, "standoff": self.standoff, "t_approach": self.t_approach,
                "t_ramp": self.t_ramp, "period": self.period}


class PlatePressReference(Benchmark4RTaskReference):
    """The ``plate-press`` tip path for the benchmark 4R, pitch held, closed-form IK and
    exact joint derivatives (:class:`~amgc.sim.references.CircleReference`'s machinery)."""

    name: ClassVar[str] = "plate-press"
    _dir_cos: ClassVar[np.ndarray] = np.array([1.0, 0.0, 0.0])
    _dir_sin: ClassVar[np.ndarray] = np.array([0.0, 0.0, 1.0])

    def __init__(self, robot: Robot, path: ContactPath, **kwargs):
        super().__init__(robot, **kwargs)
        self.path = path

    def position(self, t):
        return self.path(t)


class TablePressReference(PoseCircleReference):
    """The ``table-press`` tip path for any arm with >= 6 joints: orientation held at home,
    the position on the path; differential IK of :class:`~amgc.sim.references.PoseCircleReference`."""

    name: ClassVar[str] = "table-press"

    def __init__(self, robot: Robot, q_home, path: ContactPath, **kwargs):
        self.path = path
        super().__init__(robot, q_home, radius=path.radius, period=path.duration,
                         normal=path.normal, ode_step=2e-3, **kwargs)

    def desired_pose(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        p, dp, ddp = self.path(t)
        R = self.T_home[:3, :3]
        N = t.shape[0]
        T = make_poses(np.broadcast_to(R, (N, 3, 3)), p)
        V = np.concatenate([np.zeros((N, 3)), dp @ R], axis=1)
        A = np.concatenate([np.zeros((N, 3)), ddp @ R], axis=1)
        return T, V, A


# ------------------------------------------------------------------ scenarios
@dataclass
class ContactSetup:
    """Everything a contact run needs: the surface, the reference, the desired force and the
    phase times (also stored in the result's ``meta["contact_task"]`` for the metrics)."""

    name: str
    robot: Robot
    surface: ContactSurface
    reference: Any
    path: ContactPath
    force: ForceProfile
    gains: dict[str, dict] = field(default_factory=dict)  # per controller; {} = the defaults
    force_gains: dict[str, float] = field(default_factory=dict)  # {} = default_force_gains(dt)

    @property
    def duration(self) -> float:
        return self.path.duration

    def task_meta(self) -> dict:
        return {"scenario": self.name, "force": self.force.force, "t_approach": self.path.t_approach,
                "t_ramp_end": self.force.t_end, "t_trace": self.path.t_trace, **self.path.as_dict()}


#: Phase times of both scenarios [s]: approach, force ramp; and each one's circle period.
T_APPROACH, T_RAMP = 2.0, 2.0
PERIODS = {"plate-press": 60.0, "table-press": 20.0}


def scenario_duration(name: str) -> float:
    """The full duration [s] of the contact scenario ``name`` (approach + ramp + circle)."""
    return T_APPROACH + T_RAMP + PERIODS[name]


def plate_press(robot: Robot | None = None, *, period: float = PERIODS["plate-press"]) -> ContactSetup:
    """The ``plate-press`` setup (module docstring) for the benchmark 4R (``robot`` default
    :func:`amgc.robots.heavy_duty_4r`; the controller's model)."""
    from amgc.model.robots import heavy_duty_4r

    robot = robot or heavy_duty_4r()
    Rt = rot_x(np.pi / 6.0)
    centre = Rt @ np.array([5.0, 0.0, -0.5])
    u, w = Rt @ np.array([1.0, 0.0, 0.0]), Rt @ np.array([0.0, 0.0, 1.0])
    n = np.cross(w, u)  # R_x(pi/6) (0, 1, 0): the robot side of the plate
    R = 0.5
    start = centre + R * u
    r = 0.05
    path = ContactPath(start=start, normal=n, u=u, w=w, radius=R, tip_radius=r, standoff=0.05,
                       t_approach=T_APPROACH, t_ramp=T_RAMP, period=period)
    surface = ContactSurface(point=start, normal=n, friction=0.3, tip_radius=r, stiffness=2e7,
                             damping=4e5, friction_velocity=1e-3, half_size=(1.5, 1.5), solreffriction=(1.0, 1.0))
    ref = PlatePressReference(robot, path)
    return ContactSetup("plate-press", robot, surface, ref, path, ForceProfile(5000.0, T_APPROACH, T_RAMP))


#: Home configurations of the table-press for the arms the tests use [rad].
TABLE_HOMES = {
    "panda": (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785),
    "ur5": (0.0, -1.9, 1.9, -1.57, -1.57, 0.0),
}


def _table_home(robot: Robot, q_home) -> np.ndarray:
    if q_home is not None:
        return np.asarray(q_home, dtype=float)
    name = robot.name.lower()
    for key, q in TABLE_HOMES.items():
        if key in name and len(q) == robot.dof:
            return np.array(q)
    from amgc.sim.references import default_home

    return default_home(robot)


def table_press(robot: Robot, q_home=None, *, period: float = PERIODS["table-press"]) -> ContactSetup:
    """The ``table-press`` setup (module docstring) for ``robot`` (>= 6 joints) at
    ``q_home`` (n,) [rad] (default: :data:`TABLE_HOMES` by robot name, else the default home)."""
    if robot is None:
        raise InputError("robot: table-press needs an arm (e.g. Robot.from_urdf(panda.urdf, tip=...))")
    q_home = _table_home(robot, q_home)
    p_home = robot.forward_kinematics(q_home).T_world_tip[:3, 3]
    g = robot.gravity
    n = -g / np.linalg.norm(g)
    e = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = e - (e @ n) * n
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    r, standoff = 0.01, 0.05
    start = p_home - (standoff + r) * n
    path = ContactPath(start=start, normal=n, u=u, w=w, radius=0.05, tip_radius=r, standoff=standoff,
                       t_approach=T_APPROACH, t_ramp=T_RAMP, period=period)
    surface = ContactSurface(point=start, normal=n, friction=0.5, tip_radius=r, stiffness=2e4,
                             damping=4e2, friction_velocity=1e-3, half_size=(0.5, 0.5))
    ref = TablePressReference(robot, q_home, path)
    # every controller with its robot-scaled defaults (amgc.control.defaults, docs/GAINS.md)
    return ContactSetup("table-press", robot, surface, ref, path, ForceProfile(10.0, T_APPROACH, T_RAMP))


CONTACT_SCENARIOS = {"plate-press": plate_press, "table-press": table_press}

#: The controllers a contact run knows, with the force mode each uses by default.
CONTACT_CONTROLLERS = {"mgc": "hybrid", "amgc": "hybrid", "gic": "impedance", "ctc": "hybrid"}


def make_setup(name: str, robot: Robot | None = None, **kwargs) -> ContactSetup:
    """The contact scenario ``name`` (``plate-press`` | ``table-press``)."""
    try:
        builder = CONTACT_SCENARIOS[name]
    except KeyError:
        raise UnknownNameError(f"scenario: expected one of {list(CONTACT_SCENARIOS)}, got {name!r}") from None
    if name == "plate-press":
        return builder(robot, **kwargs)
    return builder(robot, **kwargs)


def make_contact_controller(setup: ContactSetup, controller: str, *, gains: dict | None = None,
                            mode: str | None = None, force_gains: dict | None = None, dt: float = 1e-3,
                            **kwargs):
    """The controller ``controller`` (``mgc | amgc | gic | ctc``) with its environment port:
    MGC/AMGC through the tip module (eq. ``Fri``), GIC and CTC with the port as an outer
    force loop (:class:`~amgc.control.force.ForceLoopController`). Gains not given: the
    robot-scaled defaults for the control period ``dt`` [s] (the paper's on the 4R), and the
    force loop's :func:`~amgc.control.force.default_force_gains`."""
    from amgc.control.force import default_force_gains
    from amgc.control.registry import make_controller

    if controller not in CONTACT_CONTROLLERS:
        raise UnknownNameError(
            f"controller: expected one of {list(CONTACT_CONTROLLERS)} for a contact run, got {controller!r}"
        )
    mode = mode or CONTACT_CONTROLLERS[controller]
    fg = {**default_force_gains(dt), **setup.force_gains, **(force_gains or {})}
    fg.setdefault("select_motion", controller in ("mgc", "amgc"))
    task = TipForceTask(setup.surface.normal, setup.force, mode=mode, **fg)
    g = {**setup.gains.get(controller, {}), **(gains or {})}
    if controller in ("mgc", "amgc"):
        g.setdefault("plant_wrench_diagnostics", False)
    g.update(kwargs)
    inner = make_controller(controller, setup.robot, dt=dt, **g)
    if controller in ("mgc", "amgc"):
        inner.set_interaction(task)
        return inner
    return ForceLoopController(inner, task)


def run_contact(name: str, controller: str = "mgc", *, robot: Robot | None = None, plant: str = "mujoco",
                density_scale: float = 1.0, duration: float | None = None, dt: float = 1e-3,
                substeps: int = 1, gains: dict | None = None, mode: str | None = None,
                force_gains: dict | None = None, sensor: ForceTorqueSensor | None = None,
                q_home=None, setup: ContactSetup | None = None, progress: bool | None = False,
                plant_robot: Robot | None = None, plant_options: dict | None = None,
                simulate_options: dict | None = None, **kwargs):
    """One contact run; returns the :class:`~amgc.sim.result.SimulationResult` (its
    ``metrics()`` include the contact metrics). ``density_scale`` scales the plant's link
    densities (the controller keeps the nominal model), or ``plant_robot`` is the plant's
    model (e.g. a study's perturbed one); ``duration`` defaults to the scenario's (shorter
    runs stop mid-way through the circle). ``plant_options`` go to
    :func:`~amgc.sim.plants.make_plant` (e.g. friction), ``simulate_options`` to
    :func:`~amgc.sim.closed_loop.simulate` (e.g. ``q0``, ``measurement``, ``torque_limit``),
    ``kwargs`` to the controller."""
    from amgc.sim.closed_loop import simulate
    from amgc.sim.plants import make_plant

    if setup is None:
        setup = make_setup(name, robot, **({"q_home": q_home} if name == "table-press" else {}))
    ctrl = make_contact_controller(setup, controller, gains=gains, mode=mode, force_gains=force_gains, dt=dt,
                                   **kwargs)
    if plant_robot is None:
        plant_robot = setup.robot.with_density_scale(density_scale) if density_scale != 1.0 else setup.robot
    p = make_plant(plant, plant_robot, dt=dt, substeps=substeps, contact=setup.surface, **(plant_options or {}))
    T = setup.duration if duration is None else float(duration)
    meta = {"scenario": setup.name, "density_scale": density_scale, "contact_task": setup.task_meta()}
    return simulate(ctrl, setup.reference, duration=T, plant=p, dt=dt, progress=progress,
                    ft_sensor=sensor, meta=meta, **(simulate_options or {}))


# ------------------------------------------------------------------ the study of docs/CONTACT.md
REPORT_KEYS = CONTACT_METRIC_KEYS

def contact_study(name: str = "plate-press", controllers=("mgc", "amgc", "gic", "ctc"),
                  densities=(1.0, 0.9, 1.1), *, plant: str = "mujoco", robot: Robot | None = None,
                  duration: float | None = None) -> list[dict]:
    """One row per (controller, plant density): status and the contact metrics (docs/CONTACT.md)."""
    rows = []
    setup = make_setup(name, robot)
    for c in controllers:
        for rho in densities:
            try:
                r = run_contact(name, c, plant=plant, density_scale=rho, duration=duration, setup=setup)
            except Exception as exc:  # a diverged run is a row too
                from amgc.errors import DivergenceError

                if not isinstance(exc, DivergenceError) or exc.result is None:
                    raise
                r = exc.result
            m = r.metrics() if r.status == "ok" else {}
            rows.append({"scenario": name, "controller": r.meta["label"], "density": rho, "plant": plant,
                         "status": r.status, **{k: m.get(k) for k in REPORT_KEYS},
                         "wall_s": r.meta["wall_time_s"]})
    return rows


def markdown_table(rows: list[dict]) -> str:
    """The rows of :func:`contact_study` as a Markdown table."""
    head = ("| controller | density | status | f_rms_err [N] | f_max [N] | contact loss |"
            " e_rms_p_tangential [mm] | penetration_max [mm] |")
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    def g(r, k, scale=1.0, fmt="{:.3g}"):
        return "-" if r[k] is None else fmt.format(r[k] * scale)

    for r in rows:
        lines.append(f"| {r['controller']} | {r['density']:g} | {r['status']} | {g(r, 'f_rms_err')}"
                     f" | {g(r, 'f_max', fmt='{:.0f}')} | {g(r, 'contact_loss_fraction')}"
                     f" | {g(r, 'e_rms_p_tangential', 1e3)} | {g(r, 'penetration_max', 1e3)} |")
    return "\n".join(lines)


if __name__ == "__main__":  # python -m amgc.experiments.contact_tasks plate-press mgc,amgc 1.0,0.9,1.1
    import json
    import sys

    args = sys.argv[1:]
    scenario = args[0] if args else "plate-press"
    ctrls = args[1].split(",") if len(args) > 1 else ["mgc", "amgc", "gic", "ctc"]
    dens = [float(x) for x in args[2].split(",")] if len(args) > 2 else [1.0, 0.9, 1.1]
    for row in contact_study(scenario, ctrls, dens):
        print(json.dumps(row), flush=True)
