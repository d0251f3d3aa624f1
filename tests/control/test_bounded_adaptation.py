"""AMGC's bounded law (default, docs/ADAPTATION.md): estimates inside B_c(L0) at every tick,
from S1's start (1.37 m initial error), exact model and +-10 % densities."""

from __future__ import annotations

import numpy as np
import pytest

from amgc.control.amgc import AdaptiveModularGeometricController as AMGC
from amgc.control.registry import make_controller
from amgc.errors import DivergenceError, InputError
from amgc.experiments.scenarios import get_scenario
from amgc.lie import inertia_bounds as ib
from amgc.sim.closed_loop import simulate

#: membership tolerance of the margin diagnostic: log((1 + INSIDE_RTOL) c) - log c
MARGIN_TOL = 2 * ib.INSIDE_RTOL




def _s1(robot, ref, controller, density, duration, **gains):
    q0, dq0 = get_scenario("nominal").initial_state(ref)
    ctrl = make_controller(controller, robot, plant_wrench_diagnostics=False, **gains)
    return simulate(ctrl, ref, duration=duration, plant_robot=robot.with_density_scale(density), q0=q0, dq0=dq0,
                    progress=False)


def _assert_inside_every_tick(res):
    assert res.diagnostics["bound_margin"].min() >= -MARGIN_TOL
    assert np.all(res.diagnostics["Lhat_min_eig"] > 0.0)


def test_defaults_are_the_bounded_law(robot):
    g = AMGC(robot).gains()
    assert g["law"] == "bounded" and g["bound"] == ib.DEFAULT_BOUND == 2.0


def test_paper_law_from_s1_diverges_the_bounded_one_does_not(robot, ref):
    """The issue's case: the paper's law from S1 (exact model) blows up within ~0.5 s (an
    estimate with eigenvalue ~ -1e30 / an overflowing step); the bounded law, same gains, runs."""
    with pytest.raises(DivergenceError, match="controller 'amgc' failed"):
        _s1(robot, ref, "amgc", 1.0, 1.0, law="paper")
    res = _s1(robot, ref, "amgc", 1.0, 1.0)
    assert res.status == "ok"
    _assert_inside_every_tick(res)
    assert res.diagnostics["projection_active"].max() == 1.0  # it acted


@pytest.mark.parametrize("density", [0.9, 1.1])
def test_short_default_run_from_s1(robot, ref, density):
    """5 s from S1 with the +-10 % plant: status ok, inside at every tick, peak torque within
    2x MGC's from the same start (measured over 60 s: 1.07x, 1.11x)."""
    a = _s1(robot, ref, "amgc", density, 5.0)
    m = _s1(robot, ref, "mgc", density, 5.0)
    assert a.status == "ok"
    _assert_inside_every_tick(a)
    assert max(a.metrics()["tau_peak"]) <= 2.0 * max(m.metrics()["tau_peak"])


@pytest.mark.slow
@pytest.mark.parametrize("density", [1.0, 0.9, 1.1])
def test_full_s1_run_bounded_amgc(robot, ref, density):
    """60 s from S1 (exact model and +-10 %), AMGC with its defaults: ok, e_ss_p <= 2 mm, every
    L_hat inside B_2(L0) at every tick, every joint's peak torque at most twice MGC's largest
    and the largest at most twice MGC's (measured: e_ss 4.6e-8 / 0.51 mm / 0.35 mm; peak ratio
    1.09 / 1.07 / 1.11)."""
    a = _s1(robot, ref, "amgc", density, 60.0)
    m = _s1(robot, ref, "mgc", density, 60.0)
    ma, mm = a.metrics(), m.metrics()
    assert a.status == "ok"
    assert ma["e_ss_p"] <= 2e-3
    _assert_inside_every_tick(a)
    assert max(ma["tau_peak"]) <= 2.0 * max(mm["tau_peak"])
    assert np.all(np.array(ma["tau_peak"]) <= 2.0 * np.array(mm["tau_peak"]) + 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["adaptive-minus10", "adaptive-plus10"])
def test_s2_bounded_law_keeps_the_papers_accuracy(robot, ref, scenario):
    """S2 (the paper's cases): the bounded law's e_rms_p within 10 % of the paper law's
    (measured: identical, the projection never acts there)."""
    sc = get_scenario(scenario)
    out = {}
    for law in ("bounded", "paper"):
        res = simulate(make_controller("amgc", robot, law=law, plant_wrench_diagnostics=False), ref,
                       duration=sc.duration, plant_robot=robot.with_density_scale(sc.density_scale),
                       progress=False)
        out[law] = res.metrics()
    assert out["bounded"]["e_rms_p"] <= 1.1 * out["paper"]["e_rms_p"]
    assert out["bounded"]["e_rms_p"] >= 0.9 * out["paper"]["e_rms_p"]


@pytest.mark.parametrize("gamma", [1e-3, 3.0])
def test_bounded_law_survives_adaptation_far_faster_than_the_papers(robot, ref, gamma):
    """gamma 1e4..1e7 times smaller than the paper's from S1 (the paper's law fails at once,
    tests/sim/test_fast_loop.py): the step cap and the projection keep every estimate inside."""
    res = _s1(robot, ref, "amgc", 1.1, 0.5, gamma=gamma)
    assert res.status == "ok"
    _assert_inside_every_tick(res)


@pytest.mark.parametrize("update", ["exp", "euler"])
def test_compiled_projection_matches_the_reference(robot, ref, update):
    """From S1 with a fast adaptation (gamma = 1e2): ticks at which the projection acts, the
    compiled kernel against the numpy reference, to 1e-10."""
    q, dq = get_scenario("nominal").initial_state(ref)
    kw = {"gamma": 1e2, "update": update, "true_robot": robot.with_density_scale(1.1),
          "plant_wrench_diagnostics": False}
    fast, refc = AMGC(robot, **kw), AMGC(robot, **kw)
    if fast._kernel is None:
        pytest.skip("the JIT is disabled")
    acted = 0
    for k in range(40):
        q_d, dq_d, ddq_d = ref.joint(1e-3 * k)
        refc.L_hat[:] = fast.L_hat
        refc.M_hat[:] = fast.M_hat
        fast.step(0.0, q, dq, q_d, dq_d, ddq_d)
        refc.step_reference(0.0, q, dq, q_d, dq_d, ddq_d)
        for name in ("L_hat", "M_hat"):
            a, b = getattr(fast, name), getattr(refc, name)
            scale = np.abs(b).reshape(len(b), -1).max(axis=1)
            assert np.all(np.abs(a - b).reshape(len(b), -1).max(axis=1) <= 1e-10 * scale), (k, name)
        da, db = fast.diagnostics(), refc.diagnostics()
        for name in ("projection_distance", "projection_active", "bound_margin"):
            assert np.allclose(da[name], db[name], rtol=1e-10, atol=1e-10), (k, name)
        assert np.all(da["bound_margin"] >= -MARGIN_TOL)
        acted += int(da["projection_active"].sum())
    assert acted > 0


def test_bad_law_and_bound(robot):
    with pytest.raises(InputError, match="law"):
        AMGC(robot, law="clip")
    with pytest.raises(InputError, match="bound"):
        AMGC(robot, bound=1.0)
    with pytest.raises(InputError, match="L_hat0"):
        AMGC(robot, L_hat0=3.0 * robot.pseudo_inertias)
    AMGC(robot, L_hat0=3.0 * robot.pseudo_inertias, law="paper")  # the paper's law has no bound
    c = AMGC(robot)
    c.law = "paper"
    assert c.gains()["law"] == "paper"


@pytest.mark.parametrize("name", ["slotine-li", "lee-natural"])
def test_adaptive_baselines_with_the_same_bound(robot, ref, name):
    """Slotine-Li (Euclidean projection) and Lee-Kwon-Park (Bregman projection) with bound=2:
    every estimate inside B_2(L0) at every tick from S1 (+10 %), at an adaptation speed that
    takes Slotine-Li's unbounded estimates out of P(4)."""
    gamma = {"slotine-li": 3e-5, "lee-natural": 1e2}[name]
    res = _s1(robot, ref, name, 1.1, 1.0, gamma=gamma, bound=2.0)
    assert res.status == "ok"
    _assert_inside_every_tick(res)
    assert res.diagnostics["projection_active"].max() == 1.0
    assert res.metrics()["min_bound_margin"] >= -MARGIN_TOL
    if name == "slotine-li":
        free = _s1(robot, ref, name, 1.1, 1.0, gamma=gamma)
        assert free.diagnostics["Lhat_min_eig"].min() < 0.0
