"""The joint-axis shortcuts of the robot passes (amgc.compiled.layout.screw_axis, C[:, AXIS], and
rotation_axis, C[:, ROT]): a joint whose screw is the unit rotation (e_k, 0) takes F[k] for
xi^T F, the k-th column of M for M xi, the sparse bracket and T0's fixed entries of the
exponential; if its zero pose does not rotate, its rotation is applied on four entries. They must
give the numbers of the general products (the same passes with C[:, AXIS] = C[:, ROT] = -1) bit
for bit, in every pass that reads them: the kinematics, RNEA, CRBA, forward dynamics and the
plant's RK4 step (with its wrench pass)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import amgc
from amgc.compiled import jit_disabled_by_environment
from amgc.compiled.layout import AXIS, ROT, pass_flags, robot_data_size, rotation_axis, screw_axis

pytestmark = pytest.mark.skipif(jit_disabled_by_environment(), reason="compiled path disabled")


def _panda():
    from amgc.experiments.bench import _panda

    return _panda()


ROBOTS = {"heavy4r": amgc.robots.heavy_duty_4r, "panda": _panda}


def test_screw_axis_names_only_exact_unit_rotations():
    for k in range(3):
        assert screw_axis(np.eye(6)[k]) == k
    for screw in (-np.eye(6)[2], 2.0 * np.eye(6)[0], np.eye(6)[3], [0.0, 0.0, 1.0, 0.1, 0.0, 0.0],
                  [0.6, 0.8, 0.0, 0.0, 0.0, 0.0]):
        assert screw_axis(screw) == -1


def test_rotation_axis_needs_a_zero_pose_without_rotation():
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    assert rotation_axis(T, np.eye(6)[1]) == 1
    assert rotation_axis(T, [0.6, 0.8, 0.0, 0.0, 0.0, 0.0]) == -1
    T[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    assert rotation_axis(T, np.eye(6)[1]) == -1


def test_the_benchmark_arms_take_the_shortcuts():
    C = ROBOTS["heavy4r"]().compiled_dynamics().C
    assert np.all(C[:-1, AXIS] >= 0) and np.array_equal(C[:-1, ROT], C[:-1, AXIS])
    C = ROBOTS["panda"]().compiled_dynamics().C
    assert np.all(C[:-1, AXIS] >= 0)


def _passes(C, n, q, dq, tau):
    """Every pass's outputs on the constants ``C``: kinematics, RNEA, CRBA, forward dynamics
    (their RobotData buffers) and two plant steps (wrench + RK4, two substeps)."""
    from amgc.compiled import cache, dynamics, loop

    for kernel in (dynamics.fk_kernel, dynamics.rnea_kernel, dynamics.crba_kernel, dynamics.forward_dynamics_kernel,
                   loop.native_plant_step):
        cache.ready(kernel)  # the declared signature (a direct call would compile another one)
    out = []
    for kernel, args in ((dynamics.fk_kernel, (q,)), (dynamics.rnea_kernel, (pass_flags(True, False), q, dq, tau)),
                         (dynamics.crba_kernel, (q,)),
                         (dynamics.forward_dynamics_kernel, (pass_flags(True, False), q, dq, tau))):
        W = np.zeros(robot_data_size(n))
        assert kernel(C, *args, W) == 0
        out.append(W)
    W = np.zeros(loop.plant_work_size(n))
    qq, vv = q.copy(), dq.copy()
    for flags in (loop.WRENCH | loop.STEP, loop.STEP):
        assert loop.native_plant_step(C, W, qq, vv, tau, np.full(n, 0.2), 1e-3, 2, flags) == loop.DONE
        out += [qq.copy(), vv.copy(), loop.plant_wrench(W, n).copy()]
    return out


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(list(ROBOTS)), seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([0.1, 1.0, 10.0]))
def test_shortcuts_equal_the_general_products_bit_for_bit(name, seed, scale):
    robot = ROBOTS[name]()
    C = robot.compiled_dynamics().C
    general = C.copy()
    general[:, AXIS] = general[:, ROT] = -1.0
    rng = np.random.default_rng(seed)
    n = robot.dof
    q, dq, tau = scale * rng.normal(size=n), scale * rng.normal(size=n), 10 * scale * rng.normal(size=n)
    for a, b in zip(_passes(C, n, q, dq, tau), _passes(general, n, q, dq, tau)):
        assert np.array_equal(a, b)
