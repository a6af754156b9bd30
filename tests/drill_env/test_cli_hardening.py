"""Bad input, bad paths and Ctrl-C in `python -m drill_env.simulate` and `python -m drill_env.demo`, and the
shared helpers of drill_env.cli (issue 11: A2, A3, A4, 12, 21)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import run_main

from drill_env import cli, files, simulate_cli
from drill_env import paper_cases as demo
from drill_env import simulate as sim
from drill_env.params import LIMITS

ROOT = Path(__file__).resolve().parents[2]
SIM = "python -m drill_env.simulate"


def _run(*args, module="drill_env.simulate", timeout=300):
    """The CLI's exit code and output: ``python -m drill_env.simulate``'s main in this process; another module
    (``drill_env.demo``, the alias) in a fresh process."""
    if module == "drill_env.simulate":
        return run_main(simulate_cli.main, *args)
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=timeout)


def _strict_json(text: str):
    def bad(name):
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=bad)


def _one_error_line(stderr: str, prog: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f"{prog}: error: "), stderr
    assert "Traceback" not in stderr and "usage:" not in stderr
    return lines[0]


# --------------------------------------------------------------------------------------------------
# A2 and 12: what simulate prints


def test_one_tick_horizon_gives_metrics():
    p = _run("--t-end", "0.01", "--json")
    assert p.returncode == 0, p.stderr
    out = _strict_json(p.stdout)
    assert out["status"] == "ok" and all(out[k] is not None for k in ("J", "severity", "stick_fraction"))


def test_stuck_bit_json_is_strict_json():
    p = _run("--kp", "0", "--ki", "0", "--t-end", "20", "--json")
    assert p.returncode == 0, p.stderr
    out = _strict_json(p.stdout)  # NaN used to be printed for severity
    assert out["severity"] == 0.0 and out["stick_fraction"] > 0.9


def _blow_up_at(monkeypatch, t_fail: float):
    """The CLI's simulate, but the run goes non-finite at t_fail as a failed kernel run does (status 1,
    NaN samples from then on). With the torque clipped to the top-drive rating no CLI input blows the fast
    kernel up any more (``--kp 1e6 --ki 1e6`` used to), so the failure is injected."""
    real = sim.simulate

    def failing(*args, **kwargs):
        traj = real(*args, **kwargs)
        traj.status[0] = 1
        for name, ch in traj.channels.items():
            if name != "stuck":
                ch[0, traj.t >= t_fail] = np.nan
        return traj

    monkeypatch.setattr(sim, "simulate", failing)


def test_non_finite_run_exits_non_zero_with_one_line(monkeypatch, capsys):
    _blow_up_at(monkeypatch, 0.41)
    assert simulate_cli.main(["--t-end", "5", "--json"]) == 1
    cap = capsys.readouterr()
    line = _one_error_line(cap.err, SIM)
    assert "non-finite at t = 0.41 s" in line
    out = _strict_json(cap.out)
    assert out["status"] == "non-finite state" and out["J"] is None


def test_absurd_gains_stay_finite_under_the_torque_rating():
    p = _run("--kp", "1e6", "--ki", "1e6", "--t-end", "5", "--json")
    assert p.returncode == 0, p.stderr
    out = _strict_json(p.stdout)
    assert out["status"] == "ok" and out["max_torque_knm"] == pytest.approx(40.0)


@pytest.mark.parametrize("flag, value, key", [("--rpm", "0.01", "rpm"), ("--rpm", "1000", "rpm"),
                                              ("--initial-rpm", "500", "initial_rpm"), ("--kw", "2000", "kw_kns"),
                                              ("--t-end", "20000", "t_end"), ("--wob-kn", "250", "wob_kn")])
def test_ranges_are_the_shared_limits(flag, value, key, capsys):
    with pytest.raises(SystemExit) as e:
        simulate_cli.main([flag, value])
    assert e.value.code == 2
    line = _one_error_line(capsys.readouterr().err, SIM)
    assert flag in line and f"allowed: {LIMITS[key]}" in line


def test_rpm_range_agrees_with_the_env():
    import gymnasium

    import drill_env  # noqa: F401 -- registers the env

    with pytest.raises(ValueError, match=r"\[10, 300\] rpm"):
        gymnasium.make("DrillString-v0", rpm=0.01)
    assert str(LIMITS["rpm"]) == "[10, 300] rpm"


# --------------------------------------------------------------------------------------------------
# 21: one error style


@pytest.mark.parametrize("args, fragment", [(["--bogus"], "unrecognized arguments"),
                                            (["--time", "10"], "unrecognized arguments"),
                                            (["--t-end", "0.015"], "whole multiple"),
                                            (["--kp", "abc"], "--kp")])
def test_simulate_error_is_one_prefixed_line(args, fragment):
    p = _run(*args)
    assert p.returncode == 2
    assert fragment in _one_error_line(p.stderr, SIM)
    assert p.stdout == ""


def test_demo_error_is_one_prefixed_line(tmp_path):
    p = _run("--bogus", module="drill_env.demo")
    assert p.returncode == 2
    _one_error_line(p.stderr, "python -m drill_env.paper_cases")


# --------------------------------------------------------------------------------------------------
# A3: output paths, checked before the work


def test_plot_without_suffix_reports_the_file_written(tmp_path):
    p = _run("--t-end", "1", "--json", "--plot", str(tmp_path / "dir"))
    assert p.returncode == 0, p.stderr
    out = _strict_json(p.stdout)
    assert out["plot"] == str(tmp_path / "dir.png")
    assert (tmp_path / "dir.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["dir.png"]  # no temporary file left


def test_plot_other_format_by_suffix(tmp_path):
    p = _run("--t-end", "1", "--plot", str(tmp_path / "fig.svg"))
    assert p.returncode == 0, p.stderr
    assert f"plot written to {tmp_path / 'fig.svg'}" in p.stdout
    assert (tmp_path / "fig.svg").read_text().lstrip().startswith("<?xml")


@pytest.mark.parametrize("kind", ["suffix", "folder", "parent_is_file", "unwritable"])
def test_bad_plot_path_is_refused_before_the_work(kind, tmp_path, unwritable_dir, monkeypatch, capsys):
    (tmp_path / "f").write_text("x")
    path = {"suffix": tmp_path / "x.jpgz", "folder": tmp_path, "parent_is_file": tmp_path / "f" / "x.png",
            "unwritable": unwritable_dir / "x.png"}[kind]

    def no_work(*a, **k):
        raise AssertionError("the simulation ran before --plot was checked")

    monkeypatch.setattr(sim, "simulate", no_work)
    assert simulate_cli.main(["--plot", str(path)]) == 2
    line = _one_error_line(capsys.readouterr().err, SIM)
    assert line.startswith(f"{SIM}: error: --plot {path}")
    if kind == "suffix":
        assert "'.jpgz'" in line and ".png" in line and ".pdf" in line and ".svg" in line


@pytest.mark.parametrize("kind", ["file", "parent_is_file", "unwritable", "unwritable_existing"])
def test_demo_bad_out_is_refused_before_the_work(kind, bad_out, monkeypatch, capsys):
    out = bad_out(kind)

    def no_work(*a, **k):
        raise AssertionError("the demo ran before --out was checked")

    monkeypatch.setattr(demo, "warm_up", no_work)
    assert demo.main(["--out", str(out)]) == 2
    assert _one_error_line(capsys.readouterr().err, "python -m drill_env.paper_cases").startswith(
        f"python -m drill_env.paper_cases: error: --out {out}")


def test_demo_interrupted_writes_none_of_its_files(tmp_path, monkeypatch, capsys):
    """Ctrl-C while the figure is drawn: the table files of this run do not appear without it."""
    import drill_env.render as render

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(render, "plot_response", interrupted)
    out = tmp_path / "demo"
    assert demo.main(["--out", str(out)]) == 130
    assert "interrupted" in _one_error_line(capsys.readouterr().err, "python -m drill_env.paper_cases")
    assert list(out.iterdir()) == []


# --------------------------------------------------------------------------------------------------
# A4: Ctrl-C on simulate


def test_simulate_ctrl_c_is_one_line_exit_130():
    """A real SIGINT during a (slow, reference-integrator) run: one line, no traceback, status 130."""
    script = """
import sys
import drill_env.simulate as sim
import drill_env.simulate_cli as simulate_cli
real = sim._run_reference
def run_reference(*a, **k):  # says when the work has started, then does it
    print("ready", flush=True)
    return real(*a, **k)
sim._run_reference = run_reference
sys.exit(simulate_cli.main(["--integrator", "reference", "--t-end", "1000", "--json"]))
"""
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in _one_error_line(err, SIM)
    assert out == ""


# --------------------------------------------------------------------------------------------------
# the shared helpers of drill_env.cli


def test_check_output_file_suffixes_and_default(tmp_path):
    assert files.check_image_path(tmp_path / "a") == tmp_path / "a.png"
    assert files.check_image_path(tmp_path / "new" / "b.PDF") == tmp_path / "new" / "b.PDF"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    with pytest.raises(cli.CLIError, match="no file type"):
        files.check_output_file(tmp_path / "c", "--report", suffixes=["md"])
    (tmp_path / "a.png").mkdir()
    with pytest.raises(cli.CLIError, match="is a folder"):
        files.check_image_path(tmp_path / "a")


def test_check_output_dir(tmp_path):
    assert files.check_output_dir(tmp_path / "x" / "y") == tmp_path / "x" / "y"
    assert not (tmp_path / "x").exists()
    files.check_output_dir(tmp_path / "x" / "y", create=True)
    assert (tmp_path / "x" / "y").is_dir() and list((tmp_path / "x" / "y").iterdir()) == []


def test_atomic_outputs_all_or_nothing(tmp_path):
    a, b, stale = tmp_path / "a.txt", tmp_path / "b.png", tmp_path / "old.png"
    a.write_text("old a")
    stale.write_text("old figure")
    with pytest.raises(RuntimeError), files.atomic_outputs([a, b], remove=[stale]) as (ta, tb):
        ta.write_text("new a")
        raise RuntimeError("failed before the second file")
    assert a.read_text() == "old a" and not b.exists() and stale.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "old.png"]
    with files.atomic_outputs([a, b], remove=[stale]) as (ta, tb):
        assert ta.suffix == ".txt" and tb.suffix == ".png"
        ta.write_text("new a")
        tb.write_text("new b")
    assert a.read_text() == "new a" and b.read_text() == "new b" and not stale.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.png"]
    assert (a.stat().st_mode & 0o777) == (0o666 & ~_umask())


def _umask() -> int:
    m = os.umask(0o022)
    os.umask(m)
    return m


def test_json_safe():
    import numpy as np

    got = files.json_safe({"a": float("nan"), "b": [np.float64(1.5), np.inf], "c": np.array([1, 2]), "d": "x"})
    assert got == {"a": None, "b": [1.5, None], "c": [1, 2], "d": "x"}
    json.dumps(got, allow_nan=False)


def test_demo_folder_in_place_of_a_result_file(tmp_path, monkeypatch, capsys):
    (tmp_path / "figure6.png").mkdir()

    def no_work(*a, **k):
        raise AssertionError("the demo ran before --out was checked")

    monkeypatch.setattr(demo, "warm_up", no_work)
    assert demo.main(["--out", str(tmp_path)]) == 2
    assert "figure6.png is a folder" in _one_error_line(capsys.readouterr().err, "python -m drill_env.paper_cases")


def test_non_finite_run_writes_no_plot(tmp_path, monkeypatch, capsys):
    _blow_up_at(monkeypatch, 1.0)
    assert simulate_cli.main(["--t-end", "2", "--plot", str(tmp_path / "f.png")]) == 1
    cap = capsys.readouterr()
    assert cap.out == ""
    assert "no plot was written" in _one_error_line(cap.err, SIM)
    assert list(tmp_path.iterdir()) == []


def test_demo_writes_exactly_its_three_files(tmp_path, capsys):
    out = tmp_path / "demo"
    out.mkdir()
    (out / ".figure6.k2j3.tmp.png").write_text("left by a killed run")
    assert demo.main(["--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["figure6.png", "paper_cases.csv", "paper_cases.md"]
    assert (out / "figure6.png").read_bytes()[:4] == b"\x89PNG"
    assert "Table 3, 120 kN" in (out / "paper_cases.md").read_text()
