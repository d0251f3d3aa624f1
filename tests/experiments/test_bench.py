"""``amgc bench``'s timing rounds: ratios taken within a round, so a machine whose speed drifts
between rounds still gives the true ratio (a fake timer stands in for the clock: no wall time
is asserted)."""

from __future__ import annotations

import numpy as np
import pytest

from amgc.experiments.bench import time_rounds


class DriftingTimer:
    """``timer(fn, number=N)``: ``N`` calls of ``fn`` at its cost (µs per call), on a machine that
    gets slower every round (the drift factor steps after each batch of the reference)."""

    def __init__(self, cost_us: dict, reference: str, drift: float = 1.5):
        self.cost_us, self.reference, self.drift, self.speed = cost_us, reference, drift, 1.0
        self.calibrating = set(cost_us)

    def __call__(self, fn, number: int) -> float:
        name = fn.__name__
        if name in self.calibrating:  # the calibration call, at the nominal speed
            self.calibrating.discard(name)
            return self.cost_us[name] * 1e-6 * number
        if name == self.reference:
            self.speed *= self.drift
        return self.cost_us[name] * 1e-6 * number * self.speed


def _named(name: str):
    def fn():
        return None
    fn.__name__ = name
    return fn


def test_ratios_are_taken_within_a_round_so_drift_between_rounds_cancels():
    cost = {"ref": 1.0, "twice": 2.0, "half": 0.5}
    timed = time_rounds({n: _named(n) for n in cost}, "ref", repeats=5, target_s=1e-3,
                        timer=DriftingTimer(cost, "ref"))
    assert timed["ref"]["ratio"] == 1.0
    assert timed["twice"]["ratio"] == pytest.approx(2.0)
    assert timed["half"]["ratio"] == pytest.approx(0.5)
    # the per-call times themselves drift (min 1.5x, max 1.5**5 x the nominal cost) ...
    assert timed["ref"]["min_us"] == pytest.approx(1.5) and timed["ref"]["max_us"] == pytest.approx(1.5 ** 5)
    # ... and each batch is sized to about target_s at the calibration's speed
    assert timed["twice"]["calls"] == 500 and timed["half"]["calls"] == 2000
    assert np.isfinite([t["median_us"] for t in timed.values()]).all()


def test_an_unknown_reference_is_named():
    with pytest.raises(ValueError, match=r"reference: expected one of \['a'\], got 'b'"):
        time_rounds({"a": _named("a")}, "b", repeats=1)
