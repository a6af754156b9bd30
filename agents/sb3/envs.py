"""The envs of an SB3 run: the training VecEnv (native / dummy / subproc, VecNormalize), the observation
history's lags, and the paper-scenario evaluation env (single or vector)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agents.envs import PAPER_SCENARIO, TRAINING_ONLY_KWARGS, make_env, make_kwargs
from agents.rundir import first_line as _first_line
from agents.sb3.hyperparams import normalize_kwargs
from drill_env import ENV_ID
from drill_env.cli import CLIError

#: How ``train.py`` vectorizes the training envs (the config's ``vec_env``): ``native`` -- the env's own vector
#: env (``DrillStringVectorEnv``: one compiled call steps every sub-env) behind the SB3 adapter
#: :class:`agents.sb3.vec_adapter.GymnasiumVecEnv`; ``dummy`` / ``subproc`` -- SB3's DummyVecEnv /
#: SubprocVecEnv of single envs, each in a ``Monitor``.
VEC_ENV_KINDS = ("native", "dummy", "subproc")


def resolve_vec_env(kind: str | None, env_id: str) -> str:
    """The vectorization to use: ``kind`` if given (CLIError if unknown or impossible), else ``native`` when
    the env id has a native vector env, else ``dummy``."""
    from agents.sb3.vec_adapter import has_native_vector_env

    if kind is None:
        return "native" if has_native_vector_env(env_id) else "dummy"
    if kind not in VEC_ENV_KINDS:
        raise CLIError(f"vec_env = {kind!r} is not allowed; allowed: {', '.join(VEC_ENV_KINDS)}")
    if kind == "native" and not has_native_vector_env(env_id):
        raise CLIError(f"vec_env = 'native': {env_id} has no vector entry point taking autoreset_mode; "
                       f"use dummy or subproc")
    return kind


def make_training_env(
    cfg: dict[str, Any],
    vecnormalize_path: Path | None = None,
    monitor_dir: Path | None = None,
    append_monitor: bool = False,
):
    """SB3 VecEnv of ``n_envs`` monitored envs of a run config (vectorized as its ``vec_env`` says, see
    :data:`VEC_ENV_KINDS`), behind VecNormalize when the config asks (with the statistics of
    ``vecnormalize_path`` when given, e.g. on resume). With ``monitor_dir``, one ``<i>.monitor.csv`` per env
    (continued with ``append_monitor``). CLIError on bad env kwargs or an unreadable statistics file."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

    make_env(cfg["env_kwargs"], cfg["env_id"]).close()  # validates the kwargs (one clear error line)
    kind = resolve_vec_env(cfg.get("vec_env"), cfg["env_id"])
    kwargs = make_kwargs(cfg["env_kwargs"], cfg["env_id"])
    if kind == "native":
        from agents.sb3.vec_adapter import native_vec_env

        try:
            venv = native_vec_env(cfg["env_id"], cfg["n_envs"], kwargs, seed=cfg["seed"], monitor_dir=monitor_dir,
                                  append=append_monitor)
        except (ValueError, TypeError) as exc:
            raise CLIError(f"native vector env of {cfg['env_id']}: {exc}") from None
    else:
        venv = make_vec_env(
            cfg["env_id"],
            n_envs=cfg["n_envs"],
            seed=cfg["seed"],
            env_kwargs=kwargs,
            monitor_dir=str(monitor_dir) if monitor_dir is not None else None,
            vec_env_cls=SubprocVecEnv if kind == "subproc" else None,
            monitor_kwargs={"override_existing": not append_monitor},
        )
    lags = history_lags(cfg)
    if lags:  # inside VecNormalize: its statistics and SB3's replay buffer see the augmented observation
        from agents.sb3.obs_history import make_vec_obs_history

        venv = make_vec_obs_history(venv, lags)
    gamma = cfg["hyperparameters"].get("gamma", 0.99)
    nkw = normalize_kwargs(cfg.get("normalize"), gamma)
    if nkw is not None:
        if vecnormalize_path is not None:
            try:
                venv = VecNormalize.load(str(vecnormalize_path), venv)
            except Exception as exc:  # noqa: BLE001 -- a truncated or foreign pickle: one line
                venv.close()
                raise CLIError(f"{vecnormalize_path}: cannot load VecNormalize statistics ({_first_line(exc)})"
                               ) from None
            venv.training = True
        else:
            try:
                venv = VecNormalize(venv, **nkw)
            except TypeError as exc:
                venv.close()
                raise CLIError(f"normalize = {cfg.get('normalize')!r}: {exc}") from None
    return venv


def history_lags(cfg: dict[str, Any]) -> tuple[int, ...]:
    """The observation-history lags in ticks of a run config (:mod:`agents.sb3.obs_history`; empty: none)."""
    from agents.sb3.obs_history import lag_ticks
    from drill_env.env_config import EnvConfig

    dt = float((cfg.get("env_kwargs") or {}).get("control_dt", EnvConfig.control_dt))
    return lag_ticks(cfg.get("obs_history"), dt)


def make_eval_env(cfg: dict[str, Any]):
    """The env of a run's evaluations (:func:`eval_env_kwargs`)."""
    return make_env(eval_env_kwargs(cfg), cfg["env_id"])


def eval_env_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs of a run's evaluations: the training env's interface on the paper scenario
    (:data:`PAPER_SCENARIO`, no randomization, the paper's initial state), overridden by the config's
    ``eval_env_kwargs``; with a ``selection`` (:func:`selection_env_kwargs`), its randomization on top."""
    interface = {k: v for k, v in cfg["env_kwargs"].items() if k not in TRAINING_ONLY_KWARGS}
    out = {**interface, **PAPER_SCENARIO, **(cfg.get("eval_env_kwargs") or {})}
    if cfg.get("selection"):
        out.pop("randomize", None)
        out.update(selection_env_kwargs(cfg))
    return out


def selection_env_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs a config's ``selection`` (:data:`drill_env.protocol.SELECTIONS`) adds to the evaluation
    env: ``train-grid`` -- ``randomize="train"``; ``env-random`` -- the training env's ``randomize`` (none
    given: the registered one, so nothing). CLIError for an unknown name."""
    from drill_env.protocol import SELECTIONS, selection_cases

    name = cfg.get("selection")
    if name not in SELECTIONS:
        raise CLIError(f"selection = {name!r} is not allowed; allowed: {', '.join(SELECTIONS)} (or absent: the "
                       f"paper scenario)")
    kw = {k: v for k, v in selection_cases(name, cfg.get("env_id", ENV_ID), 1)[0].env_kwargs.items() if k != "t_end"}
    if name == "env-random" and "randomize" in cfg["env_kwargs"]:
        kw["randomize"] = cfg["env_kwargs"]["randomize"]
    return kw


def selection_seeds(cfg: dict[str, Any]) -> list[int] | None:
    """The reset seeds of a config's selection episodes (``eval_episodes`` of them from
    :data:`drill_env.protocol.SELECTION_SEEDS`), or None without a ``selection``."""
    from drill_env.protocol import selection_cases

    if not cfg.get("selection"):
        return None
    return [c.seed for c in selection_cases(cfg["selection"], cfg.get("env_id", ENV_ID), int(cfg["eval_episodes"]))]


def make_eval_vector_env(cfg: dict[str, Any]):
    """``n_eval_envs`` evaluation envs (:func:`eval_env_kwargs`) as one Gymnasium vector env: the env's native
    one where it has it, else a SyncVectorEnv."""
    import gymnasium as gym

    kwargs = make_kwargs(eval_env_kwargs(cfg), cfg["env_id"])
    try:
        return gym.make_vec(cfg["env_id"], num_envs=int(cfg["n_eval_envs"]), **kwargs)
    except (ValueError, TypeError) as exc:
        raise CLIError(f"evaluation vector env: {exc}") from None
