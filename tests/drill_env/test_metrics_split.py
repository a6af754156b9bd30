"""J split into start-up and steady state (drill_env.metrics, issue 18 item 3): J_start, J_steady and
J_start_share against a hand-computed trajectory, their identities with J, and NaN for short windows."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drill_env import metrics
from drill_env.metrics import SPLIT_NAMES, j_split

ROOT = Path(__file__).resolve().parents[2]
W_REF = 10.0


def _piecewise(dt=0.01, t_end=30.0):
    """Bit speed 0 for t < 2 s (deviation 1), a ramp to w_ref over [2, 4] s, then w_ref + 2 (deviation 0.2)
    for 4 <= t < 25 s, then w_ref (0)."""
    t = np.round(np.arange(0.0, t_end + dt / 2, dt), 10)
    w = np.where(t < 2, 0.0, np.where(t < 4, W_REF * (t - 2) / 2, np.where(t < 25, W_REF + 2.0, W_REF)))
    return t, w


def test_split_matches_the_hand_computed_integrals():
    t, w = _piecewise()
    s = j_split(t, w, W_REF, dt_window=None)
    # deviation d on the 10 ms samples: 1 up to t = 2 s (integral 2); the ramp 1 -> 0.005 over [2, 3.99]
    # (trapezoid exact on a line: 1.99 x 1.005 / 2); the step 0.005 -> 0.2 over [3.99, 4] (0.01 x 0.205 / 2);
    # 0.2 over [4, 5] (0.2); so the first 5 s integrate to 3.201
    first5 = 2.0 + 1.99 * 1.005 / 2 + 0.01 * 0.205 / 2 + 0.2
    assert first5 == pytest.approx(3.201, abs=1e-12)
    assert s["J_start"] == pytest.approx(first5 / 5.0, abs=1e-12)
    # steady, t in [20, 30]: 0.2 over [20, 24.99], the step to 0 over [24.99, 25] (0.01 x 0.2 / 2), then 0
    steady = 0.2 * 4.99 + 0.01 * 0.2 / 2
    assert s["J_steady"] == pytest.approx(steady / 10.0, abs=1e-12)
    # J: the first 5 s, 0.2 over [5, 24.99], the step at 25 s: 7.2 over 30 s
    whole = first5 + 0.2 * 19.99 + 0.01 * 0.2 / 2
    J = float(metrics.deviation_index(t, w, W_REF, dt_window=None))
    assert J == pytest.approx(whole / 30.0, abs=1e-12) and J == pytest.approx(0.24, abs=1e-12)
    # the share is the first 5 s' part of J's integral: share * J * T == the integral over the first 5 s
    assert s["J_start_share"] * J * 30.0 == pytest.approx(first5, rel=1e-12)
    assert s["J_start_share"] == pytest.approx(3.201 / 7.2, rel=1e-12)


def test_split_is_in_compute_batched_and_on_js_window():
    t, w = _piecewise(t_end=100.0)
    wb = np.vstack([w, np.full_like(w, W_REF * 1.5)])  # second system: deviation 0.5 throughout
    traj = {"t": t, "omega_bit": wb, "omega_table": wb, "torque_table": wb, "wob": wb, "stuck": wb * 0}
    m = metrics.compute(traj, W_REF, 1.0)
    assert set(SPLIT_NAMES) <= set(m) and set(m) == set(metrics.METRIC_NAMES)
    assert m["J_start"][1] == pytest.approx(0.5) and m["J_steady"][1] == pytest.approx(0.5)
    assert m["J_start_share"][1] == pytest.approx(5.0 / 100.0)
    for i in range(2):
        one = j_split(t, wb[i], W_REF)
        assert all(m[k][i] == pytest.approx(one[k], rel=1e-14) for k in SPLIT_NAMES)
    # on J's window [tau, tau + dt_window]: the first 5 s of the window, t >= tau + 20 s
    late = metrics.compute(traj, W_REF, 1.0, tau=10.0, dt_window=50.0)
    assert late["J_start"][0] == pytest.approx(0.2) and late["J_steady"][0] == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize(("t_end", "nan"), [(0.5, SPLIT_NAMES), (4.99, SPLIT_NAMES), (5.0, ("J_steady",)),
                                            (20.0, ("J_steady",)), (20.5, ())])
def test_short_windows_give_nan_documented(t_end, nan):
    t, w = _piecewise(t_end=t_end)
    s = j_split(t, w, W_REF, dt_window=None)
    assert {k for k in SPLIT_NAMES if math.isnan(float(s[k]))} == set(nan)
    assert set(metrics.undefined_metrics(float(t[-1]))) == set(nan)
    if "J_start" not in nan and t_end == 5.0:
        assert s["J_start_share"] == pytest.approx(1.0)  # the whole window is the start-up


def test_share_is_zero_without_deviation():
    t = np.linspace(0.0, 30.0, 3001)
    s = j_split(t, np.full_like(t, W_REF), W_REF, dt_window=None)
    assert (s["J_start"], s["J_steady"], s["J_start_share"]) == (0.0, 0.0, 0.0)


def _cli(*args):
    out = subprocess.run([sys.executable, "-m", "drill_env.simulate", *args, "--json"], cwd=ROOT,
                         capture_output=True, text=True, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)  # strict JSON: no NaN


def test_simulate_json_prints_the_split_and_null_for_a_short_run():
    r = _cli("--wob-kn", "120", "--kp", "675", "--ki", "175", "--t-end", "30")
    assert all(isinstance(r[k], float) for k in SPLIT_NAMES) and r["status"] == "ok"
    assert r["J_start_share"] * r["J"] * 30.0 == pytest.approx(r["J_start"] * 5.0, rel=1e-9)
    short = _cli("--t-end", "3")
    assert short["status"] == "ok" and all(short[k] is None for k in SPLIT_NAMES)
