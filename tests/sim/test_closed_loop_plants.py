"""The same closed loop on the three plants (native RK4, Pinocchio aba + RK4, MuJoCo RK4)
produces the same trajectory: 5 s of S1 on the benchmark 4R, and of Panda from URDF."""

from __future__ import annotations

import warnings

import numpy as np

import amgc
from amgc.control.mgc import ModularGeometricController
from amgc.experiments.scenarios import get_scenario
from amgc.sim.closed_loop import simulate
from amgc.sim.references import make_reference

PANDA_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def _runs(robot, ctrl_factory, ref, q0, dq0, duration=5.0):
    return {p: simulate(ctrl_factory(), ref, duration=duration, plant=p, q0=q0, dq0=dq0, progress=False)
            for p in ("native", "pinocchio", "mujoco")}


def _max_state_difference(a, b) -> float:
    return float(max(np.abs(a.q - b.q).max(), np.abs(a.dq - b.dq).max()))


def test_three_plants_agree_on_s1_heavy4r():
    robot = amgc.robots.heavy_duty_4r()
    ref = make_reference("circle", robot)
    q0, dq0 = get_scenario("nominal").initial_state(ref)
    runs = _runs(robot, lambda: ModularGeometricController(robot), ref, q0, dq0)
    # measured over 5 s of the 1.37 m transient: native vs Pinocchio 1.4e-16 (q, rad) and
    # 1.4e-16 (dq, rad/s), native vs MuJoCo 2.2e-16 and 3.4e-15; tip positions to 1.8e-15 m
    for other in ("pinocchio", "mujoco"):
        assert _max_state_difference(runs["native"], runs[other]) < 1e-9, other
        assert np.abs(runs["native"].position_error - runs[other].position_error).max() < 1e-9


def test_three_plants_agree_on_panda(panda_urdf):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        panda = amgc.Robot.from_urdf(panda_urdf, tip="panda_link8")
    ref = make_reference("joint-sine", panda, q_home=PANDA_HOME)

    def ctrl():
        return ModularGeometricController(panda, Gamma=[10.0] * 6, Kv=20.0 * panda.spatial_inertias)

    runs = _runs(panda, ctrl, ref, PANDA_HOME + 0.05, np.zeros(7))
    # measured: native vs Pinocchio 2.2e-16 / 1.4e-15, native vs MuJoCo 2.2e-16 / 2.1e-15
    for other in ("pinocchio", "mujoco"):
        assert _max_state_difference(runs["native"], runs[other]) < 1e-8, other
