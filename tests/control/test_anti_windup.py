"""Anti-windup of the adaptive laws (#11, :mod:`amgc.control.anti_windup`): the estimates hold
on ticks whose commanded torque exceeds an effort limit, on the compiled and the reference
path alike, and a saturated run keeps the estimates closer to the truth than adapting through
saturation does."""

from __future__ import annotations

import numpy as np
import pytest

import amgc
from amgc.control.registry import controller_class
from amgc.errors import InputError
from amgc.sim.closed_loop import simulate
from amgc.sim.plants import NativePlant

ADAPTIVE = ("amgc", "slotine-li", "lee-natural")
Q0 = np.deg2rad([-10.0, 70.0, -90.0, -70.0])  # S1's start (1.37 m initial tip error)


def _pair(name, robot, **kw):
    cls = controller_class(name)
    extra = {"gamma": 1e3} if name == "slotine-li" else {}
    return cls(robot, **extra, **kw), cls(robot, **extra, **kw)


def _state(rng, n):
    q, dq, ddq = rng.normal(size=(3, n))
    return q, dq, q + 0.1 * rng.normal(size=n), dq + 0.1 * rng.normal(size=n), ddq


@pytest.mark.parametrize("name", ADAPTIVE)
def test_gate_holds_the_estimates_on_a_saturated_tick_on_both_paths(name, rng):
    robot = amgc.robots.random_chain(4, 1)
    fast, ref = _pair(name, robot)
    args = _state(rng, 4)
    L0 = fast.L_hat.copy()
    # limits above every torque: both paths adapt, and agree
    for c in (fast, ref):
        c.set_effort_limits(1e12)
    fast.step(0.0, *args)
    ref.step_reference(0.0, *args)
    assert not np.allclose(fast.L_hat, L0) and np.allclose(fast.L_hat, ref.L_hat, rtol=1e-9, atol=1e-12)
    tau = fast.tau.copy()
    # one joint's limit below its torque: both paths hold, the torque is the same law's
    limits = np.full(4, np.inf)
    limits[2] = 0.5 * abs(tau[2])
    for c in (fast, ref):
        c.reset()
        c.set_effort_limits(limits)
    fast.step(0.0, *args)
    ref.step_reference(0.0, *args)
    assert np.array_equal(fast.L_hat, L0) and np.array_equal(ref.L_hat, L0)
    assert np.allclose(fast.tau, tau, rtol=1e-10) and np.allclose(ref.tau, tau, rtol=1e-10)
    # "ignore" adapts through saturation
    fast.reset()
    fast.saturation_adaptation = "ignore"
    fast.step(0.0, *args)
    assert not np.allclose(fast.L_hat, L0)


@pytest.mark.parametrize("name", ["amgc", "slotine-li", "lee-natural"])
def test_gate_keeps_the_compiled_closed_loop_and_its_results(robot, ref, name):
    """Every adaptive kernel gates itself (an effort-limit column in its constants): the compiled
    loop runs with the limits and gives the Python loop's numbers."""
    limit = np.array([3e3, 3e4, 1e4, 2e3])
    runs = [simulate(controller_class(name)(robot), ref, duration=0.3, q0=Q0, dq0=np.zeros(4), torque_limit=limit,
                     compiled=compiled, progress=False) for compiled in (False, True)]
    assert runs[0].metrics()["saturated_fraction"] > 0.1
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    np.testing.assert_array_equal(runs[0].tau, runs[1].tau)
    c = controller_class(name)(robot)
    c.set_effort_limits(limit)
    assert c.compiled_tick() is not None and c.gates_saturation
    c.set_effort_limits(None)
    assert not c.gates_saturation


@pytest.mark.parametrize("name", ["slotine-li", "lee-natural"])
def test_baselines_gate_in_the_kernel_as_the_reference_does(robot, ref, name):
    """A saturated run of the compiled kernel against the numpy reference step: the same
    estimates held on the same ticks (agreement to rounding)."""
    limit = np.array([3e3, 3e4, 1e4, 2e3])
    runs = []
    for compiled in (True, False):
        c = controller_class(name)(robot)
        if not compiled:
            c._fast = None  # the numpy reference step (the Python loop)
        runs.append(simulate(c, ref, duration=0.3, q0=Q0, dq0=np.zeros(4), torque_limit=limit, progress=False))
        runs[-1].L_hat = c.L_hat.copy()
    assert runs[0].metrics()["saturated_fraction"] > 0.1
    np.testing.assert_allclose(runs[0].tau, runs[1].tau, rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(runs[0].L_hat, runs[1].L_hat, rtol=1e-8, atol=1e-10)


def test_effort_limits_are_checked_and_passed_by_simulate(robot, ref):
    c = controller_class("amgc")(robot)
    with pytest.raises(InputError, match="limits: expected"):
        c.set_effort_limits([1.0, -1.0, 1.0, 1.0])
    with pytest.raises(InputError, match="limits: expected"):
        c.set_effort_limits([1.0, 2.0])
    with pytest.raises(InputError, match="saturation_adaptation: expected"):
        controller_class("lee-natural")(robot, saturation_adaptation="freeze")
    simulate(c, ref, duration=0.01, torque_limit=5e3, progress=False)
    assert np.array_equal(c.effort_limits, np.full(4, 5e3))
    simulate(c, ref, duration=0.01, progress=False)  # the 4R has no effort limits
    assert np.all(np.isinf(c.effort_limits))


@pytest.mark.slow
def test_saturated_run_with_the_gate_stays_closer_to_the_truth(robot, ref):
    """The 4R from S1's start, plant densities x1.2, limits at 1.3 x the largest static torque,
    5 s. Adapting through saturation, AMGC stays saturated ~90 % of the time, ends metres off
    the path with its estimates pinned on the bound; with the gate it saturates ~20 % of the
    time and is converging (measured: e_ss_p 0.10 m vs 4.15 m)."""
    plant_robot = amgc.robots.heavy_duty_4r(density_scale=1.2)
    limit = 1.3 * np.abs(robot.gravity_torques(ref.joint(0.0)[0])).max()
    out = {}
    for mode in ("gate", "ignore"):
        c = controller_class("amgc")(robot, saturation_adaptation=mode)
        res = simulate(c, ref, duration=5.0, plant=NativePlant(plant_robot), q0=Q0, dq0=np.zeros(4),
                       torque_limit=limit, progress=False)
        out[mode] = res.status, res.metrics(), res.diagnostics["riemannian_distance"][-1]
    (s_g, m_g, d_g), (_, m_i, d_i) = out["gate"], out["ignore"]
    assert s_g == "ok" and m_g["saturated_fraction"] < 0.5 * m_i["saturated_fraction"]
    assert m_g["e_ss_p"] < 0.1 * m_i["e_ss_p"]
    assert d_g.sum() < d_i.sum()
    assert m_g["projection_fraction"] < 0.5 * m_i["projection_fraction"]
