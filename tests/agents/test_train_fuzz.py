"""Fuzzed flags of train.py (tests/cli_fuzz.py): acceptance or one error line with exit 2, never a traceback;
the trainers are stubbed out (milliseconds per example)."""

from __future__ import annotations

from cli_fuzz import fuzz, reached


def test_fuzz_train(tmp_path, monkeypatch):
    import agents.cli as cli
    import agents.direct.cli
    import agents.sb3.trainer

    monkeypatch.setattr(agents.direct.cli, "train", reached)
    monkeypatch.setattr(agents.sb3.trainer, "train", reached)
    r = fuzz(cli.main, cli.build_parser()[0], ["--algo", "cmaes", "--run-dir", str(tmp_path / "r")], tmp_path)
    assert r.examples >= 100 and r.refused and r.accepted
