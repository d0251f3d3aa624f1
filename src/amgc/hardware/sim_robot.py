"""A simulated robot in its own process, streaming like a real arm (UDP on loopback).

:class:`SimulatedRobot` implements :class:`~amgc.hardware.protocol.RobotInterface`. On
entering its context it starts a process (``python -m amgc.hardware.robot_process``: a fresh
interpreter, nothing shared with the runner, control messages over a socket pair) that builds
the plant (:func:`amgc.sim.plants.make_plant`, ``native`` or ``mujoco``), warms it up and waits.
:meth:`~SimulatedRobot.start` starts its clock; then at every tick ``k`` (wall time
``T0 + k dt``, CLOCK_MONOTONIC) the robot

1. publishes state ``k`` (``q``, ``dq`` at robot time ``k dt``; seq, timestamps, the seq of
   the last command it accepted, its brake/watchdog flags) as a state packet;
2. waits for the command answering state ``k`` until ``T0 + k dt + cutoff dt`` (``cutoff``
   0.9 by default: the command must arrive within the period). A command for another seq is
   stale and dropped; a command with the brake flag is accepted whatever its seq (braking is
   always safe); a non-finite torque is rejected;
3. integrates the plant over ``[k dt, (k + 1) dt]`` with the accepted torques, or, when none
   came, with the previous ones held (as FRI and FCI do for a few lost packets); after
   ``watchdog_ticks`` ticks without a valid command it stops itself (brakes: ``dq = 0``, ``q``
   held) and says so in its flags. Once braked it stays braked (a real arm needs an operator
   reset).

So with every command on time the robot's trajectory is exactly the one of
:func:`amgc.sim.closed_loop.simulate` (same plant, same zero-order hold, same ``dt``).
Robot-side faults (:mod:`amgc.hardware.faults`) are injected here, with a seeded generator.
At :meth:`~SimulatedRobot.stop` the process returns its log (true ``q``, ``dq``, applied
``tau`` per tick, per-tick flags, command arrival latencies) and counts through a pipe (the
control channel, like the TCP channel beside the arms' UDP stream), then exits. The process
also exits on its own if the runner disappears or overruns by seconds; the context manager
joins it, terminates it after a timeout, and closes the socket in every case.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time
from multiprocessing.connection import Connection
from typing import Self

import numpy as np

from amgc.errors import AmgcError, InputError
from amgc.hardware import packets as pk
from amgc.hardware.faults import ROBOT_FAULTS, Fault, FaultDraws
from amgc.hardware.protocol import RobotState, monotonic_ns
from amgc.hardware.transport import UdpEndpoint

# per-tick flags of the robot's log
LOG_COMMAND_ON_TIME = 1
LOG_BRAKED = 2
LOG_STATE_DROPPED = 4
LOG_STATE_DELAYED = 8
LOG_SENSOR_FROZEN = 16
LOG_COMMAND_LOST = 32
LOG_HELD = 64

SIM_PLANTS = ("native", "mujoco", "pinocchio")


class RobotProcessError(AmgcError, RuntimeError):
    """The simulated robot process failed to start, answer or stop."""


def _robot_main(conn, cfg: dict) -> None:  # pragma: no cover - runs in the child process
    """Entry point of the robot process (see the module docstring)."""
    parent = os.getppid()
    ep = None
    try:
        from amgc.hardware.realtime import public, setup_realtime
        from amgc.sim.plants import make_plant

        robot, dt, n = cfg["robot"], cfg["dt"], cfg["robot"].dof
        plant = make_plant(cfg["plant"], robot, dt=dt, substeps=cfg["substeps"], damping=cfg["damping"])
        plant.reset(cfg["q0"], cfg["dq0"])
        plant.step(np.zeros(n), dt)  # warm-up (compiles/loads the kernels)
        plant.reset(cfg["q0"], cfg["dq0"])
        ep = UdpEndpoint()
        ep.connect(cfg["runner_port"])
        draws = FaultDraws([f for f in cfg["faults"] if f.kind in ROBOT_FAULTS], seed=cfg["seed"])
        rt = public(setup_realtime(cfg["rt_priority"], cfg["cpu"], lock_memory=cfg["lock_memory"]))
        conn.send(("ready", ep.port, rt))
        while not conn.poll(1.0):  # the runner samples its reference, warms up ...
            if os.getppid() != parent:
                return
        msg = conn.recv()
        if msg[0] != "start":
            return
        report = _stream(conn, ep, plant, draws, cfg, parent)
        report["realtime"] = rt
        conn.send(("report", report))
        conn.poll(10.0)
    except BaseException as exc:  # noqa: BLE001 - the robot process reports any failure, then exits
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except Exception:  # noqa: BLE001, S110 - the runner is gone: nothing to tell
            pass
    finally:
        if ep is not None:
            ep.close()
        conn.close()


def _stream(conn, ep, plant, draws: FaultDraws, cfg: dict, parent: int) -> dict:  # pragma: no cover - child
    """The robot's real-time loop over ``cfg["ticks"]`` states; its log and counts."""
    dt, N, n = cfg["dt"], cfg["ticks"], plant.dof
    dt_ns = round(dt * 1e9)
    cutoff_ns = round(cfg["cutoff"] * dt_ns)
    state = pk.PacketCodec(pk.KIND_STATE, n)
    cmd = pk.PacketCodec(pk.KIND_COMMAND, n)
    # np.full touches every page now: no page faults in the loop
    log_q, log_dq, log_tau = np.full((N, n), 0.0), np.full((N, n), 0.0), np.full((N, n), 0.0)
    log_flags = np.full(N, 0, dtype=np.int16)
    log_cmd_latency = np.full(N, -1, dtype=np.int64)  # state sent -> command accepted [ns]
    log_send = np.full(N, 0, dtype=np.int64)
    tau = np.zeros(n)
    frozen_q = frozen_dq = None
    delayed: list[tuple[int, bytes]] = []
    braked = watchdog = False
    ack = pk.ACK_NONE
    missing = 0
    counts = {"commands_accepted": 0, "commands_stale": 0, "commands_rejected": 0, "commands_nonfinite": 0,
                  "command_timeouts": 0, "states_sent": 0, "overruns": 0, "diverged": False}
    has_drop, has_delay = draws.has("drop-state"), draws.has("delay-state")
    has_freeze, has_lose = draws.has("freeze-sensor"), draws.has("lose-command")
    T0 = monotonic_ns() + 2_000_000
    k_end = N
    for k in range(N):
        target = T0 + k * dt_ns
        now = monotonic_ns()
        if target > now:
            time.sleep((target - now) * 1e-9)
        elif now - target > dt_ns:
            counts["overruns"] += 1
        if k % 200 == 0 and (conn.poll() or os.getppid() != parent):
            k_end = k  # told to stop early, or the runner is gone
            break
        t = k * dt
        q, dq = plant._q, plant._dq
        log_q[k], log_dq[k] = q, dq
        flags = 0
        if has_freeze and draws.active("freeze-sensor", t) is not None:
            if frozen_q is None:
                frozen_q, frozen_dq = q.copy(), dq.copy()
            state.q[:], state.dq[:] = frozen_q, frozen_dq
            flags |= LOG_SENSOR_FROZEN
        else:
            state.q[:], state.dq[:] = q, dq
        state.seq, state.t, state.ack = k, t, ack
        state.flags = (pk.FLAG_BRAKED if braked else 0) | (pk.FLAG_ROBOT_WATCHDOG if watchdog else 0)
        while delayed and delayed[0][0] <= k:
            ep.send(delayed.pop(0)[1])
        state.t_send = log_send[k] = monotonic_ns()
        data = state.encode()
        if has_drop and draws.active("drop-state", t) is not None:
            flags |= LOG_STATE_DROPPED
        elif has_delay and (f := draws.active("delay-state", t)) is not None:
            delayed.append((k + f.ticks, bytes(data)))
            flags |= LOG_STATE_DELAYED
        else:
            ep.send(data)
            counts["states_sent"] += 1
        if k == N - 1:
            log_flags[k] = flags | (LOG_BRAKED if braked else 0)
            break
        # wait for the command answering state k (or a brake request) until the cutoff
        deadline = target + cutoff_ns
        got = False
        while True:
            now = monotonic_ns()
            nbytes = ep.recv_into(cmd.buffer, max(deadline - now, 0) * 1e-9)
            if nbytes == 0:
                if monotonic_ns() >= deadline:
                    break
                continue
            if not cmd.decode(nbytes):
                counts["commands_rejected"] += 1
                continue
            brake_request = bool(cmd.flags & pk.FLAG_BRAKE)
            if cmd.seq != k and not brake_request:
                counts["commands_stale"] += 1
                continue
            if has_lose and draws.active("lose-command", t) is not None:
                flags |= LOG_COMMAND_LOST
                continue
            if brake_request:
                braked = True
                got = True
                break
            if not np.isfinite(cmd.tau).all():
                counts["commands_nonfinite"] += 1
                continue
            tau[:] = cmd.tau
            got = True
            break
        if got:
            log_cmd_latency[k] = monotonic_ns() - log_send[k]
            ack, missing = k, 0
            counts["commands_accepted"] += 1
            flags |= LOG_COMMAND_ON_TIME
        else:
            missing += 1
            counts["command_timeouts"] += 1
            flags |= LOG_HELD
            if missing >= cfg["watchdog_ticks"] and not braked:
                braked = watchdog = True
        if braked:
            plant._dq[:] = 0.0  # brakes: the joints are held where they are
            log_tau[k] = 0.0
            flags |= LOG_BRAKED
        else:
            log_tau[k] = tau
            try:
                plant.step(tau, dt)
            except AmgcError:  # diverged: brake, keep the log
                counts["diverged"] = True
                plant._q[:] = log_q[k]
                plant._dq[:] = 0.0
                braked = True
        log_flags[k] = flags
    sl = slice(0, k_end)
    if k_end < N:
        log_tau[k_end - 1:] = 0.0
    counts.update({f"injected_{kind.replace('-', '_')}": c for kind, c in draws.counts.items()})
    counts["braked"], counts["robot_watchdog"] = braked, watchdog
    counts["ticks"] = k_end
    return {"counts": counts, "q": log_q[sl], "dq": log_dq[sl], "tau": log_tau[sl], "flags": log_flags[sl],
            "command_latency_ns": log_cmd_latency[sl], "t_send_ns": log_send[sl],
            "final_q": plant._q.copy(), "final_dq": plant._dq.copy()}


class SimulatedRobot:
    """The :class:`~amgc.hardware.protocol.RobotInterface` of a plant in its own process.

    Parameters
    ----------
    robot : the plant's (true) :class:`~amgc.model.robot.Robot`
    duration : seconds of streaming; the robot publishes ``round(duration / dt) + 1`` states
    plant : ``"native"`` (RK4 on our dynamics), ``"mujoco"`` or ``"pinocchio"``
    dt : control period [s]; ``substeps`` plant steps per tick; ``damping`` joint damping
    q0, dq0 : initial state (n,)
    faults : :class:`~amgc.hardware.faults.Fault` s (the robot-side ones act here)
    seed : of the fault draws
    cutoff : fraction of the period within which a command must arrive
    watchdog_ticks : ticks without a valid command after which the robot brakes
    rt_priority, cpu, lock_memory : the robot process' real-time set-up
        (:func:`~amgc.hardware.realtime.setup_realtime`)
    start_timeout : seconds to wait for the process to come up
    """

    def __init__(self, robot, *, duration: float, plant: str = "native", dt: float = 1e-3,
                 substeps: int = 1, damping=0.0, q0=None, dq0=None, faults=(), seed: int = 0,
                 cutoff: float = 0.9, watchdog_ticks: int = 20, rt_priority: int | None = 50,
                 cpu: int | None = None, lock_memory: bool = True, start_timeout: float = 120.0) -> None:
        if plant not in SIM_PLANTS:
            raise InputError(f"plant: expected one of {list(SIM_PLANTS)}, got {plant!r}")
        if not (0.0 < cutoff <= 1.0):
            raise InputError(f"cutoff: expected a fraction of the period in (0, 1], got {cutoff!r}")
        if not (isinstance(watchdog_ticks, int) and watchdog_ticks >= 1):
            raise InputError(f"watchdog_ticks: expected a positive integer, got {watchdog_ticks!r}")
        if not (isinstance(dt, float) and math.isfinite(dt) and dt > 0):
            raise InputError(f"dt: expected a positive period [s], got {dt!r}")
        if not (math.isfinite(duration) and duration > 0):
            raise InputError(f"duration: expected a positive number of seconds, got {duration!r}")
        n = robot.dof
        self.robot, self.dof, self.dt = robot, n, dt
        self.ticks = round(duration / dt) + 1
        self.faults = tuple(f if isinstance(f, Fault) else Fault.parse(f) for f in faults)
        self._cfg = {
            "robot": robot, "plant": plant, "dt": dt, "substeps": substeps, "damping": damping,
            "q0": np.zeros(n) if q0 is None else np.asarray(q0, dtype=float),
            "dq0": np.zeros(n) if dq0 is None else np.asarray(dq0, dtype=float),
            "faults": self.faults, "seed": seed, "cutoff": cutoff, "watchdog_ticks": watchdog_ticks,
            "rt_priority": rt_priority, "cpu": cpu, "lock_memory": lock_memory, "ticks": self.ticks,
            "start_timeout": start_timeout}
        self.start_timeout = start_timeout
        self.plant = plant
        self._state = pk.PacketCodec(pk.KIND_STATE, n)
        self._cmd = pk.PacketCodec(pk.KIND_COMMAND, n)
        self._ep: UdpEndpoint | None = None
        self._proc = None
        self._conn = None
        self.robot_realtime: dict = {}
        self.report: dict | None = None

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        """Start the robot process and wait until it is ready (plant built and warmed up)."""
        self._ep = UdpEndpoint()
        mine, theirs = socket.socketpair()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "amgc.hardware.robot_process", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, close_fds=True)
        except BaseException:
            mine.close()
            theirs.close()
            self.close()
            raise
        theirs.close()
        self._conn = conn = Connection(mine.detach())
        try:
            conn.send(dict(self._cfg, runner_port=self._ep.port))
            if not conn.poll(self.start_timeout):
                raise RobotProcessError(f"simulated robot: not ready within {self.start_timeout:g} s")
            msg = conn.recv()
            if msg[0] != "ready":
                raise RobotProcessError(f"simulated robot failed to start: {msg[1]}")
            self._ep.connect(msg[1])
            self.robot_realtime = msg[2]
        except (EOFError, OSError) as exc:
            self.close()
            raise RobotProcessError(f"simulated robot process died while starting ({exc})") from exc
        except BaseException:
            self.close()
            raise

    def start(self) -> None:
        """Start the robot's clock (state 0 follows within about 2 ms)."""
        self._conn.send(("start",))

    def clock(self) -> int:
        return monotonic_ns()

    # ------------------------------------------------------------------ stream
    def read_state(self, state: RobotState, timeout: float) -> bool:
        """The newest valid state into ``state`` within ``timeout`` [s] (older ones waiting in
        the socket are counted in ``state.skipped``); ``False`` if none came."""
        ep, codec = self._ep, self._state
        got = False
        skipped = 0
        wait = timeout
        while True:
            nbytes = ep.recv_into(codec.buffer, wait)
            if nbytes == 0:
                break
            wait = 0.0
            if not codec.decode(nbytes):
                continue
            if got:
                skipped += 1
            got = True
            state.seq, state.t, state.t_send, state.ack = codec.seq, codec.t, codec.t_send, codec.ack
            state.q[:] = codec.q
            state.dq[:] = codec.dq
            state.has_wrench = bool(codec.flags & pk.FLAG_HAS_WRENCH)
            if state.has_wrench:
                state.wrench[:] = codec.wrench
            state.braked = bool(codec.flags & pk.FLAG_BRAKED)
            state.robot_watchdog = bool(codec.flags & pk.FLAG_ROBOT_WATCHDOG)
        if got:
            state.t_recv = monotonic_ns()
            state.skipped = skipped
        return got

    def write_torque(self, seq: int, tau: np.ndarray, brake: bool = False) -> None:
        """Send the torques (n,) answering state ``seq`` (or a brake request)."""
        c = self._cmd
        c.seq, c.ack, c.t = seq, seq, seq * self.dt
        c.flags = pk.FLAG_BRAKE if brake else 0
        c.tau[:] = tau
        c.t_send = monotonic_ns()
        self._ep.send(c.encode())

    @property
    def rejected_packets(self) -> int:
        return self._state.rejected

    def stop(self, timeout: float = 30.0) -> dict:
        """Stop streaming; the robot's report (log arrays and counts; see the module docstring)."""
        if self.report is not None:
            return self.report
        conn = self._conn
        try:
            conn.send(("stop",))
        except (OSError, ValueError):
            pass
        t_end = time.monotonic() + timeout
        report = None
        while time.monotonic() < t_end:
            try:
                if conn.poll(0.1):
                    msg = conn.recv()
                    if msg[0] == "report":
                        report = msg[1]
                        break
                    if msg[0] == "error":
                        raise RobotProcessError(f"simulated robot failed: {msg[1]}")
                elif self._proc.poll() is not None:
                    break
            except (EOFError, OSError):
                break
        if report is None:
            raise RobotProcessError(f"simulated robot: no report within {timeout:g} s")
        self.report = report
        return report

    def close(self) -> None:
        """Wait for (or terminate, then kill) the process; close the socket and the pipe."""
        proc = self._proc
        if proc is not None:
            try:
                if self._conn is not None:
                    self._conn.send(("bye",))
            except (OSError, ValueError):
                pass
            for action in (None, proc.terminate, proc.kill):
                if action is not None:
                    action()
                try:
                    proc.wait(5.0)
                    break
                except subprocess.TimeoutExpired:
                    continue
            self._proc = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._ep is not None:
            self._ep.close()
            self._ep = None


def _child_entry(fd: int) -> None:  # pragma: no cover - runs in the child process
    conn = Connection(fd)
    if not conn.poll(60.0):
        return
    cfg = conn.recv()
    _robot_main(conn, cfg)
