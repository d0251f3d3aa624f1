"""The public dynamics screen their inputs inside the compiled kernel (status ``OUT_OF_RANGE`` /
``NON_FINITE``); the error raised then is the one of the Python screen
(:func:`amgc._validation.screen_joint_inputs`), naming the first bad argument."""

from __future__ import annotations

import numpy as np
import pytest

import amgc
from amgc._validation import MAX_JOINT_EFFORT, MAX_JOINT_STATE, screen_joint_inputs
from amgc.errors import InputError, InputTypeError

ROBOT = amgc.robots.heavy_duty_4r()
N = ROBOT.dof
GOOD = np.array([0.1, -0.2, 0.3, 0.05])

# (method, argument names in the screen's order, their bounds, positional order of the call)
CALLS = {
    "inverse_dynamics": (("q", "dq", "ddq"), (MAX_JOINT_STATE, MAX_JOINT_STATE, MAX_JOINT_EFFORT), ("q", "dq", "ddq")),
    "forward_dynamics": (("tau", "q", "dq"), (MAX_JOINT_EFFORT, MAX_JOINT_STATE, MAX_JOINT_STATE), ("q", "dq", "tau")),
}
BAD = [np.nan, np.inf, -np.inf, 1e51, -1e60, 1e151, 1e300]


def _call(method, values, data):
    _, _, order = CALLS[method]
    return getattr(ROBOT, method)(*(values[k] for k in order), data)


def _expected(method, values):
    names, bounds, _ = CALLS[method]
    try:
        screen_joint_inputs(N, [(k, values[k], b) for k, b in zip(names, bounds)])
    except (InputError, InputTypeError) as exc:
        return type(exc), str(exc)
    return None


@pytest.mark.parametrize("method", list(CALLS))
@pytest.mark.parametrize("bad", BAD)
@pytest.mark.parametrize("where", [0, 1, 2])
def test_a_refused_input_raises_the_screens_error(method, bad, where):
    names = CALLS[method][0]
    values = {k: GOOD.copy() for k in names}
    values[names[where]][2] = bad
    expected = _expected(method, values)
    data = ROBOT.create_data()
    if expected is None:  # within the bound of this argument (1e51 for tau/ddq): a finite result
        assert np.all(np.isfinite(_call(method, values, data)))
        return
    with pytest.raises(expected[0]) as info:
        _call(method, values, data)
    assert str(info.value) == expected[1]
    assert names[where] in str(info.value)


@pytest.mark.parametrize("method", list(CALLS))
def test_the_bound_itself_is_accepted_and_the_next_float_refused(method):
    names, bounds, _ = CALLS[method]
    values = {k: GOOD.copy() for k in names}
    values[names[0]][1] = bounds[0]
    assert _expected(method, values) is None
    assert np.all(np.isfinite(_call(method, values, ROBOT.create_data())))
    values[names[0]][1] = np.nextafter(bounds[0], np.inf)
    with pytest.raises(InputError, match=names[0]):
        _call(method, values, ROBOT.create_data())


@pytest.mark.parametrize("method", list(CALLS))
def test_wrong_types_and_shapes_are_named(method):
    names = CALLS[method][0]
    for bad, err in ((GOOD[:3], InputError), ("abc", InputTypeError), (GOOD.astype(complex), InputTypeError)):
        values = {k: GOOD.copy() for k in names}
        values[names[1]] = bad
        with pytest.raises(err, match=names[1]):
            _call(method, values, ROBOT.create_data())


def test_the_screened_result_equals_the_reference():
    data = ROBOT.create_data()
    tau = ROBOT.inverse_dynamics(GOOD, 2 * GOOD, -GOOD, data).copy()
    np.testing.assert_allclose(tau, ROBOT.inverse_dynamics_reference(GOOD, 2 * GOOD, -GOOD), rtol=1e-12, atol=1e-9)
    ddq = ROBOT.forward_dynamics(GOOD, 2 * GOOD, tau)
    np.testing.assert_allclose(ddq, -GOOD, rtol=1e-9, atol=1e-9)
