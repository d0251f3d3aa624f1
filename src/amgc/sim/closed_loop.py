"""The closed loop: a controller against a plant at a fixed control rate (zero-order hold).

One tick ``k`` at ``t_k = k dt``:
  1. read the plant state ``(q, dq)``; stop with :class:`DivergenceError` if it is non-finite
     or past the bounds;
  2. ``tau = controller.step(t_k, q, dq, q_d[k], dq_d[k], ddq_d[k])`` (desired samples were
     computed and validated before the run);
  3. saturate ``tau`` if torque limits are set, record everything;
  4. ``plant.step(tau, dt)``: RK4 (``substeps`` per tick) with ``tau`` held.
Samples cover ``[0, T]`` with both ends, ``N = round(T/dt) + 1``.

The ticks run in the compiled loop of :mod:`amgc.sim.fast_loop` when it covers the run (a
native plant without Coulomb friction, one of the package's controllers on its compiled
path), with the Python loop's results; else in the Python loop below (``compiled=False``
forces it).
"""

from __future__ import annotations

import os
import time
import weakref
from typing import Any, Callable

import numpy as np
from tqdm.auto import tqdm

from amgc._validation import as_array, positive_scalar
from amgc.control.base import Controller
from amgc.errors import DivergenceError, InputError, InputTypeError
from amgc.sim.measurement import Measurement
from amgc.sim.plants import Plant, make_plant
from amgc.sim.result import SimulationResult


def tip_poses_and_gravity(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tip poses (N, 4, 4) and gravity torques ``G(q)`` (N, n) of the controller's model along
    the recorded joint path (after the run, so the loop itself stays lean)."""
    N, n = q.shape
    T = np.empty((N, 4, 4))
    G = np.empty((N, n))
    fast = robot.compiled_dynamics()
    if fast is not None:  # one kernel call for the whole path (amgc.compiled.loop.path_passes)
        from amgc.compiled.cache import import_kernels, ready

        loop = import_kernels("loop")
        qc = np.array(q, dtype=float, order="C")  # a writable C-contiguous copy (the signature)
        ready(loop.path_passes)(fast.C, qc, qc, qc, loop.TIP, 0, N, T, G)
        bad = ~np.isfinite(qc).all(axis=1)  # as below: a non-finite recorded state has no values
        T[bad], G[bad] = np.nan, np.nan
        return T, G
    data = robot.create_data()
    zero = np.zeros(n)
    for k in range(N):
        try:  # unscreened: the last states of a diverged run are reported as they are
            G[k] = robot.inverse_dynamics(q[k], zero, zero, data, screen=False)  # fills the kinematics too
            T[k] = data.T_world_tip
        except InputError:  # a blown-up (non-finite) recorded state: nothing to report
            G[k], T[k] = np.nan, np.nan
    return T, G


#: tau_ff per reference (or sample grid) and model: owner -> {(id(robot), N, t_0, t_N): (robot, tau_ff)}.
#: A reference object reused across runs (a study, a search, the reproduction's workers) gets
#: each grid's tau_ff computed once.
_FEEDFORWARD_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def feedforward_torques(robot, samples, owner=None) -> np.ndarray:
    """``tau_ff`` (N, n) [N m]: the inverse dynamics of ``robot`` (the controller's nominal
    model) along the desired trajectory ``samples.q, dq, ddq`` (docs/BENCHMARK.md §5, "Effort").
    Read-only; cached per ``owner`` (the reference that produced ``samples``; default the
    samples themselves), grid and model."""
    per_owner = _FEEDFORWARD_CACHE.setdefault(samples if owner is None else owner, {})
    key = (id(robot), len(samples), float(samples.t[0]), float(samples.t[-1]))
    hit = per_owner.get(key)
    if hit is not None and hit[0] is robot:
        return hit[1]
    fast = robot.compiled_dynamics()
    start = 0
    ff = np.empty(np.shape(samples.q))
    path = [np.array(x, dtype=float, order="C") for x in (samples.q, samples.dq, samples.ddq)]
    if fast is not None and ff.ndim == 2 and ff.shape[1] == robot.dof and all(x.shape == ff.shape for x in path):
        # one kernel call for the whole path: the compiled loop's path pass (it shares the robot
        # passes' compiled helpers with the native plant's step: a first run compiles less);
        # the same numbers as rnea_kernel row by row
        from amgc.compiled.cache import import_kernels, ready

        loop = import_kernels("loop")
        start = ready(loop.path_passes)(fast.C, *path, loop.RATES | loop.SCREEN, 0, ff.shape[0],
                                        np.empty((1, 4, 4)), ff)
    data = robot.create_data()
    for k in range(start if start >= 0 else ff.shape[0], ff.shape[0]):  # raises naming a refused input
        ff[k] = robot.inverse_dynamics(samples.q[k], samples.dq[k], samples.ddq[k], data)
    ff.setflags(write=False)
    per_owner[key] = (robot, ff)
    return ff


def feedforward_alongside(robot, samples, owner=None) -> Callable[[], None] | None:
    """A job computing :func:`feedforward_torques` that the compiled loop runs in its worker
    thread (the kernel releases the GIL) ahead of the path passes, while the loop runs on this
    one: the call after the loop then finds the torques in the cache. One worker for both: two
    threads on a 2-core machine (a thread of its own for the torques made three while they ran).
    ``None`` on one core or
    without the compiled dynamics. An input the job refuses is left for that later call to raise,
    where it did."""
    if (os.cpu_count() or 1) < 2 or robot.compiled_dynamics() is None:
        return None

    def warm() -> None:
        try:
            feedforward_torques(robot, samples, owner)
        except Exception:  # noqa: BLE001 - raised again, in order, by the call after the loop
            pass

    return warm


def plant_wrench_failure(controller, plant, plant_data, q, dq, tau) -> str:
    """Feed the controller the wrenches the plant's joints transmit at ``(q, dq, tau)``
    (its power-flow diagnostics); ``""``, or what failed when the state has blown up (the
    run then ends as diverged, with its result: the public ``Robot.inverse_dynamics`` refuses
    a non-finite or overflowing state with an :class:`~amgc.errors.InputError`). With a contact
    surface the wrenches include the environment's at the tip (eq. ``Fi`` with the environment
    as module ``n + 1``), and the controller's port flows are observed too (docs/CONTACT.md)."""
    W_env = None
    try:
        if getattr(plant, "contact", None) is not None:  # issue 16: the environment port
            ddq, W_env = plant.acceleration_and_tip_wrench(q, dq, tau)
        else:
            ddq = plant.acceleration(q, dq, tau)
        plant.robot.inverse_dynamics(q, dq, ddq, plant_data)
    except (InputError, DivergenceError) as exc:
        return f"the plant's joint wrenches for the power flows failed: {exc}"
    if W_env is not None:
        from amgc.sim.contact import add_environment_wrench

        add_environment_wrench(plant.robot, plant_data, W_env)
    controller.observe_plant_wrench(plant_data.F)
    if W_env is not None and hasattr(controller, "observe_port_flow"):
        controller.observe_port_flow(plant_data.F, W_env, dq)
    return ""


def orientation_errors_deg(T: np.ndarray, T_d: np.ndarray, zeta_d: np.ndarray | None) -> np.ndarray:
    """``zeta_d - zeta`` (wrapped, deg) for the 4R's pitch task, ``zeta = atan2(-R20, R22)``;
    else the geodesic angle of ``R_d^T R`` [deg] (atan2 form, accurate at 0 and pi)."""
    if zeta_d is not None:
        zeta = np.arctan2(-T[:, 2, 0], T[:, 2, 2])
        return np.rad2deg((zeta_d - zeta + np.pi) % (2 * np.pi) - np.pi)
    Re = np.einsum("nji,njk->nik", T_d[:, :3, :3], T[:, :3, :3])
    skew = np.stack([Re[:, 2, 1] - Re[:, 1, 2], Re[:, 0, 2] - Re[:, 2, 0], Re[:, 1, 0] - Re[:, 0, 1]], axis=1)
    cos = 0.5 * (np.trace(Re, axis1=1, axis2=2) - 1.0)
    return np.rad2deg(np.arctan2(0.5 * np.linalg.norm(skew, axis=1), cos))


def simulate(
    controller: Controller,
    reference,
    *,
    duration: float,
    plant: str | Plant = "native",
    plant_robot=None,
    dt: float = 1e-3,
    substeps: int = 1,
    q0: np.ndarray | None = None,
    dq0: np.ndarray | None = None,
    torque_limit: np.ndarray | float | None = None,
    effort_limits: bool = True,
    damping: np.ndarray | float = 0.0,
    velocity_bound: float = 1e3,
    progress: bool | None = None,
    progress_callback=None,
    measurement: Measurement | None = None,
    label: str | None = None,
    meta: dict[str, Any] | None = None,
    compiled: bool | None = None,
    ft_sensor=None,
) -> SimulationResult:
    """Run ``controller`` on ``plant`` tracking ``reference`` for ``duration`` seconds.

    Parameters
    ----------
    controller : any :class:`~amgc.control.base.Controller` (its own model of the robot)
    reference : a :class:`~amgc.sim.references.Reference` (desired joint trajectory and tip pose)
    plant : ``"native" | "pinocchio" | "mujoco"`` or a :class:`Plant` instance
    plant_robot : the plant's true robot (default: the controller's model)
    dt : control period [s] (1 kHz default); ``substeps`` RK4 steps per tick
    q0, dq0 : initial state (n,) (default: the desired state at t = 0)
    torque_limit : symmetric saturation ``|tau_i| <= limit_i`` [N m] (scalar or (n,))
    effort_limits : when ``torque_limit`` is not given, saturate at the plant robot's joint
        effort limits (``JointModule.effort_limit``, from the URDF/MJCF) where they are finite
        (default); ``False`` applies the controller's torques unsaturated. The fraction of ticks
        with a saturated joint is the metric ``saturated_fraction``. A controller with
        ``set_effort_limits`` (the adaptive ones) is told the limits of the run: their
        adaptation holds on saturated ticks (anti-windup, docs/ADAPTATION.md)
    damping : joint viscous damping of the plant [N m s/rad]
    velocity_bound : a joint speed above this [rad/s or m/s] counts as divergence (> 0; ``inf``
        disables the bound; NaN is refused)
    progress : show a progress bar (default: only for runs that last over a second)
    progress_callback : ``f(ticks_done, ticks_total)`` called every 500 ticks (for
        progress displays of parallel studies; the compiled loop makes the same calls in
        bursts, between chunks of 2000 ticks)
    measurement : a :class:`~amgc.sim.measurement.Measurement` (sensor noise, delay): the
        controller sees the corrupted, delayed state; the plant, the divergence checks and
        the recorded ``q``, ``dq`` stay the true state, and the measured state is recorded
        in the diagnostics ``measured_q``, ``measured_dq`` (default: perfect measurement)
    compiled : run the ticks in the compiled loop of :mod:`amgc.sim.fast_loop` (same results
        as the Python loop; a native plant without Coulomb friction and one of the package's
        controllers on its compiled path): ``None`` (default) when it applies, ``False``
        never, ``True`` or :class:`InputError` saying why it does not apply
    ft_sensor : a :class:`~amgc.sim.contact.ForceTorqueSensor` for a plant with a contact
        surface (default: a perfect one). Contact runs (``plant.contact`` set, docs/CONTACT.md)
        take the Python loop; each tick reads the environment's wrench on the tip, hands the
        sensor's reading to ``controller.observe_tip_wrench`` before ``step`` and records
        ``contact_wrench`` (6), ``measured_wrench`` (6), ``contact_normal_force``,
        ``penetration`` and ``tip_twist`` (6) in the diagnostics
    """
    if not isinstance(controller, Controller):
        raise InputTypeError(f"controller: expected an amgc Controller, got {type(controller).__name__}")
    if not hasattr(reference, "sample"):
        raise InputTypeError(f"reference: expected an amgc Reference (with .sample(times)), got"
                             f" {type(reference).__name__}")
    duration = positive_scalar("duration", duration)
    dt = positive_scalar("dt", dt)
    velocity_bound = _velocity_bound(velocity_bound)
    robot = controller.robot
    n = robot.dof
    steps = _check_size(duration, dt, n)
    if plant is None or not isinstance(plant, (str, Plant)):
        raise InputTypeError(f"plant: expected 'native', 'pinocchio', 'mujoco' or an amgc Plant, got"
                             f" {type(plant).__name__} {plant!r}"[:200])
    if isinstance(plant, str):
        plant = make_plant(plant, plant_robot or robot, dt=dt, substeps=substeps, damping=damping)
    elif plant_robot is not None:
        raise InputError("plant_robot: give it only when plant is a name; a Plant instance carries its robot")
    if plant.robot.dof != n:
        raise InputError(f"plant: expected a robot with {n} joints like the controller's, got {plant.robot.dof}")
    times = np.arange(steps + 1) * dt
    samples = reference.sample(times)  # validates the whole reference before the run
    q0 = samples.q[0] if q0 is None else as_array("q0", q0, (n,))
    dq0 = samples.dq[0] if dq0 is None else as_array("dq0", dq0, (n,))
    limit = None if torque_limit is None else _torque_limit(torque_limit, n)
    if limit is None and effort_limits:  # the actuators' limits of URDF/MJCF robots (#11)
        effort = np.array([j.effort_limit for j in plant.robot.joints], dtype=float)
        limit = effort if np.isfinite(effort).any() else None
    zeta_d = getattr(samples, "zeta", None)

    N = steps + 1
    rec_q, rec_dq, rec_tau = np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
    diag_rec: dict[str, np.ndarray] = {}
    contact = getattr(plant, "contact", None)  # issue 16: the environment at the tip port
    if contact is not None:
        from amgc.sim.contact import ForceTorqueSensor

        if compiled:
            raise InputError("compiled=True: the compiled loop does not cover contact runs (plant.contact is set)")
        compiled = False
        sensor = ft_sensor if ft_sensor is not None else ForceTorqueSensor()
        if not isinstance(sensor, ForceTorqueSensor):
            raise InputTypeError(f"ft_sensor: expected an amgc ForceTorqueSensor, got {type(sensor).__name__}")
        sensor.reset()
        crec = {"contact_wrench": np.full((N, 6), np.nan), "measured_wrench": np.full((N, 6), np.nan),
                "contact_normal_force": np.full(N, np.nan), "penetration": np.full(N, np.nan),
                "tip_twist": np.full((N, 6), np.nan)}
        diag_rec.update(crec)
        observe_tip = getattr(controller, "observe_tip_wrench", None)
    elif ft_sensor is not None:
        raise InputError("ft_sensor: given for a plant without a contact surface")
    # the plant's transmitted wrenches (eq:vpf); with contact they include the environment's
    wants_wrench = getattr(controller, "wants_plant_wrench", False)
    plant_data = plant.robot.create_data() if wants_wrench else None
    if measurement is not None:
        if not isinstance(measurement, Measurement):
            raise InputTypeError(f"measurement: expected an amgc Measurement, got {type(measurement).__name__}")
        # all the noise up front; row k of meas_q/meas_dq becomes the measurement of tick k
        meas_q, meas_dq = measurement.draw(N, n)
        delay = measurement.delay_ticks

    plant.reset(q0, dq0)
    if hasattr(controller, "attach_plant_model"):  # adaptive controllers' distance diagnostics
        controller.attach_plant_model(plant.robot)
    if hasattr(controller, "dt"):  # discrete-time laws (adaptation) run at the control period
        controller.dt = dt
    if hasattr(controller, "set_effort_limits"):  # #11: anti-windup of the adaptive laws
        controller.set_effort_limits(limit)
    controller.reset()
    fast_run = None
    if compiled is None or compiled:
        noisy = measurement is not None
        fast_run, why = _compiled_run(
            controller, plant, times=times, samples=samples, steps=steps, dt=dt,
            velocity_bound=velocity_bound, limit=limit, measurement=measurement,
            meas_q=meas_q if noisy else None, meas_dq=meas_dq if noisy else None,
            rec_q=rec_q, rec_dq=rec_dq, rec_tau=rec_tau, wants_wrench=wants_wrench, plant_data=plant_data)
        if fast_run is None and compiled:
            raise InputError(f"compiled=True: the compiled loop does not cover this run: {why}")
    show = progress if progress is not None else True
    bar = tqdm(total=steps, desc=f"{controller.name} on {plant.kind}", unit="tick", unit_scale=True,
               delay=1.0 if progress is None else 0.0, disable=not show, leave=False, mininterval=0.5)
    wall0 = time.perf_counter()
    status, message, k_end = "ok", "", N
    s_q, s_dq, s_ddq = samples.q, samples.dq, samples.ddq
    try:
        if fast_run is not None:  # the compiled loop (fills the same records)
            status, message, k_end = fast_run.run(bar, progress_callback, diag_rec,
                                                  alongside=feedforward_alongside(robot, samples, reference))
        for k in range(N if fast_run is None else 0):  # the Python loop
            t = times[k]
            q, dq = plant.q, plant.dq
            # cheap screen first; the detailed message only when something is wrong
            if not (np.isfinite(q).all() and np.isfinite(dq).all()) or float(np.abs(dq).max()) > velocity_bound:
                status, message, k_end = "diverged", (
                    f"simulation diverged at t = {t:.4f} s: {_state_problem(q, dq, velocity_bound, robot)}"), k
                break
            if measurement is None:
                q_c, dq_c = q, dq
            else:  # the true state of tick max(k - delay, 0) plus this tick's noise, in place
                j = k - delay if k > delay else 0
                q_c, dq_c = meas_q[k], meas_dq[k]
                q_c += q if j == k else rec_q[j]
                dq_c += dq if j == k else rec_dq[j]
            if contact is not None:  # the F/T sensor at the tip, read before the controller
                W, f_n, delta, _, V_tip = plant.tip_contact()
                W_m = sensor.measure(W, dt)
                if observe_tip is not None:
                    observe_tip(W_m)
                crec["contact_wrench"][k], crec["measured_wrench"][k] = W, W_m
                crec["contact_normal_force"][k], crec["penetration"][k], crec["tip_twist"][k] = f_n, delta, V_tip
            try:
                tau = controller.step(t, q_c, dq_c, s_q[k], s_dq[k], s_ddq[k])
            except (InputError, DivergenceError, FloatingPointError, np.linalg.LinAlgError) as exc:
                # e.g. an adaptive estimate whose update would overflow: stop, keep the run
                status, message, k_end = "diverged", (
                    f"simulation diverged at t = {t:.4f} s: controller {controller.name!r} failed: {exc}"), k
                break
            if not np.isfinite(tau).all():
                j = int(np.argmax(~np.isfinite(tau)))
                status, message, k_end = "diverged", (
                    f"simulation diverged at t = {t:.4f} s: controller {controller.name!r} returned"
                    f" tau[{j}] = {tau[j]} (joint {robot.joints[j].name!r})"), k
                break
            if limit is not None:
                tau = np.clip(tau, -limit, limit)
            rec_q[k], rec_dq[k], rec_tau[k] = q, dq, tau
            if wants_wrench:  # the wrenches the plant's joints transmit at this tick
                why = plant_wrench_failure(controller, plant, plant_data, q, dq, tau)
                if why:
                    status, message, k_end = "diverged", f"simulation diverged at t = {t:.4f} s: {why}", k
                    break
            for name, value in controller.diagnostics().items():
                recording = diag_rec.get(name)
                if recording is None:
                    recording = diag_rec[name] = np.full((N,) + np.shape(value), np.nan)
                recording[k] = value
            if k < steps:
                try:
                    plant.step(tau, dt)
                except DivergenceError as exc:
                    status, message, k_end = "diverged", f"simulation diverged at t = {t + dt:.4f} s: {exc}", k + 1
                    break
                if k % 100 == 99:
                    bar.update(100)
                    if progress_callback is not None and k % 500 == 499:
                        progress_callback(k + 1, steps)
    finally:
        bar.close()
    sl = slice(0, k_end)
    if fast_run is not None:  # computed along the compiled loop
        T_tip, gravity_torque = fast_run.T_tip[sl], fast_run.gravity_torque[sl]
    else:
        T_tip, gravity_torque = tip_poses_and_gravity(robot, rec_q[sl])
    T_des = samples.T_tip[sl]
    position_error = T_des[:, :3, 3] - T_tip[:, :3, 3]
    orientation_error = orientation_errors_deg(T_tip, T_des, None if zeta_d is None else zeta_d[sl])
    wall = time.perf_counter() - wall0
    if measurement is not None:
        diag_rec["measured_q"], diag_rec["measured_dq"] = meas_q, meas_dq
    result = SimulationResult(
        t=times[sl], q=rec_q[sl], dq=rec_dq[sl], q_desired=samples.q[sl], dq_desired=samples.dq[sl],
        tau=rec_tau[sl], T_tip=T_tip, T_tip_desired=T_des,
        position_error=position_error, orientation_error_deg=orientation_error,
        gravity_torque=gravity_torque, feedforward_torque=feedforward_torques(robot, samples, reference)[sl],
        diagnostics={k: v[sl] for k, v in diag_rec.items()},
        meta={
            "controller": controller.name, "label": label or controller.name, "gains": controller.gains(),
            "plant": plant.kind, "plant_robot": plant.robot.name, "controller_robot": robot.name,
            "joint_names": robot.joint_names, "torque_unit": _torque_unit(robot),
            "reference": reference.name, "dt": dt, "substeps": getattr(plant, "substeps", substeps),
            "duration": duration, "status": status, "message": message, "wall_time_s": wall,
            "torque_limit": None if limit is None else [float(x) if np.isfinite(x) else None for x in limit],
            "measurement": None if measurement is None else measurement.as_dict(),
            "summaries": getattr(controller, "summaries", {}),
            **({"contact": contact.as_dict(), "ft_sensor": sensor.as_dict()} if contact is not None else {}),
            **(meta or {}),
        },
    )
    if status != "ok":
        t_fail = float(times[min(k_end, steps)])
        result.meta.update(diverged_at_s=t_fail, cause=message.split(": ", 1)[-1])
        raise DivergenceError(message, time=t_fail, where=message.split(": ", 1)[-1], result=result)
    return result


#: Largest run :func:`simulate` allocates, in bytes of its records (``AMGC_MAX_RUN_BYTES``
#: overrides; default: a quarter of the physical memory, at most 16 GiB).
def max_run_bytes() -> int:
    """The memory bound of one run's records [bytes]."""
    import os

    env = os.environ.get("AMGC_MAX_RUN_BYTES")
    if env:
        return int(float(env))
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        phys = 8 << 30
    return int(min(phys // 4, 16 << 30))


def run_bytes(samples: int, n: int) -> int:
    """Estimated bytes of a run's records for ``samples`` ticks of an ``n``-joint robot: the
    desired samples, the recorded state and torques, tip poses, errors and about ``10 n``
    diagnostics per tick (float64)."""
    per_tick = 8 * (3 * n + 3 * n + 2 * 16 + 4 + n + 10 * n)
    return int(samples) * per_tick


def _check_size(duration: float, dt: float, n: int) -> int:
    """``round(duration / dt)`` ticks, or :class:`InputError` before anything is allocated
    when the run's records would not fit the bound of :func:`max_run_bytes`."""
    ticks = duration / dt
    need = run_bytes(ticks + 1, n) if ticks < 1e15 else float("inf")
    limit = max_run_bytes()
    if need > limit:
        raise InputError(
            f"duration: {duration:g} s at dt = {dt:g} s is {ticks + 1:.3g} samples, whose records need"
            f" about {need / 2**30:.3g} GiB; the bound is {limit / 2**30:.3g} GiB (shorten the run, raise"
            " dt, or set AMGC_MAX_RUN_BYTES)")
    return int(round(ticks))


def _velocity_bound(value) -> float:
    """``velocity_bound`` > 0 (``inf``: no bound, explicitly); NaN, 0, negatives and
    non-numbers are refused (a NaN bound would silently disable the divergence check)."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and value == np.inf:
        return float("inf")
    return positive_scalar("velocity_bound", value)


def _torque_limit(torque_limit, n: int) -> np.ndarray:
    """A scalar or (n,) torque limit as a positive finite (n,) array, else a clear error."""
    from amgc.control.gains import Gain

    return Gain("torque_limit", "joint", "positive").validate(torque_limit, _Dof(n))


class _Dof:
    def __init__(self, n: int):
        self.dof = n


def _torque_unit(robot) -> str:
    """kN m for the 9.35 t benchmark arm (the paper's unit), N m for every other robot."""
    from amgc.model.home import is_benchmark_4r

    return "kN m" if is_benchmark_4r(robot) else "N m"


def _compiled_run(controller, plant, **kw):
    """:func:`amgc.sim.fast_loop.plan` (``(run, "")`` or ``(None, reason)``); numba is not
    imported when the JIT is disabled by ``AMGC_DISABLE_JIT``."""
    from amgc.compiled import jit_disabled_by_environment

    if jit_disabled_by_environment():
        return None, "the JIT is disabled (AMGC_DISABLE_JIT)"
    from amgc.sim import fast_loop

    return fast_loop.plan(controller, plant, **kw)


def _state_problem(q: np.ndarray, dq: np.ndarray, velocity_bound: float, robot) -> str:
    """A description of what is wrong with the state, or '' if nothing is."""
    for name, x in (("q", q), ("dq", dq)):
        if not np.all(np.isfinite(x)):
            j = int(np.argmax(~np.isfinite(x)))
            return f"{name}[{j}] = {x[j]} (joint {robot.joints[j].name!r})"
    j = int(np.argmax(np.abs(dq)))
    if abs(dq[j]) > velocity_bound:
        return f"|dq[{j}]| = {abs(dq[j]):.3g} exceeds the bound {velocity_bound:g} (joint {robot.joints[j].name!r})"
    return ""
