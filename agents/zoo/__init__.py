"""This project's hyperparameters in rl-baselines3-zoo's format, for ``python -m rl_zoo3.train -conf``::

    python -m rl_zoo3.train --algo ppo --env DrillString-v0 --gym-packages drill_env -conf agents.zoo.ppo
    python -m rl_zoo3.train --algo sac --env DrillString-v0 --gym-packages drill_env -conf agents.zoo.sac -n 2000

rl-zoo reads ``hyperparams`` from the module named by ``-conf``: here, the section of
``agents/hyperparams/<algo>.yml`` keyed by env id, flattened as zoo expects (the algorithm's
hyperparameters beside ``n_timesteps``, ``policy``, ``n_envs``, ``normalize`` and ``env_kwargs``). What only
``train.py`` does is left out: the paper-scenario evaluation (``eval_freq``, ``eval_wob_kn``), the
checkpoint period, the vectorization, the observation history (``obs_history``, :mod:`agents.sb3.obs_history`;
zoo's own ``frame_stack`` stacks consecutive frames, not lags of 0.5-2 s) and SAC's PI warm-up (``warmup``;
under zoo, SAC warms up with uniform random actions, which agents/sb3/warmup.py explains is much worse here).
Without ``-conf``, zoo falls back to its ``default`` section, which trains too.
"""

from __future__ import annotations

from typing import Any

#: Keys of our YAML sections that rl-zoo does not know (train.py's own).
TRAIN_PY_ONLY = ("eval_env_kwargs", "eval_freq", "eval_wob_kn", "eval_episodes", "selection", "n_eval_envs",
                 "checkpoint_freq", "warmup", "vec_env", "obs_history")


def zoo_hyperparams(algo: str) -> dict[str, dict[str, Any]]:
    """``{env_id: flat zoo section}`` for every env id of ``agents/hyperparams/<algo>.yml``."""
    import yaml

    from agents.config import default_hyperparams_path, load_hyperparams

    path = default_hyperparams_path(algo)
    out = {}
    for env_id in yaml.safe_load(path.read_text()) or {}:
        section = load_hyperparams(path, env_id)
        flat = {k: v for k, v in section.items() if k not in (*TRAIN_PY_ONLY, "hyperparameters")}
        flat.update(section.get("hyperparameters") or {})
        out[env_id] = flat
    return out
