"""Post-processing along a whole path in one kernel call (issue 15): the feed-forward torques
and the tip poses / gravity torques equal the per-sample public calls, bit for bit, and a
refused sample raises the per-sample call's error."""

from __future__ import annotations

import numpy as np
import pytest

import amgc
from amgc.errors import InputError
from amgc.sim.closed_loop import feedforward_torques, tip_poses_and_gravity

ROBOT = amgc.robots.heavy_duty_4r()


class _Samples:
    """A reference's samples (``t``, ``q``, ``dq``, ``ddq``)."""

    def __init__(self, N, seed):
        rng = np.random.default_rng(seed)
        self.t = np.linspace(0.0, 1.0, N)
        self.q, self.dq, self.ddq = (rng.normal(size=(N, 4)) for _ in range(3))

    def __len__(self):
        return len(self.t)


def _path(N=50, seed=0):
    return _Samples(N, seed)


def test_feedforward_torques_equal_the_per_sample_calls():
    s = _path()
    ff = feedforward_torques(ROBOT, s)
    loop = np.array([ROBOT.inverse_dynamics(s.q[k], s.dq[k], s.ddq[k]) for k in range(len(s.t))])
    assert np.array_equal(ff, loop)
    assert not ff.flags.writeable


@pytest.mark.parametrize("bad, name", [(np.nan, "dq"), (1e60, "dq"), (np.inf, "dq")])
def test_a_refused_sample_raises_the_per_sample_error(bad, name):
    s = _path(seed=1)
    s.dq[17, 2] = bad
    with pytest.raises(InputError) as info:
        feedforward_torques(ROBOT, s)
    with pytest.raises(InputError) as per_sample:
        ROBOT.inverse_dynamics(s.q[17], s.dq[17], s.ddq[17])
    assert str(info.value) == str(per_sample.value) and name in str(info.value)


def test_tip_poses_and_gravity_equal_the_per_sample_passes_with_nan_for_a_blown_up_state():
    q = _path(seed=2).q
    q[5, 1] = np.nan
    q[6, 0] = 1e80  # huge but finite: reported as computed (unscreened), not refused
    T, G = tip_poses_and_gravity(ROBOT, q)
    data = ROBOT.create_data()
    zero = np.zeros(4)
    fast = ROBOT.compiled_dynamics()
    for k in range(len(q)):
        if k == 5:
            assert np.isnan(T[k]).all() and np.isnan(G[k]).all()
            continue
        if fast is None:
            continue
        g = fast.inverse_dynamics(q[k], zero, zero, data)
        with np.errstate(all="ignore"):
            assert np.array_equal(G[k], g, equal_nan=True)
            assert np.array_equal(T[k], data.T_world_tip, equal_nan=True)


def test_feedforward_alongside_fills_the_cache_with_the_same_torques():
    """The job the compiled loop's worker thread runs leaves exactly what the synchronous call
    computes in the cache, and a refused sample is left to that call to raise."""
    from concurrent.futures import ThreadPoolExecutor

    from amgc.sim.closed_loop import feedforward_alongside

    s = _path(seed=3)
    job = feedforward_alongside(ROBOT, s)
    if job is None:
        pytest.skip("one core or no compiled dynamics: nothing runs alongside")
    with ThreadPoolExecutor(max_workers=1) as worker:  # as the loop's worker runs it
        assert worker.submit(job).result() is None
    from amgc.sim import closed_loop

    assert len(closed_loop._FEEDFORWARD_CACHE.get(s, {})) == 1  # filled by the job
    ff = feedforward_torques(ROBOT, s)  # the cached array from the job
    assert ff is feedforward_torques(ROBOT, s)
    loop = np.array([ROBOT.inverse_dynamics(s.q[k], s.dq[k], s.ddq[k]) for k in range(len(s.t))])
    assert np.array_equal(ff, loop)
    bad = _path(seed=4)
    bad.dq[9, 1] = np.nan
    feedforward_alongside(ROBOT, bad)()  # refuses quietly ...
    with pytest.raises(InputError, match="dq"):  # ... and the call after the loop says why
        feedforward_torques(ROBOT, bad)
