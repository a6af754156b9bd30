"""Run folders, resolved configs, checkpoints and model loading for ``train.py`` and ``evaluate.py``.

A run folder (``runs/<algo>_<timestamp>`` by default) holds::

    config.yml            the resolved config (algo, env id, env_kwargs, hyperparameters, ...)
    command.txt           the exact command line(s) that made it (one line per start / resume)
    model.zip             final model              vecnormalize.pkl       its VecNormalize statistics
    best_model.zip        best model on eval J     best_vecnormalize.pkl  its statistics
    best.json             eval metrics of the best model
    checkpoints/          ckpt_<N>_steps.zip, ckpt_replay_buffer_<N>_steps.pkl,
                          ckpt_vecnormalize_<N>_steps.pkl
    tb/                   TensorBoard logs (one curve, continued across resumes)

Shipped models (``agents/pretrained/<name>/``) use the same names for ``model.zip``, ``vecnormalize.pkl``
and ``config.yml``.
"""

from __future__ import annotations

import argparse
import inspect
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ENV_ID = "DrillString-v0"
ALGOS = ("sac", "ppo")
#: Env kwargs that define the *scenario* (set by the evaluation) rather than the agent's interface.
SCENARIO_KWARGS = ("wob_kn", "rpm", "initial_rpm", "t_end", "randomize", "render_mode")
CKPT_PREFIX = "ckpt"
_CKPT_RE = re.compile(rf"^{CKPT_PREFIX}_(\d+)_steps\.zip$")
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
    "checkpoint_freq",
    "warmup",
    "hyperparameters",
)


class CLIError(Exception):
    """Bad input to a command-line tool: printed as one line, non-zero exit, no traceback."""


# --------------------------------------------------------------------------------------------------
# parsing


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
    """``["a=1", "b=true"]`` -> ``{"a": 1, "b": True}``; raises CLIError on an item without ``=``."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise CLIError(f"{what}: {item!r} is not of the form key=value")
        out[key.strip()] = parse_value(text)
    return out


# --------------------------------------------------------------------------------------------------
# configs


def default_hyperparams_path(algo: str) -> Path:
    return Path(__file__).resolve().parent / "hyperparams" / f"{algo}.yml"


def load_hyperparams(path: str | Path, env_id: str = ENV_ID) -> dict[str, Any]:
    """The section of an rl-zoo style YAML keyed by ``env_id``, validated."""
    path = Path(path)
    if not path.is_file():
        raise CLIError(f"--hyperparams: no such file {str(path)!r}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise CLIError(f"--hyperparams: {path} is not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict) or env_id not in data:
        raise CLIError(f"--hyperparams: {path} has no section for env id {env_id!r}")
    section = dict(data[env_id] or {})
    unknown = sorted(set(section) - set(CONFIG_KEYS))
    if unknown:
        raise CLIError(f"--hyperparams: {path} [{env_id}] has unknown keys {unknown}; allowed: {list(CONFIG_KEYS)}")
    section.setdefault("policy", "MlpPolicy")
    section.setdefault("n_envs", 1)
    section.setdefault("normalize", False)
    section.setdefault("env_kwargs", {})
    section.setdefault("hyperparameters", {})
    return section


def normalize_kwargs(normalize: Any, gamma: float | None) -> dict[str, Any] | None:
    """VecNormalize kwargs from the config's ``normalize`` (false / true / mapping), or None."""
    if not normalize:
        return None
    kw: dict[str, Any] = {"norm_obs": True, "norm_reward": True}
    if isinstance(normalize, dict):
        kw.update(normalize)
    if gamma is not None:
        kw.setdefault("gamma", gamma)
    return kw


def write_config(path: Path, config: dict[str, Any]) -> None:
    path.write_text(yaml.safe_dump(_plain(config), sort_keys=False))


def read_config(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise CLIError(f"no config.yml in {str(path.parent)!r} (not a run folder?)")
    try:
        cfg = yaml.safe_load(path.read_text())
    except yaml.YAMLError:
        raise CLIError(f"{path} is not valid YAML") from None
    if not isinstance(cfg, dict):
        raise CLIError(f"{path} is not a run config")
    return cfg


def _plain(x):
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse that reports a bad flag as one ``prog: error: ...`` line (no usage block) and exits 2."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        sys.exit(2)


def command_line(script: str | None = None, argv: list[str] | None = None) -> str:
    """The exact command as a shell line: ``python SCRIPT ARGV...`` when called through ``main(argv)``
    (e.g. from a test), else this process's own command line."""
    if argv is None:
        return shlex.join(["python", *sys.argv])
    return shlex.join(["python", script or sys.argv[0], *argv])


# --------------------------------------------------------------------------------------------------
# env kwargs


def env_entry_point(env_id: str = ENV_ID):
    import gymnasium as gym

    import drill_env  # noqa: F401  (registers DrillString-v0)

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

    import drill_env  # noqa: F401

    check_env_kwargs(env_kwargs, env_id)
    try:
        return gym.make(env_id, **make_kwargs(env_kwargs, env_id))
    except (ValueError, TypeError) as exc:
        raise CLIError(f"env kwargs {env_kwargs}: {exc}") from None


def agent_env_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs that define an agent's interface (control tick, observations, action scaling...)."""
    return {k: v for k, v in (env_kwargs or {}).items() if k not in SCENARIO_KWARGS}


# --------------------------------------------------------------------------------------------------
# run folders and checkpoints


@dataclass(frozen=True)
class RunPaths:
    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.yml"

    @property
    def command(self) -> Path:
        return self.root / "command.txt"

    @property
    def model(self) -> Path:
        return self.root / "model.zip"

    @property
    def vecnormalize(self) -> Path:
        return self.root / "vecnormalize.pkl"

    @property
    def best_model(self) -> Path:
        return self.root / "best_model.zip"

    @property
    def best_vecnormalize(self) -> Path:
        return self.root / "best_vecnormalize.pkl"

    @property
    def best_json(self) -> Path:
        return self.root / "best.json"

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def tb(self) -> Path:
        return self.root / "tb"


@dataclass(frozen=True)
class Checkpoint:
    steps: int
    model: Path
    replay_buffer: Path | None
    vecnormalize: Path | None


def checkpoint_paths(ckpt_dir: Path, steps: int) -> Checkpoint:
    """File names used by SB3's CheckpointCallback with ``name_prefix=CKPT_PREFIX``."""
    rb = ckpt_dir / f"{CKPT_PREFIX}_replay_buffer_{steps}_steps.pkl"
    vn = ckpt_dir / f"{CKPT_PREFIX}_vecnormalize_{steps}_steps.pkl"
    return Checkpoint(steps, ckpt_dir / f"{CKPT_PREFIX}_{steps}_steps.zip", rb, vn)


def latest_checkpoint(ckpt_dir: Path) -> Checkpoint | None:
    """The checkpoint with the most steps in ``ckpt_dir`` (None if there is none)."""
    if not ckpt_dir.is_dir():
        return None
    steps = [int(m.group(1)) for p in ckpt_dir.iterdir() if (m := _CKPT_RE.match(p.name))]
    if not steps:
        return None
    c = checkpoint_paths(ckpt_dir, max(steps))
    return Checkpoint(
        c.steps,
        c.model,
        c.replay_buffer if c.replay_buffer.is_file() else None,
        c.vecnormalize if c.vecnormalize.is_file() else None,
    )


def save_checkpoint(model, ckpt_dir: Path) -> Checkpoint:
    """Save model, replay buffer (off-policy) and VecNormalize stats under CheckpointCallback's names."""
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    c = checkpoint_paths(ckpt_dir, int(model.num_timesteps))
    model.save(c.model)
    rb = None
    if getattr(model, "replay_buffer", None) is not None:
        model.save_replay_buffer(c.replay_buffer)
        rb = c.replay_buffer
    vn = None
    if model.get_vec_normalize_env() is not None:
        model.get_vec_normalize_env().save(str(c.vecnormalize))
        vn = c.vecnormalize
    return Checkpoint(c.steps, c.model, rb, vn)


# --------------------------------------------------------------------------------------------------
# loading a saved agent


@dataclass
class LoadedAgent:
    """A saved SB3 model ready to act on raw observations of the env it was trained on."""

    name: str
    model: Any
    obs_rms: Any  #: VecNormalize RunningMeanStd of observations, or None
    clip_obs: float
    epsilon: float
    env_kwargs: dict[str, Any]  #: agent-interface env kwargs from the training config
    algo: str
    path: Path

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        z = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        action, _ = self.model.predict(self.normalize(np.asarray(obs, dtype=np.float32)), deterministic=deterministic)
        return action, state


def _resolve_model_files(path: Path) -> tuple[Path, Path | None, Path | None]:
    """(model zip, VecNormalize pickle or None, config.yml or None) for a run / pretrained folder or a zip."""
    if path.is_dir():
        for model_name, vn_name in (
            ("best_model.zip", "best_vecnormalize.pkl"),
            ("model.zip", "vecnormalize.pkl"),
        ):
            if (path / model_name).is_file():
                model, vn = path / model_name, path / vn_name
                break
        else:
            ck = latest_checkpoint(path / "checkpoints")
            if ck is None:
                raise CLIError(f"no model in {str(path)!r} (expected best_model.zip, model.zip or checkpoints/)")
            model, vn = ck.model, ck.vecnormalize
        cfg = path / "config.yml"
    else:
        if not path.is_file():
            raise CLIError(f"no such model file or run folder {str(path)!r}")
        model = path
        stem = path.name.removesuffix(".zip")
        m = _CKPT_RE.match(path.name)
        if m:
            vn = path.parent / f"{CKPT_PREFIX}_vecnormalize_{m.group(1)}_steps.pkl"
        elif stem.endswith("model"):
            vn = path.parent / f"{stem[: -len('model')]}vecnormalize.pkl"
        else:
            vn = path.parent / f"{stem}_vecnormalize.pkl"
        cfg = path.parent / "config.yml"
        if not cfg.is_file() and path.parent.name == "checkpoints":
            cfg = path.parent.parent / "config.yml"
    return model, (vn if vn is not None and vn.is_file() else None), (cfg if cfg.is_file() else None)


def quiet_load(cls, *args, **kwargs):
    """``cls.load`` without SB3's spurious warning that a loaded n-step model ignores ``n_steps`` (the
    saved replay_buffer_kwargs keep the n-step returns)."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*n_steps=.*is ignored because a custom")
        return cls.load(*args, **kwargs)


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC

    return {"sac": SAC, "ppo": PPO}[algo]


def load_agent(path: str | Path, device: str = "cpu", name: str | None = None) -> LoadedAgent:
    """Load a saved agent (run folder, pretrained folder or model zip); CLIError on anything unusable."""
    import zipfile

    path = Path(path)
    model_path, vn_path, cfg_path = _resolve_model_files(path)
    cfg = read_config(cfg_path) if cfg_path is not None else {}
    algo = str(cfg.get("algo", "")).lower()
    if not algo:
        algo = _sniff_algo(model_path)
    if algo not in ALGOS:
        raise CLIError(f"{model_path}: unknown algorithm {algo!r} in its config; allowed: {', '.join(ALGOS)}")
    try:
        zipfile.ZipFile(model_path).close()
    except (zipfile.BadZipFile, OSError) as exc:
        raise CLIError(f"{model_path}: not a saved SB3 model ({exc})") from None
    try:
        model = quiet_load(_algo_class(algo), model_path, device=device)
    except Exception as exc:  # noqa: BLE001 -- any failure to unpickle is "corrupt" for the user
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CLIError(f"{model_path}: cannot load as a {algo.upper()} model ({msg})") from None
    obs_rms, clip_obs, eps = None, 10.0, 1e-8
    if vn_path is not None:
        import pickle

        try:
            with open(vn_path, "rb") as fh:
                vn = pickle.load(fh)
        except Exception as exc:  # noqa: BLE001
            raise CLIError(f"{vn_path}: cannot load VecNormalize statistics ({exc})") from None
        if getattr(vn, "norm_obs", False):
            obs_rms, clip_obs, eps = vn.obs_rms, float(vn.clip_obs), float(vn.epsilon)
    elif cfg.get("normalize"):
        raise CLIError(f"{model_path}: trained with VecNormalize but its statistics file is missing")
    label = name or (path.name.removesuffix(".zip") if path.is_file() else path.name)
    return LoadedAgent(
        label, model, obs_rms, clip_obs, eps, agent_env_kwargs(cfg.get("env_kwargs", {})), algo, model_path
    )


def _sniff_algo(model_path: Path) -> str:
    """Guess the algorithm of a bare model zip from its saved policy class."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(model_path) as zf:
            data = json.loads(zf.read("data"))
    except Exception:  # noqa: BLE001
        raise CLIError(f"{model_path}: not a saved SB3 model (unreadable zip or missing 'data')") from None
    qual = str(data.get("policy_class", {}).get(":serialized:", "")) + json.dumps(data.get("policy_class", ""))
    if "SACPolicy" in qual or "sac" in json.dumps(data.get("policy_class", "")).lower():
        return "sac"
    if "ActorCriticPolicy" in qual or "ent_coef" in data and "n_steps" in data:
        return "ppo"
    if "n_steps" in data:
        return "ppo"
    if "buffer_size" in data:
        return "sac"
    return ""


def check_spaces(agent: LoadedAgent, env) -> None:
    """CLIError unless the model's observation and action spaces are those of ``env``."""
    for what, ms, es in (
        ("action", agent.model.action_space, env.action_space),
        ("observation", agent.model.observation_space, env.observation_space),
    ):
        same = type(ms) is type(es) and getattr(ms, "shape", None) == getattr(es, "shape", None)
        if same and hasattr(ms, "low"):
            same = bool(np.allclose(ms.low, es.low) and np.allclose(ms.high, es.high))
        if not same:
            hint = ""
            if what == "observation":
                hint = f" (this env has obs_mode {agent.env_kwargs.get('obs_mode', 'surface')!r})"
            raise CLIError(
                f"{agent.path}: the model was trained for {what} space {_space(ms)} but the env's is {_space(es)}{hint}"
            )


def _space(sp) -> str:
    shape = getattr(sp, "shape", None)
    return f"{type(sp).__name__}{tuple(shape) if shape is not None else ''}"
