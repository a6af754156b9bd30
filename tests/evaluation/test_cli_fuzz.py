"""Fuzzed flags of evaluate.py, the baseline table and the scoreboard (tests/cli_fuzz.py): acceptance or one
error line with exit 2, never a traceback; the work itself is stubbed out (milliseconds per example)."""

from __future__ import annotations

from pathlib import Path

from cli_fuzz import fuzz, reached

ROOT = Path(__file__).resolve().parents[2]


def test_fuzz_evaluate(tmp_path, monkeypatch):
    import evaluation.cli as cli

    monkeypatch.setattr(cli, "evaluate", reached)
    r = fuzz(cli.main, cli.build_parser(), ["--policy", "pi", "--no-plots", "--out", str(tmp_path / "o")], tmp_path)
    assert r.examples >= 100 and r.refused and r.accepted


def test_fuzz_baseline_table(tmp_path, monkeypatch):
    import evaluation.baseline_table as table

    monkeypatch.setattr(table, "evaluate", reached)
    r = fuzz(table.main, table.build_parser(), ["--policies", "pi", "--out", str(tmp_path / "o")], tmp_path)
    assert r.examples >= 100 and r.refused and r.accepted


def test_fuzz_scoreboard(tmp_path, monkeypatch):
    import evaluation.scoreboard.cli as sb

    monkeypatch.setattr(sb, "check_plan", reached)
    base = ["--baselines", "pi", "--agents", str(ROOT / "agents" / "pretrained" / "cmaes_v0"), "--seed-runs",
            str(tmp_path / "none"), "--out", str(tmp_path / "o"), "--no-progress"]
    r = fuzz(sb.main, sb.build_parser(), base, tmp_path)
    assert r.examples >= 100 and r.refused and r.accepted
