"""train.py: smoke training of SAC and PPO, run folders, SIGINT checkpoints, resume, bad input."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents import cli as train
from agents.config import parse_kv
from agents.loading import load_agent, quiet_load
from agents.rundir import latest_checkpoint
from drill_env.cli import CLIError

ROOT = Path(__file__).resolve().parents[2]

#: A 2 s episode at a 0.1 s tick (20 ticks) and tiny networks: seconds, not minutes.
TINY_ENV = ["control_dt=0.1", "t_end=2"]
TINY = {
    "sac": ["learning_starts=50", "batch_size=16", "buffer_size=1000", "policy_kwargs={net_arch: [8]}"],
    "ppo": ["n_steps=32", "batch_size=32", "n_epochs=1", "policy_kwargs={net_arch: [8]}"],
    "rppo": ["n_steps=32", "batch_size=32", "n_epochs=1", "policy_kwargs={net_arch: [8], lstm_hidden_size: 8}"],
    "tqc": ["learning_starts=50", "batch_size=16", "buffer_size=1000", "policy_kwargs={net_arch: [8], n_critics: 2}"],
}


def tiny_args(algo: str, run_dir: Path, timesteps: int = 200, extra_env=()) -> list[str]:
    return [
        "--algo",
        algo,
        "--run-dir",
        str(run_dir),
        "--timesteps",
        str(timesteps),
        "--n-envs",
        "2",
        "--env-kwargs",
        *TINY_ENV,
        *extra_env,
        "--params",
        *TINY[algo],
        "--eval-env-kwargs",
        "t_end=2",
        "--eval-freq",
        "60",
        "--checkpoint-freq",
        "100",
        "--no-progress",
    ]


@pytest.mark.parametrize("algo", ["sac", "ppo", "rppo", "tqc"])
def test_smoke_train_save_reload_evaluate(algo, tmp_path):
    import evaluation.cli as evaluate

    run = tmp_path / algo
    assert train.main(tiny_args(algo, run)) == 0
    for name in (
        "model.zip",
        "vecnormalize.pkl",
        "best_model.zip",
        "best_vecnormalize.pkl",
        "config.yml",
        "command.txt",
        "best.json",
    ):
        assert (run / name).is_file(), name
    cfg = yaml.safe_load((run / "config.yml").read_text())
    assert cfg["algo"] == algo
    assert cfg["env_kwargs"]["control_dt"] == 0.1 and cfg["env_kwargs"]["t_end"] == 2  # CLI over YAML
    assert cfg["hyperparameters"]["policy_kwargs"]["net_arch"] == [8]
    assert "train.py" in (run / "command.txt").read_text()
    assert list((run / "tb").iterdir()), "no TensorBoard log"
    ck = latest_checkpoint(run / "checkpoints")
    assert ck is not None and ck.steps >= 200 and ck.vecnormalize is not None
    assert (ck.replay_buffer is not None) == (algo in ("sac", "tqc"))

    agent = load_agent(run)
    assert agent.env_kwargs["control_dt"] == 0.1
    assert not {"t_end", "randomize", "wob_kn"} & set(agent.env_kwargs)  # the scenario is the evaluation's
    norm = cfg.get("normalize")  # ppo.yml normalizes the rewards only (issue 17): no observation statistics
    assert (agent.obs_rms is not None) == bool(norm and (not isinstance(norm, dict) or norm.get("norm_obs", True)))
    out = tmp_path / "eval"
    assert (
        evaluate.main(
            ["--policy", str(run), "pi", "--wob-kn", "120", "--t-end", "2", "--no-plots", "--out", str(out)]
        )
        == 0
    )
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0].startswith("policy,wob_kn,rpm,episode,J,stick_fraction,")
    assert len(rows) == 3
    model_row = dict(zip(rows[0].split(","), rows[1].split(","), strict=True))
    assert model_row["policy"] == algo
    # the row's J is eq. (5) of the agent's own episode: replay it here and recompute J from the env's
    # reward terms (reward_deviation = -|w_b - w_ref| / w_ref at the end of each tick; trapezoidal J adds
    # (e_0 - e_N) / (2N) to their mean, see the env docstring)
    from drill_env.env import DrillStringEnv

    env = DrillStringEnv(**{**agent.env_kwargs, "wob_kn": 120.0, "t_end": 2.0})
    obs, info = env.reset(seed=int(model_row["seed"]))
    e0 = abs(info["omega_bit"] - env.omega_ref) / env.omega_ref
    r_dev, truncated, state, start = [], False, None, np.ones(1, dtype=bool)
    while not truncated:  # the recurrent agent's LSTM state and episode starts carried as evaluate.py does
        action, state = agent.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated
        r_dev.append(info["reward_deviation"])
    n = len(r_dev)
    assert n == 20
    j_model = float(model_row["J"])
    assert j_model == pytest.approx(-np.mean(r_dev) + (e0 + r_dev[-1]) / (2 * n), rel=1e-9)
    assert float(model_row["control_dt"]) == pytest.approx(0.1)


def test_parse_kv_types():
    kv = parse_kv(["a=1", "b=0.1", "c=true", "d=surface", "e=[1, 2]", "f={x: 1}", "g=1e-3"])
    assert kv == {"a": 1, "b": 0.1, "c": True, "d": "surface", "e": [1, 2], "f": {"x": 1}, "g": 0.001}
    with pytest.raises(CLIError):
        parse_kv(["novalue"])


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_unknown_algo_cli():
    p = subprocess.run(
        [sys.executable, "train.py", "--algo", "dqn"], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 2
    assert "dqn" in _one_error_line(p.stderr)


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--env-kwargs", "bogus=1"], "bogus"),
        (["--env-kwargs", "control_dt=-1"], "control_dt"),
        (["--env-kwargs", "obs_mode=downhole"], "obs_mode"),
        (["--hyperparams", "/nonexistent.yml"], "nonexistent"),
        (["--params", "not_a_param=3"], "not_a_param"),
    ],
)
def test_bad_input_one_line(extra, needle, tmp_path, capsys):
    args = ["--algo", "sac", "--run-dir", str(tmp_path / "r"), "--timesteps", "10", "--no-progress", *extra]
    assert train.main(args) == 2
    assert needle in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "r").exists()  # no half-made run folder


@pytest.mark.parametrize(
    "script, shown",
    [("train", ["(default: DrillString-v0)", "(default: cpu)"]), ("evaluate", ["(default: 100.0)", "(default: cpu)"])],
)
def test_help_shows_real_defaults_only(script, shown, capsys):
    """train.py and evaluate.py --help: the defaults that mean something, never an empty one."""
    import importlib

    with pytest.raises(SystemExit) as exc:
        importlib.import_module(script).main(["--help"])
    assert exc.value.code == 0
    out = " ".join(capsys.readouterr().out.split())  # undo argparse's line wrapping
    for text in shown:
        assert text in out
    for empty in ("(default: None)", "(default: False)", "(default: [])"):
        assert empty not in out


def test_abbreviated_flag_is_one_error_line(tmp_path, capsys):
    """``--time`` is not taken for ``--timesteps``: one error line from the parser, before any work."""
    args = ["--algo", "sac", "--run-dir", str(tmp_path / "r"), "--time", "10", "--hyperparams", "/nonexistent.yml"]
    with pytest.raises(SystemExit) as exc:
        train.main(args)
    assert exc.value.code == 2
    line = _one_error_line(capsys.readouterr().err)
    assert line.startswith("train.py: error:") and "--time" in line
    assert not (tmp_path / "r").exists()


def test_resume_needs_a_checkpoint(tmp_path, capsys):
    assert train.main(["--resume", str(tmp_path / "missing")]) == 2
    assert "missing" in _one_error_line(capsys.readouterr().err)


def test_sigint_leaves_loadable_checkpoint_and_resume_continues(tmp_path):
    """Ctrl-C a real train.py process: exit 130, checkpoint with replay buffer loads; --resume goes on."""
    from stable_baselines3 import SAC

    run = tmp_path / "sac"
    args = tiny_args("sac", run, timesteps=1_000_000)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "train.py", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # not inherited as ignored from CI
    )
    try:
        deadline = time.time() + 60
        for line in proc.stdout:
            if line.startswith("[eval]") or time.time() > deadline:  # learning (and logging) is under way
                break
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    ck = latest_checkpoint(run / "checkpoints")
    assert ck is not None and ck.replay_buffer is not None and ck.vecnormalize is not None
    model = quiet_load(SAC, ck.model, device="cpu")
    model.load_replay_buffer(ck.replay_buffer)
    assert model.replay_buffer.size() > 0
    assert model.num_timesteps == ck.steps
    obs = np.zeros(model.observation_space.shape, dtype=np.float32)
    assert model.action_space.contains(model.predict(obs, deterministic=True)[0])

    # resume: same TensorBoard run folder, the step count continues from the checkpoint
    tb_before = sorted(p.name for p in (run / "tb").iterdir())
    assert train.main(["--resume", str(run), "--timesteps", str(ck.steps + 60), "--no-progress"]) == 0
    assert sorted(p.name for p in (run / "tb").iterdir()) == tb_before
    final = quiet_load(SAC, run / "model.zip", device="cpu")
    assert final.num_timesteps >= ck.steps + 60
    assert len((run / "command.txt").read_text().splitlines()) == 2
