"""The shipped PPO (issue 17; seed 2 of the searched config): it loads, acts through the one episode loop, and
reproduces its README's J at 120 kN -- below the paper's PI there, at an ROP ratio not below the PI's."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_shipped_ppo_reproduces_its_readme_j_below_the_papers_pi():
    from agents.envs import make_env
    from agents.loading import load_agent
    from baselines.registry import make_baseline
    from drill_env.rollout import episode_metrics, run_episode

    agent = load_agent(ROOT / "agents" / "pretrained" / "ppo")
    assert agent.env_kwargs["action_mode"] == "centred_torque" and "initial_mix" not in agent.env_kwargs
    env = make_env({**agent.env_kwargs, "wob_kn": 120.0})
    j = episode_metrics(run_episode(env, agent, seed=0))["J"]
    assert j == pytest.approx(0.05657, abs=5e-5)  # README: 5.66 %
    pi_env = make_env({"control_dt": 0.1, "torque_max_knm": 16.0, "wob_kn": 120.0})
    assert j < episode_metrics(run_episode(pi_env, make_baseline("pi", pi_env), seed=0))["J"]
