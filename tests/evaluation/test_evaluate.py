"""evaluate.py: baselines against drill_env.simulate, outputs, same scenarios for every policy, bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import evaluation.cli as evaluate
from drill_env.metrics import METRIC_NAMES
from drill_env.params import BitRockLaw, Controller, Scenario
from drill_env.simulate import simulate

ROOT = Path(__file__).resolve().parents[2]


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_baselines_match_continuous_simulation_and_outputs(tmp_path):
    """pi / dynwob through evaluate.py give the continuous-PI J of drill_env.simulate (100 s, 120 kN) on the
    env's bit-rock law (eq. 6 of the instantaneous WOB, for every policy), which the report names."""
    out = tmp_path / "ev"
    assert evaluate.main(["--policy", "pi", "dynwob", "fig6", "--wob-kn", "120", "--out", str(out)]) == 0
    rows = read_rows(out / "results.csv")
    assert list(rows[0])[: 4 + len(METRIC_NAMES)] == ["policy", "wob_kn", "rpm", "episode", *METRIC_NAMES]
    by = {r["policy"]: r for r in rows}
    for pol, kp, ki, kw in (("pi", 675, 175, 0.0), ("dynwob", 675, 175, 1.4), ("fig6", 200, 100, 0.0)):
        law = BitRockLaw(source="eq6")
        ref = simulate(Scenario(wob_kn=120), Controller(kp=kp, ki=ki, kw_kns=kw), law=law).metrics()
        assert float(by[pol]["J"]) == pytest.approx(float(ref["J"][0]), abs=0.003), pol
        assert float(by[pol]["mean_wob_kn"]) == pytest.approx(float(ref["mean_wob_kn"][0]), abs=0.5)
    # a constant-WOB PI holds the WOB; the dynamic WOB moves it
    assert float(by["pi"]["mean_wob_kn"]) == pytest.approx(120.0, abs=1e-6)
    table = (out / "table.md").read_text()
    assert table.count("\n") == 5 and "| pi | 120 | 100 |" in table
    report = (out / "report.md").read_text()
    for link in ("results.csv", "bit_rpm.png", "J_bar.png"):
        assert f"({link})" in report and (out / link).is_file()
    assert "eq. (6)" in report
    assert (out / "bit_rpm.png").stat().st_size > 10_000


def test_same_scenarios_and_seeds_for_every_policy(tmp_path):
    """With randomization, every policy meets the same drawn scenarios; episodes differ from each other."""
    out = tmp_path / "ev"
    assert (
        evaluate.main(
            [
                "--policy",
                "pi",
                "dynwob",
                "--wob-kn",
                "120",
                "--t-end",
                "3",
                "--episodes",
                "3",
                "--randomize",
                "--no-plots",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = read_rows(out / "results.csv")
    assert len(rows) == 6
    cols = ("scale_a1", "scale_a2", "scale_beta", "seed")
    pi = [tuple(r[c] for c in cols) for r in rows if r["policy"] == "pi"]
    dyn = [tuple(r[c] for c in cols) for r in rows if r["policy"] == "dynwob"]
    assert pi == dyn
    assert len(set(pi)) == 3
    assert all(0.9 <= float(r[c]) <= 1.1 for r in rows for c in cols[:3])  # the default friction_scale 0.1


def test_baseline_without_paper_gains_is_one_error_line(tmp_path, capsys):
    assert evaluate.main(["--policy", "pi", "--wob-kn", "90", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "90" in err[0]


def test_abbreviated_flag_is_one_error_line(tmp_path, capsys):
    """``--t-e`` is not taken for ``--t-end``: one error line from the parser, before any work."""
    with pytest.raises(SystemExit) as exc:
        evaluate.main(["--policy", "pi", "--wob-kn", "90", "--t-e", "1", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("evaluate.py: error:") and "--t-e" in err[0], err
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def bad_models(tmp_path_factory):
    """A corrupt zip, a model for another action space, a model for the full observation."""
    import gymnasium as gym
    from stable_baselines3 import SAC

    import drill_env  # noqa: F401

    d = tmp_path_factory.mktemp("models")
    (d / "corrupt.zip").write_bytes(b"PK\x03\x04 this is not a model")
    (d / "text.zip").write_text("hello")
    SAC("MlpPolicy", "Pendulum-v1", learning_starts=0, buffer_size=10, policy_kwargs={"net_arch": [4]}).save(
        d / "pendulum.zip"
    )
    env = gym.make("DrillString-v0", obs_mode="full")
    SAC("MlpPolicy", env, buffer_size=10, policy_kwargs={"net_arch": [4]}).save(d / "full_obs.zip")
    return d


@pytest.mark.parametrize(
    "name, needle",
    [
        ("missing.zip", "missing.zip"),
        ("corrupt.zip", "corrupt.zip"),
        ("text.zip", "text.zip"),
        ("pendulum.zip", "action space"),
        ("full_obs.zip", "observation space"),
    ],
)
def test_unusable_model_is_one_error_line(bad_models, name, needle, tmp_path, capsys):
    code = evaluate.main(
        [
            "--policy",
            "pi",
            str(bad_models / name),
            "--wob-kn",
            "120",
            "--t-end",
            "1",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert not (tmp_path / "o" / "results.csv").exists()  # nothing ran


def test_full_obs_model_runs_with_its_obs_mode(bad_models, tmp_path):
    """The same full-observation model works when its config says obs_mode=full."""
    d = tmp_path / "full_run"
    d.mkdir()
    (d / "model.zip").write_bytes((bad_models / "full_obs.zip").read_bytes())
    (d / "config.yml").write_text(json.dumps({"algo": "sac", "env_kwargs": {"obs_mode": "full", "t_end": 7}}))
    out = tmp_path / "o"
    assert (
        evaluate.main(
            ["--policy", str(d), "--wob-kn", "120", "--t-end", "0.5", "--no-plots", "--out", str(out)]
        )
        == 0
    )
    rows = read_rows(out / "results.csv")
    assert len(rows) == 1 and np.isfinite(float(rows[0]["J"]))


def test_cli_bad_policy_no_traceback(tmp_path):
    p = subprocess.run(
        [sys.executable, "evaluate.py", "--policy", str(tmp_path / "nope")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


@pytest.mark.parametrize("name, env_id", [("sac", "DrillString-v0"), ("sac_rig", "DrillStringRig-v0")])
def test_shipped_sac_reproduces_its_selection_J_and_beats_half_the_figure6_pi(name, env_id, tmp_path):
    """The shipped agent (agents/pretrained/sac), at 120 and 160 kN / 100 rpm through evaluate.py, scores the J
    its training run recorded when it kept this model (best.json; the run evaluated on the native vector env,
    so torch's batched forward pass may differ in the last bits), and at most half the Figure 6 PI's J."""
    import json

    shipped = ROOT / "agents" / "pretrained" / name
    if not (shipped / "model.zip").is_file():
        pytest.skip("no shipped model")
    best = json.loads((shipped / "best.json").read_text())
    out = tmp_path / "ev"
    assert evaluate.main(["--env", env_id, "--policy", "fig6", str(shipped), "--wob-kn", "120", "160",
                          "--no-plots", "--out", str(out)]) == 0
    rows = read_rows(out / "results.csv")
    for wob in (120.0, 160.0):
        by = {r["policy"]: r for r in rows if float(r["wob_kn"]) == wob}
        assert float(by[name]["J"]) == pytest.approx(best[f"J_{wob:g}kN"], abs=1e-6)
        assert float(by[name]["J"]) <= 0.5 * float(by["fig6"]["J"])
        assert float(by[name]["control_dt"]) == pytest.approx(0.1)  # its training tick, from its config.yml
