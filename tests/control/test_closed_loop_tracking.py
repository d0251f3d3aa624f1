"""Closed-loop behaviour of the controllers on the benchmark 4R (short horizons by default;
the full 60 s scenarios are marked slow)."""

from __future__ import annotations

import numpy as np
import pytest

from amgc.control.registry import make_controller
from amgc.lie import se3
from amgc.sim.closed_loop import simulate
from amgc.sim.references import JointSineReference, make_reference

ALL = ["mgc", "amgc", "vdc", "gic", "ctc", "slotine-li", "lee-natural"]



@pytest.mark.parametrize("name", ALL)
def test_perfect_model_and_start_tracks_the_circle(robot, name):
    """theta(0) = theta^d(0), exact model: the feed-forward is exact, so the only tracking
    error left is the zero-order hold's lag, first order in the control period. Measured on
    1.5 s of the circle: at 1 kHz 1.7e-6 (MGC) to 6e-6 m (VDC); at 4 kHz four times less."""
    ref = make_reference("circle", robot)
    peak = {}
    for dt in (1e-3, 2.5e-4):
        res = simulate(make_controller(name, robot), ref, duration=1.5, dt=dt, plant="pinocchio", progress=False)
        peak[dt] = np.linalg.norm(res.position_error, axis=1).max()
    assert peak[1e-3] < 1e-5, f"{name}: max tip error {peak[1e-3]:.3e} m at 1 kHz"
    assert peak[2.5e-4] < 2.5e-6, f"{name}: max tip error {peak[2.5e-4]:.3e} m at 4 kHz"
    assert 3.0 < peak[1e-3] / peak[2.5e-4] < 5.0, "the error should be the hold's, O(dt)"


def test_mgc_is_invariant_to_the_world_frame(robot):
    """The geometric formulation promises: the same closed loop in a rotated and translated
    world frame produces the same tip trajectory, transformed."""
    W = se3.exp(np.array([0.3, -0.8, 1.1, 2.0, -1.0, 0.5]))
    moved = robot.with_base_pose(W)
    q_home = np.deg2rad([2.6, 55.8, -80.2, -65.6])
    q0 = np.deg2rad([-10.0, 70.0, -90.0, -70.0])
    runs = []
    for rob in (robot, moved):
        ref = JointSineReference(rob, q_home=q_home, amplitude=0.1, frequency=0.3)
        runs.append(simulate(make_controller("mgc", rob), ref, duration=0.5, plant="native",
                             q0=q0, dq0=np.zeros(4), progress=False))
    a, b = runs
    assert np.abs(a.q - b.q).max() < 1e-9
    transformed = np.einsum("ij,njk->nik", W, a.T_tip)
    assert np.abs(transformed - b.T_tip).max() < 1e-9
    assert np.allclose(a.tau, b.tau, rtol=1e-9, atol=1e-6)


def test_simulate_cli_style_errors_and_divergence_keep_partial_result(robot):
    from amgc.errors import DivergenceError

    ref = make_reference("circle", robot)
    ctrl = make_controller("mgc", robot, Kv=1e12)  # damping far too stiff for dt: RK4 blows up
    with pytest.raises(DivergenceError) as info:
        simulate(ctrl, ref, duration=5.0, plant="pinocchio", velocity_bound=50.0, progress=False)
    err = info.value
    assert "diverged at t =" in str(err) and err.time > 0
    assert err.result is not None and err.result.status == "diverged"
    assert 0 < len(err.result.t) < 5001
    assert np.all(np.isfinite(err.result.q))
