"""Fuzzed flags of python -m baselines.sweep (tests/cli_fuzz.py): acceptance or one error line with exit 2,
never a traceback; the sweep itself is stubbed out (milliseconds per example)."""

from __future__ import annotations

from cli_fuzz import fuzz, reached


def test_fuzz_sweep(tmp_path, monkeypatch):
    import baselines.sweep.cli as cli

    monkeypatch.setattr(cli, "run_sweep", reached)
    r = fuzz(cli.main, cli.build_parser(), ["--t-end", "1", "--no-progress", "--out", str(tmp_path / "s")], tmp_path)
    assert r.examples >= 100 and r.refused and r.accepted
