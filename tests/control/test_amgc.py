"""AMGC (paper §4): the trace representation, SPD-preserving updates, adaptation in S2."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amgc.control.amgc import AdaptiveModularGeometricController, adaptation_direction
from amgc.control.registry import make_controller
from amgc.errors import DivergenceError, InputError
from amgc.experiments.scenarios import get_scenario
from amgc.lie import pseudo_inertia as p4
from amgc.model.robots import random_chain
from amgc.sim.closed_loop import simulate
from amgc.sim.references import make_reference

vec6 = st.lists(st.floats(-5, 5, allow_nan=False), min_size=6, max_size=6).map(np.array)


@settings(max_examples=60)
@given(s=vec6, V=vec6, Vr=vec6, Ar=vec6, seed=st.integers(0, 50))
def test_trace_representation_of_the_adaptation_direction(s, V, Vr, Ar, seed):
    """tr(L Lcal) = s . (Y(V, V^r, A^r) phi(L)) for random physically consistent L."""
    L = random_chain(1, seed).pseudo_inertias[0]
    Lcal = adaptation_direction(s, V, Vr, Ar)
    Y = p4.wrench_regressor(Ar, V, Vr)
    lhs = np.trace(L @ Lcal)
    rhs = s @ (Y @ p4.params_from_pseudo(L))
    assert lhs == pytest.approx(rhs, rel=1e-9, abs=1e-9 * (1 + abs(rhs)))
    assert np.allclose(Lcal, Lcal.T)
    assert np.allclose(Lcal, p4.trace_representation(Y.T @ s), atol=1e-9 * (1 + np.abs(Lcal).max()))



def test_gamma_100x_smaller_exp_map_stays_spd_where_euler_fails(robot):
    """From S1's 1.37 m initial error with gamma = 1e2 (100x the paper's adaptation speed), one
    explicit-Euler step already takes L_hat out of P(4) (relative steps of -1.6 along the
    tool's thin axis), and the run then diverges; the exponential map keeps every L_hat SPD
    at every tick. (It cannot make such a fast law stable: that run stops when an update would
    overflow, which the loop reports as divergence.) The paper's law, unprojected."""
    ref = make_reference("circle", robot)
    q0, dq0 = get_scenario("nominal").initial_state(ref)
    runs = {}
    for update in ("exp", "euler"):
        ctrl = make_controller("amgc", robot, gamma=1e2, update=update, law="paper",
                               plant_wrench_diagnostics=False)
        try:
            res = simulate(ctrl, ref, duration=0.1, plant_robot=robot.with_density_scale(1.1), q0=q0, dq0=dq0,
                           progress=False)
        except DivergenceError as exc:
            res = exc.result
        runs[update] = res.diagnostics["Lhat_min_eig"]
    assert np.all(runs["exp"] > 0.0)
    assert runs["euler"][1].min() < 0.0  # lost after the first update


def test_estimates_are_state_visible_and_reset(robot):
    ctrl = AdaptiveModularGeometricController(robot, gamma=1e3, plant_wrench_diagnostics=False)
    ref = make_reference("circle", robot)
    q_d, dq_d, ddq_d = ref.joint(0.0)
    L0 = ctrl.L_hat.copy()
    ctrl.step(0.0, q_d + 0.01, dq_d, q_d, dq_d, ddq_d)
    assert not np.allclose(ctrl.L_hat, L0)
    assert np.allclose(ctrl.M_hat[2], p4.spatial_from_pseudo(ctrl.L_hat[2]))
    ctrl.reset()
    assert np.array_equal(ctrl.L_hat, L0)


def test_bad_adaptation_arguments(robot):
    with pytest.raises(InputError, match="gamma"):
        AdaptiveModularGeometricController(robot, gamma=0.0)
    with pytest.raises(InputError, match="update"):
        AdaptiveModularGeometricController(robot, update="rk4")
    bad = robot.pseudo_inertias.copy()
    bad[1] = -bad[1]
    with pytest.raises(InputError, match=r"L0\[0\]|L0\[1\]"):
        AdaptiveModularGeometricController(robot, L0=bad)


def _s2(robot, controller, density, duration, **kw):
    ref = make_reference("circle", robot)
    return simulate(make_controller(controller, robot, **kw), ref, duration=duration,
                    plant_robot=robot.with_density_scale(density), progress=False)


def test_s2_short_amgc_beats_mgc(robot):
    """10 s of S2 (-10 % densities): AMGC's error shrinks while MGC's stays (measured:
    e_ss 0.5 mm vs 46 mm)."""
    a = _s2(robot, "amgc", 0.9, 10.0).metrics()
    m = _s2(robot, "mgc", 0.9, 10.0).metrics()
    assert a["e_ss_p"] < 2e-3
    assert m["e_ss_p"] > 10 * a["e_ss_p"]
    assert a["min_eig_Lhat"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("density", [0.9, 1.1])
def test_s2_full_amgc_vs_mgc(robot, density):
    """benchmark S2 (docs/BENCHMARK.md §4): AMGC reaches e_ss <= 2 mm and e_rms at least 10x below
    MGC's on the same run, and every L_hat stays SPD over a 120 s run."""
    long = _s2(robot, "amgc", density, 120.0)
    assert np.all(long.diagnostics["Lhat_min_eig"] > 0)
    from amgc.experiments.reproduce import _slice

    a = _slice(long, 60.0).metrics()
    m = _s2(robot, "mgc", density, 60.0).metrics()
    assert a["e_ss_p"] <= 2e-3
    assert a["e_rms_p"] * 10 <= m["e_rms_p"]


def test_euclidean_update_leaves_the_consistent_set_where_amgc_does_not(robot):
    """What the geometric law buys. S2 (+10 % densities), 1 s: Slotine-Li's Euclidean gradient
    with gamma = 3e-5 drives the tool's and the arm's pseudo-inertia estimates out of P(4) at
    t = 0.514 s (measured; min eigenvalues reach -226 and -170 within 40 s while tracking stays
    sub-millimetre), while AMGC, adapting at 100x the paper's speed (gamma = 1e2), keeps every
    L_hat SPD (over 40 s too)."""
    sl = _s2(robot, "slotine-li", 1.1, 1.0, gamma=3e-5)
    am = _s2(robot, "amgc", 1.1, 1.0, gamma=1e2)
    sl_eig = sl.diagnostics["Lhat_min_eig"].min(axis=1)
    assert sl_eig.min() < 0.0
    assert 0.3 < sl.t[np.argmax(sl_eig < 0)] < 0.8
    assert am.diagnostics["Lhat_min_eig"].min() > 0.0
