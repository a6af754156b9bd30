"""Fuzzed flags of python -m drill_env.simulate (tests/cli_fuzz.py): acceptance or one error line with exit 2,
never a traceback; the simulation is stubbed out (milliseconds per example)."""

from __future__ import annotations

from cli_fuzz import fuzz, reached


def test_fuzz_simulate(tmp_path, monkeypatch):
    import drill_env.simulate_cli as cli

    monkeypatch.setattr(cli._sim, "simulate", reached)
    r = fuzz(cli.main, cli.build_parser(), ["--t-end", "1"], tmp_path)
    assert r.examples >= 100 and r.refused and r.accepted
