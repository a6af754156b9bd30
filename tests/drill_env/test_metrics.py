"""Metrics against analytic values."""

import numpy as np
import pytest

from drill_env import metrics
from drill_env.params import RAD_S_TO_RPM


def _grid(n=20001, t_end=100.0):
    return np.linspace(0.0, t_end, n)


def test_J_of_a_sinusoid_is_2A_over_pi():
    t = _grid()
    w_ref, amp = 10.0, 0.3
    wb = w_ref * (1 + amp * np.sin(2 * np.pi * 0.5 * t))
    assert metrics.deviation_index(t, wb, w_ref) == pytest.approx(2 * amp / np.pi, rel=1e-4)


def test_J_window_and_batch_shape():
    t = _grid()
    wb = np.where(t < 50, 0.0, 10.0)[None, :].repeat(3, axis=0)
    j = metrics.deviation_index(t, wb, np.array([10.0, 10.0, 10.0]), tau=0.0, dt_window=50.0)
    assert j.shape == (3,) and np.allclose(j, 1.0, atol=1e-3)
    j2 = metrics.deviation_index(t, wb, 10.0, tau=50.0, dt_window=50.0)
    assert np.allclose(j2, 0.0, atol=1e-3)
    with pytest.raises(ValueError, match="window"):
        metrics.deviation_index(t, wb, 10.0, tau=200.0)


def test_compute_on_a_square_wave_stick_slip():
    t = _grid()
    period = 5.0  # the second half [50, 100] s holds whole periods
    stuck = (t % period) < 1.25  # stuck a quarter of the time
    wb = np.where(stuck, 0.0, 4.0 / 3.0 * 10.0)  # mean speed = 10 rad/s
    wob = np.full_like(t, 1.2e5)
    tq = 5e3 + 1e3 * np.sin(t)
    wt = 10.0 - 2.0 * np.cos(t)  # table speed dips to 8 rad/s
    m = metrics.compute(
        {"t": t, "omega_bit": wb, "omega_table": wt, "torque_table": tq, "wob": wob, "stuck": stuck}, 10.0, 1.2e5
    )
    assert m["stick_fraction"] == pytest.approx(0.25, abs=2e-3)
    # plausibility: lowest speeds, peak slew rates (d/dt of 1e3 sin t peaks at 1 kN m/s), first stick 1.25 s
    assert m["min_table_rpm"] == pytest.approx(8.0 * RAD_S_TO_RPM, rel=1e-6)
    assert m["min_bit_rpm"] == 0.0
    assert m["max_torque_rate_knm_s"] == pytest.approx(1.0, rel=1e-3)
    assert m["max_wob_rate_kn_s"] == 0.0
    assert m["startup_stick_s"] == pytest.approx(1.25, abs=0.011)
    assert m["max_bit_rpm"] == pytest.approx(40.0 / 3.0 * RAD_S_TO_RPM)
    assert m["severity"] == pytest.approx((40.0 / 3.0) / 20.0, rel=5e-3)
    assert m["rop_ratio"] == pytest.approx(1.0, abs=5e-3)
    assert m["mean_wob_kn"] == pytest.approx(120.0)
    assert m["max_torque_knm"] == pytest.approx(6.0, abs=1e-4)
    assert m["mean_torque_knm"] == pytest.approx(5.0, abs=0.01)
    assert m["J"] == pytest.approx(0.25 * 1.0 + 0.75 * (1.0 / 3.0), abs=2e-3)
    assert set(m) == set(metrics.METRIC_NAMES)


@pytest.mark.parametrize("grid", ["uniform", "nonuniform"])
def test_time_mean_against_closed_form_integrals(grid):
    """Mean of a linear signal (the trapezoidal rule is exact) and of sin t over [t_0, t_n], batch axis first."""
    if grid == "uniform":
        t = np.linspace(0.5, 10.5, 2001)
    else:
        inner = np.sort(np.random.default_rng(1).uniform(0.5, 10.5, 3000))
        t = np.concatenate([[0.5], inner, [10.5]])
        assert np.ptp(np.diff(t)) > 1e-3  # really non-uniform
    t0, t1 = t[0], t[-1]
    x = np.stack([3.0 * t - 2.0, -0.5 * t + 7.0, np.sin(t)])
    m = metrics.time_mean(t, x)
    assert m.shape == (3,)
    assert m[0] == pytest.approx(1.5 * (t0 + t1) - 2.0, rel=1e-12)  # (1/(t1-t0)) int (3t - 2) dt
    assert m[1] == pytest.approx(-0.25 * (t0 + t1) + 7.0, rel=1e-12)
    exact_sin = (np.cos(t0) - np.cos(t1)) / (t1 - t0)
    assert m[2] == pytest.approx(exact_sin, abs=2e-5)  # trapezoidal error ~ h^2/12 with h <= ~0.01


def test_time_mean_of_a_step_weights_each_level_by_its_duration():
    """A stuck flag held 1 s out of 4 on an irregular grid: the mean is 1/4 up to one linear ramp."""
    t = np.array([0.0, 0.25, 1.0, 1.0 + 1e-9, 1.5, 3.0, 4.0])
    x = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    assert metrics.time_mean(t, x) == pytest.approx(0.25, abs=1e-9)


def test_startup_stick_and_rates_on_hand_made_traces():
    t = np.linspace(0.0, 10.0, 1001)
    never = np.zeros((1, t.size), dtype=bool)
    late = (t > 2.0) & (t < 5.5)  # the first stick phase: 2.01 .. 5.5 s (release at the 5.5 s sample)
    stuck_forever = t >= 3.0
    got = metrics.startup_stick(t, np.vstack([never[0], late, stuck_forever]))
    assert got == pytest.approx([0.0, 5.5 - 2.01, 10.0 - 3.0], abs=1e-9)
    wob = np.where(t < 4.0, 100e3, 124e3)  # a 24 kN jump within one 10 ms sample: 2400 kN/s
    assert metrics.max_rate(t, wob) * 1e-3 == pytest.approx(2400.0)


def test_rop_ratio_weights_the_bit_speed_by_the_wob():
    """ROP ~ WOB x bit speed: with WOB and speed in phase, mean(WOB w_b) / (WOB_ref w_ref) = 1 + 1/8 over
    whole periods (mean of (1 + sin/2)^2), not the speed ratio 1 alone."""
    t = np.linspace(0.0, 20.0 * np.pi, 20001)
    s = 1.0 + 0.5 * np.sin(t)
    got = metrics.rop_ratio(t, 1.2e5 * s, 10.0 * s, 1.2e5, 10.0)
    assert got == pytest.approx(1.125, rel=1e-6)
