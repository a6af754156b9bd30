"""An SB3 run's config and folder: the config of a new run (YAML section + command line), the env kwargs
merge, the rl-zoo run folder, and opening or resuming a run folder (its checkpoints, its config)."""

from __future__ import annotations

import copy
import importlib
import re
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from agents.config import (
    ALGOS,
    CONFIG_KEYS,
    check_run_config,
    check_seed,
    default_hyperparams_path,
    load_hyperparams,
    parse_kv,
    read_config,
    write_config,
)
from agents.rundir import (
    Checkpoint,
    RunPaths,
    checkpoints,
    read_meta,
)
from agents.sb3.envs import (
    history_lags,
    resolve_vec_env,
    selection_env_kwargs,
)
from drill_env.cli import CLIError
from drill_env.files import check_output_dir, display_path
from drill_env.protocol import SELECTION_EPISODES, TRAIN_RANDOMIZE, grid_randomize

# --------------------------------------------------------------------------------------------------

#: Scenario kwargs that the env's ``randomize`` may draw; an explicit ``--env-kwargs`` value of one wins
#: over the YAML's randomization of it.
RANDOMIZED_SCENARIO = ("wob_kn", "rpm", "initial_rpm")



def resolve_config(args) -> dict[str, Any]:
    """The full config of a new run from the YAML section and the command-line overrides."""
    hp_path = Path(args.hyperparams) if args.hyperparams else default_hyperparams_path(args.algo)
    section = load_hyperparams(hp_path, args.env)
    cfg = copy.deepcopy(section)
    cli_env = parse_kv(args.env_kwargs, "--env-kwargs")
    cfg["env_kwargs"] = merge_env_kwargs(section.get("env_kwargs") or {}, cli_env)
    params = parse_kv(args.params, "-params")
    for key in [k for k in params if k in CONFIG_KEYS and k != "hyperparameters"]:  # rl-zoo: -params n_envs:4
        if key in ("env_kwargs", "eval_env_kwargs") and not isinstance(params[key], dict):
            raise CLIError(f"-params {key} = {params[key]!r} is not a mapping")
        cfg[key] = merge_env_kwargs(cfg[key], params.pop(key)) if key == "env_kwargs" else params.pop(key)
    cfg["hyperparameters"] = {**(section.get("hyperparameters") or {}), **params}
    cfg["eval_env_kwargs"] = {
        **(section.get("eval_env_kwargs") or {}),
        **parse_kv(args.eval_env_kwargs, "--eval-env-kwargs"),
    }
    for key in ("n_envs", "eval_freq", "checkpoint_freq", "eval_episodes", "n_eval_envs", "vec_env"):
        if getattr(args, key) is not None:
            cfg[key] = getattr(args, key)
    if args.timesteps is not None and args.timesteps != -1:
        cfg["n_timesteps"] = args.timesteps
    cfg.setdefault("n_timesteps", 100_000)
    cfg.setdefault("eval_freq", 10_000)
    cfg.setdefault("checkpoint_freq", 50_000)
    if cfg.get("selection") is not None:
        selection_env_kwargs({**cfg, "env_id": args.env})  # CLIError for an unknown name
        cfg.setdefault("eval_episodes", SELECTION_EPISODES)
        if cfg.get("eval_wob_kn"):
            print(f"[train] note: selection {cfg['selection']} replaces eval_wob_kn {cfg['eval_wob_kn']}", flush=True)
            cfg.pop("eval_wob_kn")
    cfg.setdefault("eval_episodes", 1)
    cfg.setdefault("n_eval_envs", 1)
    if isinstance(cfg["n_timesteps"], float) and cfg["n_timesteps"].is_integer():  # rl-zoo writes 1e6
        cfg["n_timesteps"] = int(cfg["n_timesteps"])
    for key, minus_one in (("n_envs", False), ("n_timesteps", False), ("eval_freq", True),
                           ("checkpoint_freq", True), ("eval_episodes", False), ("n_eval_envs", False)):
        v = cfg[key]
        if not isinstance(v, int) or isinstance(v, bool) or not (v >= 1 or (minus_one and v == -1)):
            allowed = "integer >= 1, or -1 for none" if minus_one else "integer >= 1"
            raise CLIError(f"{key} = {v!r} is out of range; allowed: {allowed}")
    cfg["vec_env"] = resolve_vec_env(cfg.get("vec_env"), args.env)
    check_eval_wobs(cfg.get("eval_wob_kn"))
    try:
        history_lags(cfg)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    return {
        "algo": args.algo,
        "env_id": args.env,
        "seed": check_seed(args.seed),
        "hyperparams_file": display_path(hp_path),
        **cfg,
    }


def check_eval_wobs(wobs: Any) -> None:
    """CLIError unless the config's ``eval_wob_kn`` is absent or a list of WOB_ref values inside the env's range."""
    if wobs is None:
        return
    from drill_env.params import LIMITS

    if not isinstance(wobs, list) or not wobs:
        raise CLIError(f"eval_wob_kn = {wobs!r}: expected a list of WOB_ref values in kN, e.g. [100, 120]")
    for i, w in enumerate(wobs):
        try:
            LIMITS["wob_kn"].check(f"eval_wob_kn[{i}]", w)
        except ValueError as exc:
            raise CLIError(str(exc)) from None


def merge_env_kwargs(yaml_kwargs: dict[str, Any], cli_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The YAML's env kwargs overridden by the command line's. An explicit ``wob_kn``/``rpm``/``initial_rpm``
    on the command line wins over the YAML's ``randomize`` of that quantity (which is dropped, with a note);
    giving both the value and its randomization on the command line is a conflict (CLIError)."""
    out = {**yaml_kwargs, **cli_kwargs}
    cli_rand = cli_kwargs.get("randomize")
    if isinstance(cli_rand, dict):
        both = [k for k in RANDOMIZED_SCENARIO if k in cli_kwargs and k in cli_rand]
        if both:
            k = both[0]
            raise CLIError(f"--env-kwargs sets {k}={cli_kwargs[k]!r} and randomize[{k!r}] = {cli_rand[k]!r}: "
                           f"one or the other")
        return out
    rand = yaml_kwargs.get("randomize")
    if rand == TRAIN_RANDOMIZE and any(k in cli_kwargs for k in RANDOMIZED_SCENARIO):
        rand = grid_randomize()  # the grid's dict, so that a pinned quantity drops out of it
    if "randomize" not in cli_kwargs and isinstance(rand, dict):
        fixed = [k for k in RANDOMIZED_SCENARIO if k in cli_kwargs and k in rand]
        if fixed:
            rest = {k: v for k, v in rand.items() if k not in fixed}
            for k in fixed:
                print(f"[train] note: --env-kwargs {k}={cli_kwargs[k]!r} replaces the YAML's randomize "
                      f"{k} {rand[k]!r}", flush=True)
            if rest:
                out["randomize"] = rest
            else:
                out.pop("randomize", None)
    return out


# --------------------------------------------------------------------------------------------------
# the stages of train()


def import_gym_packages(modules: list[str]) -> None:
    """Import the ``--gym-packages`` modules (they may register env ids); CLIError naming one that fails."""
    for mod in modules:
        try:
            importlib.import_module(mod)
        except ImportError as exc:
            raise CLIError(f"--gym-packages: cannot import {mod!r} ({exc})") from None


def zoo_run_dir(log_folder: Path, algo: str, env_id: str) -> Path:
    """rl-zoo's layout: ``<log_folder>/<algo>/<env_id>_<N>`` with N one more than the largest there."""
    base = log_folder / algo
    pat = re.compile(rf"^{re.escape(env_id)}_(\d+)$")
    ids = [int(m.group(1)) for d in (base.iterdir() if base.is_dir() else []) if (m := pat.match(d.name))]
    return base / f"{env_id}_{max(ids, default=0) + 1}"


#: Flags that define a run; ``--resume`` takes them from the run's config instead.
RUN_DEFINING = ("env_kwargs", "eval_env_kwargs", "params", "n_envs", "hyperparams", "eval_freq", "checkpoint_freq",
                "eval_episodes", "n_eval_envs", "vec_env", "log_folder", "run_dir")


def open_run(args) -> tuple[RunPaths, dict[str, Any], list[Checkpoint]]:
    """Stage 1: the run folder, its config, and the checkpoints to continue from, newest first (empty for a
    new run).

    With ``--resume``: the run's own ``config.yml`` (only ``--timesteps`` may change it; when it is corrupt,
    the config carried by the newest checkpoint's model) and its checkpoints. Else: the config resolved from
    the YAML and the flags, and a writable folder that holds no run yet. Nothing is written here.
    """
    if args.resume is not None:
        run = RunPaths(Path(args.resume))
        if not run.root.is_dir():
            raise CLIError(f"--resume: no such run folder {args.resume!r}")
        given = [k for k in RUN_DEFINING if getattr(args, k) not in (None, [], False)]
        if given:
            flags = ", ".join("--" + k.replace("_", "-") for k in given)
            raise CLIError(f"--resume continues the run's own config; {flags} not allowed")
        ckpts = checkpoints(run.checkpoints)
        if not ckpts:
            raise CLIError(f"--resume: no checkpoint in {str(run.checkpoints)!r}")
        cfg = resume_config(run, ckpts)
        import_gym_packages(cfg.get("gym_packages") or [])
        if args.algo and args.algo != cfg.get("algo"):
            raise CLIError(f"--algo {args.algo} does not match the run's algorithm {cfg.get('algo')!r}")
        if args.timesteps is not None and args.timesteps != -1:
            if args.timesteps < 1:
                raise CLIError(f"--n-timesteps = {args.timesteps} is out of range; allowed: integer >= 1")
            cfg["n_timesteps"] = args.timesteps
        check_output_dir(run.root, "--resume")
    else:
        if not args.algo:
            raise CLIError("--algo is required (sac or ppo) unless --resume is given")
        if args.run_dir and args.log_folder:
            raise CLIError("--run-dir and -f/--log-folder name the run folder twice; give one")
        import_gym_packages(args.gym_packages)
        cfg = resolve_config(args)
        if args.gym_packages:
            cfg["gym_packages"] = list(args.gym_packages)
        stamp_ = time.strftime("%Y%m%d-%H%M%S")
        if args.run_dir:
            root, flag = Path(args.run_dir), "--run-dir"
        elif args.log_folder:
            root, flag = zoo_run_dir(Path(args.log_folder), args.algo, args.env), "-f/--log-folder"
        else:
            root, flag = Path("runs") / f"{args.algo}_{stamp_}", "--run-dir"
        run = RunPaths(root)
        check_output_dir(run.root, flag)
        if run.config.exists():
            raise CLIError(f"{flag} {str(run.root)!r} already holds a run; use --resume or another folder")
        ckpts = []
    if cfg.get("algo") not in ALGOS:
        raise CLIError(f"algo = {cfg.get('algo')!r} is not allowed; allowed: {', '.join(ALGOS)}")
    return run, cfg, ckpts


def resume_config(run: RunPaths, ckpts: list[Checkpoint]) -> dict[str, Any]:
    """The run's config.yml, checked; if it is corrupt, the config that the newest checkpoint's model carries
    (the corrupt file is kept as ``config.yml.corrupt`` and config.yml rewritten), else CLIError."""
    try:
        return check_run_config(read_config(run.config), run.config)
    except CLIError as exc:
        problem = str(exc)
    for c in ckpts:
        meta = read_meta(c.model)
        if meta is None:
            continue
        try:
            cfg = check_run_config(dict(meta["config"]), c.model)
        except CLIError:
            continue
        print(f"[train] warning: {problem}; using the config saved in {c.model.name} (the corrupt file is kept as "
              f"config.yml.corrupt)", file=sys.stderr, flush=True)
        if run.config.exists():
            shutil.copyfile(run.config, run.config.with_name("config.yml.corrupt"))
        write_config(run.config, cfg)
        return cfg
    raise CLIError(f"{problem} (and no checkpoint carries a config to recover it from)")
