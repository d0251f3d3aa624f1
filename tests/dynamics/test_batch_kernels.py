"""The batched kernels the references sample large grids with: tip poses and body Jacobians
of many configurations in one call, and the benchmark 4R's task rates, against the
per-configuration reference (``Robot.body_jacobian``) and the numpy batch formulas (which
also sample grids below ``COMPILED_SAMPLING_MIN``)."""

from __future__ import annotations

import numpy as np
import pytest

from amgc.dynamics import fast
from amgc.errors import InputError
from amgc.model.robots import random_chain
from amgc.sim import references

requires_jit = pytest.mark.skipif(
    not fast.JIT_ENABLED or fast.jit_disabled_by_environment(),
    reason="compiled path disabled (AMGC_DISABLE_JIT / NUMBA_DISABLE_JIT)",
)


@requires_jit
@pytest.mark.parametrize("n, seed", [(1, 0), (3, 1), (4, 2), (7, 3), (9, 4)])
def test_tip_jacobians_equal_the_per_configuration_reference(n, seed, rng):
    robot = random_chain(n, seed)
    Q = rng.normal(scale=1.5, size=(25, n))
    T_tip, J = robot.compiled_dynamics().tip_jacobians_path(Q)
    for k in range(Q.shape[0]):
        data = robot.create_data()
        np.testing.assert_allclose(J[k], robot.body_jacobian(Q[k], data), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(T_tip[k], data.T_world_tip, rtol=1e-12, atol=1e-12)
    kin = references._ChainKinematics(robot)
    R_b, p_b, R_t, p_t = kin.forward(Q)
    np.testing.assert_allclose(kin.body_jacobian(R_b, p_b, R_t, p_t), J, rtol=1e-12, atol=1e-12)
    big = np.tile(Q, (references.COMPILED_SAMPLING_MIN // Q.shape[0] + 1, 1))
    R1, p1, J1 = kin.tip_jacobians(big)  # compiled (a large batch)
    assert np.array_equal(J1[:25], J) and np.array_equal(R1[:25], T_tip[:, :3, :3])
    assert np.array_equal(p1[:25], T_tip[:, :3, 3])
    R0, p0, J0 = kin.tip_jacobians(Q)  # numpy (a small batch)
    np.testing.assert_allclose(J0, J, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n, seed", [(2, 0), (4, 1), (7, 2)])
def test_tip_bias_is_the_derivative_of_the_jacobian_along_the_motion(n, seed, rng):
    robot = random_chain(n, seed)
    kin = references._ChainKinematics(robot)
    Q, DQ = rng.normal(size=(10, n)), rng.normal(size=(10, n))
    _, _, J = kin.tip_jacobians(Q)
    bias = references._tip_bias_acceleration(J, DQ)
    # dJ/dt dq by a central difference of J along q(t) = q + t dq
    h = 1e-6
    Jp, Jm = kin.tip_jacobians(Q + h * DQ)[2], kin.tip_jacobians(Q - h * DQ)[2]
    fd = np.einsum("nij,nj->ni", (Jp - Jm) / (2 * h), DQ)
    np.testing.assert_allclose(bias, fd, rtol=1e-6, atol=1e-7)


@requires_jit
def test_batch_kernels_refuse_bad_input():
    robot = random_chain(3, 0)
    fd_model = robot.compiled_dynamics()
    Q = np.zeros((4, 3))
    Q[2, 1] = np.nan
    with pytest.raises(InputError, match=r"Q\[2\]: expected finite"):
        fd_model.tip_jacobians_path(Q)
    with pytest.raises(InputError, match=r"Q: expected an \(N, 3\) array"):
        fd_model.tip_jacobians_path(np.zeros((4, 2)))
    with pytest.raises(InputError, match="J, T_tip, dP, ddP: expected"):
        fd_model.task4_rates_path(np.zeros((4, 6, 4)), np.zeros((4, 4, 4)), np.zeros((4, 2)), np.zeros((4, 3)), 0.0)


@requires_jit
@pytest.mark.parametrize("name", ["circle", "paper-literal"])
def test_compiled_4r_task_rates_equal_the_numpy_batch(name, monkeypatch):
    import amgc

    robot = amgc.robots.heavy_duty_4r()
    t = np.linspace(0.0, 60.0, references.COMPILED_SAMPLING_MIN)  # the compiled path's smallest grid
    compiled = references.make_reference(name, robot).sample(t)
    monkeypatch.setattr(type(robot), "compiled_dynamics", lambda self: None)
    numpy_batch = references.make_reference(name, robot).sample(t)
    assert np.array_equal(compiled.q, numpy_batch.q)
    for field in ("dq", "ddq", "T_tip"):
        a, b = getattr(compiled, field), getattr(numpy_batch, field)
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-12 * np.abs(b).max(), err_msg=field)


@requires_jit
def test_compiled_4r_task_names_the_singular_time_as_the_numpy_batch(monkeypatch):
    import amgc
    from amgc.errors import WorkspaceError

    robot = amgc.robots.heavy_duty_4r()
    t = np.linspace(0.0, 60.0, references.COMPILED_SAMPLING_MIN)
    messages = []
    for compiled in (True, False):
        if not compiled:
            monkeypatch.setattr(type(robot), "compiled_dynamics", lambda self: None)
        ref = references.make_reference("circle", robot, singularity_threshold=50.0)
        with pytest.raises(WorkspaceError, match="too close to a singularity") as info:
            ref.sample(t)
        messages.append(str(info.value))
    assert messages[0] == messages[1]
