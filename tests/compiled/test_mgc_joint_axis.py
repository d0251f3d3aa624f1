"""MGC's compiled tick takes the joint-axis shortcuts (amgc.compiled.layout.screw_axis, P[:, AXIS]:
xi^T F as F[k], the sparse bracket, xi^T xi = 1) in its passes and joint modules, and skips the
products with the tip pose's last row (0, 0, 0, 1): the torques, the module state and the
diagnostics must equal those of the general products (P[:, AXIS] = -1, a tip pose whose last row
is not exactly (0, 0, 0, 1)), tick after tick."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import amgc
from amgc.compiled import jit_disabled_by_environment
from amgc.compiled.layout import AXIS, TIP
from amgc.control.registry import make_controller
from tests.strategies import smooth_trajectory

pytestmark = pytest.mark.skipif(jit_disabled_by_environment(), reason="compiled path disabled")


def _panda():
    from amgc.experiments.bench import _panda

    return _panda()


ROBOTS = {"heavy4r": amgc.robots.heavy_duty_4r, "panda": _panda}


def _ticks(name, kind, general_axes, seed, error):
    robot = ROBOTS[name]()
    c = make_controller(kind, robot)
    c.reset()
    assert c._kernel is not None
    n = robot.dof
    if general_axes:
        c._P[:n, AXIS] = -1.0
    out = []
    for q, dq, q_d, dq_d, ddq_d in smooth_trajectory(robot, np.random.default_rng(seed), 20, error=error):
        tau = np.array(c.step(0.0, q, dq, q_d, dq_d, ddq_d), dtype=float)
        out.append((tau, c._S.copy()))
    return out


@settings(max_examples=12, deadline=None)
@given(name=st.sampled_from(list(ROBOTS)), kind=st.sampled_from(["mgc", "amgc"]), seed=st.integers(0, 2**32 - 1),
       error=st.sampled_from([1e-3, 0.05, 1.0]))
def test_axis_shortcuts_equal_the_general_products(name, kind, seed, error):
    robot = ROBOTS[name]()
    C = robot.compiled_dynamics().C
    assert np.all(C[:-1, AXIS] >= 0)  # the benchmark arms take the shortcuts
    for (ta, Sa), (tb, Sb) in zip(_ticks(name, kind, False, seed, error), _ticks(name, kind, True, seed, error)):
        assert np.array_equal(ta, tb)
        assert np.array_equal(Sa, Sb, equal_nan=True)


def test_tip_pose_general_last_row():
    """A tip pose whose last row is not exactly (0, 0, 0, 1) takes the general sums (its last row
    enters the tip's world pose), the exact one the short form: both equal T_world[n-1] T_tip."""
    robot = amgc.robots.heavy_duty_4r()
    n = robot.dof
    q, dq, q_d, dq_d, ddq_d = smooth_trajectory(robot, np.random.default_rng(3), 1)[0]
    for last in ([0.0, 0.0, 0.0, 1.0], [1e-3, -2e-3, 0.0, 1.0 + 1e-3]):
        c = make_controller("mgc", robot)
        c.reset()
        T_tip = c._P[n, TIP:TIP + 16].reshape(4, 4).copy()
        T_tip[3] = last
        c._P[n, TIP:TIP + 16] = T_tip.ravel()
        c.step(0.0, q, dq, q_d, dq_d, ddq_d)
        for pre in ("a_", "d_"):
            o, shape = c._layout["S"][pre + "T_world_tip"]
            got = c._S[o:o + 16].reshape(shape)
            o, shape = c._layout["S"][pre + "T_world"]
            T_last = c._S[o:o + 16 * n].reshape(shape)[-1]
            np.testing.assert_allclose(got, T_last @ T_tip, rtol=0, atol=1e-14)
