"""The feedback-effort signal of a run: ``tau_ff`` is the nominal inverse dynamics along the
desired trajectory (checked against Pinocchio), and a controller that needs no feedback has
``tau_fb`` ~ 0 (docs/BENCHMARK.md §5, "Effort")."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from amgc.control.registry import make_controller
from amgc.model.pinocchio_bridge import to_pinocchio
from amgc.sim.closed_loop import feedforward_torques, simulate
from amgc.sim.references import make_reference
from amgc.sim.result import SimulationResult



def test_feedforward_is_inverse_dynamics_along_the_reference(robot):
    ref = make_reference("circle", robot)
    s = ref.sample(np.linspace(0.0, 2.0, 21))
    ff = feedforward_torques(robot, s)
    model = to_pinocchio(robot)
    data = model.createData()
    for k in range(0, 21, 5):
        np.testing.assert_allclose(ff[k], pin.rnea(model, data, s.q[k], s.dq[k], s.ddq[k]), rtol=1e-10, atol=1e-6)
    assert feedforward_torques(robot, s) is ff  # cached per grid and model
    assert feedforward_torques(robot, s, ref) is feedforward_torques(robot, ref.sample(np.linspace(0.0, 2.0, 21)), ref)
    assert not ff.flags.writeable


def test_exact_computed_torque_on_the_reference_needs_no_feedback(robot):
    ref = make_reference("circle", robot)
    ctc = make_controller("ctc", robot)
    res = simulate(ctc, ref, duration=0.5, progress=False)
    m = res.metrics()
    assert m["tau_rms"] > 50.0  # gravity-dominated total [kN m]
    assert m["tau_fb_rms"] < 1e-3 * m["tau_rms"]
    assert m["tau_feedback_rms"] > 100 * m["tau_fb_rms"]  # tau - G(q) keeps the inertial part
    mgc = simulate(make_controller("mgc", robot), ref, duration=0.5, progress=False, q0=res.q[0] + 0.01)
    assert mgc.metrics()["tau_fb_rms"] > 10 * m["tau_fb_rms"]  # an initial error costs feedback


def test_feedforward_survives_save_load_and_slicing(robot, tmp_path):
    ref = make_reference("circle", robot)
    res = simulate(make_controller("mgc", robot), ref, duration=0.2, progress=False)
    back = SimulationResult.load(res.save(tmp_path / "r.npz"))
    np.testing.assert_array_equal(back.feedforward_torque, res.feedforward_torque)
    assert back.metrics()["tau_fb_rms"] == res.metrics()["tau_fb_rms"]
    assert res.decimated(10).feedforward_torque.shape[0] == res.decimated(10).t.shape[0]
    old = res.select(slice(None))
    old.feedforward_torque = None  # a result saved before tau_ff was recorded
    again = SimulationResult.load(old.save(tmp_path / "old.npz"))
    assert again.feedforward_torque is None and "tau_fb_rms" not in again.metrics()
