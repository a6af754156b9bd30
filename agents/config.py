"""Run configs: ``key=value`` values from the command line, the rl-zoo style hyperparameter YAML, a run's
``config.yml``, and what a config means to SB3 (the algorithm class, its keyword arguments, VecNormalize).

A hyperparameter YAML has one section per env id (``DrillString-v0:``) holding the keys of
:data:`CONFIG_KEYS`; ``train.py`` adds its command-line overrides and records the result as the run's
``config.yml``, which ``--resume`` and ``evaluate.py`` read back.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from drill_env import ENV_ID
from drill_env.cli import CLIError

ALGOS = ("sac", "ppo")
#: Keys a per-env-id section of a hyperparameter YAML may hold besides ``hyperparameters``.
CONFIG_KEYS = (
    "n_timesteps",
    "policy",
    "n_envs",
    "normalize",
    "env_kwargs",
    "eval_env_kwargs",
    "eval_freq",
    "eval_wob_kn",
    "eval_episodes",
    "n_eval_envs",
    "checkpoint_freq",
    "vec_env",
    "warmup",
    "obs_history",
    "hyperparameters",
)


# --------------------------------------------------------------------------------------------------
# command-line values


def parse_value(text: str) -> Any:
    """A command-line value, parsed as YAML: ``3``, ``0.1``, ``1e-3``, ``true``, ``[64, 64]``, ``{a: 1}``."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if isinstance(value, str):
        try:  # YAML 1.1 reads "1e-3" as a string
            return float(value)
        except ValueError:
            return value
    return value


def parse_kv(items: list[str] | None, what: str = "--env-kwargs") -> dict[str, Any]:
    """``["a=1", "b=true"]`` -> ``{"a": 1, "b": True}``; raises CLIError on an item without ``=`` or ``:``.

    rl-baselines3-zoo's ``key:value`` form is accepted too (``learning_rate:lin_1e-3``): an item is split at
    its first ``=`` or ``:``, whichever comes first.
    """
    out: dict[str, Any] = {}
    for item in items or []:
        cut = min((i for i in (item.find("="), item.find(":")) if i >= 0), default=-1)
        key, text = (item[:cut].strip(), item[cut + 1 :]) if cut >= 0 else ("", "")
        if not key:
            raise CLIError(f"{what}: {item!r} is not of the form key=value (or rl-zoo's key:value)")
        out[key] = parse_value(text)
    return out


def add_kv_option(parser, flag: str | tuple[str, ...], help: str, none_when_absent: bool = False) -> None:
    """Add a ``flag KEY=VALUE ...`` option (items for :func:`parse_kv`) to an argparse parser; its value is
    ``[]`` when the flag is absent, or None with ``none_when_absent``. ``flag`` may be several names of one
    option (``("-params", "--params")``)."""
    flags = (flag,) if isinstance(flag, str) else tuple(flag)
    parser.add_argument(*flags, nargs="*", metavar="KEY=VALUE", default=None if none_when_absent else [], help=help)


# --------------------------------------------------------------------------------------------------
# hyperparameter YAML and config.yml


def default_hyperparams_path(algo: str) -> Path:
    """``agents/hyperparams/<algo>.yml``."""
    return Path(__file__).resolve().parent / "hyperparams" / f"{algo}.yml"


def read_yaml_section(path: str | Path, env_id: str) -> dict[str, Any]:
    """The ``env_id`` section (a mapping) of a hyperparameter YAML; one-line CLIError otherwise."""
    path = Path(path)
    if not path.is_file():
        hint = " (rl-zoo's --hyperparams KEY:VALUE overrides are -params here)" if ":" in str(path) else ""
        raise CLIError(f"--hyperparams: no such file {str(path)!r}{hint}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise CLIError(f"--hyperparams: {path} is not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict) or env_id not in data:
        raise CLIError(f"--hyperparams: {path} has no section for env id {env_id!r}")
    section = data[env_id] or {}
    if not isinstance(section, dict):
        raise CLIError(f"--hyperparams: {path} [{env_id}] is not a mapping")
    return dict(section)


def load_hyperparams(path: str | Path, env_id: str = ENV_ID) -> dict[str, Any]:
    """The section of an rl-zoo style YAML keyed by ``env_id``, validated."""
    section = read_yaml_section(path, env_id)
    # rl-zoo's flat sections: every key that is not a config key is an algorithm hyperparameter
    flat = {k: section.pop(k) for k in list(section) if k not in CONFIG_KEYS}
    nested = section.get("hyperparameters") or {}
    if not isinstance(nested, dict):
        raise CLIError(f"--hyperparams: {path} [{env_id}] hyperparameters is not a mapping")
    both = sorted(set(flat) & set(nested))
    if both:
        raise CLIError(f"--hyperparams: {path} [{env_id}] sets {both} both flat and under hyperparameters")
    if flat:
        section["hyperparameters"] = {**nested, **flat}
    for key in ("env_kwargs", "eval_env_kwargs"):
        if section.get(key) is not None and not isinstance(section[key], dict):
            raise CLIError(f"--hyperparams: {path} [{env_id}] {key} = {section[key]!r} is not a mapping")
    section.setdefault("policy", "MlpPolicy")
    section.setdefault("n_envs", 1)
    section.setdefault("normalize", False)
    section.setdefault("env_kwargs", {})
    section.setdefault("hyperparameters", {})
    return section


def write_config(path: Path, config: dict[str, Any]) -> None:
    """Write a run's resolved config as YAML (numpy scalars as plain numbers)."""
    path.write_text(yaml.safe_dump(_plain(config), sort_keys=False))


def read_config(path: Path) -> dict[str, Any]:
    """A run's ``config.yml``; CLIError if it is missing, unreadable or not a mapping."""
    if not path.is_file():
        raise CLIError(f"no config.yml in {str(path.parent)!r} (not a run folder?)")
    try:
        cfg = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError, OSError) as exc:
        raise CLIError(f"{path} is not valid YAML ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
                       ) from None
    if not isinstance(cfg, dict):
        raise CLIError(f"{path} is not a run config (not a mapping)")
    return cfg


#: What every run config holds, with a check of its value (``check_run_config``).
RUN_CONFIG_FIELDS: dict[str, tuple[str, Any]] = {
    "algo": ("a string", lambda v: isinstance(v, str) and bool(v)),
    "env_id": ("a string", lambda v: isinstance(v, str) and bool(v)),
    "seed": ("an integer in [0, 2**31 - 1]", lambda v: _is_int(v) and 0 <= v <= MAX_SEED),
    "n_envs": ("an integer >= 1", lambda v: _is_int(v) and v >= 1),
    "n_timesteps": ("an integer >= 1", lambda v: _is_int(v) and v >= 1),
    "env_kwargs": ("a mapping", lambda v: isinstance(v, dict)),
    "hyperparameters": ("a mapping", lambda v: isinstance(v, dict)),
}


def check_run_config(cfg: dict[str, Any], path: Path | str) -> dict[str, Any]:
    """CLIError naming the first missing or malformed field of a run's config (e.g. a truncated file)."""
    for key, (what, ok) in RUN_CONFIG_FIELDS.items():
        if key not in cfg:
            raise CLIError(f"{path}: corrupt run config: {key!r} is missing")
        if not ok(cfg[key]):
            raise CLIError(f"{path}: corrupt run config: {key} = {cfg[key]!r}; expected {what}")
    for key in ("eval_freq", "checkpoint_freq"):
        if key in cfg and not (_is_int(cfg[key]) and (cfg[key] >= 1 or cfg[key] == -1)):
            raise CLIError(f"{path}: corrupt run config: {key} = {cfg[key]!r}; expected an integer >= 1 or -1")
    return cfg


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


#: Largest seed accepted (numpy's legacy seeding, which SB3 uses, takes [0, 2**32 - 1]; the n_envs envs
#: are seeded seed + i).
MAX_SEED = 2**31 - 1


def check_seed(seed: Any, flag: str = "--seed") -> int:
    """CLIError unless ``seed`` is an integer in [0, MAX_SEED]."""
    if not _is_int(seed) or not 0 <= seed <= MAX_SEED:
        raise CLIError(f"{flag} = {seed!r} is out of range; allowed: integer in [0, {MAX_SEED}]")
    return int(seed)


def _plain(x):
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


# --------------------------------------------------------------------------------------------------
# what a config means to SB3


def algo_class(algo: str):
    """The SB3 class of ``algo`` (one of :data:`ALGOS`)."""
    from stable_baselines3 import PPO, SAC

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
    if algo == "ppo":
        rollout = int(hp.get("n_steps", 2048)) * n_envs
        if rollout < 2:
            raise CLIError(f"hyperparameters for ppo: n_steps x n_envs = {rollout}; allowed: >= 2 (a rollout "
                           f"needs two samples to normalize advantages)")
    if algo == "sac":
        buf = int(hp.get("buffer_size", 1_000_000))
        if buf < n_envs:
            raise CLIError(f"hyperparameter buffer_size = {buf} is out of range for sac with {n_envs} envs; "
                           f"allowed: >= n_envs")
