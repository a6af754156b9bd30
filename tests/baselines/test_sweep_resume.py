"""The sweep keeps the user's work (issue 11, A1/A3/A4): finite metrics and strict JSON for stuck bits, the
files in --out as one set, rows streamed as chunks finish, SIGKILL then --resume, SIGTERM, bad --out."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import baselines.sweep.execute as sweep_execute
from baselines.sweep import FIG_CONSTANT, FIG_DYNAMIC, main, read_csv
from drill_env.metrics import METRIC_NAMES, undefined_metrics

ROOT = Path(__file__).resolve().parents[2]
#: 2 panels x 3 x 3 = 18 points of 10 s in chunks of 2: nine chunks.
SMALL = ["--wob-kn", "100", "--kw", "1.2", "--kp", "400:800:3", "--ki", "50:250:3", "--t-end", "10", "--chunk", "2",
         "--no-progress"]


def _strict_json(text: str):
    """json.loads that refuses NaN / Infinity (which Python's json accepts by default)."""
    def bad(name):
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=bad)


def _sweep(*args, cwd=ROOT, timeout=300):
    return subprocess.run([sys.executable, "-m", "baselines.sweep", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


def _sweep_killed_by(sig: int, on_call: int, args: list[str]):
    """Run the sweep CLI in a subprocess that sends itself ``sig`` when chunk number ``on_call`` starts."""
    script = f"""
import os, sys
import baselines.sweep.execute as ex
from baselines.sweep.cli import main
real = ex.evaluate_points
calls = []
def evaluate(*a, **k):
    calls.append(1)
    if len(calls) == {on_call}:
        os.kill(os.getpid(), {int(sig)})
    return real(*a, **k)
ex.evaluate_points = evaluate
sys.exit(main({args!r}))
"""
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=300,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """The uninterrupted sweep every resumed run must reproduce."""
    out = tmp_path_factory.mktemp("ref") / "sweep"
    p = _sweep(*SMALL, "--no-plots", "--out", str(out))
    assert p.returncode == 0, p.stderr
    return out


# --------------------------------------------------------------------------------------------------
# A1: a stuck bit has finite metrics, the summary is strict JSON, the files in --out are one set


def test_stuck_bit_panel_writes_strict_json(tmp_path):
    """K_p, K_i <= 1: the bit is stuck through the second half (severity was 0/0 and crashed json.dumps)."""
    out = tmp_path / "s1"
    p = _sweep("--kp", "0:1:2", "--ki", "0:1:2", "--wob-kn", "120", "--t-end", "20", "--out", str(out),
               "--no-progress", "--no-plots")
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    summary = _strict_json((out / "summary.json").read_text())
    opt = summary["panels"][0]["optimum"]
    assert opt is not None and opt["severity"] == 0.0 and opt["stick_fraction"] > 0.9
    rows = read_csv(out / "sweep.csv")
    assert rows["J"].size == 4 and np.all(rows["status"] == 0)
    short = undefined_metrics(20.0)  # J_steady of a 20 s horizon: NaN in the CSV, null in the JSON
    assert short == ("J_steady",) and opt["J_steady"] is None and np.all(np.isnan(rows["J_steady"]))
    for name in METRIC_NAMES:
        assert name in short or np.all(np.isfinite(rows[name])), name


def test_reused_out_never_mixes_old_and_new_files(tmp_path):
    out = tmp_path / "reused"
    assert main([*SMALL, "--out", str(out)]) == 0
    assert (out / FIG_DYNAMIC).exists() and (out / FIG_CONSTANT).exists()
    (out / "notes.txt").write_text("mine")  # not a sweep file: never touched
    # a constant-WOB sweep makes no dynamic figure: the older one must go
    assert main(["--wob-kn", "120", "--kp", "400:800:2", "--ki", "50:250:2", "--t-end", "5", "--no-progress",
                 "--out", str(out)]) == 0
    summary = _strict_json((out / "summary.json").read_text())
    assert summary["files"]["figures"] == [FIG_CONSTANT]
    assert sorted(p.name for p in out.iterdir()) == sorted([FIG_CONSTANT, "notes.txt", "summary.json", "sweep.csv"])
    assert summary["config"]["wob_kn"] == [120.0] and read_csv(out / "sweep.csv")["J"].size == 4
    # --no-plots: no figure of the older run stays beside the new CSV
    assert main(["--wob-kn", "140", "--kp", "400:800:2", "--ki", "50:250:2", "--t-end", "5", "--no-progress",
                 "--no-plots", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.json", "sweep.csv"]
    assert (out / "notes.txt").read_text() == "mine"


def test_interrupted_before_any_point_leaves_out_unchanged(tmp_path, monkeypatch, capsys):
    out = tmp_path / "keep"
    assert main([*SMALL, "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_execute, "evaluate_points", interrupted)
    code = main(["--wob-kn", "140", "--kp", "400:800:2", "--ki", "50:250:2", "--t-end", "5", "--no-progress",
                 "--out", str(out)])
    assert code == 130
    assert "unchanged" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


# --------------------------------------------------------------------------------------------------
# A4: rows streamed as chunks finish; SIGKILL, then --resume gives the uninterrupted run's files


def test_sigkill_midway_then_resume_equals_uninterrupted_run(tmp_path, reference_run):
    out = tmp_path / "killed"
    args = [*SMALL, "--no-plots", "--out", str(out)]
    p = _sweep_killed_by(signal.SIGKILL, on_call=6, args=args)  # five chunks (10 points) finished
    assert p.returncode == -signal.SIGKILL, p.stderr
    rows = read_csv(out / "sweep.csv")
    assert rows["J"].size == 10 and np.all(np.isfinite(rows["J"]))  # streamed, not lost
    summary = _strict_json((out / "summary.json").read_text())
    assert summary["finished"] is False and summary["n_points"] == 18

    r = _sweep(*args, "--resume")
    assert r.returncode == 0, r.stderr
    assert "10 of 18 points already" in r.stderr
    assert (out / "sweep.csv").read_bytes() == (reference_run / "sweep.csv").read_bytes()
    got = _strict_json((out / "summary.json").read_text())
    ref = _strict_json((reference_run / "summary.json").read_text())
    assert got["finished"] and got["complete"] and got["n_done"] == 18 and got["n_resumed"] == 10
    assert [p["optimum"] for p in got["panels"]] == [p["optimum"] for p in ref["panels"]]
    assert [p["area_J_lt_20"] for p in got["panels"]] == [p["area_J_lt_20"] for p in ref["panels"]]


def test_resume_after_a_half_written_line_and_with_another_chunk(tmp_path, reference_run):
    """A kill in the middle of an append leaves a fragment of a row: it is dropped and that point rerun."""
    out = tmp_path / "torn"
    args = [*SMALL, "--no-plots", "--out", str(out)]
    p = _sweep_killed_by(signal.SIGKILL, on_call=4, args=args)
    assert p.returncode == -signal.SIGKILL
    csv_path = out / "sweep.csv"
    text = csv_path.read_bytes()
    lines = text.splitlines(keepends=True)
    assert len(lines) == 1 + 6
    csv_path.write_bytes(b"".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # tear the last row
    r = _sweep(*args, "--chunk", "5", "--resume")  # another chunk size this time (the last --chunk wins)
    assert r.returncode == 0, r.stderr
    assert "5 of 18 points already" in r.stderr
    assert csv_path.read_bytes() == (reference_run / "sweep.csv").read_bytes()


def test_sigterm_stops_like_ctrl_c_and_resume_completes(tmp_path, reference_run):
    out = tmp_path / "term"
    args = [*SMALL, "--no-plots", "--out", str(out)]
    p = _sweep_killed_by(signal.SIGTERM, on_call=3, args=args)
    assert p.returncode == 130, p.stderr
    assert "interrupted: kept" in p.stderr and "Traceback" not in p.stderr
    summary = _strict_json((out / "summary.json").read_text())
    assert summary["interrupted"] and summary["finished"] and 0 < summary["n_done"] < 18
    assert read_csv(out / "sweep.csv")["J"].size == summary["n_done"]
    r = _sweep(*args, "--resume")
    assert r.returncode == 0, r.stderr
    assert (out / "sweep.csv").read_bytes() == (reference_run / "sweep.csv").read_bytes()


def test_resume_of_a_complete_sweep_reruns_nothing(tmp_path, reference_run, monkeypatch):
    out = tmp_path / "done"
    assert main([*SMALL, "--no-plots", "--out", str(out)]) == 0

    def no_work(*a, **k):
        raise AssertionError("a point ran again")

    monkeypatch.setattr(sweep_execute, "evaluate_points", no_work)
    assert main([*SMALL, "--no-plots", "--out", str(out), "--resume"]) == 0
    assert (out / "sweep.csv").read_bytes() == (reference_run / "sweep.csv").read_bytes()


@pytest.mark.parametrize(
    "change, fragment",
    [(["--t-end", "5"], "differing: t_end"), (["--kp", "400:800:5"], "differing: kp"), (["--rpm", "90"], "rpm")],
)
def test_resume_refuses_another_sweep(tmp_path, change, fragment, capsys):
    out = tmp_path / "other"
    assert main([*SMALL, "--no-plots", "--out", str(out)]) == 0
    capsys.readouterr()
    before = (out / "sweep.csv").read_bytes()
    args = list(SMALL)
    for flag, value in zip(change[::2], change[1::2], strict=True):
        if flag in args:
            args[args.index(flag) + 1] = value
        else:
            args += [flag, value]
    assert main([*args, "--no-plots", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0] and err[0].startswith("python -m baselines.sweep: error: --resume")
    assert (out / "sweep.csv").read_bytes() == before


def test_resume_refuses_a_csv_it_cannot_check(tmp_path, capsys):
    out = tmp_path / "bare"
    out.mkdir()
    (out / "sweep.csv").write_text("wob_kn,rpm\n")
    assert main([*SMALL, "--out", str(out), "--resume"]) == 2
    assert "no summary.json" in capsys.readouterr().err
    (out / "summary.json").write_text("{not json")
    assert main([*SMALL, "--out", str(out), "--resume"]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_resume_with_nothing_there_starts_the_sweep(tmp_path, reference_run, capsys):
    out = tmp_path / "new"
    assert main([*SMALL, "--no-plots", "--out", str(out), "--resume"]) == 0
    assert "starting it" in capsys.readouterr().err
    assert (out / "sweep.csv").read_bytes() == (reference_run / "sweep.csv").read_bytes()


# --------------------------------------------------------------------------------------------------
# A3: a bad --out is refused before the sweep runs


@pytest.mark.parametrize("kind", ["file", "parent_is_file", "unwritable", "unwritable_existing"])
def test_bad_out_is_one_line_before_any_work(kind, bad_out, monkeypatch, capsys):
    out = bad_out(kind)

    def no_work(*a, **k):
        raise AssertionError("the sweep ran before --out was checked")

    monkeypatch.setattr(sweep_execute, "evaluate_points", no_work)
    assert main([*SMALL, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"python -m baselines.sweep: error: --out {out}"), err


def test_bad_out_subprocess_one_line(tmp_path):
    (tmp_path / "f").write_text("x")
    p = _sweep(*SMALL, "--out", str(tmp_path / "f" / "sub"))
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        f"python -m baselines.sweep: error: --out {tmp_path / 'f' / 'sub'}: {tmp_path / 'f'} is a file, not a folder"]


def test_sweep_ranges_are_the_shared_limits(capsys, tmp_path):
    from drill_env.params import LIMITS

    for flag, value, key in (("--rpm", "0.01", "rpm"), ("--rpm", "301", "rpm"), ("--initial-rpm", "400", "initial_rpm"),
                             ("--t-end", "20000", "t_end"), ("--kw", "2000", "kw_kns")):
        assert main([flag, value, "--out", str(tmp_path / "o"), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"python -m baselines.sweep: error: {flag} {float(value):g} is out of range; "
                              f"allowed: {LIMITS[key]}"), err


def test_folder_in_place_of_a_result_file_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    (out / "summary.json").mkdir(parents=True)

    def no_work(*a, **k):
        raise AssertionError("the sweep ran before --out was checked")

    monkeypatch.setattr(sweep_execute, "evaluate_points", no_work)
    assert main([*SMALL, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"python -m baselines.sweep: error: --out {out}: {out / 'summary.json'} is a folder, where the "
                   "sweep writes a file"]


def test_read_csv_of_a_killed_sweep_skips_the_torn_line(tmp_path, reference_run):
    text = (reference_run / "sweep.csv").read_bytes()
    torn = tmp_path / "sweep.csv"
    torn.write_bytes(text[: len(text) - 40])  # the last row cut in the middle
    rows = read_csv(torn)
    assert rows["J"].size == 17
    np.testing.assert_array_equal(rows["J"], read_csv(reference_run / "sweep.csv")["J"][:17])


def test_temporary_files_of_a_killed_run_are_cleaned(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    stale = [out / ".sweep.k3j2h1.tmp.csv", out / ".summary.a8b7.tmp.json", out / ".fig7_constant_wob.x1.tmp.png"]
    for p in stale:
        p.write_text("half")
    (out / ".hidden.txt").write_text("mine")
    assert main([*SMALL, "--out", str(out)]) == 0
    assert not any(p.exists() for p in stale) and (out / ".hidden.txt").exists()
