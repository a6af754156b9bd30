"""Model selection on the protocol's selection seeds (issue 16): an SB3 run with ``selection: train-grid``
evaluates on grid contexts drawn by ``randomize="train"`` from reset seeds in SELECTION_SEEDS, never a test
seed, and its best.json J is what those episodes give the saved best model."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import yaml

import drill_env  # noqa: F401
from agents import cli as train
from agents.sb3.envs import eval_env_kwargs, selection_env_kwargs, selection_seeds
from drill_env import protocol as P
from drill_env.cli import CLIError
from drill_env.rollout import episode_metrics, run_episode


def test_selection_env_kwargs_and_seeds():
    cfg = {"env_id": P.V0_ID, "env_kwargs": {"control_dt": 0.1, "randomize": "train"}, "selection": "train-grid",
           "eval_episodes": 5, "eval_env_kwargs": {"randomize": None}}
    ev = eval_env_kwargs(cfg)
    assert ev["randomize"] == "train" and ev["control_dt"] == 0.1 and ev["t_end"] == 100.0
    seeds = selection_seeds(cfg)
    assert seeds == list(range(P.SELECTION_SEEDS.start, P.SELECTION_SEEDS.start + 5))
    assert all(s in P.SELECTION_SEEDS and s not in P.TEST_SEEDS for s in seeds)
    # env-random: the training env's randomize, or the registered one (the rig's) when none is given
    rig = {"env_id": P.RIG_ID, "env_kwargs": {}, "selection": "env-random", "eval_env_kwargs": {"randomize": None}}
    assert "randomize" not in eval_env_kwargs(rig)
    box = {**rig, "env_kwargs": {"randomize": {"friction_scale": 0.1}}}
    assert eval_env_kwargs(box)["randomize"] == {"friction_scale": 0.1}
    assert selection_seeds({**cfg, "selection": None}) is None
    with pytest.raises(CLIError, match=r"^selection = 'test' is not allowed; allowed: train-grid, env-random"):
        selection_env_kwargs({**cfg, "selection": "test"})
    with pytest.raises(ValueError, match="unknown selection"):
        P.selection_cases("v0-test")


def _replay_best_on_selection_seeds(run, env_id: str, n: int, **env_kwargs) -> tuple[float, set[float]]:
    """(mean J, drawn WOB_refs kN) of the run's best model replayed one episode per selection seed (the first
    ``n``), 100 s, on ``env_id`` with its env kwargs and ``env_kwargs``: what the selection callback scored."""
    from agents.loading import load_agent

    agent = load_agent(run / "best_model.zip")
    env = gym.make(env_id, **{**agent.env_kwargs, **env_kwargs, "t_end": 100.0})
    js, wobs = [], set()
    for s in P.SELECTION_SEEDS.seeds(n):
        js.append(episode_metrics(run_episode(env, agent.policy, seed=s))["J"])
        wobs.add(float(env.unwrapped.scenario.wob_kn))
    return float(np.mean(js)), wobs


def test_train_selects_on_selection_seeds(tmp_path, capsys):
    run = tmp_path / "run"
    rc = train.main(["--algo", "sac", "--env-kwargs", "randomize=train", "t_end=2", "--params",
                     "selection:train-grid", "learning_starts:100", "--n-timesteps", "800", "--eval-freq", "400",
                     "--eval-episodes", "3", "--n-eval-envs", "1", "--run-dir", str(run)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "selection train-grid replaces eval_wob_kn" in out
    best = json.loads((run / "best.json").read_text())
    with np.load(run / "evaluations.npz") as ev:
        assert ev["ep_lengths"].shape == (2, 3)
    j, wobs = _replay_best_on_selection_seeds(run, P.V0_ID, 3, randomize="train")
    assert best["J"] == pytest.approx(j, rel=1e-12)
    assert wobs <= set(P.TRAINING_GRID.wob_kn)


@pytest.mark.parametrize("argv, line", [
    (["--algo", "sac", "--env-kwargs", "randomize=trian"],
     "randomize = 'trian' is not allowed; allowed: None, 'train'"),
    (["--algo", "sac", "--params", "selection:v0-test"],
     "selection = 'v0-test' is not allowed; allowed: train-grid, env-random"),
    (["--algo", "cmaes", "--params", "train_scenarios=tran"],
     "train_scenarios = 'tran' is not allowed; allowed: 'train'"),
])
def test_bad_train_split_input_is_one_error_line(tmp_path, capsys, argv, line):
    assert train.main([*argv, "--run-dir", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("train.py: error: ") and line in err[0], err
    assert not (tmp_path / "r").exists()


def test_rig_v1_section_selects_on_env_random_selection_seeds(tmp_path):
    """sac.yml [DrillStringRig-v1] (sac_rig_split's config): the best model is scored on the rig's own
    randomization at selection seeds (contexts differ per seed, inside the rig's ranges); timing.json records
    the process CPU time beside the wall time."""
    from drill_env import RIG_V1_ENV_ID
    from drill_env.presets import RIG_RANDOMIZE

    run = tmp_path / "run"
    rc = train.main(["--algo", "sac", "--env", RIG_V1_ENV_ID, "--env-kwargs", "t_end=2", "--params",
                     "learning_starts:100", "--n-timesteps", "800", "--eval-freq", "400", "--eval-episodes", "3",
                     "--n-eval-envs", "3", "--run-dir", str(run)])
    assert rc == 0
    cfg = yaml.safe_load((run / "config.yml").read_text())
    assert cfg["selection"] == "env-random" and cfg["env_kwargs"]["wob_penalty"] == 1.0
    best = json.loads((run / "best.json").read_text())
    j, wobs = _replay_best_on_selection_seeds(run, RIG_V1_ENV_ID, 3)
    # the callback ran them on the native vector env (float32 batched inference): equal to ~1e-7, not bitwise
    assert best["J"] == pytest.approx(j, rel=1e-6)
    lo, hi = RIG_RANDOMIZE["wob_kn"]
    assert len(wobs) == 3 and all(lo <= w <= hi for w in wobs)
    timing = json.loads((run / "timing.json").read_text())
    assert timing["env_steps"] == 800 and 0 < timing["cpu_s"] and 0 < timing["wall_s"]
