"""``true_diagnostics_every`` (control.base.TrueDiagnosticsPeriod): the adaptive controllers'
distances against the true model evaluated on every k-th tick and held in between, on the
compiled and the reference path; nothing else changes (bitwise)."""

from __future__ import annotations

import numpy as np
import pytest

import amgc
from amgc.control.registry import make_controller
from amgc.errors import InputError, InputTypeError
from amgc.sim.closed_loop import simulate
from amgc.sim.references import make_reference
from strategies import smooth_trajectory

#: The distances against the true model, per controller.
TRUE_DIAGNOSTICS = {"amgc": ("bregman", "riemannian_distance", "lambda_max_ratio"),
                    "slotine-li": ("bregman",), "lee-natural": ("bregman",)}
#: AMGC's Lyapunov total adds the (held) Bregman terms.
ADDS_HELD = ("lyapunov_adaptive_total",)


def _controller(name, robot, every):
    kw = {"gamma": 1e2} if name == "amgc" else {}  # (AMGC: estimates that move within 20 ticks)
    c = make_controller(name, robot, **kw)
    c.attach_plant_model(robot.with_density_scale(1.1))
    c.true_diagnostics_every = every
    c.reset()
    return c


def _snapshot(c):
    d = {k: np.array(v, copy=True) for k, v in c.diagnostics().items()}
    d["tau"] = np.array(c.tau, copy=True)
    d["L_hat"] = np.array(c.L_hat, copy=True)
    return d


@pytest.mark.parametrize("path", ["compiled", "reference"])
@pytest.mark.parametrize("name", list(TRUE_DIAGNOSTICS))
def test_distances_every_kth_tick_and_held_between(name, path, rng):
    robot = amgc.robots.heavy_duty_4r()
    k = 3
    every, sparse = _controller(name, robot, 1), _controller(name, robot, k)
    assert sparse.true_diagnostics_every == k and every.true_diagnostics_every == 1
    held = None
    for tick, state in enumerate(smooth_trajectory(robot, rng, 20)):
        for c in (every, sparse):
            (c.step if path == "compiled" else c.step_reference)(0.0, *state)
        a, b = _snapshot(every), _snapshot(sparse)
        true = TRUE_DIAGNOSTICS[name]
        for key in a:
            if key in true or key in ADDS_HELD:
                continue
            assert np.array_equal(a[key], b[key], equal_nan=True), (tick, key)  # the law and the rest: bitwise
        if tick % k == 0:
            for key in true + tuple(x for x in ADDS_HELD if x in a):
                assert np.array_equal(a[key], b[key]), (tick, key)
            held = {key: b[key] for key in true}
        else:
            for key in true:
                assert np.array_equal(b[key], held[key]), (tick, key)  # held since the last evaluation
    assert not np.array_equal(a["bregman"], held["bregman"]) or tick % k == 0  # (they did move)
    if "lyapunov_adaptive_total" in b:
        assert b["lyapunov_adaptive_total"][0] == b["lyapunov_total"][0] + b["bregman"].sum()


@pytest.mark.parametrize("name", list(TRUE_DIAGNOSTICS))
def test_reset_restarts_the_countdown(name, rng):
    robot = amgc.robots.heavy_duty_4r()
    states = smooth_trajectory(robot, rng, 4)
    ref, c = _controller(name, robot, 1), _controller(name, robot, 5)
    for state in states[:2]:
        c.step(0.0, *state)
    c.reset()
    ref.step(0.0, *states[2])
    c.step(0.0, *states[2])  # the first tick after reset evaluates them
    for key in TRUE_DIAGNOSTICS[name]:
        assert np.array_equal(c.diagnostics()[key], ref.diagnostics()[key]), key


@pytest.mark.parametrize("name", list(TRUE_DIAGNOSTICS))
def test_decimated_closed_loop_record_is_the_same(name):
    """A compiled closed loop with k = 10: its record decimated by 10 equals the k = 1 run's,
    every array and diagnostic (what ``amgc reproduce`` saves)."""
    robot = amgc.robots.heavy_duty_4r()
    ref = make_reference("circle", robot)
    results = []
    for every in (1, 10):
        c = make_controller(name, robot)
        c.true_diagnostics_every = every
        results.append(simulate(c, ref, duration=0.25, plant_robot=robot.with_density_scale(0.9), progress=False))
    a, b = (r.decimated(10) for r in results)
    assert results[0].meta.get("loop") == results[1].meta.get("loop")
    for key in a.diagnostics:
        assert np.array_equal(a.diagnostics[key], b.diagnostics[key], equal_nan=True), key
    assert np.array_equal(a.tau, b.tau) and np.array_equal(results[0].tau, results[1].tau)
    assert results[0].metrics() == results[1].metrics()
    full = results[1].diagnostics["bregman"]
    assert np.array_equal(full[1:10], np.repeat(full[:1], 9, axis=0))  # held between the records


@pytest.mark.parametrize("name", list(TRUE_DIAGNOSTICS))
@pytest.mark.parametrize("bad, error", [(0, InputError), (-2, InputError), (2.0, InputTypeError),
                                        (True, InputTypeError), ("3", InputTypeError)])
def test_bad_period_is_refused_by_name(name, bad, error):
    c = make_controller(name, amgc.robots.heavy_duty_4r())
    with pytest.raises(error, match="true_diagnostics_every"):
        c.true_diagnostics_every = bad
    assert c.true_diagnostics_every == 1
