"""What a run config means to stable-baselines3: the algorithm class, its keyword arguments (rl-zoo's
``policy_kwargs`` strings and ``lin_<x>`` schedules), the VecNormalize kwargs, and the hyperparameter values
checked before anything is built (SB3 checks few of them, some only mid-training)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.config import _is_int
from drill_env.cli import CLIError

# --------------------------------------------------------------------------------------------------
# what a config means to SB3


def algo_class(algo: str):
    """The SB3 class of ``algo`` (one of :data:`ALGOS`)."""
    from stable_baselines3 import PPO, SAC

    if algo in ("rppo", "tqc"):
        from sb3_contrib import TQC, RecurrentPPO

        return {"rppo": RecurrentPPO, "tqc": TQC}[algo]
    return {"sac": SAC, "ppo": PPO}[algo]


#: Hyperparameters that may be rl-zoo schedules: ``lin_<x>`` decays linearly from x to 0 over the run.
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")


def _dict_expr(text: str, what: str) -> dict:
    try:
        value = eval(text, {"__builtins__": {}}, {"dict": dict, "True": True, "False": False, "None": None})  # noqa: S307
    except Exception:  # noqa: BLE001
        raise CLIError(f"{what} = {text!r} is not a dict expression") from None
    if not isinstance(value, dict):
        raise CLIError(f"{what} = {text!r} is not a dict expression")
    return value


def schedule(value: Any, key: str) -> Any:
    """A constant, or rl-zoo's ``lin_<x>`` as SB3's ``LinearSchedule(x -> 0)`` (a picklable class)."""
    if isinstance(value, str) and value.startswith("lin_"):
        from stable_baselines3.common.utils import LinearSchedule

        try:
            start = float(value[4:])
        except ValueError:
            raise CLIError(f"{key} = {value!r}: expected lin_<number>, e.g. lin_3e-4") from None
        if not (math.isfinite(start) and start > 0):
            raise CLIError(f"{key} = {value!r} is out of range; allowed: lin_<x> with x > 0")
        return LinearSchedule(start, 0.0, 1.0)
    return value


def algo_kwargs(hyperparameters: dict[str, Any]) -> dict[str, Any]:
    """The config's ``hyperparameters`` as keyword arguments of the SB3 algorithm: a copy, with rl-zoo's
    ``policy_kwargs`` string (``"dict(net_arch=[64, 64])"``) evaluated and ``lin_<x>`` schedules built."""
    hp = dict(hyperparameters)
    pk = hp.get("policy_kwargs")
    if isinstance(pk, str):
        hp["policy_kwargs"] = _dict_expr(pk, "policy_kwargs")
    for key in SCHEDULE_KEYS:
        if key in hp:
            hp[key] = schedule(hp[key], key)
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    return hp


def normalize_kwargs(normalize: Any, gamma: float | None) -> dict[str, Any] | None:
    """VecNormalize kwargs from the config's ``normalize`` (false / true / mapping / rl-zoo's
    ``"dict(norm_obs=True, ...)"`` string), or None."""
    if isinstance(normalize, str):
        normalize = _dict_expr(normalize, "normalize")
    if not normalize:
        return None
    kw: dict[str, Any] = {"norm_obs": True, "norm_reward": True}
    if isinstance(normalize, dict):
        kw.update(normalize)
    if gamma is not None:
        kw.setdefault("gamma", gamma)
    return kw


# --------------------------------------------------------------------------------------------------
# hyperparameter values, checked before anything is built (SB3 checks few of them, some only mid-training)


def _num(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def _interval(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False):
    def ok(v):
        return _num(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)

    lb, rb = "(" if lo_open else "[", ")" if hi_open else "]"
    return ok, f"{lb}{lo:g}, {hi:g}{rb}"


def _int_at_least(n: int):
    return (lambda v: _is_int(v) and v >= n), f"integer >= {n}"


def _positive_or_schedule(v: Any) -> bool:
    return callable(v) or (_num(v) and v > 0) or (isinstance(v, str) and v.startswith("lin_"))


def _ent_coef(v: Any) -> bool:
    if isinstance(v, str):
        if v == "auto":
            return True
        if v.startswith("auto_"):
            try:
                return float(v[5:]) > 0
            except ValueError:
                return False
        return False
    return _num(v) and v >= 0


def _train_freq(v: Any) -> bool:
    if _is_int(v):
        return v >= 1
    if isinstance(v, (list, tuple)) and len(v) == 2:
        return _is_int(v[0]) and v[0] >= 1 and v[1] in ("step", "episode")
    return False


_COMMON_CHECKS: dict[str, tuple[Any, str]] = {
    "learning_rate": (_positive_or_schedule, "number > 0 or lin_<x>"),
    "gamma": _interval(0.0, 1.0, lo_open=True),
    "batch_size": _int_at_least(1),
    "sde_sample_freq": ((lambda v: _is_int(v) and (v == -1 or v >= 1)), "integer >= 1, or -1"),
    "use_sde": ((lambda v: isinstance(v, bool)), "true or false"),
    "policy_kwargs": ((lambda v: isinstance(v, dict)), "a mapping, e.g. {net_arch: [64, 64]}"),
}
HYPERPARAMETER_CHECKS: dict[str, dict[str, tuple[Any, str]]] = {
    "sac": {
        **_COMMON_CHECKS,
        "buffer_size": _int_at_least(1),
        "learning_starts": _int_at_least(0),
        "tau": _interval(0.0, 1.0, lo_open=True),
        "train_freq": (_train_freq, "integer >= 1 or [n, step|episode]"),
        "gradient_steps": ((lambda v: _is_int(v) and (v >= 1 or v == -1)), "integer >= 1, or -1"),
        "ent_coef": (_ent_coef, "number >= 0, 'auto' or 'auto_<x>' with x > 0"),
        "target_update_interval": _int_at_least(1),
        "n_steps": _int_at_least(1),
    },
    "ppo": {
        **_COMMON_CHECKS,
        "batch_size": _int_at_least(2),  # advantages are normalized per minibatch
        "n_steps": _int_at_least(1),
        "n_epochs": _int_at_least(1),
        "gae_lambda": _interval(0.0, 1.0),
        "clip_range": (_positive_or_schedule, "number > 0 or lin_<x>"),
        "clip_range_vf": ((lambda v: v is None or _positive_or_schedule(v)), "null, a number > 0 or lin_<x>"),
        "ent_coef": ((lambda v: _num(v) and v >= 0), "number >= 0"),
        "vf_coef": ((lambda v: _num(v) and v >= 0), "number >= 0"),
        "max_grad_norm": ((lambda v: _num(v) and v > 0), "number > 0"),
        "target_kl": ((lambda v: v is None or (_num(v) and v > 0)), "null or a number > 0"),
        "normalize_advantage": ((lambda v: isinstance(v, bool)), "true or false"),
    },
}
HYPERPARAMETER_CHECKS["rppo"] = HYPERPARAMETER_CHECKS["ppo"]
HYPERPARAMETER_CHECKS["tqc"] = {
    **HYPERPARAMETER_CHECKS["sac"],
    "top_quantiles_to_drop_per_net": _int_at_least(0),
}


def check_hyperparameters(algo: str, hp: dict[str, Any], n_envs: int) -> None:
    """CLIError naming a hyperparameter whose value SB3 would take and then fail on (mid-training, or with
    a traceback): ``batch_size=-1``, ``n_epochs=0``, ``gamma=1.5``, ... ``hp`` are the SB3 kwargs of
    :func:`algo_kwargs` (policy_kwargs evaluated)."""
    checks = HYPERPARAMETER_CHECKS.get(algo, {})
    for key, value in hp.items():
        if key in checks:
            ok, allowed = checks[key]
            if not ok(value):
                raise CLIError(f"hyperparameter {key} = {value!r} is out of range for {algo}; allowed: {allowed}")
    if algo in ("ppo", "rppo"):
        rollout = int(hp.get("n_steps", 2048)) * n_envs
        if rollout < 2:
            raise CLIError(f"hyperparameters for ppo: n_steps x n_envs = {rollout}; allowed: >= 2 (a rollout "
                           f"needs two samples to normalize advantages)")
    if algo in ("sac", "tqc"):
        buf = int(hp.get("buffer_size", 1_000_000))
        if buf < n_envs:
            raise CLIError(f"hyperparameter buffer_size = {buf} is out of range for sac with {n_envs} envs; "
                           f"allowed: >= n_envs")
