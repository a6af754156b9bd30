"""train.py --optimize (issue 17 item 2): an Optuna study of 2 trials on a tiny budget, confirmation, best.yml,
and resuming the study from its sqlite file."""

from __future__ import annotations

import pytest
import yaml

import train
from agents.config import load_hyperparams
from agents.sb3.optimize import SEARCH_SPACE, apply


def _args(run, n):
    return ["--algo", "ppo", "--run-dir", str(run), "--optimize", str(n), "--optimize-timesteps", "128",
            "--confirm-top", "1", "--confirm-timesteps", "192", "--n-envs", "2",
            "--env-kwargs", "control_dt=0.1", "t_end=2", "--eval-env-kwargs", "t_end=2", "--eval-freq", "64",
            "-params", "n_steps=32", "batch_size=32", "n_epochs=1", "--no-progress"]


@pytest.mark.slow
def test_optimize_two_trials_confirms_writes_best_yaml_and_resumes(tmp_path, monkeypatch):
    import agents.sb3.optimize as opt

    small = {k: v for k, v in SEARCH_SPACE.items() if k not in ("hyperparameters.n_steps", "n_envs")}
    monkeypatch.setattr(opt, "SEARCH_SPACE", small)  # a tiny budget needs tiny rollouts
    run = tmp_path / "study"
    assert train.main(_args(run, 2)) == 0
    import optuna

    study = optuna.load_study(study_name=opt.STUDY_NAME, storage=f"sqlite:///{run / opt.STUDY_DB}")
    assert len(study.trials) == 2
    best = yaml.safe_load((run / opt.BEST_YAML).read_text())
    section = best["DrillString-v0"]
    assert section["n_timesteps"] == 192
    assert {"learning_rate", "gamma", "policy_kwargs"} <= set(section["hyperparameters"])
    # best.yml is a hyperparameter YAML train.py reads
    assert load_hyperparams(run / opt.BEST_YAML, "DrillString-v0")["n_timesteps"] == 192
    assert (run / "confirm").is_dir() and (run / opt.CONFIRM_JSON).is_file()
    # the same command with 3 trials continues the study: one more trial, not three
    assert train.main(_args(run, 3)) == 0
    study = optuna.load_study(study_name=opt.STUDY_NAME, storage=f"sqlite:///{run / opt.STUDY_DB}")
    assert len(study.trials) == 3


def test_apply_puts_dotted_keys_into_the_config():
    base = {"n_envs": 8, "normalize": True, "hyperparameters": {"policy_kwargs": "dict(log_std_init=-2)",
                                                                "sde_sample_freq": 4}}
    cfg = apply(base, {"hyperparameters.gamma": 0.95, "policy_kwargs.net_arch": "linear_actor",
                       "normalize.norm_obs": False, "n_envs": 16, "hyperparameters.use_sde": False})
    assert cfg["hyperparameters"]["gamma"] == 0.95 and cfg["n_envs"] == 16
    assert cfg["hyperparameters"]["policy_kwargs"] == {"log_std_init": -2, "net_arch": {"pi": [], "vf": [64, 64]}}
    assert cfg["normalize"] == {"norm_obs": False, "norm_reward": True}
    assert "sde_sample_freq" not in cfg["hyperparameters"]
    assert base["n_envs"] == 8  # the base is left alone
