"""The one loader of saved agents -- an SB3 run folder, pretrained folder, model zip or rl-zoo run, or a
direct policy file (:mod:`agents.direct`) -- ready to act on raw observations, and checking that an
agent fits an env.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.config import ALGOS, read_config
from agents.envs import agent_env_kwargs
from agents.predictor import SB3OnRaw, stats_normalizer
from agents.rundir import CKPT_RE, RunPaths, checkpoint_paths, latest_checkpoint, read_meta
from agents.rundir import first_line as _first_line
from agents.sb3.hyperparams import algo_class
from drill_env.cli import CLIError


@dataclass
class LoadedAgent:
    """A saved agent ready to act on raw observations of the env it was trained on: where it came from, the
    interface it was trained with, and its ``policy`` (:class:`agents.predictor.RawObsPolicy`): an SB3 model
    behind its frozen observation statistics and history (:class:`agents.predictor.SB3OnRaw`, built from the
    fields when not given), or a direct policy (:class:`agents.direct.policy.DirectPolicy`)."""

    name: str
    model: Any  #: the object with the trained ``observation_space`` / ``action_space`` (the SB3 model)
    env_kwargs: dict[str, Any]  #: agent-interface env kwargs from the training config
    algo: str
    path: Path
    #: where the training settings came from: "model" (the zip carries them), "config.yml" (beside it), "policy
    #: file", "rl-zoo config" or "" (a bare model: tick, action scaling and normalization unknown)
    settings_from: str = ""
    obs_rms: Any = None  #: VecNormalize RunningMeanStd of observations, or None
    clip_obs: float = 10.0
    epsilon: float = 1e-8
    #: observation-history lags in ticks (:mod:`agents.sb3.obs_history`; empty: the plain observation)
    history_lags: tuple = ()
    policy: Any = None  #: what acts (:class:`agents.predictor.RawObsPolicy`)

    def __post_init__(self):
        if self.policy is None:
            norm = None
            if self.obs_rms is not None:
                norm = stats_normalizer(self.obs_rms.mean, self.obs_rms.var, self.clip_obs, self.epsilon)
            self.policy = SB3OnRaw(self.model, norm, self.history_lags)

    @property
    def bare(self) -> bool:
        """True for a model with neither a config nor settings of its own."""
        return not self.settings_from

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.policy.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def resolve_model_files(path: Path) -> tuple[Path, Path | None, Path | None]:
    """(model zip, VecNormalize pickle or None, config.yml or None) for a run / pretrained folder or a zip.

    A folder gives its best model, else its final one, else its latest checkpoint; a zip gives the
    statistics saved beside it under the run folder's names.
    """
    if path.is_dir():
        run = RunPaths(path)
        saved = [(run.best_model, run.best_vecnormalize), (run.model, run.vecnormalize)]
        found = next(((m, v) for m, v in saved if m.is_file()), None)
        if found is None:
            ck = latest_checkpoint(run.checkpoints)
            if ck is None:
                raise CLIError(f"no model in {str(path)!r} ({_missing_model(run)})")
            found = ck.model, ck.vecnormalize
        model, vn = found
        cfg = run.config
    else:
        if not path.is_file():
            raise CLIError(f"no such model file or run folder {str(path)!r}")
        model = path
        stem = path.name.removesuffix(".zip")
        m = CKPT_RE.match(path.name)
        if m:
            vn = checkpoint_paths(path.parent, int(m.group(1))).vecnormalize
        elif stem.endswith("model"):
            vn = path.parent / f"{stem[: -len('model')]}vecnormalize.pkl"
        else:
            vn = path.parent / f"{stem}_vecnormalize.pkl"
        cfg = RunPaths(path.parent).config
        if not cfg.is_file() and path.parent.name == "checkpoints":
            cfg = RunPaths(path.parent.parent).config
    return model, (vn if vn is not None and vn.is_file() else None), (cfg if cfg.is_file() else None)


def _missing_model(run: RunPaths) -> str:
    """What a run folder without a usable model lacks, in its own terms (a cmaes run: its policy file)."""
    algo = ""
    if run.config.is_file():
        try:
            algo = str(read_config(run.config).get("algo", ""))
        except CLIError:
            algo = ""
    if any(run.checkpoints.glob("cma_gen_*.pkl")):
        return "a cmaes run whose best_policy.json is missing, though checkpoints/ holds generation checkpoints"
    if algo == "cmaes":
        return "a cmaes run with no best_policy.json yet: no generation has completed"
    if run.checkpoints.is_dir():
        return "no best_model.zip or model.zip, and checkpoints/ holds no ckpt_<N>_steps.zip yet"
    return "expected best_model.zip, model.zip or checkpoints/"


def read_zoo_yaml(path: Path) -> dict[str, Any]:
    """A YAML file that rl-baselines3-zoo wrote (``config.yml`` / ``args.yml``: an OrderedDict dumped with
    Python tags), read without executing anything: the tag becomes a plain dict. CLIError if unreadable."""
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    def ordered(loader, node):
        pairs = loader.construct_sequence(node, deep=True)
        return dict(pairs[0]) if pairs else {}

    _Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered)
    try:
        data = yaml.load(path.read_text(), Loader=_Loader)  # noqa: S506 -- a SafeLoader subclass
    except (yaml.YAMLError, OSError, UnicodeDecodeError, TypeError, ValueError) as exc:
        raise CLIError(f"{path}: not a readable rl-zoo YAML ({str(exc).splitlines()[0] if str(exc) else exc})"
                       ) from None
    if not isinstance(data, dict):
        raise CLIError(f"{path}: not a readable rl-zoo YAML (not a mapping)")
    return data


def zoo_run(path: Path) -> tuple[Path, Path | None, dict[str, Any]] | None:
    """(model zip, VecNormalize pickle or None, config in train.py's terms) of an rl-baselines3-zoo run
    folder -- ``<env id>.zip`` (or ``best_model.zip``) beside ``<env id>/config.yml`` and ``args.yml`` --
    or None when ``path`` is not one. The env kwargs are the config's, overridden by the command line's."""
    if not path.is_dir():
        return None
    found = [z for z in sorted(path.glob("*.zip")) if (path / z.stem / "config.yml").is_file()]
    if not found or RunPaths(path).config.is_file():
        return None
    final = found[0]
    sub = path / final.stem
    hp = read_zoo_yaml(sub / "config.yml")
    args = read_zoo_yaml(sub / "args.yml") if (sub / "args.yml").is_file() else {}
    env_kwargs = {**(hp.get("env_kwargs") or {}), **(args.get("env_kwargs") or {})}
    cfg = {
        "algo": str(args.get("algo", "")).lower(),
        "env_id": args.get("env", final.stem),
        "env_kwargs": env_kwargs,
        "normalize": hp.get("normalize", False),
    }
    model = path / "best_model.zip" if (path / "best_model.zip").is_file() else final
    vn = sub / "vecnormalize.pkl"
    return model, (vn if vn.is_file() else None), cfg


def quiet_load(cls, *args, **kwargs):
    """``cls.load`` without SB3's spurious warning that a loaded n-step model ignores ``n_steps`` (the
    saved replay_buffer_kwargs keep the n-step returns)."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*n_steps=.*is ignored because a custom")
        return cls.load(*args, **kwargs)


def load_agent(path: str | Path, device: str = "cpu", name: str | None = None) -> LoadedAgent:
    """Load a saved agent (run folder, pretrained folder or model zip); CLIError on anything unusable."""
    import zipfile

    from agents.direct.policy import policy_file

    if policy_file(path) is not None:  # a direct-search policy (train.py --algo cmaes): a JSON file, no SB3 model
        return load_direct_agent(path, name=name)
    path = Path(path)
    zoo = zoo_run(path)
    if zoo is not None:  # an rl-baselines3-zoo run folder (logs/<algo>/<env id>_<N>)
        model_path, vn_path, zoo_cfg = zoo
        meta, cfg_path = None, None
    else:
        model_path, vn_path, cfg_path = resolve_model_files(path)
        meta = read_meta(model_path)
    if zoo is not None:
        cfg, settings_from = zoo_cfg, "rl-zoo config"
    elif meta is not None:  # the model's own settings win over any file beside it
        cfg, settings_from, vn_path = meta["config"], "model", None
    elif cfg_path is not None:
        cfg, settings_from = read_config(cfg_path), "config.yml"
    else:
        cfg, settings_from = {}, ""
    if not isinstance(cfg.get("env_kwargs", {}), dict):
        raise CLIError(f"{cfg_path or model_path}: corrupt run config (env_kwargs is not a mapping)")
    algo = str(cfg.get("algo", "")).lower()
    if not algo:
        algo = sniff_algo(model_path)
    if algo not in ALGOS:
        raise CLIError(f"{model_path}: unknown algorithm {algo!r} in its config; allowed: {', '.join(ALGOS)}")
    try:
        zipfile.ZipFile(model_path).close()
    except (zipfile.BadZipFile, OSError) as exc:
        raise CLIError(f"{model_path}: not a saved SB3 model ({exc})") from None
    try:
        model = quiet_load(algo_class(algo), model_path, device=device)
    except Exception as exc:  # noqa: BLE001 -- any failure to unpickle is "corrupt" for the user
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CLIError(f"{model_path}: cannot load as a {algo.upper()} model ({msg})") from None
    obs_rms, clip_obs, eps = None, 10.0, 1e-8
    if meta is not None and meta.get("obs_rms"):
        rms = meta["obs_rms"]
        try:
            obs_rms = _Stats(np.asarray(rms["mean"], dtype=np.float64), np.asarray(rms["var"], dtype=np.float64))
            clip_obs, eps = float(rms["clip_obs"]), float(rms["epsilon"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CLIError(f"{model_path}: corrupt stored observation normalization ({_first_line(exc)})") from None
        _check_stats(model_path, "stored observation normalization", obs_rms, clip_obs, eps, model)
    elif vn_path is not None:
        import pickle

        try:
            with open(vn_path, "rb") as fh:
                vn = pickle.load(fh)
        except Exception as exc:  # noqa: BLE001
            raise CLIError(f"{vn_path}: cannot load VecNormalize statistics ({exc})") from None
        if getattr(vn, "norm_obs", False):
            try:
                obs_rms, clip_obs, eps = vn.obs_rms, float(vn.clip_obs), float(vn.epsilon)
            except (AttributeError, TypeError, ValueError) as exc:
                raise CLIError(f"{vn_path}: corrupt VecNormalize statistics ({_first_line(exc)})") from None
            _check_stats(vn_path, "VecNormalize statistics", obs_rms, clip_obs, eps, model)
    elif cfg.get("normalize") and meta is None:
        raise CLIError(f"{model_path}: trained with VecNormalize but its statistics file is missing")
    label = name or (path.name.removesuffix(".zip") if path.is_file() else path.name)
    from agents.sb3.envs import history_lags

    try:
        lags = history_lags(cfg)
    except ValueError as exc:
        raise CLIError(f"{cfg_path or model_path}: {exc}") from None
    return LoadedAgent(label, model, agent_env_kwargs(cfg.get("env_kwargs", {})), algo, model_path, settings_from,
                       obs_rms=obs_rms, clip_obs=clip_obs, epsilon=eps, history_lags=lags)


def load_direct_agent(path: str | Path, name: str | None = None) -> LoadedAgent:
    """A direct policy (``train.py --algo cmaes``: a policy file, run folder or shipped folder) as a loaded
    agent; CLIError if unusable. The file carries the interface (tick, action scaling); no normalization."""
    from agents.direct.policy import load_policy_file, policy_file

    policy = load_policy_file(path)
    path = Path(path)
    label = name or (path.stem if path.is_file() else path.name)
    return LoadedAgent(label, policy, policy.config.interface(), "cmaes", policy_file(path), "policy file",
                       policy=policy)


def _check_stats(path: Path, what: str, rms, clip_obs: float, eps: float, model) -> None:
    """CLIError naming ``path`` unless the observation statistics fit the model's observation space (mean and
    variance of its shape, finite, variance >= 0; clip and epsilon finite and > 0)."""
    shape = tuple(getattr(model.observation_space, "shape", None) or ())
    for key in ("mean", "var"):
        try:
            a = np.asarray(getattr(rms, key), dtype=np.float64)
        except (AttributeError, TypeError, ValueError) as exc:
            raise CLIError(f"{path}: corrupt {what}: {key} unreadable ({_first_line(exc)})") from None
        if a.shape != shape:
            raise CLIError(f"{path}: corrupt {what}: {key} has shape {a.shape}, the model's observation space "
                           f"{shape}")
        if not np.all(np.isfinite(a)):
            raise CLIError(f"{path}: corrupt {what}: {key} holds NaN or infinite values")
        if key == "var" and np.any(a < 0):
            raise CLIError(f"{path}: corrupt {what}: negative variance")
    for key, v in (("clip_obs", clip_obs), ("epsilon", eps)):
        if not (np.isfinite(v) and v > 0):
            raise CLIError(f"{path}: corrupt {what}: {key} = {v!r}; allowed: number > 0")


@dataclass
class _Stats:
    """Observation statistics read from a model's own settings (like VecNormalize's RunningMeanStd)."""

    mean: np.ndarray
    var: np.ndarray


def sniff_algo(model_path: Path) -> str:
    """Guess the algorithm of a bare model zip from its saved policy class ("" when it cannot tell)."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(model_path) as zf:
            data = json.loads(zf.read("data"))
    except Exception:  # noqa: BLE001
        raise CLIError(f"{model_path}: not a saved SB3 model (unreadable zip or missing 'data')") from None
    qual = str(data.get("policy_class", {}).get(":serialized:", "")) + json.dumps(data.get("policy_class", ""))
    if "RecurrentActorCriticPolicy" in qual or "Lstm" in qual:
        return "rppo"
    if "TQCPolicy" in qual:
        return "tqc"
    if "SACPolicy" in qual or "sac" in json.dumps(data.get("policy_class", "")).lower():
        return "sac"
    if "ActorCriticPolicy" in qual or "n_steps" in data:
        return "ppo"
    if "buffer_size" in data:
        return "sac"
    return ""


def check_spaces(agent: LoadedAgent, env) -> None:
    """CLIError unless the model's observation and action spaces are those of ``env`` (the observation with
    the agent's observation history, :mod:`agents.sb3.obs_history`, when it has one)."""
    env_obs = env.observation_space
    if agent.history_lags:
        from agents.sb3.obs_history import augmented_space

        env_obs = augmented_space(env_obs, agent.history_lags)
    for what, ms, es in (
        ("action", agent.model.action_space, env.action_space),
        ("observation", agent.model.observation_space, env_obs),
    ):
        same = type(ms) is type(es) and getattr(ms, "shape", None) == getattr(es, "shape", None)
        if same and hasattr(ms, "low"):
            same = bool(np.allclose(ms.low, es.low) and np.allclose(ms.high, es.high))
        if not same:
            hint = ""
            if what == "observation":
                hint = f" (the agent was trained with obs_mode {agent.env_kwargs.get('obs_mode', 'surface')!r})"
            raise CLIError(
                f"{agent.path}: the model was trained for {what} space {_space(ms)} but the env's is {_space(es)}{hint}"
            )


def _space(sp) -> str:
    shape = getattr(sp, "shape", None)
    return f"{type(sp).__name__}{tuple(shape) if shape is not None else ''}"
