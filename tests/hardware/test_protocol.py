"""The robot interface is small enough to implement in a few lines: an in-process robot (no
clock, no socket) driven by ``run_hil`` gives exactly ``simulate``'s trajectory, and a
``RobotInterface`` without a log yields a result built from the measured state."""

from __future__ import annotations

import numpy as np

import amgc
from amgc.control.registry import make_controller
from amgc.experiments.scenarios import get_scenario
from amgc.hardware import RobotInterface, RobotState, run_hil
from amgc.hardware.packets import ACK_NONE
from amgc.hardware.protocol import monotonic_ns
from amgc.sim.closed_loop import simulate
from amgc.sim.plants import make_plant
from amgc.sim.references import make_reference


class InProcessRobot:
    """A user's implementation of the protocol: a plant that steps when it gets a command."""

    def __init__(self, robot, q0, dq0, dt=1e-3):
        self.dof, self.dt = robot.dof, dt
        self.plant = make_plant("native", robot)
        self.plant.reset(q0, dq0)
        self.k, self.answered, self.braked = 0, -1, False

    def start(self):
        pass

    def read_state(self, state: RobotState, timeout: float) -> bool:
        if self.answered != self.k - 1:
            return False
        state.seq, state.t = self.k, self.k * self.dt
        state.q[:], state.dq[:] = self.plant.q, self.plant.dq
        state.t_send = state.t_recv = monotonic_ns()
        state.ack = self.k - 1 if self.k else ACK_NONE
        state.braked, state.robot_watchdog, state.skipped = self.braked, False, 0
        return True

    def write_torque(self, seq, tau, brake=False):
        self.braked |= brake
        if not self.braked:
            self.plant.step(np.array(tau), self.dt)
        self.answered, self.k = seq, seq + 1

    def clock(self) -> int:
        return monotonic_ns()

    def stop(self) -> dict:
        return {"counts": {"ticks": self.k}}


def test_an_in_process_implementation_reproduces_simulate():
    robot = amgc.robots.heavy_duty_4r()
    ref = make_reference("circle", robot)
    q0, dq0 = get_scenario("adaptive-minus10").initial_state(ref)
    plant_robot = robot.with_density_scale(0.9)
    iface = InProcessRobot(plant_robot, q0, dq0)
    assert isinstance(iface, RobotInterface)
    res = run_hil(make_controller("amgc", robot), ref, iface, duration=0.3, q0=q0, dq0=dq0, rt_priority=None,
                  lock_memory=False, warmup_ticks=5)
    sim = simulate(make_controller("amgc", robot), ref, duration=0.3, plant_robot=plant_robot, q0=q0, dq0=dq0)
    assert res.meta["hil"]["ticks"] == 301 == res.meta["hil"]["ticks_run"]
    assert np.array_equal(res.q, sim.q) and np.array_equal(res.tau, sim.tau)
    assert res.metrics()["e_rms_p"] == sim.metrics()["e_rms_p"]
    assert "robot_flags" not in res.diagnostics and res.status == "ok"
