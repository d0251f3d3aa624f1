"""Property (issue #14): random finite and non-finite inputs to the public dynamics and every
controller's step give either a documented exception (amgc.errors, a ValueError/TypeError
subclass, or a DivergenceError of an adaptive estimate) or a finite output -- never a NaN."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import amgc
from amgc.control.registry import CONTROLLERS, make_controller
from amgc.errors import AmgcError

ROBOT = amgc.robots.heavy_duty_4r()
Q0 = np.deg2rad([-10.0, 70.0, -90.0, -70.0])

# entries: ordinary, large, huge (overflowing), tiny, and non-finite values
_entry = st.one_of(
    st.floats(-10.0, 10.0),
    st.floats(-1e60, 1e60, allow_nan=False, allow_infinity=False),
    st.sampled_from([1e300, -1e300, 1e160, 1e50, 1e-300, 0.0, np.nan, np.inf, -np.inf]),
)
joint_vectors = hnp.arrays(np.float64, (4,), elements=_entry)
mostly_good = st.one_of(st.just(Q0), joint_vectors)


def _documented(exc: BaseException) -> bool:
    return isinstance(exc, AmgcError) and isinstance(exc, (ValueError, TypeError, RuntimeError))


def _finite_or_documented(call):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            out = call()
        except Exception as exc:  # noqa: BLE001 (the property: only documented ones)
            assert _documented(exc), f"{type(exc).__name__}: {exc}"
            return
    arr = np.asarray(out.T_world_tip if hasattr(out, "T_world_tip") else out)
    assert np.all(np.isfinite(arr)), f"non-finite output {arr}"


@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(q=joint_vectors, dq=joint_vectors, x=joint_vectors,
       which=st.sampled_from(["inverse_dynamics", "mass_matrix", "forward_kinematics", "forward_dynamics",
                              "gravity_torques", "bias_forces"]))
def test_dynamics_are_finite_or_refuse(q, dq, x, which):
    f = getattr(ROBOT, which)
    args = {"inverse_dynamics": (q, dq, x), "forward_dynamics": (q, dq, x), "bias_forces": (q, dq)}.get(which, (q,))
    _finite_or_documented(lambda: f(*args))


_controllers = {name: make_controller(name, ROBOT) for name in CONTROLLERS}


@pytest.mark.parametrize("name", list(CONTROLLERS))
@settings(max_examples=40, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(q=mostly_good, dq=joint_vectors, q_d=mostly_good, dq_d=joint_vectors, ddq_d=joint_vectors)
def test_every_controller_step_is_finite_or_refuses(name, q, dq, q_d, dq_d, ddq_d):
    ctrl = _controllers[name]
    ctrl.reset()
    _finite_or_documented(lambda: ctrl.step(0.0, q, dq, q_d, dq_d, ddq_d))
