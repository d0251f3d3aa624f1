"""The compiled closed loop (amgc.sim.fast_loop) gives the Python loop's results.

Every test runs the same simulation twice, ``simulate(..., compiled=False)`` (the Python loop)
and ``compiled=True`` (the compiled loop, which must apply), and compares everything: the
result's arrays (bitwise: ``np.array_equal``, which only lets the sign of a zero differ), the
diagnostics, the meta data (but the wall time), the divergence message, time and partial
result, and the state the plant and the controller are left in. No timing assertions.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import amgc
from amgc.control.registry import make_controller
from amgc.errors import DivergenceError, InputError
from amgc.sim import fast_loop
from amgc.sim.closed_loop import simulate
from amgc.sim.measurement import Measurement
from amgc.sim.plants import NativePlant
from amgc.sim.references import make_reference
from amgc.sim.result import SimulationResult

ALL = ["mgc", "amgc", "ctc", "vdc", "gic", "slotine-li", "lee-natural"]
Q0 = np.deg2rad([-10.0, 70.0, -90.0, -70.0])  # S1's initial state
DQ0 = np.zeros(4)

pytestmark = pytest.mark.skipif(not fast_loop._jit_available(), reason="the JIT is disabled")




def _buffer(controller) -> np.ndarray:
    """The controller's compiled state buffer (MGC/AMGC ``_S``, the benchmarks' ``W``)."""
    fast = controller.__dict__.get("_fast")
    return controller._S if fast is None else fast.W


def _run(make, ref, *, compiled, plant_factory=None, **kw):
    """``(result or None, error or None, controller, plant)`` of one run."""
    controller = make()
    plant = plant_factory() if plant_factory is not None else kw.pop("plant", "native")
    try:
        res = simulate(controller, ref, plant=plant, progress=False, compiled=compiled, **kw)
        err = None
    except DivergenceError as exc:
        res, err = exc.result, exc
    return res, err, controller, plant


def assert_same_result(a: SimulationResult, b: SimulationResult) -> None:
    for field in SimulationResult._ARRAYS:
        x, y = getattr(a, field), getattr(b, field)
        assert x.shape == y.shape, field
        assert np.array_equal(x, y, equal_nan=True), (field, np.nanmax(np.abs(x - y)))
    assert list(a.diagnostics) == list(b.diagnostics)
    for name, x in a.diagnostics.items():
        y = b.diagnostics[name]
        assert x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=True), (name, np.nanmax(np.abs(x - y)))
    ma = {k: v for k, v in a.meta.items() if k != "wall_time_s"}
    mb = {k: v for k, v in b.meta.items() if k != "wall_time_s"}
    assert ma == mb


def assert_same_runs(make, ref, *, plant_factory=None, **kw):
    """Run both loops; compare results, errors, and the plant's and controller's final state."""
    py = _run(make, ref, compiled=False, plant_factory=plant_factory, **dict(kw))
    jit = _run(make, ref, compiled=True, plant_factory=plant_factory, **dict(kw))
    (ra, ea, ca, pa), (rb, eb, cb, pb) = py, jit
    assert (ea is None) == (eb is None)
    if ea is not None:
        assert str(ea) == str(eb)
        assert ea.time == eb.time and ea.where == eb.where
    assert_same_result(ra, rb)
    assert np.array_equal(_buffer(ca), _buffer(cb), equal_nan=True)
    if plant_factory is not None:
        assert np.array_equal(pa.q, pb.q, equal_nan=True) and np.array_equal(pa.dq, pb.dq, equal_nan=True)
        assert pa.time == pb.time
    return ra, ea


# ----------------------------------------------------------------------------- equality
@pytest.mark.parametrize("name", ALL)
def test_every_compiled_controller_gives_the_python_loops_results(robot, ref, name):
    res, err = assert_same_runs(lambda: make_controller(name, robot), ref, duration=0.4, q0=Q0, dq0=DQ0,
                                plant_factory=lambda: NativePlant(robot))
    assert err is None and res.status == "ok" and len(res.t) == 401


def test_gic_with_its_posture_term_runs_compiled_and_gives_the_python_loops_results():
    """A 7-joint arm: GIC's null-space posture term (G7) is in its kernel, so the compiled loop
    runs it, with the Python loop's numbers."""
    arm = amgc.robots.random_chain(7, 7)
    arm_ref = make_reference("joint-sine", arm)
    res, err = assert_same_runs(lambda: make_controller("gic", arm), arm_ref, duration=0.2,
                                plant_factory=lambda: NativePlant(arm))
    assert err is None and res.status == "ok"  # (compiled=True: the compiled loop, or InputError)


@pytest.mark.parametrize("update", ["exp", "euler"])
def test_amgc_with_the_true_robot_attached(robot, ref, update):
    """S2's setting: the plant's densities x1.1, the true pseudo-inertias attached (the
    distance diagnostics), both discrete updates."""
    true = amgc.robots.heavy_duty_4r(density_scale=1.1)
    res, err = assert_same_runs(
        lambda: make_controller("amgc", robot, update=update, true_robot=true), ref, duration=0.5,
        plant_factory=lambda: NativePlant(true))
    assert err is None and {"bregman", "riemannian_distance", "power_flow"} <= set(res.diagnostics)


def test_plant_robot_different_from_the_controllers(robot, ref):
    """The power flows use the plant's inertias, the tip poses and G(q) the controller's."""
    assert_same_runs(lambda: make_controller("mgc", robot), ref, duration=0.3, q0=Q0, dq0=DQ0,
                     plant_robot=amgc.robots.heavy_duty_4r(density_scale=0.9, armature=0.2))


def test_saturation(robot, ref):
    limit = np.array([3e3, 3e4, 1e4, 2e3])
    res, _ = assert_same_runs(lambda: make_controller("mgc", robot), ref, duration=0.3, q0=Q0, dq0=DQ0,
                              torque_limit=limit)
    assert np.all(np.abs(res.tau) <= limit) and np.any(np.abs(res.tau) == limit)


@pytest.mark.parametrize("name", ["mgc", "vdc"])
def test_damping_viscous_friction_and_substeps(robot, ref, name):
    assert_same_runs(lambda: make_controller(name, robot), ref, duration=0.3, q0=Q0, dq0=DQ0,
                     plant_factory=lambda: NativePlant(robot, substeps=3, damping=[50.0, 400.0, 100.0, 20.0],
                                                       friction_viscous=10.0))


def test_damping_given_to_simulate(robot, ref):
    assert_same_runs(lambda: make_controller("amgc", robot), ref, duration=0.3, q0=Q0, dq0=DQ0, damping=30.0,
                     substeps=2)


@pytest.mark.parametrize("name", ["mgc", "ctc"])
def test_measurement_noise_and_delay(robot, ref, name):
    res, _ = assert_same_runs(lambda: make_controller(name, robot), ref, duration=0.3, q0=Q0, dq0=DQ0,
                              measurement=Measurement(noise_q=1e-4, noise_dq=1e-3, delay_ticks=3, seed=7))
    assert "measured_q" in res.diagnostics


def test_runs_in_chunks(robot, ref, monkeypatch):
    """Chunk boundaries (here every 7 ticks) change nothing."""
    monkeypatch.setattr(fast_loop, "CHUNK", 7)
    assert_same_runs(lambda: make_controller("amgc", robot), ref, duration=0.1, q0=Q0, dq0=DQ0,
                     measurement=Measurement(noise_dq=1e-3, delay_ticks=2, seed=1))


def test_progress_callback_gets_the_same_calls(robot, ref):
    calls = {}
    for compiled in (False, True):
        seen = calls[compiled] = []
        simulate(make_controller("ctc", robot), ref, duration=1.2, progress=False, compiled=compiled,
                 progress_callback=lambda done, total: seen.append((done, total)))
    assert calls[False] == calls[True] == [(500, 1200), (1000, 1200)]


# ----------------------------------------------------------------------------- divergence
def test_divergence_past_the_velocity_bound(robot, ref):
    res, err = assert_same_runs(lambda: make_controller("mgc", robot, Kv=1e7), ref, duration=1.0,
                                velocity_bound=50.0, plant_factory=lambda: NativePlant(robot))
    assert "exceeds the bound 50" in str(err) and res.status == "diverged" and 0 < len(res.t) < 1001
    assert err.result is not None


# damping far too stiff for the 1 ms step (the gain layer refuses destabilising signs)
@pytest.mark.parametrize("Kv, what", [(1e7, "non-finite state in an RK4 stage"),
                                      (1e10, "non-finite state at t")])
def test_divergence_of_the_plant(robot, ref, Kv, what):
    """No velocity bound: the plant's RK4 meets a NaN mass matrix, or its state overflows."""
    _, err = assert_same_runs(lambda: make_controller("mgc", robot, Kv=Kv, plant_wrench_diagnostics=False),
                              ref,
                              duration=1.0, velocity_bound=np.inf, plant_factory=lambda: NativePlant(robot))
    assert what in str(err)


def test_non_finite_acceleration_in_the_power_flows_ends_the_run_as_diverged(robot, ref):
    """A blown-up state makes the power-flow evaluation fail: both loops end the run as
    diverged at the same tick with the same message (a result, not an escaping InputError)."""
    res, err = assert_same_runs(lambda: make_controller("mgc", robot, Kv=1e7), ref, duration=1.0,
                                velocity_bound=np.inf)
    assert "power flows failed" in str(err) and res.status == "diverged"


def test_non_finite_torque(robot, ref):
    _, err = assert_same_runs(lambda: make_controller("vdc", robot), ref, duration=0.1,
                              measurement=Measurement(noise_dq=1e306, seed=1))
    assert "failed: dq: expected magnitudes <= 1e+50" in str(err)  # the culprit, named (#14)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("gamma", [1e-3, 3.0, 1e3])
def test_amgc_adaptation_fallbacks_and_failures(robot, ref, gamma):
    """Adaptation steps the compiled exponential map does not take go to the reference
    ``_adapt`` (a Python fallback tick, then the compiled loop resumes); one that would
    overflow raises InertiaError there: the same "controller 'amgc' failed" divergence.
    (The paper's law: the bounded one does not fail, tests/control/test_bounded_adaptation.py.)"""
    _, err = assert_same_runs(lambda: make_controller("amgc", robot, gamma=gamma, law="paper"), ref,
                              duration=0.5, q0=Q0, dq0=DQ0, plant_factory=lambda: NativePlant(robot))
    assert "controller 'amgc' failed" in str(err)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("name, gamma", [("lee-natural", 1e-3), ("slotine-li", 1e-6)])
def test_adaptive_benchmark_fallbacks(robot, ref, name, gamma):
    assert_same_runs(lambda: make_controller(name, robot, gamma=gamma), ref, duration=0.3, q0=Q0, dq0=DQ0)


# ----------------------------------------------------------------------------- dispatch
def test_coulomb_friction_runs_the_python_loop(robot, ref):
    plant = NativePlant(robot, friction_coulomb=5.0)
    with pytest.raises(InputError, match="Coulomb friction"):
        simulate(make_controller("mgc", robot), ref, duration=0.01, plant=plant, progress=False,
                 compiled=True)
    a = simulate(make_controller("mgc", robot), ref, duration=0.1, progress=False, compiled=False,
                 plant=NativePlant(robot, friction_coulomb=5.0))
    b = simulate(make_controller("mgc", robot), ref, duration=0.1, progress=False,
                 plant=NativePlant(robot, friction_coulomb=5.0))
    assert_same_result(a, b)


def test_other_plants_and_reference_controllers_run_the_python_loop(robot, ref):
    with pytest.raises(InputError, match="not a NativePlant"):
        simulate(make_controller("mgc", robot), ref, duration=0.01, plant="pinocchio", progress=False,
                 compiled=True)
    ctrl = make_controller("ctc", robot)
    ctrl._fast = None  # its numpy reference step
    with pytest.raises(InputError, match="reference"):
        simulate(ctrl, ref, duration=0.01, progress=False, compiled=True)


def test_default_is_the_compiled_loop(robot, ref, monkeypatch):
    used = []
    real = fast_loop.CompiledRun.run
    monkeypatch.setattr(fast_loop.CompiledRun, "run", lambda self, *a, **k: used.append(1) or real(self, *a, **k))
    simulate(make_controller("mgc", robot), ref, duration=0.01, progress=False)
    assert used


def test_disable_jit_environment_switch_still_works():
    """``AMGC_DISABLE_JIT=1``: the Python loop on the reference paths, numba never imported,
    and ``compiled=True`` says why it cannot apply."""
    code = (
        "import sys, numpy as np, amgc\n"
        "from amgc.control.registry import make_controller\n"
        "from amgc.sim.closed_loop import simulate\n"
        "from amgc.sim.references import make_reference\n"
        "from amgc.errors import InputError\n"
        "robot = amgc.robots.heavy_duty_4r()\n"
        "ref = make_reference('circle', robot)\n"
        "res = simulate(make_controller('mgc', robot), ref, duration=0.02, progress=False)\n"
        "assert res.status == 'ok' and len(res.t) == 21\n"
        "try:\n"
        "    simulate(make_controller('mgc', robot), ref, duration=0.02, progress=False, compiled=True)\n"
        "except InputError as exc:\n"
        "    assert 'AMGC_DISABLE_JIT' in str(exc)\n"
        "else:\n"
        "    raise AssertionError('compiled=True ran')\n"
        "assert 'numba' not in sys.modules, 'numba was imported'\n"
        "print('OK')\n"
    )
    env = dict(os.environ, AMGC_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("OK")


def test_divergence_at_the_first_tick(robot, ref):
    """Nothing recorded: no diagnostics (the Python loop names them with their first value)."""
    res, err = assert_same_runs(lambda: make_controller("amgc", robot), ref, duration=0.1,
                                dq0=np.full(4, 2e3), plant_factory=lambda: NativePlant(robot))
    assert len(res.t) == 0 and res.diagnostics == {} and "exceeds the bound" in str(err)
