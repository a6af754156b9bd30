"""The `python -m drill_env.simulate` command line."""

import json
import subprocess
import sys

import numpy as np
import paper_values as P
import pytest
from conftest import run_main

from drill_env.metrics import METRIC_NAMES
from drill_env.params import Controller, Scenario
from drill_env.simulate import simulate

REQUIRED = {"J", "stick_fraction", "max_bit_rpm", "severity", "max_torque_knm", "mean_wob_kn", "rop_ratio",
            "wall_s"}


def _run(*args, process: bool = False):
    """``python -m drill_env.simulate ARGS``: in a fresh process with ``process``, else its main in this one."""
    if not process:
        from drill_env.simulate_cli import main

        return run_main(main, *args)
    return subprocess.run([sys.executable, "-m", "drill_env.simulate", *args], capture_output=True, text=True,
                          timeout=300)


def _simulated(wob_kn, kp, ki, kw=0.0, t_end=100.0):
    tr = simulate(Scenario(wob_kn=wob_kn, rpm=100.0, t_end=t_end), Controller(kp=kp, ki=ki, kw_kns=kw))
    return tr, {k: float(v[0]) for k, v in tr.metrics(dt_window=t_end).items()}


def test_json_output_is_simulate_and_reproduces_table3_at_120_kn(tmp_path):
    """The CLI prints simulate()'s metrics; at Table 3's optimum for 120 kN (K_p 675, K_i 175) J is the
    paper's 9.9 % within 12 % relative (our 10.1 %: the paper integrates the literal stick band with ode45)."""
    png = tmp_path / "fig6.png"
    p = _run("--wob-kn", "120", "--rpm", "100", "--kp", "675", "--ki", "175", "--t-end", "100", "--json",
             "--plot", str(png), process=True)  # the -m entry point, in a fresh process
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert REQUIRED <= set(out)
    _, m = _simulated(120.0, 675.0, 175.0)
    for name in METRIC_NAMES:
        assert out[name] == pytest.approx(m[name], rel=1e-12, abs=1e-15), name
    kp, ki, j_paper = P.TABLE3[120.0]
    assert (kp, ki) == (675.0, 175.0)
    assert 100 * out["J"] == pytest.approx(j_paper, rel=0.12)
    assert out["mean_wob_kn"] == pytest.approx(120.0, rel=1e-12)  # constant WOB
    assert png.stat().st_size > 10_000


def test_table3_deviation_indexes_are_reproduced():
    """J of the four Table 3 optima (100 s, 100 rpm, from 70 rpm) within 12 % relative of the paper's."""
    wobs = sorted(P.TABLE3)
    sc = [Scenario(wob_kn=w, rpm=100.0, t_end=100.0) for w in wobs]
    co = [Controller(kp=P.TABLE3[w][0], ki=P.TABLE3[w][1]) for w in wobs]
    j = 100 * simulate(sc, co).metrics()["J"]
    np.testing.assert_allclose(j, [P.TABLE3[w][2] for w in wobs], rtol=0.12)
    assert np.all(np.diff(j) > 0)  # the paper's ordering: harder and harder as the WOB grows


def test_dynamic_wob_mean_is_eq4_of_the_mean_table_speed():
    """WOB = WOB_ref + K_w (w_t - w_ref) (eq. 4) is linear, so mean WOB = 120 kN + K_w (mean w_t - w_ref).

    K_w = 1.4 kN s/rad at Table 3's 120 kN gains; the paper reports J from 9.9 to 8.2 % with it (Figure 13),
    ours is 8.5 %: within 12 % relative as well.
    """
    p = _run("--wob-kn", "120", "--kp", "675", "--ki", "175", "--kw", "1.4", "--t-end", "100", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    tr, m = _simulated(120.0, 675.0, 175.0, kw=1.4)
    mean_wt = np.trapezoid(tr["omega_table"][0], tr.t) / tr.t[-1]
    expected = 120.0 + 1.4 * (mean_wt - 100 * P.RPM)
    assert out["mean_wob_kn"] == pytest.approx(expected, rel=1e-9)
    assert abs(out["mean_wob_kn"] - 120.0) > 0.1  # the WOB really moved
    assert out["J"] == pytest.approx(m["J"], rel=1e-12)
    assert 100 * out["J"] == pytest.approx(8.2, rel=0.12)
    assert out["J"] < _simulated(120.0, 675.0, 175.0)[1]["J"]  # and it helps, as in the paper


@pytest.mark.parametrize(
    "args, field",
    [
        (["--wob-kn", "250"], "--wob-kn"),
        (["--kp", "-5"], "--kp"),
        (["--ki", "nan"], "--ki"),
        (["--t-end", "0"], "--t-end"),
        (["--rpm", "abc"], "--rpm"),
        (["--integrator", "euler"], "--integrator"),
    ],
)
def test_bad_flags_exit_nonzero_with_one_clear_line(args, field):
    p = _run(*args)
    assert p.returncode != 0
    assert "Traceback" not in p.stderr
    last = p.stderr.strip().splitlines()[-1]
    assert field in last


def test_simulate_names_its_law_and_clips_like_the_env():
    import json
    import subprocess
    import sys

    def run(*extra):
        out = subprocess.run([sys.executable, "-m", "drill_env.simulate", "--wob-kn", "120", "--kp", "675", "--ki",
                              "175", "--t-end", "20", "--json", *extra], capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    paper, eq6, capped = run(), run("--law", "eq6"), run("--torque-max-knm", "5")
    assert (paper["law"], eq6["law"]) == ("table2", "eq6")
    assert paper["J"] != eq6["J"]
    assert paper["max_torque_knm"] > 5.0 and capped["max_torque_knm"] == pytest.approx(5.0)
