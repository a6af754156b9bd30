"""The envs of the learners and of the evaluation: env kwargs checked against the env's constructor, single
envs through ``gymnasium.make``, the interface kwargs an agent keeps (the SB3 training VecEnv and the
paper-scenario evaluation env are :mod:`agents.sb3.envs`).
"""

from __future__ import annotations

import inspect
from typing import Any

from drill_env import ENV_ID
from drill_env.cli import CLIError

#: Env kwargs that define the *scenario* (set by the evaluation) rather than the agent's interface.
SCENARIO_KWARGS = ("wob_kn", "rpm", "initial_rpm", "t_end", "randomize", "initial_mix", "render_mode")
#: Env kwargs of the training distribution only: the evaluation env drops them (the paper's start, no draws).
TRAINING_ONLY_KWARGS = ("randomize", "initial_mix")
#: Keys of the evaluation env that the paper scenario fixes (section 4.1), whatever the training env used.
PAPER_SCENARIO = {"wob_kn": 120.0, "rpm": 100.0, "initial_rpm": 70.0, "t_end": 100.0}


def env_entry_point(env_id: str = ENV_ID):
    """The callable registered for ``env_id``; CLIError for an unknown id."""
    import gymnasium as gym

    try:
        spec = gym.spec(env_id)
    except gym.error.Error as exc:
        raise CLIError(f"unknown env id {env_id!r} ({exc})") from None
    ep = spec.entry_point
    if isinstance(ep, str):
        from gymnasium.envs.registration import load_env_creator

        ep = load_env_creator(ep)
    return ep


def check_env_kwargs(env_kwargs: dict[str, Any], env_id: str = ENV_ID) -> None:
    """Raise CLIError naming an env kwarg the env's constructor does not take."""
    ep = env_entry_point(env_id)
    try:
        params = inspect.signature(ep).parameters
    except (TypeError, ValueError):
        return
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    allowed = [n for n, p in params.items() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and n != "self"]
    for key in env_kwargs:
        if key not in allowed:
            raise CLIError(f"unknown env kwarg {key!r}; allowed: {', '.join(allowed)}")


def make_kwargs(env_kwargs: dict[str, Any], env_id: str = ENV_ID) -> dict[str, Any]:
    """Keyword arguments of ``gymnasium.make``: the env kwargs, and for DrillString-v0 a ``max_episode_steps``
    equal to the episode's ticks (the registered TimeLimit is for the default 100 s at 10 ms)."""
    kw = dict(env_kwargs)
    if env_id == ENV_ID:
        t_end = float(kw.get("t_end", 100.0))
        dt = float(kw.get("control_dt", 0.01))
        if dt > 0:
            kw["max_episode_steps"] = max(1, round(t_end / dt))
    return kw


def make_env(env_kwargs: dict[str, Any], env_id: str = ENV_ID):
    """``gymnasium.make(env_id, **env_kwargs)`` with bad kwargs turned into a CLIError."""
    import gymnasium as gym

    check_env_kwargs(env_kwargs, env_id)
    try:
        return gym.make(env_id, **make_kwargs(env_kwargs, env_id))
    except (ValueError, TypeError) as exc:
        raise CLIError(f"env kwargs {env_kwargs}: {exc}") from None


def agent_env_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs that define an agent's interface (control tick, observations, action scaling...)."""
    return {k: v for k, v in (env_kwargs or {}).items() if k not in SCENARIO_KWARGS}
