"""The runner against the simulated robot process: every injected fault trips the safety layer
and brings the plant to a stop; fault-free runs follow ``simulate``; every tick is accounted for.

No wall-time assertions: what the tests check holds however late the shared machine runs
(a late tick may add a trip or a missed tick, never break an accounting identity). Every
blocking call has a timeout and the robot process is always reaped by its context manager.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

import amgc
from amgc.control.base import Controller
from amgc.control.registry import make_controller
from amgc.experiments.scenarios import get_scenario
from amgc.hardware import SafetyConfig, SimulatedRobot, run_hil
from amgc.hardware import safety as sf
from amgc.hardware.sim_robot import LOG_BRAKED, LOG_COMMAND_ON_TIME
from amgc.sim.closed_loop import simulate
from amgc.sim.references import make_reference
from amgc.sim.result import SimulationResult

ROBOT = amgc.robots.heavy_duty_4r()
PLANT = ROBOT.with_density_scale(0.9)
REF = make_reference("circle", ROBOT)
Q0, DQ0 = get_scenario("adaptive-minus10").initial_state(REF)


def _run(faults=(), *, duration=1.0, safety=None, controller=None, plant="native", watchdog_ticks=200, **kw):
    ctrl = controller or make_controller("mgc", ROBOT)
    with SimulatedRobot(PLANT, duration=duration, q0=Q0, dq0=DQ0, faults=faults, plant=plant,
                        watchdog_ticks=watchdog_ticks) as sim:
        res = run_hil(ctrl, REF, sim, duration=duration, q0=Q0, dq0=DQ0, faults=faults, safety=safety,
                      warmup_ticks=20, **kw)
    return res


def _accounted(res):
    h = res.meta["hil"]
    assert h["ticks"] == h["ticks_run"] + h["ticks_stopped"] + h["ticks_missed"]
    status = res.diagnostics["hil_tick_status"]
    assert len(status) == len(res.t) == h["ticks"] <= res.meta["robot"]["counts"]["ticks"]
    return h


def _stopped(res):
    """The plant is braked at the end: the robot log says so and its last velocities are zero."""
    counts = res.meta["robot"]["counts"]
    assert counts["braked"]
    flags = res.diagnostics["robot_flags"].astype(int)
    first = int(np.argmax(flags & LOG_BRAKED > 0))
    assert np.all(flags[first:-1] & LOG_BRAKED)
    assert np.all(res.dq[first + 1:] == 0.0) and np.all(res.q[first + 1:] == res.q[first + 1])
    assert np.all(res.tau[first:] == 0.0)


# Each case keeps only the watchdog it exercises at its default (or a tolerant value): a
# stall of the shared machine must not trip another watchdog before the fault is injected.
_QUIET = {"stale_ticks": 500, "ack_ticks": 0, "max_consecutive_misses": 0}
_TIMING = (sf.STALE_STATE, sf.DEADLINE_MISSES, sf.COMMANDS_UNACKED, sf.ROBOT_STOPPED)


def _skip_if_the_machine_stalled_first(res, t_fault):
    trips = res.meta["safety"]["trips"]
    if trips and trips[0]["t"] < t_fault and trips[0]["code"] in _TIMING:
        pytest.skip(f"the shared machine stalled before the fault: {trips[0]}")


@pytest.mark.parametrize("fault, causes, watchdogs", [
    ("drop-state@0.3", {sf.STALE_STATE}, {"stale_ticks": 15}),
    ("delay-state@0.3/3", {sf.DEADLINE_MISSES}, {"max_consecutive_misses": 5}),
    ("freeze-sensor@0.3", {sf.FROZEN_SENSOR}, {}),
    ("lose-command@0.3", {sf.COMMANDS_UNACKED, sf.ROBOT_STOPPED}, {"ack_ticks": 10}),
    ("nan-torque@0.3", {sf.NONFINITE_TORQUE}, {}),
    ("stall-controller@0.3", {sf.DEADLINE_MISSES}, {"max_consecutive_misses": 5}),
])
def test_each_injected_fault_trips_and_stops_the_plant(fault, causes, watchdogs):
    res = _run([fault], safety=SafetyConfig(**(_QUIET | watchdogs)),
               watchdog_ticks=20 if fault.startswith("lose-command") else 200)
    h = _accounted(res)
    _skip_if_the_machine_stalled_first(res, 0.3)
    trips = res.meta["safety"]["trips"]
    assert res.status == "tripped" and h["safety_trips"] >= 1
    assert trips[0]["code"] in causes, trips
    assert trips[0]["t"] >= 0.3 - 1e-9
    _stopped(res)
    # the controller was not stepped after the trip: its diagnostics end at the trip
    ran = res.diagnostics["hil_tick_status"] == 1
    assert not ran[round(trips[0]["t"] / 1e-3) + 1:].any()


def test_joint_beyond_its_limit_trips_and_stops():
    s = REF.sample(np.linspace(0.0, 0.4, 50))  # a box the reference leaves after 0.4 s
    lo, hi = s.q.min(axis=0) - 1e-6, s.q.max(axis=0) + 1e-6
    res = _run(safety=SafetyConfig(position_limits=(lo, hi), **_QUIET), duration=1.5)
    _accounted(res)
    assert res.meta["safety"]["trips"][0]["code"] == sf.JOINT_LIMIT
    _stopped(res)


def test_the_runner_survives_sparse_faults_and_reports_them():
    faults = ["drop-state:0.03", "lose-command:0.03", "delay-state:0.02/2"]
    res = _run(faults, duration=1.0, safety=SafetyConfig(max_consecutive_misses=50, ack_ticks=50, stale_ticks=50))
    h = _accounted(res)
    c = res.meta["robot"]["counts"]
    assert c["injected_drop_state"] > 0 and c["injected_lose_command"] > 0 and c["injected_delay_state"] > 0
    assert h["ticks_missed"] >= c["injected_drop_state"] - 1  # a dropped state is a missed tick
    assert res.status == "ok" and not res.meta["safety"]["trips"]
    assert res.metrics()["e_rms_p"] < 0.05


@pytest.mark.parametrize("plant", ["native", "mujoco"])
def test_fault_free_run_is_bit_identical_to_simulate_until_a_command_is_late(plant):
    ctrl = make_controller("amgc", ROBOT)
    res = _run(duration=1.0, controller=ctrl, plant_robot=PLANT, plant=plant)
    h = _accounted(res)
    sim = simulate(make_controller("amgc", ROBOT), REF, duration=1.0, plant=plant, plant_robot=PLANT,
                   q0=Q0, dq0=DQ0)
    flags = res.diagnostics["robot_flags"].astype(int)[:-1]
    on_time = flags & LOG_COMMAND_ON_TIME > 0
    first_late = len(on_time) if on_time.all() else int(np.argmin(on_time))
    # the robot integrates tick k with the command of tick k: the trajectories agree bit for bit
    assert np.array_equal(res.q[:first_late + 1], sim.q[:first_late + 1])
    assert np.array_equal(res.tau[:first_late], sim.tau[:first_late])
    if res.status == "ok":
        assert h["ticks_run"] + h["ticks_missed"] == h["ticks"]


def test_controller_exception_trips():
    class Failing(Controller):
        name = "failing"

        def __init__(self, robot):
            super().__init__(robot)
            self.inner = make_controller("mgc", robot)

        def reset(self):
            self.inner.reset()

        def step(self, t, q, dq, q_d, dq_d, ddq_d):
            if t > 0.2:
                raise RuntimeError("boom")
            return self.inner.step(t, q, dq, q_d, dq_d, ddq_d)

    res = _run(controller=Failing(ROBOT), duration=1.0, safety=SafetyConfig(**_QUIET))
    assert res.meta["safety"]["trips"][0]["code"] == sf.CONTROLLER_ERROR
    assert "boom" in res.meta["safety"]["trips"][0]["detail"]
    _stopped(res)


@pytest.mark.skipif(threading.current_thread() is not threading.main_thread(), reason="needs the main thread")
def test_ctrl_c_trips_and_stops_cleanly():
    default = signal.getsignal(signal.SIGINT)
    done = threading.Event()

    def interrupt_once_the_loop_runs():  # the runner installs its own handler for the loop
        while not done.wait(0.01):
            if signal.getsignal(signal.SIGINT) is not default:
                done.wait(0.3)
                os.kill(os.getpid(), signal.SIGINT)
                return

    thread = threading.Thread(target=interrupt_once_the_loop_runs, daemon=True)
    thread.start()
    try:
        res = _run(duration=3.0, safety=SafetyConfig(**_QUIET))
    finally:
        done.set()
        thread.join(5.0)
    h = _accounted(res)
    assert res.meta["safety"]["trips"][0]["code"] == sf.INTERRUPTED
    assert h["ended_early"] and h["ticks"] < 3001  # it did not wait for the end of the run
    _stopped(res)


def _cli(*args):
    cmd = [sys.executable, "-m", "amgc.cli.main", "hil", "--robot", "heavy4r", "--controller", "amgc",
           "--scenario", "adaptive-minus10", "--json", *args]
    out = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=300)
    assert out.returncode in (0, 3), out.stderr
    doc = json.loads(out.stdout)
    assert (out.returncode == 0) == (doc["safety_trips"] == 0)
    return doc


def test_amgc_hil_cli_two_seconds_accounts_for_every_tick():
    doc = _cli("--duration", "2")
    for key in ("ticks", "period_p50_us", "period_p99_us", "period_max_us", "deadline_misses",
                "latency_p99_us", "safety_trips", "e_rms_p", "tau_rms"):
        assert key in doc
    assert doc["ticks"] == 2001 == doc["ticks_run"] + doc["ticks_stopped"] + doc["ticks_missed"]


@pytest.mark.slow
def test_amgc_hil_cli_writes_the_result_files(tmp_path):
    doc = _cli("--duration", "1", "--fault", "drop-state:0.02", "--out", str(tmp_path))
    for name in ("result.npz", "metrics.json", "timing.png", "tracking.png", "errors.png", "torques.png"):
        assert (tmp_path / name).is_file()
    loaded = SimulationResult.load(tmp_path / "result.npz")
    assert loaded.meta["hil"]["ticks"] == doc["ticks"] == 1001
    assert loaded.meta["robot"]["counts"]["injected_drop_state"] > 0


def test_bad_arguments():
    from amgc.errors import InputError, InputTypeError

    with pytest.raises(InputError, match="plant"):
        SimulatedRobot(PLANT, duration=1.0, plant="gazebo")
    with pytest.raises(InputError, match="cutoff"):
        SimulatedRobot(PLANT, duration=1.0, cutoff=1.5)
    with pytest.raises(InputTypeError, match="iface"):
        run_hil(make_controller("mgc", ROBOT), REF, object(), duration=1.0)
