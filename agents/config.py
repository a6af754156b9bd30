"""Run configs: ``key=value`` values from the command line, the rl-zoo style hyperparameter YAML and a run's
``config.yml`` (what they mean to SB3 is :mod:`agents.sb3.hyperparams`).

A hyperparameter YAML has one section per env id (``DrillString-v0:``) holding the keys of
:data:`CONFIG_KEYS`; ``train.py`` adds its command-line overrides and records the result as the run's
``config.yml``, which ``--resume`` and ``evaluate.py`` read back.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from drill_env import ENV_ID
from drill_env.cli import CLIError

#: The SB3 learners of train.py: SAC, PPO (stable-baselines3), RecurrentPPO ("rppo") and TQC (sb3-contrib).
ALGOS = ("sac", "ppo", "rppo", "tqc")
#: On-policy learners (whole rollouts of n_steps x n_envs; no replay buffer, no warm-up).
ON_POLICY = ("ppo", "rppo")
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
    "selection",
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


#: How close (relative) a lag must be to a whole number of ticks to count as one (float noise: 0.35 / 0.1).
LAG_TICK_TOL = 1e-9


def lag_in_ticks(lag_s: float, control_dt: float, what: str = "lag", warn: bool = True) -> int:
    """A lag in seconds as whole control ticks, the one rule of every learner's history (the SB3 agents'
    ``obs_history``, the direct policies' ``speed_lags_s`` / ``torque_lags_s``): the nearest tick, a half
    rounded up (0.25 s -> 3 ticks, 0.35 s -> 4 at a 0.1 s tick), float noise below :data:`LAG_TICK_TOL` ignored.
    A lag that is not a whole number of ticks gives one ``warning:`` line on stderr (once per lag and tick in a
    process) saying what it becomes; ``warn=False`` for none."""
    import math
    import sys

    x = float(lag_s) / float(control_dt)
    k = math.floor(x + 0.5 + LAG_TICK_TOL * max(1.0, abs(x)))
    if warn and abs(x - k) > LAG_TICK_TOL * max(1.0, abs(x)) and (lag_s, control_dt) not in _WARNED_LAGS:
        _WARNED_LAGS.add((lag_s, control_dt))
        print(f"warning: {what} {lag_s:g} s is not a whole number of control ticks ({control_dt:g} s): {x:.4g} "
              f"ticks, rounded to {k} ({k * float(control_dt):g} s; halves round up)", file=sys.stderr, flush=True)
    return k


_WARNED_LAGS: set = set()

