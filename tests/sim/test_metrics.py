"""docs/BENCHMARK.md §5 metrics on hand-made signals with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from amgc.errors import InputError
from amgc.sim.metrics import METRIC_KEYS, tracking_metrics


def test_constant_error_and_torque():
    t = np.linspace(0.0, 10.0, 10001)
    ep = np.tile([0.06, 0.0, 0.08], (t.size, 1))  # |e| = 0.1 m
    eo = np.full(t.size, -2.0)
    tau = np.tile([3000.0, -4000.0], (t.size, 1))  # rms over joints: sqrt((9e6 + 16e6)/2)
    m = tracking_metrics(t, ep, eo, tau)
    assert set(METRIC_KEYS) <= set(m)
    assert m["e_rms_p"] == pytest.approx(0.1)
    assert m["e_max_p"] == pytest.approx(0.1)
    assert m["e_ss_p"] == pytest.approx(0.1)
    assert m["e_iae_p"] == pytest.approx(1.0)  # 0.1 m over 10 s
    assert m["e_rms_o"] == pytest.approx(2.0)
    assert m["e_max_o"] == pytest.approx(2.0)
    assert m["tau_rms"] == pytest.approx(np.sqrt(12.5e6) / 1e3)
    assert m["tau_peak"] == pytest.approx([3.0, 4.0])


def test_ramp_error_and_sinusoidal_orientation():
    T = 4.0
    t = np.linspace(0.0, T, 40001)
    ep = np.zeros((t.size, 3))
    ep[:, 1] = 1.0 - t / T  # 1 m decaying linearly to 0
    eo = 3.0 * np.sin(2 * np.pi * t)  # four full periods
    tau = np.zeros((t.size, 1))
    m = tracking_metrics(t, ep, eo, tau)
    assert m["e_rms_p"] == pytest.approx(1 / np.sqrt(3), rel=1e-4)
    assert m["e_max_p"] == pytest.approx(1.0)
    assert m["e_ss_p"] == pytest.approx(0.0, abs=1e-12)
    assert m["e_iae_p"] == pytest.approx(T / 2, rel=1e-9)  # trapezoid is exact on a ramp
    assert m["e_rms_o"] == pytest.approx(3.0 / np.sqrt(2), rel=1e-4)
    assert m["e_max_o"] == pytest.approx(3.0, rel=1e-6)
    assert m["tau_rms"] == 0.0


def test_feedback_torque_rms():
    t = np.linspace(0, 1, 11)
    G = np.full((11, 2), 5000.0)
    tau = G + np.array([1000.0, -1000.0])
    m = tracking_metrics(t, np.zeros((11, 3)), np.zeros(11), tau, G)
    assert m["tau_feedback_rms"] == pytest.approx(1.0)


def test_bad_signals_are_rejected():
    t = np.linspace(0, 1, 5)
    with pytest.raises(InputError, match="position_error: expected shape"):
        tracking_metrics(t, np.zeros((5, 2)), np.zeros(5), np.zeros((5, 1)))
    with pytest.raises(InputError, match="t: expected an increasing"):
        tracking_metrics(t[::-1], np.zeros((5, 3)), np.zeros(5), np.zeros((5, 1)))
    ep = np.zeros((5, 3))
    ep[2, 0] = np.nan
    with pytest.raises(InputError, match="position_error: expected finite"):
        tracking_metrics(t, ep, np.zeros(5), np.zeros((5, 1)))


def test_feedback_effort_against_feedforward():
    t = np.linspace(0, 1, 101)
    ff = np.column_stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)]) * 1e4
    fb = np.zeros((101, 2))
    fb[:, 0] = 3000.0
    fb[50, 1] = -7000.0  # one spike on joint 2
    m = tracking_metrics(t, np.zeros((101, 3)), np.zeros(101), ff + fb, feedforward_torque=ff)
    assert m["tau_fb_rms"] == pytest.approx(np.sqrt((101 * 9e6 + 49e6) / 202) / 1e3)
    assert m["tau_fb_peak"] == pytest.approx([3.0, 7.0])
    assert "tau_feedback_rms" not in m  # that one needs G(q)
    with pytest.raises(InputError, match="feedforward_torque: expected shape"):
        tracking_metrics(t, np.zeros((101, 3)), np.zeros(101), ff, feedforward_torque=ff[:, :1])
