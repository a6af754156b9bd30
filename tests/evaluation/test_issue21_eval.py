"""Issue 21, the evaluation side: like-with-like time to beat (5), --randomize against --wob-kn (7), one error
line from the baseline table (10 a/b, 14e), scoreboard seeds (13), unknown policy names (14c), SIGTERM (15),
cosmetics (16 a/b/c/f). Each test fails before its fix."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import one_line, run_main

ROOT = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------------------------------
# 10 a/b, 14e, 16a: the baseline table


def table(*args):
    from evaluation.baseline_table import main

    return run_main(lambda argv: main(argv, prog="python -m baselines.table"), *args)


def test_table_t_end_not_a_multiple_of_the_tick_is_one_line(tmp_path):
    p = table("--t-end", "0.005", "--policies", "pi", "--no-rig", "--out", tmp_path / "o")
    assert p.returncode == 2
    assert "whole multiple of control_dt" in one_line(p.stderr) and not (tmp_path / "o").exists()


def test_table_out_is_a_file_is_one_line(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    p = table("--out", f, "--policies", "pi")
    assert p.returncode == 2 and "--out" in one_line(p.stderr) and "not a folder" in p.stderr


def _sweep(folder: Path, wobs=(160.0,), baseline="softspeed", rpm=100.0, t_end=100.0) -> Path:
    folder.mkdir()
    panels = [{"law": "eq6", "kw_kns": 0, "wob_kn": w, "optimum": {"kp": 1.0, "ki": 1.0}} for w in wobs]
    summary = {"baseline": baseline, "axes": ["kp", "ki"], "config": {"rpm": rpm, "t_end": t_end}, "panels": panels}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def test_table_from_sweeps_that_matches_no_wob_says_which_and_why(tmp_path):
    sweep = _sweep(tmp_path / "sw")
    p = table("--from-sweeps", sweep, "--wob-kn", "100", "--no-rig", "--policies", "pi", "--out", tmp_path / "o")
    assert p.returncode == 2
    line = one_line(p.stderr)
    assert str(sweep) in line and "160 kN" in line and "100" in line


@pytest.mark.parametrize("text", ["[]", "null", "{\"config\": 3}", "{trunc"])
def test_table_from_sweeps_hostile_summary_is_one_line(tmp_path, text):
    (tmp_path / "sw").mkdir()
    (tmp_path / "sw" / "summary.json").write_text(text)
    p = table("--from-sweeps", tmp_path / "sw", "--no-rig", "--policies", "pi", "--out", tmp_path / "o")
    assert p.returncode == 2 and "--from-sweeps" in one_line(p.stderr)


def test_table_console_tables_are_separated_by_a_blank_line(tmp_path):
    p = table("--t-end", "0.01", "--wob-kn", "100", "120", "--no-rig", "--policies", "pi", "--out", tmp_path / "o")
    assert p.returncode == 0, p.stderr
    assert "|\n\n**DrillString-v0, WOB 120 kN" in p.stdout
