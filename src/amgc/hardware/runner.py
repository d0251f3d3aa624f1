"""The real-time runner: a controller against a robot interface at the robot's rate.

:func:`run_hil` runs one tick per state the robot publishes (the robot owns the clock, as on
the arms; 1 kHz by default), in the order **read → compute → check → write**:

1. ``read``: the newest state (``iface.read_state``, waiting at most one period);
2. ``compute``: ``tau = controller.step(t, q, dq_f, q_d[k], dq_d[k], ddq_d[k])`` with the
   desired samples of tick ``k = seq`` (sampled and validated before the run) and the
   (optionally filtered) velocity ``dq_f``;
3. ``check``: the :class:`~amgc.hardware.safety.SafetyLayer` checks the state and the torques
   (limits, rate limits) and the runner its watchdogs;
4. ``write``: ``iface.write_torque(seq, tau)``; recording and diagnostics come after the
   write, outside the latency.

Before the first tick the controller, the safety kernels and the packet path are **warmed
up** (compiled and run ``warmup_ticks`` times on the initial state, then the controller is
``reset()``), and the process is set up for timing (:mod:`amgc.hardware.realtime`). After a
trip the controller is not stepped again (adaptation frozen) and the safety layer commands
the safe stop until the robot's stream ends.

Per tick ``k`` the runner records the state's send time (robot), its receive time and the
torque's write time (runner), all CLOCK_MONOTONIC [ns]. The timing figures (docs/HARDWARE.md):

- **period**: time between the reads of consecutive processed ticks;
- **latency**: state read → torque written (the runner's compute and check time);
- **deadline miss**: a tick whose torque was written later than ``deadline`` periods after
  the robot sent its state (the robot then holds the previous torque), or a state the runner
  never processed because a newer one was already waiting (the runner fell behind);
- **missed ticks**: states never processed for any reason (dropped or delayed packets too).

Every state ``0 .. N-1`` (``N = round(duration / dt) + 1``) is accounted for: run, stopped
(after a trip) or missed.
"""

from __future__ import annotations

import signal
import threading
import time

import numpy as np

from amgc.control.base import Controller
from amgc.errors import InputError, InputTypeError
from amgc.hardware import realtime
from amgc.hardware import safety as sf
from amgc.hardware.faults import RUNNER_FAULTS, Fault, FaultDraws
from amgc.hardware.packets import ACK_NONE
from amgc.hardware.protocol import RobotInterface, RobotState
from amgc.sim.result import SimulationResult

TICK_MISSED, TICK_RUN, TICK_STOPPED = 0, 1, 2


def _percentiles(x: np.ndarray) -> tuple[float, float, float, float]:
    if x.size == 0:
        return (float("nan"),) * 4
    p50, p99 = np.percentile(x, [50.0, 99.0])
    return float(p50), float(p99), float(x.max()), float(x.mean())


def timing_summary(status: np.ndarray, t_send: np.ndarray, t_recv: np.ndarray, t_write: np.ndarray,
                   late: np.ndarray, overtaken: int, dt: float) -> dict:
    """The timing figures of a run (module docstring) from the per-tick records [ns]."""
    done = status != TICK_MISSED
    idx = np.flatnonzero(done)
    period = np.diff(t_recv[idx]) * 1e-3
    latency = (t_write[idx] - t_recv[idx]) * 1e-3
    delivery = (t_recv[idx] - t_send[idx]) * 1e-3
    N = len(status)
    misses = int(late.sum()) + int(overtaken)
    out = {"ticks": N, "ticks_run": int((status == TICK_RUN).sum()),
           "ticks_stopped": int((status == TICK_STOPPED).sum()), "ticks_missed": int((~done).sum()),
           "dt_us": dt * 1e6}
    for name, x in (("period", period), ("latency", latency), ("state_delivery", delivery)):
        p50, p99, mx, mean = _percentiles(x)
        out.update({f"{name}_p50_us": p50, f"{name}_p99_us": p99, f"{name}_max_us": mx, f"{name}_mean_us": mean})
    out.update({"deadline_misses": misses, "late_writes": int(late.sum()), "overtaken_states": int(overtaken),
                "misses_per_1e5_ticks": misses / max(N, 1) * 1e5})
    return out


class _Interrupt:
    """SIGINT sets a flag (the loop trips and stops cleanly) instead of raising mid-tick."""

    def __init__(self) -> None:
        self.flag = False
        self._old = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame) -> None:
        self.flag = True

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def run_hil(
    controller: Controller,
    reference,
    iface: RobotInterface,
    *,
    duration: float,
    q0: np.ndarray | None = None,
    dq0: np.ndarray | None = None,
    safety: sf.SafetyConfig | None = None,
    faults=(),
    seed: int = 0,
    deadline: float = 0.9,
    warmup_ticks: int = 200,
    rt_priority: int | None = 50,
    cpu: int | None = None,
    lock_memory: bool = True,
    plant_robot=None,
    label: str | None = None,
    meta: dict | None = None,
) -> SimulationResult:
    """Run ``controller`` against the started-to-be robot ``iface`` for ``duration`` [s].

    Parameters
    ----------
    controller : any :class:`~amgc.control.base.Controller` (its own model of the robot)
    reference : a :class:`~amgc.sim.references.Reference`
    iface : an open :class:`~amgc.hardware.protocol.RobotInterface` (e.g. an entered
        :class:`~amgc.hardware.sim_robot.SimulatedRobot`); ``run_hil`` calls ``start`` and ``stop``
    q0, dq0 : the robot's initial state (n,), for the warm-up and the safety layer's start
        (default: the reference at ``t = 0``)
    safety : :class:`~amgc.hardware.safety.SafetyConfig` (default limits and watchdogs)
    faults : :class:`~amgc.hardware.faults.Fault` s; the runner-side ones act here
    deadline : a torque written later than ``deadline`` periods after the state was sent is
        a deadline miss (0.9: the simulated robot's cut-off)
    warmup_ticks : controller steps on the initial state before the run (then ``reset()``)
    rt_priority, cpu, lock_memory : :func:`~amgc.hardware.realtime.setup_realtime`
    plant_robot : the plant's model, for adaptive controllers' distance diagnostics only

    Returns a :class:`~amgc.sim.result.SimulationResult` like :func:`~amgc.sim.closed_loop.simulate`'s:
    ``q``, ``dq``, ``tau`` are the robot's own log when the interface returns one (the
    simulated robot does: the true plant state and the applied torques), else the measured
    state and the commanded torques (held over missed ticks). ``meta["hil"]`` holds the
    timing figures (:func:`timing_summary`), ``meta["safety"]`` the limits, counts and trips,
    ``meta["realtime"]`` what the process set-up could and could not set, ``meta["robot"]``
    the robot's counts; diagnostics add ``hil_tick_status``, ``hil_period_us``,
    ``hil_latency_us``, ``measured_q``, ``measured_dq`` and ``tau_commanded``.
    """
    from amgc.sim.closed_loop import orientation_errors_deg, tip_poses_and_gravity

    if not isinstance(controller, Controller):
        raise InputTypeError(f"controller: expected an amgc Controller, got {type(controller).__name__}")
    if not isinstance(iface, RobotInterface):
        raise InputTypeError(f"iface: expected a RobotInterface (dof, dt, start, read_state, write_torque,"
                             f" clock, stop), got {type(iface).__name__}")
    robot = controller.robot
    n, dt = robot.dof, float(iface.dt)
    if iface.dof != n:
        raise InputError(f"iface: expected a robot with {n} joints like the controller's, got {iface.dof}")
    if not (duration > 0):
        raise InputError(f"duration: expected a positive number of seconds, got {duration!r}")
    if not (0.0 < deadline <= 1.0):
        raise InputError(f"deadline: expected a fraction of the period in (0, 1], got {deadline!r}")
    N = round(duration / dt) + 1
    times = np.arange(N) * dt
    samples = reference.sample(times)
    s_q, s_dq, s_ddq = samples.q, samples.dq, samples.ddq
    q0 = s_q[0].copy() if q0 is None else np.asarray(q0, dtype=float)
    dq0 = s_dq[0].copy() if dq0 is None else np.asarray(dq0, dtype=float)
    faults = tuple(f if isinstance(f, Fault) else Fault.parse(f) for f in faults)
    draws = FaultDraws([f for f in faults if f.kind in RUNNER_FAULTS], seed=seed + 1)
    has_nan, has_stall = draws.has("nan-torque"), draws.has("stall-controller")

    layer = sf.SafetyLayer(robot, dt, safety, reference=reference)
    cfg = layer.config
    if plant_robot is not None and hasattr(controller, "attach_plant_model"):
        controller.attach_plant_model(plant_robot)
    if hasattr(controller, "dt"):
        controller.dt = dt
    if hasattr(controller, "set_effort_limits"):  # #11: anti-windup at the safety layer's limits
        controller.set_effort_limits(layer.torque_limit)
    # ---- warm-up: compile and run every per-tick path on the initial state
    controller.reset()
    for _ in range(max(1, warmup_ticks)):
        controller.step(0.0, q0, dq0, s_q[0], s_dq[0], s_ddq[0])
        controller.diagnostics()
    controller.reset()
    layer.warm_up(q0, dq0)
    state = RobotState(n)
    np.percentile(np.arange(3.0), [50.0, 99.0])

    rec_status = np.zeros(N, dtype=np.int8)
    rec_send, rec_recv, rec_write = (np.zeros(N, dtype=np.int64) for _ in range(3))
    rec_late = np.zeros(N, dtype=bool)
    rec_qm, rec_dqm, rec_tau = (np.full((N, n), np.nan) for _ in range(3))
    # the diagnostics' records, allocated (and, under mlockall, paged in) before the first tick
    diag_rec = {name: np.full((N,) + np.shape(value), np.nan) for name, value in controller.diagnostics().items()}
    counts = {"states_out_of_order": 0, "states_skipped_in_read": 0, "stale_reads": 0,
              "injected_nan_torque": 0, "injected_stall_controller": 0}
    dt_ns = round(dt * 1e9)
    deadline_ns = round(deadline * dt_ns)
    stale_ns = cfg.stale_ticks * dt_ns
    last_seq, last_fresh, consecutive, stream_end = -1, 0, 0, 0
    aborted = ""
    tripped = ended_early = False

    def trip(t, seq, code, detail=""):
        nonlocal tripped
        layer.trip(t, seq, code, detail)
        tripped = True

    rt = realtime.setup_realtime(rt_priority, cpu, lock_memory=lock_memory)
    wall0 = time.perf_counter()
    try:
        with _Interrupt() as interrupt:
            iface.start()
            t_start = iface.clock()
            hard_end = t_start + int((duration + 5.0) * 1e9)
            first_by = t_start + int(10.0 * 1e9)
            while True:
                got = iface.read_state(state, dt)
                if interrupt.flag and not tripped:
                    trip(max(last_seq, 0) * dt, max(last_seq, 0), sf.INTERRUPTED)
                if not got:
                    now = iface.clock()
                    counts["stale_reads"] += 1
                    if last_seq >= 0 and now - last_fresh > stale_ns and not tripped and now < stream_end:
                        trip(last_seq * dt + (now - last_fresh) * 1e-9, last_seq, sf.STALE_STATE,
                             f"no state for {(now - last_fresh) * 1e-6:.1f} ms after state {last_seq}")
                    if tripped:  # keep asking for the brakes while the stream is silent
                        iface.write_torque(max(last_seq, 0), layer.tau_out * 0.0, True)
                    if last_seq >= 0 and now > stream_end + stale_ns:
                        break  # the robot's schedule is over (its last states were lost)
                    if now > hard_end or (last_seq < 0 and now > first_by):
                        aborted = "the robot stopped streaming" if last_seq >= 0 else "the robot never streamed"
                        break
                    continue
                k = state.seq
                if k <= last_seq or k >= N:
                    counts["states_out_of_order"] += 1
                    continue
                counts["states_skipped_in_read"] += state.skipped
                if last_seq < 0:  # when the robot will send its last state (its clock)
                    stream_end = state.t_send + (N - 1 - k) * dt_ns
                last_seq, last_fresh = k, state.t_recv
                t = state.t
                q, dq = state.q, state.dq
                if not tripped:
                    if state.braked or state.robot_watchdog:
                        trip(t, k, sf.ROBOT_STOPPED, "watchdog" if state.robot_watchdog else "brakes engaged")
                    else:
                        lag = k if state.ack == ACK_NONE else k - 1 - state.ack
                        if cfg.ack_ticks and lag >= cfg.ack_ticks:
                            trip(t, k, sf.COMMANDS_UNACKED, f"last command accepted: {lag} ticks ago")
                if not tripped:
                    code, j = layer.check_state(q, dq)
                    if code:
                        trip(t, k, code, f"joint {j}: q = {q[j]:.6g}, dq = {dq[j]:.6g}" if j >= 0 else "")
                if not tripped:
                    try:
                        tau = controller.step(t, q, layer.filter_velocity(dq), s_q[k], s_dq[k], s_ddq[k])
                    except Exception as exc:  # noqa: BLE001 - any controller failure must stop the arm
                        trip(t, k, sf.CONTROLLER_ERROR, f"{type(exc).__name__}: {exc}")
                    else:
                        if has_nan and draws.active("nan-torque", t) is not None:
                            tau = np.array(tau)
                            tau[0] = np.nan
                        if has_stall and (f := draws.active("stall-controller", t)) is not None:
                            time.sleep(f.ticks * dt)
                        code, j = layer.limit_torque(tau)
                        if code:
                            trip(t, k, code, f"tau[{j}] = {tau[j]}")
                if tripped:
                    tau_out, brake = layer.safe_stop_torque(t, q, dq)
                    status = TICK_STOPPED
                else:
                    tau_out, brake, status = layer.tau_out, False, TICK_RUN
                iface.write_torque(k, tau_out, brake)
                t_write = iface.clock()
                # ---- bookkeeping, after the write
                rec_status[k], rec_send[k], rec_recv[k], rec_write[k] = status, state.t_send, state.t_recv, t_write
                late = t_write - state.t_send > deadline_ns
                rec_late[k] = late
                rec_qm[k], rec_dqm[k], rec_tau[k] = q, dq, tau_out
                if late or state.skipped:
                    consecutive += 1
                    if consecutive >= cfg.max_consecutive_misses > 0 and not tripped:
                        trip(t, k, sf.DEADLINE_MISSES, f"{consecutive} in a row")
                else:
                    consecutive = 0
                if status == TICK_RUN:
                    for name, value in controller.diagnostics().items():
                        recording = diag_rec.get(name)
                        if recording is None:
                            recording = diag_rec[name] = np.full((N,) + np.shape(value), np.nan)
                        recording[k] = value
                if k == N - 1:
                    break
                if interrupt.flag and state.braked:  # Ctrl-C: end once the arm holds its brakes
                    ended_early = True
                    break
    finally:
        wall = time.perf_counter() - wall0
        realtime.restore(rt)
        try:
            report = iface.stop()
        except Exception as exc:  # noqa: BLE001 - keep what the runner recorded
            report = {"error": f"{type(exc).__name__}: {exc}"}
    counts["injected_nan_torque"] = draws.counts.get("nan-torque", 0)
    counts["injected_stall_controller"] = draws.counts.get("stall-controller", 0)
    if ended_early:  # the ticks after the stop were never scheduled
        N = last_seq + 1
        rec_status, rec_send, rec_recv, rec_write, rec_late = (
            a[:N] for a in (rec_status, rec_send, rec_recv, rec_write, rec_late))
    timing = timing_summary(rec_status, rec_send, rec_recv, rec_write, rec_late,
                            counts["states_skipped_in_read"], dt)
    timing["ended_early"] = ended_early
    timing.update(counts)
    if "flags" in report and len(report["flags"]) > 1:  # the robot's view: commands it did not get in time
        from amgc.hardware.sim_robot import LOG_BRAKED, LOG_COMMAND_ON_TIME

        f = report["flags"][:-1].astype(int)
        timing["robot_commands_not_on_time"] = int(((f & LOG_COMMAND_ON_TIME == 0) & (f & LOG_BRAKED == 0)).sum())
        lat = report["command_latency_ns"][:-1]
        lat = lat[lat >= 0] * 1e-3
        timing["round_trip_p50_us"], timing["round_trip_p99_us"], timing["round_trip_max_us"], _ = _percentiles(lat)
    timing["safety_trips"] = len(layer.trips)
    timing["aborted"] = aborted

    # ---- the result: the robot's own log when it gives one
    if "q" in report:
        K = min(len(report["q"]), N)
        q_rec, dq_rec, tau_rec = report["q"][:K], report["dq"][:K], report["tau"][:K]
    else:
        K = last_seq + 1 if last_seq >= 0 else 0
        q_rec, dq_rec, tau_rec = (_hold(a[:K]) for a in (rec_qm, rec_dqm, rec_tau))
    sl = slice(0, K)
    T_tip, gravity_torque = tip_poses_and_gravity(robot, q_rec)
    T_des = samples.T_tip[sl]
    zeta_d = getattr(samples, "zeta", None)
    period_us = np.full(N, np.nan)
    idx = np.flatnonzero(rec_status != TICK_MISSED)
    period_us[idx[1:]] = np.diff(rec_recv[idx]) * 1e-3
    latency_us = np.where(rec_status != TICK_MISSED, (rec_write - rec_recv) * 1e-3, np.nan)
    diag = {k: v[sl] for k, v in diag_rec.items()}
    diag.update({"hil_tick_status": rec_status[sl].astype(float), "hil_period_us": period_us[sl],
                 "hil_latency_us": latency_us[sl], "measured_q": rec_qm[sl], "measured_dq": rec_dqm[sl],
                 "tau_commanded": rec_tau[sl]})
    if "flags" in report:
        diag["robot_flags"] = report["flags"][:K].astype(float)
    trips = layer.trips
    status_s = "ok" if not trips and not aborted else "tripped" if trips else "aborted"
    message = (f"safety trip at t = {trips[0].t:.4f} s: {trips[0].cause}"
               + (f" ({trips[0].detail})" if trips[0].detail else "")) if trips else aborted
    robot_meta = {k: v for k, v in report.items() if not isinstance(v, np.ndarray)}
    return SimulationResult(
        t=times[sl],
        q=q_rec,
        dq=dq_rec,
        q_desired=s_q[sl],
        dq_desired=s_dq[sl],
        tau=tau_rec,
        T_tip=T_tip,
        T_tip_desired=T_des,
        position_error=T_des[:, :3, 3] - T_tip[:, :3, 3],
        orientation_error_deg=orientation_errors_deg(T_tip, T_des, None if zeta_d is None else zeta_d[sl]),
        gravity_torque=gravity_torque,
        diagnostics=diag,
        meta={
            "controller": controller.name,
            "label": label or f"{controller.name} (hil)",
            "gains": controller.gains(),
            "plant": getattr(iface, "plant", type(iface).__name__),
            "plant_robot": getattr(getattr(iface, "robot", None), "name", None),
            "controller_robot": robot.name,
            "reference": reference.name,
            "dt": dt,
            "duration": duration,
            "status": status_s,
            "message": message,
            "wall_time_s": wall,
            "torque_limit": layer.summary()["torque_limit"],
            "summaries": getattr(controller, "summaries", {}),
            "hil": timing,
            "safety": layer.summary(),
            "faults": [f.as_dict() for f in faults],
            "realtime": {"runner": realtime.public(rt), "robot": getattr(iface, "robot_realtime", {})},
            "robot": robot_meta,
            **(meta or {}),
        },
    )


def _hold(a: np.ndarray) -> np.ndarray:
    """Fill NaN rows with the previous row (zero before the first)."""
    out = np.nan_to_num(a.copy(), nan=0.0)
    bad = np.isnan(a).any(axis=1)
    for k in np.flatnonzero(bad):
        out[k] = out[k - 1] if k > 0 else 0.0
    return out
