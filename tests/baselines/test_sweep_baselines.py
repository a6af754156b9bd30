"""python -m baselines.sweep --baseline softspeed|ztorque: the industrial baselines' two tuning parameters
swept through the native vector env, with the PI sweep's CSV / summary / contour outputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from baselines import SoftSpeedPolicy, ZTorquePolicy
from baselines.sweep import GainRange, SweepConfig, csv_columns, main, read_csv
from drill_env.rollout import run_episodes

ROOT = Path(__file__).resolve().parents[2]


def test_ztorque_sweep_files_and_points_equal_vector_env_episodes(tmp_path, capsys):
    out = tmp_path / "zt"
    code = main(["--baseline", "ztorque", "--wob-kn", "100", "--impedance-factor", "1:2:2", "--highpass-factor",
                 "0.1:0.3:3", "--t-end", "10", "--law", "eq6", "--out", str(out), "--no-progress"])
    assert code == 0
    rows = read_csv(out / "sweep.csv")
    assert tuple(rows) == csv_columns(SweepConfig(baseline="ztorque", wob_kn=(100.0,), kw_kns=(0.0,),
                                                  kp=GainRange(1, 2, 2), ki=GainRange(0.1, 0.3, 3)))
    assert list(rows)[3:5] == ["impedance_factor", "highpass_factor"]
    np.testing.assert_allclose(rows["impedance_factor"], [1, 1, 1, 2, 2, 2])
    np.testing.assert_allclose(rows["highpass_factor"], [0.1, 0.2, 0.3] * 2)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["baseline"] == "ztorque" and summary["axes"] == ["impedance_factor", "highpass_factor"]
    panel = summary["panels"][0]
    k = int(np.argmin(rows["J"]))
    assert panel["optimum"]["J"] == rows["J"][k] and panel["law"] == "eq6" and "paper" not in panel
    assert panel["optimum"]["impedance_factor"] == rows["impedance_factor"][k]
    assert set(panel["grid"]) == {"impedance_factor", "highpass_factor"}
    assert (out / "ztorque_constant_wob.png").stat().st_size > 10_000 and not (out / "fig7_constant_wob.png").exists()
    assert "impedance_factor*" in capsys.readouterr().out
    # each point is an episode of that policy through the vector env, as baselines.table / evaluate score it
    fz, fc = rows["impedance_factor"], rows["highpass_factor"]
    m = run_episodes(None, num_envs=6, env_kwargs={"wob_kn": 100.0, "t_end": 10.0, "friction_source": "eq6"},
                     make_policy=lambda v: ZTorquePolicy.for_env(v, impedance_factor=fz, highpass_factor=fc))
    np.testing.assert_array_equal(rows["J"], m["J"])
    np.testing.assert_array_equal(rows["max_torque_knm"], m["max_torque_knm"])


def test_softspeed_sweep_resumes_to_the_uninterrupted_csv(tmp_path):
    args = ["--baseline", "softspeed", "--wob-kn", "120", "--impedance-factor", "1:2:2", "--frequency-factor",
            "0.5:1:2", "--t-end", "5", "--law", "eq6", "--chunk", "2", "--no-progress", "--no-plots"]
    full, part = tmp_path / "full", tmp_path / "part"
    assert main([*args, "--out", str(full)]) == 0
    assert main([*args, "--out", str(part)]) == 0
    lines = (part / "sweep.csv").read_text().splitlines(keepends=True)
    (part / "sweep.csv").write_text("".join(lines[:3]) + lines[3][:20])  # killed mid-line after 2 points
    assert main([*args, "--out", str(part), "--resume"]) == 0
    a, b = read_csv(full / "sweep.csv"), read_csv(part / "sweep.csv")
    for col in a:
        if col != "reason":
            np.testing.assert_array_equal(a[col], b[col])
    # the same points as SoftSpeedPolicy with those factors
    m = run_episodes(None, num_envs=4, env_kwargs={"wob_kn": 120.0, "t_end": 5.0},
                     make_policy=lambda v: SoftSpeedPolicy.for_env(v, impedance_factor=a["impedance_factor"],
                                                                   frequency_factor=a["frequency_factor"]))
    np.testing.assert_array_equal(a["J"], m["J"])


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--baseline", "softspeed", "--kp", "0:1000:3"], "--kp is swept with --baseline pi, not softspeed"),
    (["--baseline", "ztorque", "--frequency-factor", "0.5:1:3"],
     "--frequency-factor is swept with --baseline softspeed"),
    (["--impedance-factor", "1:2:3"], "--impedance-factor is swept with --baseline softspeed or ztorque, not pi"),
    (["--baseline", "softspeed", "--impedance-factor", "0:2:3"],
     "impedance_factor = 0.0 is out of range; allowed: (0, 100]"),
    (["--baseline", "softspeed", "--frequency-factor", "-1:2:3"], "--frequency-factor -1:2:3: gains must be >= 0"),
    (["--baseline", "ztorque", "--highpass-factor", "0.5:50:3"], "must be below lowpass_rad_s"),
    (["--baseline", "ztorque", "--kw", "1.4"], "--kw: dynamic-WOB panels are swept for --baseline pi only"),
    (["--baseline", "lqr"], "argument --baseline: invalid choice: 'lqr'"),
])
def test_bad_baseline_sweep_input_is_one_line_before_any_work(tmp_path, argv, fragment):
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "baselines.sweep", *argv, "--out", str(out), "--no-progress"],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], p.stderr
    assert not (out / "sweep.csv").exists()


def test_softspeed_maps_are_named_by_baseline_with_the_whole_title(tmp_path, monkeypatch):
    """Issue 21 item 16b: not fig7_constant_wob.png (the paper's PI figure), and a suptitle inside the figure."""
    from matplotlib.figure import Figure

    seen = []
    real = Figure.savefig

    def keep(fig, *a, **k):
        seen.append(fig)
        return real(fig, *a, **k)

    monkeypatch.setattr(Figure, "savefig", keep)
    out = tmp_path / "ss"
    assert main(["--baseline", "softspeed", "--wob-kn", "120", "--impedance-factor", "1:2:2",
                 "--frequency-factor", "0.5:1:2", "--t-end", "2", "--law", "eq6", "--out", str(out),
                 "--no-progress"]) == 0
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == ["softspeed_constant_wob.png"]
    assert json.loads((out / "summary.json").read_text())["files"]["figures"] == names
    fig = seen[0]
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    box = fig._suptitle.get_window_extent(renderer)
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width and "Figure 7" not in fig._suptitle.get_text()
