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


@requires_jit
def test_task_rates_screen_decides_as_the_eigenvalues(rng):
    """The shifted Cholesky certificate only skips the eigensolver: the first refused row, and
    its ``sigma``, are those of ``sqrt(lambda_min(J_task^T J_task))`` for thresholds right at
    the rows' singular values."""
    import amgc
    from amgc.lie import so3

    fd_model = amgc.robots.heavy_duty_4r().compiled_dynamics()
    N = 400
    J = rng.normal(size=(N, 6, 4))
    J[::7, 3:, 1] = J[::7, 3:, 2]  # some (nearly) singular rows
    J[::7, 3:, 1] += 1e-9 * rng.normal(size=(J[::7].shape[0], 3))
    T_tip = np.tile(np.eye(4), (N, 1, 1))
    T_tip[:, :3, :3] = [so3.exp_so3(w) for w in rng.normal(size=(N, 3))]
    dP, ddP = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    J_task = np.empty((N, 4, 4))
    J_task[:, :3, :] = T_tip[:, :3, :3] @ J[:, 3:, :]
    J_task[:, 3, :] = (0.0, 1.0, 1.0, 1.0)
    G = J_task.transpose(0, 2, 1) @ J_task
    sigma_ref = np.sqrt(np.maximum(np.linalg.eigvalsh(G)[:, 0], 0.0))
    scale = 1e-13 * np.trace(G, axis1=1, axis2=2)  # both eigensolvers' error on lambda = sigma^2

    def close(s, rows):
        assert np.all(np.abs(s**2 - sigma_ref[rows] ** 2) <= scale[rows])

    for threshold in [0.0, *np.quantile(sigma_ref, [0.05, 0.5, 0.95]), *(sigma_ref[[3, 50]] * (1 + 1e-6))]:
        dQ, ddQ, sigma, k = fd_model.task4_rates_path(J, T_tip, dP, ddP, threshold)
        refused = np.flatnonzero(sigma_ref < threshold)
        assert k == (refused[0] if refused.size else -1)
        if k >= 0:
            close(sigma[k], k)
        done = np.arange(k if k >= 0 else N)
        computed = done[~np.isnan(sigma[done])]
        close(sigma[computed], computed)
        assert np.all(sigma_ref[np.setdiff1d(done, computed)] >= threshold)
        done = slice(0, done.size)
        ok = np.arange(N)[done][sigma_ref[done] > 1e-3]  # well-conditioned rows
        rhs = np.c_[dP, np.zeros(N)][ok]
        np.testing.assert_allclose(dQ[ok], np.linalg.solve(J_task[ok], rhs[..., None])[..., 0], rtol=1e-8, atol=1e-10)


@requires_jit
def test_a_long_grid_sampled_in_two_halves_equals_one_pass(monkeypatch):
    """On a grid of ``2 * COMPILED_SAMPLING_MIN`` points the compiled path samples the second
    half in a thread: the samples are bitwise those of one pass, and a failure in either half
    is the whole grid's first (the unreachable target before the singularity)."""
    import amgc
    from amgc.errors import WorkspaceError

    robot = amgc.robots.heavy_duty_4r()
    t = np.linspace(0.0, 60.0, 2 * references.COMPILED_SAMPLING_MIN + 1)
    calls = []
    position = references.CircleReference.position
    monkeypatch.setattr(references.CircleReference, "position", lambda self, ts: calls.append(len(ts))
                        or position(self, ts))
    monkeypatch.setattr(references, "idle_cpu", lambda counting_self=False: True)
    split = references.make_reference("circle", robot).sample(t)
    assert sorted(calls) == [t.size // 2, t.size - t.size // 2]  # two halves
    calls.clear()
    with monkeypatch.context() as m:
        m.setattr(references, "idle_cpu", lambda counting_self=False: False)
        whole = references.make_reference("circle", robot).sample(t)
    assert calls == [t.size]
    for field in ("q", "dq", "ddq", "T_tip", "p_tip", "zeta"):
        assert np.array_equal(getattr(split, field), getattr(whole, field)), field
    messages = []
    for free in (True, False):
        with monkeypatch.context() as m:
            m.setattr(references, "idle_cpu", lambda counting_self=False, free=free: free)
            # near-singular everywhere (threshold 50), and "unreachable" from t = 45 s on (the
            # second half): the whole grid's IK fails first, so the unreachable time is named
            ref = references.make_reference("circle", robot, singularity_threshold=50.0)
            ik = ref.inverse_kinematics

            def unreachable_late(p, times, ik=ik, ref=ref):
                late = np.flatnonzero(times >= 45.0)
                if late.size:
                    raise ref._fail(f"unreachable at t = {times[late[0]]:.3f} s")
                return ik(p, times)

            m.setattr(ref, "inverse_kinematics", unreachable_late)
            with pytest.raises(WorkspaceError, match="unreachable at t = 45.000 s"):
                ref.sample(t)
            ref.inverse_kinematics = ik
            with pytest.raises(WorkspaceError, match="too close to a singularity") as info:
                ref.sample(t)
        messages.append(str(info.value))
    assert messages[0] == messages[1]
