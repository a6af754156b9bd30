"""Metrics never NaN for a finished run (issue 11, A1/A2/12): stuck and stalled bits, one-tick horizons."""

import math

import numpy as np
import pytest

from drill_env import metrics
from drill_env.params import Controller, Scenario
from drill_env.simulate import simulate


def _traj(t, wb, wob=1.2e5, tq=5e3, stuck=None):
    t = np.asarray(t, float)
    wb = np.asarray(wb, float)
    return {"t": t, "omega_bit": wb, "omega_table": wb.copy(), "torque_table": np.full_like(wb, tq),
            "wob": np.full_like(wb, wob), "stuck": (wb == 0.0) if stuck is None else stuck}


def test_two_samples_are_enough_and_exact():
    """A one-tick run (t_0 and t_1): every metric by hand, trapezoidal rule on two samples."""
    w_ref = 10.0
    m = metrics.compute(_traj([0.0, 0.01], [7.0, 9.0]), w_ref, 1.2e5)
    assert m["J"] == pytest.approx((0.3 + 0.1) / 2)
    assert m["severity"] == pytest.approx((9.0 - 7.0) / (2 * w_ref))
    assert m["stick_fraction"] == 0.0
    assert m["rop_ratio"] == pytest.approx(8.0 / w_ref)
    assert m["mean_wob_kn"] == pytest.approx(120.0) and m["max_torque_knm"] == pytest.approx(5.0)


def test_fewer_than_two_samples_is_a_clear_error():
    with pytest.raises(ValueError, match="at least two samples"):
        metrics.compute(_traj([0.0], [7.0]), 10.0, 1.2e5)
    with pytest.raises(ValueError, match="at least two samples"):
        metrics.time_mean(np.array([0.0]), np.array([1.0]))


def test_bit_stalled_through_the_second_half_has_finite_metrics():
    """Mean bit speed 0 over the second half: severity was 0/0 = NaN; now 0 (no oscillation)."""
    t = np.linspace(0.0, 100.0, 10001)
    wb = np.where(t < 20.0, 7.0 * (1 - t / 20.0), 0.0)
    m = metrics.compute(_traj(t, wb), 10.0, 1.2e5)
    assert all(math.isfinite(float(v)) for v in m.values()), m
    assert m["severity"] == 0.0
    assert m["stick_fraction"] == pytest.approx(0.8, abs=1e-3) and m["J"] > 0.9


def test_severity_is_normalised_by_the_target_speed():
    """(max - min) / (2 w_ref): the same number as (max - min) / (2 mean) when the mean is the target, and
    finite when the mean is not (here a bit oscillating about half the target, mean 5 rad/s)."""
    t = np.linspace(0.0, 100.0, 20001)
    on_target = 10.0 * (1 + 0.4 * np.sin(2 * np.pi * 0.5 * t))
    slow = 5.0 * (1 + 0.4 * np.sin(2 * np.pi * 0.5 * t))
    assert metrics.compute(_traj(t, on_target), 10.0, 1.2e5)["severity"] == pytest.approx(0.4, rel=1e-4)
    assert metrics.compute(_traj(t, slow), 10.0, 1.2e5)["severity"] == pytest.approx(0.2, rel=1e-4)
    batch = metrics.severity(t, np.stack([on_target, slow]), np.array([10.0, 5.0]))
    np.testing.assert_allclose(batch, [0.4, 0.4], rtol=1e-4)


def test_simulated_zero_gain_run_has_finite_metrics():
    """K_p = K_i = 0: no table torque, the bit sticks and stays stuck -- every metric finite."""
    traj = simulate(Scenario(t_end=20.0), Controller(kp=0.0, ki=0.0))
    m = traj.metrics(dt_window=20.0)
    assert traj.status[0] == 0
    short = metrics.undefined_metrics(20.0)  # J_steady: a 20 s run has no t > 20 s (NaN by definition)
    assert short == ("J_steady",) and np.isnan(m["J_steady"][0])
    assert all(np.isfinite(v[0]) for k, v in m.items() if k not in short), m
    assert m["severity"][0] == 0.0 and m["stick_fraction"][0] > 0.9


def test_simulated_one_tick_run_has_finite_metrics():
    traj = simulate(Scenario(t_end=0.01), Controller(), t_end=0.01)
    assert traj.t.size == 2
    m = traj.metrics(dt_window=0.01)
    short = metrics.undefined_metrics(0.01)
    assert set(short) == set(metrics.SPLIT_NAMES) and all(np.isnan(m[k][0]) for k in short)
    assert all(np.isfinite(v[0]) for k, v in m.items() if k not in short), m
