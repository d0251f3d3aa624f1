"""RobotData: every field is a view of one flat buffer (what the compiled passes take), and
the passes still fill a workspace whose fields were rebound to other arrays."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

import amgc
from amgc.compiled.layout import ROBOT_DATA_FIELDS, robot_data_layout, robot_data_size
from amgc.model.robots import random_chain
from amgc.model.robot import RobotData


@pytest.mark.parametrize("n", [1, 2, 4, 7, 9])
def test_fields_are_views_of_the_buffer_in_layout_order(n):
    data = RobotData(n)
    assert data.buffer.shape == (robot_data_size(n),)
    layout = robot_data_layout(n)
    assert list(layout) == [name for name, _ in ROBOT_DATA_FIELDS]
    for name, (offset, shape) in layout.items():
        field = getattr(data, name)
        assert field.shape == shape and field.flags.c_contiguous and field.flags.writeable
        assert np.shares_memory(field, data.buffer), name
        assert field.ctypes.data == data.buffer.ctypes.data + 8 * offset, name
    assert np.array_equal(data.T_local, np.tile(np.eye(4), (n, 1, 1)))
    assert np.array_equal(data.X, np.tile(np.eye(6), (n, 1, 1)))


@pytest.mark.parametrize("n", [1, 3, 6, 7])
def test_compiled_passes_fill_the_fields_the_reference_fills(n, rng):
    robot = random_chain(n, n)
    q, dq, ddq, tau = (rng.normal(size=n) for _ in range(4))
    fast, ref = robot.create_data(), robot.create_data()
    robot.inverse_dynamics(q, dq, ddq, fast)
    robot.inverse_dynamics_reference(q, dq, ddq, ref)
    for name in ("q", "dq", "ddq", "T_local", "X", "T_world", "T_world_tip", "V", "A", "F", "tau"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=1e-12, atol=1e-12, err_msg=name)
    robot.forward_dynamics(q, dq, tau, fast)
    robot.forward_dynamics_reference(q, dq, tau, ref)
    for name in ("mass_matrix", "composite", "ddq_out", "tau", "V"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=1e-10, atol=1e-10, err_msg=name)
    if robot._fast() is not None:  # the compiled pass also leaves the Cholesky factor
        np.testing.assert_allclose(fast.cholesky @ fast.cholesky.T, fast.mass_matrix, rtol=1e-12, atol=1e-12)


def test_a_rebound_field_unpacks_the_workspace_and_the_passes_write_into_it(rng):
    robot = amgc.robots.heavy_duty_4r()
    q, dq, ddq, tau = (rng.normal(size=4) for _ in range(4))
    packed, rebound = robot.create_data(), robot.create_data()
    own_tau, own_T = np.zeros(4), np.zeros((4, 4))
    rebound.tau = own_tau
    rebound.T_world_tip = own_T
    assert rebound.buffer is None
    out = robot.inverse_dynamics(q, dq, ddq, rebound)
    expected = robot.inverse_dynamics(q, dq, ddq, packed)
    assert out is own_tau and np.array_equal(own_tau, expected)
    assert np.array_equal(own_T, packed.T_world_tip)
    np.testing.assert_array_equal(robot.forward_dynamics(q, dq, tau, rebound),
                                  robot.forward_dynamics(q, dq, tau, packed))
    np.testing.assert_array_equal(robot.mass_matrix(q, rebound), robot.mass_matrix(q, packed))
    np.testing.assert_array_equal(robot.kinematics(q, rebound).T_world, robot.kinematics(q, packed).T_world)
    with pytest.raises(AttributeError, match="buffer is read-only"):
        packed.buffer = np.zeros(3)


def test_copies_keep_the_fields_views_of_their_own_buffer(rng):
    robot = amgc.robots.heavy_duty_4r()
    data = robot.create_data()
    robot.inverse_dynamics(*(rng.normal(size=4) for _ in range(3)), data)
    for twin in (copy.deepcopy(data), pickle.loads(pickle.dumps(data))):
        assert twin.buffer is not data.buffer and np.array_equal(twin.buffer, data.buffer)
        for name, _ in ROBOT_DATA_FIELDS:
            assert np.shares_memory(getattr(twin, name), twin.buffer), name
            assert np.array_equal(getattr(twin, name), getattr(data, name)), name
    data.V = np.ones((4, 6))
    twin = copy.deepcopy(data)
    assert twin.buffer is None and np.array_equal(twin.V, np.ones((4, 6)))
