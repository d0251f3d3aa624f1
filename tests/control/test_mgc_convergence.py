"""MGC converges from an initial error: the benchmark 4R (benchmark S1 (docs/BENCHMARK.md §4), 60 s, slow), Panda from
URDF with the pose-circle and joint-sine references, and a random 6-joint chain, on MuJoCo.

Gains for the light robots (documented in docs/DECISIONS.md): ``Gamma = 10 I`` [1/s] and the
inertia-scaled damping ``K_v,i = 20 M_i`` (a uniform 20 1/s velocity bandwidth, safe at 1 kHz
for links whose inertia is a thousandth of the 4R's)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import amgc
from amgc.control.mgc import ModularGeometricController
from amgc.experiments.scenarios import get_scenario
from amgc.model.robots import random_chain
from amgc.sim.closed_loop import simulate
from amgc.sim.references import JointSineReference, make_reference

PANDA_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def light_mgc(robot):
    return ModularGeometricController(robot, Gamma=[10.0] * 6, Kv=20.0 * robot.spatial_inertias,
                                      plant_wrench_diagnostics=False)


@pytest.fixture(scope="module")
def panda(panda_urdf):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return amgc.Robot.from_urdf(panda_urdf, tip="panda_link8")


@pytest.mark.parametrize("ref_name", ["pose-circle", "joint-sine"])
def test_mgc_panda_on_mujoco_converges(panda, ref_name):
    ref = make_reference(ref_name, panda, q_home=PANDA_HOME)
    res = simulate(light_mgc(panda), ref, duration=5.0, plant="mujoco", q0=PANDA_HOME + 0.05,
                   dq0=np.zeros(7), progress=False)
    err = np.linalg.norm(res.position_error, axis=1)
    assert err[0] > 0.04  # a real initial error (4.7 cm)
    assert err[-1] < 1e-4, f"final tip error {err[-1]:.2e} m"  # measured 2.0e-6 (pose-circle), 2.7e-6 (joint-sine)
    assert abs(res.orientation_error_deg[-1]) < 0.01  # measured 1.5e-3 deg, 3.3e-3 deg


def test_mgc_random_chain_on_mujoco_converges():
    robot = random_chain(6, 21)
    home = np.full(6, 0.3)
    ref = JointSineReference(robot, q_home=home, amplitude=0.3, frequency=0.25)
    res = simulate(light_mgc(robot), ref, duration=5.0, plant="mujoco", q0=home + 0.1, dq0=np.zeros(6),
                   progress=False)
    err = np.linalg.norm(res.position_error, axis=1)
    assert err[-1] < 1e-4 * max(1.0, err[0] / 0.05), f"final tip error {err[-1]:.2e} m from {err[0]:.2e} m"
    assert np.abs(res.q[-1] - res.q_desired[-1]).max() < 1e-3


@pytest.mark.slow
def test_mgc_s1_converges_with_the_paper_gains():
    """benchmark S1 (docs/BENCHMARK.md §4): from theta(0) = [-10, 70, -90, -70] deg, MGC with the
    paper's gains ends the 60 s run with tip error below 1 mm and orientation error below 0.01 deg."""
    robot = amgc.robots.heavy_duty_4r()
    ref = make_reference("circle", robot)
    q0, dq0 = get_scenario("nominal").initial_state(ref)
    res = simulate(ModularGeometricController(robot), ref, duration=60.0, plant="native", q0=q0, dq0=dq0,
                   progress=False)
    m = res.metrics()
    assert m["e_max_p"] == pytest.approx(1.370, abs=1e-3)  # the initial error, docs/BENCHMARK.md §3
    assert m["e_ss_p"] < 1e-3
    assert abs(res.orientation_error_deg[-1]) < 0.01
