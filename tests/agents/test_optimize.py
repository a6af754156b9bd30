"""train.py --optimize (issue 17 item 2): an Optuna study of 2 trials on a tiny budget, confirmation, best.yml,
and resuming the study from its sqlite file."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

import train
from agents.config import load_hyperparams
from agents.sb3.optimize import SEARCH_SPACE, apply
from tests.conftest import run_main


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


def test_base_values_are_the_configs_own_point_of_the_space():
    from agents.config import load_hyperparams
    from agents.sb3.optimize import base_values

    base = load_hyperparams(Path(train.__file__).parent / "agents" / "hyperparams" / "ppo.yml", "DrillString-v0")
    values = base_values(base)
    assert set(values) == set(SEARCH_SPACE)  # the shipped config is a point of the space (trial 7 of the study)
    cfg = apply(base, values)  # and putting its own values back changes nothing
    assert {k: v for k, v in cfg["hyperparameters"].items() if k != "policy_kwargs"} == {
        k: v for k, v in base["hyperparameters"].items() if k != "policy_kwargs"}
    assert cfg["hyperparameters"]["policy_kwargs"] == {"log_std_init": pytest.approx(-1.288393315214778),
                                                       "net_arch": {"pi": [], "vf": [64, 64]}}
    hand = {"hyperparameters": {"learning_rate": 3e-4, "ent_coef": 0.0, "policy_kwargs": "dict(net_arch=[64, 64])"}}
    assert base_values(hand) == {"hyperparameters.learning_rate": 3e-4, "policy_kwargs.net_arch": "64x64"}
    assert base_values({"hyperparameters": {"gamma": 0.5, "learning_rate": 3e-4}}) == {
        "hyperparameters.learning_rate": 3e-4}  # outside the choices: left out
    # equal-ROP (issue 17): the WOB penalty of sac_split, fixed in the base config, not searched
    assert base["env_kwargs"]["wob_penalty"] == 1.0 and base["checkpoint_freq"] <= 50_000


def test_a_trials_value_is_the_worst_of_its_seeds_and_trial_0_is_the_base(tmp_path, monkeypatch):
    import optuna

    import agents.sb3.optimize as opt

    calls = []

    def fake(cfg, root, watcher=None):
        calls.append((int(cfg["seed"]), root.name, int(cfg["n_timesteps"])))
        return 0.1 * (1 + int(cfg["seed"]))  # seed 1 is the bad one

    monkeypatch.setattr(opt, "train_config", fake)
    run = tmp_path / "study"
    assert train.main(["--algo", "ppo", "--run-dir", str(run), "--optimize", "2", "--optimize-timesteps", "1000",
                       "--optimize-seeds", "2", "--confirm-top", "1", "--confirm-timesteps", "3000",
                       "--seed", "0", "--no-progress"]) == 0
    assert calls[:4] == [(0, "trial_0_seed0", 1000), (1, "trial_0_seed1", 1000), (0, "trial_1_seed0", 1000),
                         (1, "trial_1_seed1", 1000)]
    assert calls[4] == (0, calls[4][1], 3000)  # the confirmation: the full horizon, the base seed
    study = optuna.load_study(study_name=opt.STUDY_NAME, storage=f"sqlite:///{run / opt.STUDY_DB}")
    assert [t.value for t in study.trials] == [pytest.approx(0.2)] * 2  # the worst seed, not the mean / best
    ref = opt.base_values(yaml.safe_load((run / opt.BASE_CONFIG).read_text()))
    assert ref and {k: study.trials[0].params[k] for k in ref} == ref


@pytest.mark.parametrize("k", ["0", "-1"])
def test_optimize_seeds_below_one_is_refused_before_the_study_exists(tmp_path, k):
    run = tmp_path / "study"
    p = run_main(train.main, "--algo", "ppo", "--run-dir", run, "--optimize", "2", "--optimize-seeds", k,
                 "--no-progress")
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [
        f"train.py: error: --optimize-seeds = {k} is out of range; allowed: integer >= 1"], p.stderr
    assert not run.exists()  # no study, no base config
