"""The safety layer's checks, limits and safe stop (unit level, no processes), and fault syntax."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amgc.errors import InputError
from amgc.hardware import Fault, SafetyConfig, SafetyLayer, default_torque_limits
from amgc.hardware import safety as sf
from amgc.sim.references import make_reference



def _layer(robot, **cfg):
    layer = SafetyLayer(robot, 1e-3, SafetyConfig(**cfg), reference=make_reference("circle", robot))
    q0 = np.deg2rad([2.6, 55.8, -80.2, -65.6])
    layer.warm_up(q0, np.zeros(4))
    return layer, q0


def test_default_limits_cover_the_reference_and_every_joint(robot):
    ref = make_reference("circle", robot)
    lim = default_torque_limits(robot, ref)
    s = ref.sample(np.linspace(0, 10, 50))
    peak = np.max([np.abs(robot.inverse_dynamics(q, dq, ddq)) for q, dq, ddq in zip(s.q, s.dq, s.ddq)], axis=0)
    assert np.all(lim >= 2.9 * peak) and np.all(lim >= 0.1 * lim.max() - 1e-9)


def test_torques_are_clipped_and_rate_limited(robot):
    layer, _q0 = _layer(robot, torque_limit=100.0, torque_rate_limit=1e4)
    start = layer.tau_prev.copy()  # gravity torques at q0, clipped to the limit
    assert np.all(np.abs(start) <= 100.0)
    code, _ = layer.limit_torque(np.array([1e6, -1e6, 0.0, 50.0]))
    assert code == sf.OK
    step = 1e4 * 1e-3
    assert np.all(np.abs(layer.tau_out - start) <= step + 1e-12)
    for _ in range(100):
        layer.limit_torque(np.array([1e6, -1e6, 0.0, 50.0]))
    assert layer.tau_out.tolist() == [100.0, -100.0, 0.0, 50.0]
    assert layer.counts["torque_clipped_ticks"] > 0 and layer.counts["torque_rate_limited_ticks"] > 0


@pytest.mark.parametrize("what", ["nan_q", "inf_dq", "limit", "velocity", "frozen"])
def test_state_checks_trip_on_each_bad_state(robot, what):
    layer, q0 = _layer(robot, position_limits=(np.full(4, -3.0), np.full(4, 3.0)), velocity_limit=2.0, frozen_ticks=5)
    q, dq = q0.copy(), np.full(4, 0.1)
    assert layer.check_state(q, dq)[0] == sf.OK
    if what == "nan_q":
        q[2] = np.nan
        expected, joint = sf.NONFINITE_STATE, 2
    elif what == "inf_dq":
        dq[1] = -np.inf
        expected, joint = sf.NONFINITE_STATE, 1
    elif what == "limit":
        q[3] = 3.01
        expected, joint = sf.JOINT_LIMIT, 3
    elif what == "velocity":
        dq[0] = -2.5
        expected, joint = sf.VELOCITY_LIMIT, 0
    else:
        codes = [layer.check_state(q, dq)[0] for _ in range(5)]
        assert codes[:3] == [sf.OK] * 3 and codes[4] == sf.FROZEN_SENSOR
        return
    assert layer.check_state(q, dq) == (expected, joint)


def test_non_finite_torque_trips_and_nothing_is_written(robot):
    layer, _ = _layer(robot)
    before = layer.tau_out.copy()
    assert layer.limit_torque(np.array([0.0, np.nan, 0.0, 0.0])) == (sf.NONFINITE_TORQUE, 1)
    assert np.array_equal(layer.tau_out, before)


def test_velocity_filter_is_a_first_order_low_pass(robot):
    layer, _ = _layer(robot, velocity_filter_hz=50.0)
    layer.reset(np.zeros(4), np.zeros(4))
    a = 1.0 - math.exp(-2 * math.pi * 50.0 * 1e-3)
    out = [layer.filter_velocity(np.ones(4))[0] for _ in range(3)]
    assert out == pytest.approx([1 - (1 - a) ** k for k in (1, 2, 3)], rel=1e-12)
    off, _ = _layer(robot)
    dq = np.arange(4.0)
    assert off.filter_velocity(dq) is dq


def test_safe_stop_damps_then_brakes_and_brakes_at_once_for_an_untrusted_state(robot):
    layer, q0 = _layer(robot)
    layer.trip(0.5, 500, sf.NONFINITE_TORQUE, "test")
    dq = np.array([0.0, 0.2, -0.1, 0.0])
    tau, brake = layer.safe_stop_torque(0.5, q0, dq)
    assert not brake and np.all(np.isfinite(tau))
    assert tau[1] < layer.robot.gravity_torques(q0)[1] or np.isclose(
        tau[1], layer.torque_limit[1]
    )  # damping opposes dq
    tau, brake = layer.safe_stop_torque(0.6, q0, np.zeros(4))  # slow: brakes
    assert brake and not tau.any()
    layer2, _ = _layer(robot)
    layer2.trip(0.1, 100, sf.FROZEN_SENSOR)
    assert layer2.safe_stop_torque(0.1, q0, dq)[1]
    assert layer2.summary()["trips"][0]["cause"] == "frozen sensor"


def test_safe_stop_times_out_into_the_brakes(robot):
    layer, q0 = _layer(robot, stop_timeout=0.05)
    layer.trip(1.0, 1000, sf.DEADLINE_MISSES)
    assert not layer.safe_stop_torque(1.0, q0, np.full(4, 0.5))[1]
    assert layer.safe_stop_torque(1.06, q0, np.full(4, 0.5))[1]


def test_config_rejects_bad_values(robot):
    with pytest.raises(InputError, match="stale_ticks"):
        SafetyConfig(stale_ticks=-1)
    with pytest.raises(InputError, match="velocity_filter_hz"):
        SafetyConfig(velocity_filter_hz=0.0)
    with pytest.raises(InputError, match="torque_limit"):
        SafetyLayer(robot, 1e-3, SafetyConfig(torque_limit=[1.0, -1.0, 1.0, 1.0]))
    with pytest.raises(InputError, match="position_limits"):
        SafetyLayer(robot, 1e-3, SafetyConfig(position_limits=(np.ones(4), np.zeros(4))))


def test_fault_syntax():
    f = Fault.parse("drop-state:0.05@1.5-2")
    assert (f.kind, f.rate, f.start, f.stop) == ("drop-state", 0.05, 1.5, 2.0)
    assert Fault.parse("delay-state/3").ticks == 3 and Fault.parse("delay-state").ticks == 5
    assert Fault.parse("freeze-sensor@1").as_dict()["stop"] is None
    for bad in ("drop", "drop-state:2", "lose-command@2-1", "freeze-sensor@x"):
        with pytest.raises(InputError, match="fault"):
            Fault.parse(bad)
