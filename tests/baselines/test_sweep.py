"""Gain sweeps (baselines.sweep): CLI, outputs, failure handling, Ctrl-C, Ray backend, paper findings."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import baselines.sweep as sweep
import baselines.sweep.execute as sweep_execute
import baselines.sweep.points as sweep_points
from baselines.sweep import GainRange, SweepConfig, evaluate_points, main, read_csv, run_sweep
from drill_env.metrics import METRIC_NAMES
from drill_env.params import Controller, Scenario
from drill_env.simulate import simulate_metrics

ROOT = Path(__file__).resolve().parents[2]

try:
    from drill_env.paper import PAPER_CASES

    TABLE3 = {c.wob_kn: (c.kp, c.ki, c.J_paper) for c in PAPER_CASES if c.kw_kns == 0}
except ImportError:  # the paper's Table 3 (J as a fraction), in case drill_env.paper is not there
    TABLE3 = {100.0: (675.0, 125.0, 0.058), 120.0: (675.0, 175.0, 0.099), 140.0: (650.0, 150.0, 0.150),
              160.0: (512.0, 63.0, 0.354)}


def small_config(**kw) -> SweepConfig:
    base = dict(wob_kn=(100.0,), kw_kns=(1.2,), kp=GainRange(400.0, 800.0, 3), ki=GainRange(50.0, 250.0, 3),
                t_end=10.0, chunk=5)
    base.update(kw)
    return SweepConfig(**base)


# --------------------------------------------------------------------------------------------------
# grid parsing and argument errors


def test_gain_range_parse():
    r = GainRange.parse("0:1000:41")
    assert (r.start, r.stop, r.n) == (0.0, 1000.0, 41)
    np.testing.assert_allclose(np.diff(r.values()), 25.0)
    assert str(r) == "0:1000:41"


@pytest.mark.parametrize(
    "text, fragment",
    [("5:1:10", "START must be less than STOP"), ("-10:100:5", ">= 0"),
     ("0:100:1", "N must be an integer >= 2"), ("0:100", "START:STOP:N"), ("a:100:5", "must be numbers"),
     ("0:100:2.5", "N must be an integer"),
     ("0:2e6:5", "<= 1e+06"), ("3:3:4", "START must be less than STOP")],
)
def test_gain_range_errors(text, fragment):
    with pytest.raises(ValueError, match="--kp") as e:
        GainRange.parse(text, "--kp")
    assert fragment in str(e.value)


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--kp", "5:1:10"], "--kp 5:1:10: START must be less than STOP"),
        (["--ki", "-50:100:5"], "--ki -50:100:5: gains must be >= 0"),
        (["--ki", "0:100:1"], "N must be an integer >= 2"),
        (["--wob-kn", "50"], "--wob-kn 50 is out of range; allowed: [60, 200] kN"),
        (["--wob-kn", "100", "250"], "--wob-kn 250 is out of range"),
        (["--wob-kn", "100", "100"], "duplicate"),
        (["--kw", "1", "2"], "one value for all WOB or one per WOB (4)"),
        (["--kw", "-1"], "--kw -1 is out of range"),
        (["--kw", "fast"], "must be a number"),
        (["--wob-kn", "90", "--kw", "paper"], "the paper gives K_w only for WOB"),
        (["--rpm", "0"], "--rpm 0 is out of range"),
        (["--t-end", "10.005"], "whole multiple"),
        (["--t-end", "-1"], "--t-end -1 is out of range"),
        (["--dt", "0.003"], "must divide"),
        (["--chunk", "0"], "--chunk"),
        (["--wob-kn", "abc"], "invalid float value"),
        (["--backend", "dask"], "invalid choice"),
        (["--ray-address", "auto"], "need --backend ray"),
    ],
)
def test_cli_bad_arguments_one_line(argv, fragment, capsys, tmp_path):
    try:
        code = main([*argv, "--out", str(tmp_path / "o"), "--no-progress"])
    except SystemExit as e:  # argparse's own errors
        code = e.code
    err = capsys.readouterr().err
    assert code == 2
    assert fragment in err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    assert not (tmp_path / "o" / "sweep.csv").exists()


def test_cli_bad_range_subprocess_no_traceback(tmp_path):
    p = subprocess.run([sys.executable, "-m", "baselines.sweep", "--kp", "5:1:10", "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "START must be less than STOP" in lines[0], p.stderr
    assert p.stdout == ""


def test_cli_help_explains_units(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    for text in ("--wob-kn", "kN", "--kp START:STOP:N", "N m s", "--ki", "N m", "--kw", "kN s/rad", "--t-end",
                 "--backend {local,ray}", "--ray-address", "--out", "rpm"):
        assert text in out, text


def test_ray_missing_says_how_to_install(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` raise ImportError
    code = main(["--backend", "ray", "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2
    assert "pip install '.[cluster]'" in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------------------------------
# the grid, the CSV, the summary and the figures


def test_points_order_and_panels():
    cfg = SweepConfig(wob_kn=(80.0, 120.0), kw_kns=(0.0, 1.4), kp=GainRange(100.0, 300.0, 3),
                      ki=GainRange(0.0, 100.0, 2))
    assert [(p.wob_kn, p.kw_kns) for p in cfg.panels] == [(80.0, 0.0), (120.0, 0.0), (120.0, 1.4)]
    pts = cfg.points()
    assert cfg.n_points == 18 == pts["kp"].size
    # K_p outer, K_i inner within a panel, panels in order
    np.testing.assert_array_equal(pts["kp"][:6], [100, 100, 200, 200, 300, 300])
    np.testing.assert_array_equal(pts["ki"][:6], [0, 100, 0, 100, 0, 100])
    np.testing.assert_array_equal(pts["kw"], [0.0] * 12 + [1.4] * 6)
    assert SweepConfig(wob_kn=(80.0, 120.0), kw_kns=(1.0,)).kw_kns == (1.0, 1.0)


def test_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "sweep_small"
    code = main(["--wob-kn", "100", "--kw", "1.2", "--kp", "400:800:3", "--ki", "50:250:3", "--t-end", "10",
                 "--chunk", "5", "--out", str(out), "--no-progress"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "constant" in printed and "dynamic" in printed and "J*[%]" in printed
    header = (out / "sweep.csv").read_text().splitlines()[0].split(",")
    assert header == ["wob_kn", "rpm", "kw", "kp", "ki", *METRIC_NAMES, "status", "reason"]
    assert header[5] == "J"
    rows = read_csv(out / "sweep.csv")
    assert rows["J"].size == 18
    assert np.all(rows["status"] == 0)
    # every row is the simulation of its point (the CSV round-trips floats exactly)
    sc = [Scenario(wob_kn=float(w), rpm=float(r), t_end=10.0) for w, r in zip(rows["wob_kn"], rows["rpm"],
                                                                               strict=True)]
    co = [Controller(kp=float(a), ki=float(b), kw_kns=float(c))
          for a, b, c in zip(rows["kp"], rows["ki"], rows["kw"], strict=True)]
    direct = simulate_metrics(sc, co, t_end=10.0)
    for name in METRIC_NAMES:
        np.testing.assert_allclose(rows[name], direct[name], rtol=1e-12, atol=0, err_msg=name)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and not summary["interrupted"] and summary["n_done"] == 18
    assert summary["command"].startswith("python -m baselines.sweep --wob-kn 100")
    for panel, kw in zip(summary["panels"], (0.0, 1.2), strict=True):
        sel = rows["kw"] == kw
        J = rows["J"][sel]
        k = np.argmin(J)
        assert panel["kw_kns"] == kw and panel["wob_kn"] == 100.0
        assert panel["optimum"]["J"] == J[k]
        assert (panel["optimum"]["kp"], panel["optimum"]["ki"]) == (rows["kp"][sel][k], rows["ki"][sel][k])
        assert panel["area_J_lt_10"] == np.mean(J < 0.10)
        assert panel["area_J_lt_20"] == np.mean(J < 0.20)
        assert panel["grid"]["kp"] == {"start": 400.0, "stop": 800.0, "n": 3, "step": 200.0}
        assert panel["wall_s"] > 0
    for name in ("fig7_constant_wob.png", "fig11_12_dynamic_wob.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_sweep_is_the_batch_kernel(tmp_path):
    """Rows of the sweep equal a direct simulate_metrics call on the same points."""
    res = run_sweep(small_config(), progress=False)
    pts = res.points
    sel = np.array([0, 4, 8, 13, 17])
    sc = [Scenario(wob_kn=float(w), t_end=10.0) for w in pts["wob_kn"][sel]]
    co = [Controller(kp=float(a), ki=float(b), kw_kns=float(c))
          for a, b, c in zip(pts["kp"][sel], pts["ki"][sel], pts["kw"][sel], strict=True)]
    direct = simulate_metrics(sc, co, t_end=10.0)
    for name in METRIC_NAMES:
        np.testing.assert_allclose(res.metrics[name][sel], direct[name], rtol=1e-12, atol=0, err_msg=name)
    # dynamic WOB really moves the WOB, constant WOB does not
    np.testing.assert_allclose(res.metrics["mean_wob_kn"][pts["kw"] == 0], 100.0, rtol=1e-12)
    assert np.all(np.abs(res.metrics["mean_wob_kn"][pts["kw"] > 0] - 100.0) > 0.1)


# --------------------------------------------------------------------------------------------------
# failures and interruptions


def test_failed_point_reported_and_isolated(tmp_path):
    """kp = 1e6 N m s makes the explicit kernel blow up; the point is reported, the others are unharmed."""
    sim = dict(rpm=100.0, t_end=5.0, initial_rpm=70.0, dt=None, string=None, law=None)
    mixed = evaluate_points([100.0, 100.0, 100.0], [1e6, 675.0, 300.0], [0.0, 125.0, 100.0], [0.0, 0.0, 0.0],
                            **sim)
    alone = evaluate_points([100.0, 100.0], [675.0, 300.0], [125.0, 100.0], [0.0, 0.0], **sim)
    assert mixed["status"][0] == sweep.STATUS_NONFINITE and "non-finite" in mixed["reason"][0]
    assert all(np.isnan(mixed[name][0]) for name in METRIC_NAMES)
    np.testing.assert_array_equal(mixed["status"][1:], 0)
    for name in METRIC_NAMES:
        np.testing.assert_array_equal(mixed[name][1:], alone[name], err_msg=name)

    out = tmp_path / "fail"
    code = main(["--wob-kn", "100", "--kp", "500:1e6:2", "--ki", "0:200:3", "--t-end", "5", "--out", str(out),
                 "--no-progress", "--no-plots"])
    assert code == 0
    rows = read_csv(out / "sweep.csv")
    bad = rows["kp"] == 1e6
    assert rows["J"].size == 6 and np.all(rows["status"][bad] == 1) and np.all(np.isnan(rows["J"][bad]))
    assert all("non-finite" in r for r, b in zip(rows["reason"], bad, strict=True) if b)
    assert np.all(rows["status"][~bad] == 0) and np.all(np.isfinite(rows["J"][~bad]))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_failed"] == summary["panels"][0]["n_failed"] == int(bad.sum())
    assert summary["panels"][0]["optimum"]["kp"] != 1e6


def test_exception_in_a_point_is_reported(monkeypatch):
    real = sweep_points._simulate

    def flaky(wob, kp, ki, kw, **sim):
        if np.any(kp == 600.0):
            raise RuntimeError("solver exploded\nsecond line")
        return real(wob, kp, ki, kw, **sim)

    monkeypatch.setattr(sweep_points, "_simulate", flaky)
    res = run_sweep(small_config(), progress=False)
    bad = res.points["kp"] == 600.0
    assert res.done.all() and not res.interrupted
    assert np.all(res.status[bad] == sweep.STATUS_ERROR) and np.all(res.status[~bad] == 0)
    assert all(res.reason[i] == "RuntimeError: solver exploded second line" for i in np.flatnonzero(bad))
    assert np.all(np.isnan(res.metrics["J"][bad])) and np.all(np.isfinite(res.metrics["J"][~bad]))


def test_ctrl_c_keeps_what_finished(monkeypatch, tmp_path, capsys):
    real = sweep_execute.evaluate_points
    calls = []

    def interrupted_on_third(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(sweep_execute, "evaluate_points", interrupted_on_third)
    out = tmp_path / "partial"
    code = main(["--wob-kn", "100", "--kw", "1.2", "--kp", "400:800:3", "--ki", "50:250:3", "--t-end", "10",
                 "--chunk", "5", "--out", str(out), "--no-progress"])
    assert code == 130
    assert "interrupted: kept 10 of 18" in capsys.readouterr().err
    rows = read_csv(out / "sweep.csv")
    assert rows["J"].size == 10 and np.all(np.isfinite(rows["J"]))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and not summary["complete"] and summary["n_done"] == 10
    assert [p["n_done"] for p in summary["panels"]] == [9, 1]
    assert (out / "fig7_constant_wob.png").exists()


def test_real_sigint_writes_partial_results(tmp_path):
    """A real Ctrl-C (SIGINT) in the middle of a sweep: exit 130, the finished chunks are in the files."""
    import signal
    import threading

    out = tmp_path / "sigint"
    n = 101 * 101  # 10,201 simulations of 100 s: far more than can finish before the signal lands
    cmd = [sys.executable, "-m", "baselines.sweep", "--wob-kn", "120", "--kp", "100:1000:101", "--ki", "0:500:101",
           "--chunk", "16", "--out", str(out), "--no-plots"]
    # a shell that starts jobs in the background (as a CI runner may) ignores SIGINT, and children inherit
    # that; give the sweep the default disposition so that Python installs its Ctrl-C handler
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = bytearray()
    started = threading.Event()
    pattern = re.compile(rb"(\d+)/" + str(n).encode())

    def watch():  # the progress bar reports "k/10201" after each chunk: wait for the first k > 0
        for byte in iter(lambda: proc.stderr.read(1), b""):
            seen.extend(byte)
            if byte == b"]" and any(int(k) > 0 for k in pattern.findall(bytes(seen))):
                started.set()

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    try:
        assert started.wait(180), seen.decode(errors="replace")
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    th.join(10)
    stdout = proc.stdout.read()
    assert proc.returncode == 130, seen.decode(errors="replace")
    assert b"interrupted: kept" in seen and b"Traceback" not in seen
    rows = read_csv(out / "sweep.csv")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and 0 < summary["n_done"] < n == summary["n_points"]
    assert rows["J"].size == summary["n_done"] and np.all(np.isfinite(rows["J"]))
    assert b"J*[%]" in stdout


# --------------------------------------------------------------------------------------------------
# Ray backend


def test_ray_unreachable_address_fails_fast(capsys, tmp_path):
    pytest.importorskip("ray")
    code = main(["--backend", "ray", "--ray-address", "127.0.0.1:1", "--wob-kn", "100", "--kp", "300:900:2",
                 "--ki", "0:100:2", "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if "error" in line]
    assert code == 1 and len(errors) == 1 and "cannot reach the Ray cluster" in errors[0]
    assert "Traceback" not in err


@pytest.mark.xdist_group("ray")
def test_ray_backend_identical_to_local():
    pytest.importorskip("ray")
    cfg = SweepConfig(wob_kn=(100.0, 140.0), kw_kns=(0.0, 1.7), kp=GainRange(300.0, 900.0, 4),
                      ki=GainRange(50.0, 250.0, 3), t_end=20.0, chunk=7)
    local = run_sweep(cfg, progress=False)
    remote = run_sweep(cfg, backend="ray", ray_num_cpus=2, progress=False)
    assert remote.error is None and remote.done.all() and remote.backend == "ray"
    for name in METRIC_NAMES:
        np.testing.assert_array_equal(remote.metrics[name], local.metrics[name], err_msg=name)
    np.testing.assert_array_equal(remote.status, local.status)
    assert remote.summary()["panels"][2]["optimum"] == local.summary()["panels"][2]["optimum"]


# --------------------------------------------------------------------------------------------------
# the paper's qualitative findings (section 4.2-4.3, Figures 7, 11, 12, Table 3) on coarse grids

PAPER_KW = {80.0: 0.0, 100.0: 0.0, 120.0: 1.4, 140.0: 1.7}


@pytest.fixture(scope="module")
def paper_grids():
    """Two coarse sweeps at 100 rpm, 100 s.

    ``wide``: the default domain K_p 0-1000 N m s, K_i 0-500 N m on a 9 x 9 grid (for the size of regions);
    ``near``: K_p 575-775, K_i 50-250 in steps of 25 around the optima -- it holds the Table 3 gains, so
    its optimum is at most J at Table 3's gains and the comparison with Table 3 is not a grid artefact.
    """
    wide = SweepConfig(wob_kn=tuple(PAPER_KW), kw_kns=tuple(PAPER_KW.values()), kp=GainRange(0.0, 1000.0, 9),
                       ki=GainRange(0.0, 500.0, 9))
    near = SweepConfig(wob_kn=(100.0, 120.0, 140.0), kw_kns=(0.0, 1.4, 1.7), kp=GainRange(575.0, 775.0, 9),
                       ki=GainRange(50.0, 250.0, 9))
    out = {}
    for name, cfg in (("wide", wide), ("near", near)):
        res = run_sweep(cfg, progress=False)
        assert res.done.all() and res.n_failed == 0
        out[name] = {(p["wob_kn"], p["kw_kns"]): p for p in res.summary()["panels"]}
    return out


def _min_j(grids, wob, kw=0.0):
    return min(g[(wob, kw)]["optimum"]["J"] for g in grids.values() if (wob, kw) in g)


@pytest.mark.slow
@pytest.mark.parametrize("wob", [80.0, 100.0])
def test_paper_low_wob_has_a_region_below_10_percent(paper_grids, wob):
    wide = paper_grids["wide"][(wob, 0.0)]
    assert wide["optimum"]["J"] < 0.10
    assert wide["area_J_lt_10"] >= 0.10  # a region, not a single lucky point (measured 0.54 / 0.20)


@pytest.mark.slow
def test_paper_120kn_region_small_or_empty_minimum_near_675_150(paper_grids):
    assert paper_grids["wide"][(120.0, 0.0)]["area_J_lt_10"] <= 0.05
    near = paper_grids["near"][(120.0, 0.0)]
    assert near["area_J_lt_10"] <= 0.10
    opt = near["optimum"]
    assert abs(opt["kp"] - 675.0) <= 50.0 and 125.0 <= opt["ki"] <= 200.0, opt


@pytest.mark.slow
def test_paper_140kn_no_gains_below_10_percent(paper_grids):
    assert _min_j(paper_grids, 140.0) >= 0.10
    assert paper_grids["wide"][(140.0, 0.0)]["area_J_lt_10"] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("wob", [100.0, 120.0, 140.0])
def test_paper_optimum_matches_table3(paper_grids, wob):
    kp, ki, j_paper = TABLE3[wob]
    near = paper_grids["near"][(wob, 0.0)]
    assert near["grid"]["kp"]["start"] <= kp <= near["grid"]["kp"]["stop"]
    opt_j = _min_j(paper_grids, wob)
    assert abs(opt_j - j_paper) / j_paper <= 0.12, (opt_j, j_paper)


@pytest.mark.slow
def test_paper_dynamic_wob_enlarges_regions(paper_grids):
    for grid in ("wide", "near"):  # Figure 11b: J < 10 % at 120 kN, K_w = 1.4
        g = paper_grids[grid]
        assert g[(120.0, 1.4)]["area_J_lt_10"] > g[(120.0, 0.0)]["area_J_lt_10"], grid
        assert g[(120.0, 1.4)]["optimum"]["J"] < g[(120.0, 0.0)]["optimum"]["J"], grid
    near = paper_grids["near"]  # Fig. 12a: J < 20 % at 140 kN, K_w 1.7 (too small for the wide grid)
    assert near[(140.0, 1.7)]["area_J_lt_20"] > near[(140.0, 0.0)]["area_J_lt_20"]
    assert near[(140.0, 1.7)]["optimum"]["J"] < near[(140.0, 0.0)]["optimum"]["J"]


def test_law_flag_puts_every_panel_on_one_law(tmp_path):
    """--law eq6: constant and dynamic panels on eq. (6) (one law); the default is the paper's protocol."""
    import json

    from baselines.sweep.cli import main

    common = ["--kp", "500:700:2", "--ki", "100:200:2", "--wob-kn", "120", "--kw", "1.4", "--t-end", "5",
              "--no-plots", "--no-progress"]
    assert main([*common, "--law", "eq6", "--out", str(tmp_path / "one")]) == 0
    assert main([*common, "--out", str(tmp_path / "paper")]) == 0
    one = json.loads((tmp_path / "one" / "summary.json").read_text())["panels"]
    paper = json.loads((tmp_path / "paper" / "summary.json").read_text())["panels"]
    assert [p["law"] for p in one] == ["eq6", "eq6"]
    assert [p["law"] for p in paper] == ["table2", "eq6"]
    # the dynamic panel is the same physics under both; the constant panel is not
    assert one[1]["optimum"]["J"] == paper[1]["optimum"]["J"]
    assert one[0]["optimum"]["J"] != paper[0]["optimum"]["J"]
