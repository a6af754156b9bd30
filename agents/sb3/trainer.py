"""Train SAC or PPO on DrillString-v0 (stable-baselines3), in a run folder that can be resumed.

Examples::

    python train.py --algo sac                                # agents/hyperparams/sac.yml, runs/sac_<time>
    python train.py --algo ppo -n 200000 --n-envs 8 --env-kwargs control_dt=0.1 wob_kn=140
    python train.py --algo ppo -f logs -params learning_rate:lin_3e-4 --eval-episodes 2
    python train.py --resume runs/sac_20250101-120000         # continue from the latest checkpoint

The flags of rl-baselines3-zoo's ``train.py`` work here with its meanings: ``-n/--n-timesteps``,
``-f/--log-folder`` (run folder ``<folder>/<algo>/<env id>_<N>``), ``-tb/--tensorboard-log``,
``--eval-freq``, ``--eval-episodes``, ``--n-eval-envs``, ``--save-freq``, ``-params`` (``key:value`` or
``key=value``), ``--log-interval``, ``-conf/--conf-file``, ``--vec-env``; the YAML accepts zoo's flat
sections and ``lin_<x>`` schedules. Today's names stay as aliases (``--timesteps``, ``--checkpoint-freq``,
``--params``, ``--hyperparams``). The run folder holds what zoo's does: the model, VecNormalize statistics,
``config.yml``, the command line, one ``monitor/<i>.monitor.csv`` per env and ``evaluations.npz``;
TensorBoard gets ``eval/mean_reward`` next to the paper metrics (``eval/J``...).

Training steps SB3 on the env's native vector env (``--vec-env native``, the default for DrillString
ids: every sub-env advanced by one compiled call, through :mod:`agents.sb3.vec_adapter`); ``dummy`` and
``subproc`` are SB3's own VecEnvs of single envs.

Everything is checked before the run folder is written: the env kwargs, the hyperparameter values (e.g.
``batch_size=-1``, ``n_epochs=0``), the seed, the output folder. Ctrl-C (SIGINT) or SIGTERM stops at the
next env step and saves a checkpoint (with the replay buffer for SAC) that ``--resume`` continues from;
the TensorBoard curve (``<run>/tb``) continues where it stopped, evaluations and checkpoints stay on
multiples of their period. A corrupt checkpoint file on ``--resume`` falls back to the previous
checkpoint; a corrupt ``config.yml`` to the config the checkpoint's model carries.

Exit codes: 0 when training completes; 2 on bad input (one ``error:`` line on stderr, nothing written);
130 after an interrupt (checkpoint saved); 1 when training itself fails (one line; the run folder is
removed if it holds no checkpoint, else ``--resume`` continues from the last one).
"""

from __future__ import annotations

import copy
import importlib
import json
import math
import re
import shutil
import sys
import time
import traceback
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
from agents.loading import quiet_load
from agents.rundir import (
    Checkpoint,
    RunPaths,
    checkpoints,
    read_meta,
    save_checkpoint,
    save_model,
    stamp,
    write_timing,
)
from agents.sb3.envs import (
    history_lags,
    make_eval_env,
    make_eval_vector_env,
    make_training_env,
    resolve_vec_env,
)
from agents.sb3.hyperparams import algo_class, algo_kwargs, check_hyperparameters
from drill_env.cli import EXIT_FAILED, EXIT_INTERRUPTED, CLIError, print_error
from drill_env.files import check_output_dir, display_path

PROG = "train.py"
#: Scenario kwargs that the env's ``randomize`` may draw; an explicit ``--env-kwargs`` value of one wins
#: over the YAML's randomization of it.
RANDOMIZED_SCENARIO = ("wob_kn", "rpm", "initial_rpm")


# --------------------------------------------------------------------------------------------------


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


def build_envs(cfg: dict[str, Any], run: RunPaths, ckpt: Checkpoint | None):
    """Stage 2: the training VecEnv (with the checkpoint's VecNormalize statistics on resume, monitor files
    in ``<run>/monitor``) and the paper-scenario evaluation env (plus its vector env for ``n_eval_envs``)."""
    venv = make_training_env(cfg, ckpt.vecnormalize if ckpt else None, monitor_dir=run.monitor,
                             append_monitor=ckpt is not None)
    try:
        eval_env = make_eval_env(cfg)
        eval_vec = make_eval_vector_env(cfg) if int(cfg.get("n_eval_envs", 1)) > 1 else None
    except BaseException:
        venv.close()
        raise
    return venv, eval_env, eval_vec


def _algo(cfg: dict[str, Any]):
    Algo = algo_class(cfg["algo"])
    if cfg.get("warmup"):
        if cfg["algo"] != "sac":
            raise CLIError(f"warmup is implemented for sac only, not {cfg['algo']}")
        from agents.sb3.warmup import PIWarmupSAC

        Algo = PIWarmupSAC
    return Algo


def checked_hyperparameters(cfg: dict[str, Any]) -> dict[str, Any]:
    """The config's hyperparameters as SB3 kwargs, every value checked (CLIError before anything is built)."""
    hp = algo_kwargs(copy.deepcopy(cfg.get("hyperparameters") or {}))
    check_hyperparameters(cfg["algo"], hp, int(cfg["n_envs"]))
    warmup = cfg.get("warmup")
    if warmup and (not isinstance(warmup, dict) or set(warmup) - {"kp", "ki", "noise"}):
        raise CLIError(f"warmup = {warmup!r}: expected a mapping with keys kp, ki (ranges) and noise")
    return hp


def build_model(cfg: dict[str, Any], venv, tb: str | None, device: str, verbose: int):
    """Stage 3 of a new run: the SB3 model on ``venv`` from the config's hyperparameters; acting with the PI
    warm-up (agents.sb3.warmup) when the config has ``warmup``; stamped with the config (:func:`stamp`)."""
    hp = checked_hyperparameters(cfg)
    try:
        model = _algo(cfg)(
            cfg.get("policy", "MlpPolicy"),
            venv,
            seed=cfg["seed"],
            device=device,
            tensorboard_log=tb,
            verbose=verbose,
            **hp,
        )
    except (TypeError, ValueError, AssertionError) as exc:
        raise CLIError(f"hyperparameters for {cfg['algo']}: {exc}") from None
    return _finish_model(model, cfg, device)


def _finish_model(model, cfg: dict[str, Any], device: str):
    warmup = cfg.get("warmup")
    if warmup:
        from agents.sb3.warmup import PIWarmup

        model.warmup = PIWarmup(cfg["n_envs"], cfg["env_kwargs"], seed=cfg["seed"], **warmup)
    stamp(model, cfg)
    if device == "cuda" and str(model.device) == "cpu":
        print("[train] warning: CUDA not available, training on the CPU", file=sys.stderr)
    return model


def load_checkpoint(cfg: dict[str, Any], run: RunPaths, ckpts: list[Checkpoint], tb: str | None, device: str):
    """Stages 2 and 3 of a resumed run: envs and model from the newest checkpoint that loads whole (model,
    VecNormalize statistics, replay buffer). Newer unusable ones are then moved to ``checkpoints/unusable/``
    with a warning each; CLIError (nothing moved) if none loads."""
    checked_hyperparameters(cfg)
    problems: list[tuple[Checkpoint, str]] = []
    for c in ckpts:
        venv = None
        try:
            venv, eval_env, eval_vec = build_envs(cfg, run, c)
            try:
                model = quiet_load(_algo(cfg), c.model, env=venv, device=device, tensorboard_log=tb)
            except Exception as exc:  # noqa: BLE001 -- a truncated zip, a foreign pickle...
                raise CLIError(f"{c.model.name}: cannot load the model ({_first_line(exc)})") from None
            if c.replay_buffer is not None and hasattr(model, "load_replay_buffer"):
                try:
                    model.load_replay_buffer(c.replay_buffer)
                except Exception as exc:  # noqa: BLE001
                    raise CLIError(f"{c.replay_buffer.name}: cannot load the replay buffer ({_first_line(exc)})"
                                   ) from None
            elif getattr(model, "replay_buffer", None) is not None:
                print(f"[train] warning: {c.model.name} has no replay buffer; SAC continues with an empty one",
                      file=sys.stderr, flush=True)
        except CLIError as exc:
            if venv is not None:
                venv.close()
            problems.append((c, str(exc)))
            continue
        for bad, why in problems:
            moved = _set_aside(bad)
            print(f"[train] warning: checkpoint at {bad.steps} steps is unusable ({why}); moved to {moved}; "
                  f"continuing from {c.steps} steps", file=sys.stderr, flush=True)
        return venv, eval_env, eval_vec, _finish_model(model, cfg, device), c
    raise CLIError(f"--resume: no usable checkpoint in {str(run.checkpoints)!r} (newest: {problems[0][1]})")


def _set_aside(c: Checkpoint) -> Path:
    dest = c.model.parent / "unusable"
    dest.mkdir(exist_ok=True)
    for p in (c.model, c.replay_buffer, c.vecnormalize):
        if p is not None and p.exists():
            p.replace(dest / p.name)
    return dest


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def build_callbacks(cfg: dict[str, Any], run: RunPaths, eval_env, eval_vec):
    """Stage 4: the callbacks of ``learn`` and, among them, its signal handler: a checkpoint at every
    multiple of ``checkpoint_freq`` steps, a paper-scenario evaluation at every multiple of ``eval_freq``
    steps, a clean stop on SIGINT / SIGTERM."""
    from stable_baselines3.common.callbacks import CallbackList

    from agents.sb3.callbacks import PaperEvalCallback, PeriodicCheckpoint, StopOnSignal

    stop = StopOnSignal()
    cbs = [PeriodicCheckpoint(cfg["checkpoint_freq"], run.checkpoints)]
    if cfg["eval_freq"] > 0:
        cbs.append(
            PaperEvalCallback(
                eval_env,
                cfg["eval_freq"],
                run.root,
                n_episodes=int(cfg.get("eval_episodes", 1)),
                seed=cfg["seed"],
                verbose=1,
                wob_kn=cfg.get("eval_wob_kn"),
                vector_env=eval_vec,
                history_lags=history_lags(cfg),
            )
        )
    return CallbackList([*cbs, stop]), stop


def budget_notes(cfg: dict[str, Any], start: int) -> tuple[int, list[str]]:
    """(env steps ``learn`` will really run, warnings about a budget too short to do what the run expects):
    SB3 runs whole rollouts (PPO: n_steps x n_envs) or whole vector steps (SAC: train_freq x n_envs)."""
    total, n_envs, hp, algo = int(cfg["n_timesteps"]), int(cfg["n_envs"]), cfg.get("hyperparameters") or {}, cfg["algo"]
    notes = []
    if algo == "ppo":
        chunk = int(hp.get("n_steps", 2048)) * n_envs
        what = f"rollouts of n_steps x n_envs = {chunk} steps"
    else:
        tf = hp.get("train_freq", 1)
        chunk = (int(tf) if not isinstance(tf, (list, tuple)) or tf[1] == "step" else 1) * n_envs
        what = f"{chunk} steps at a time (train_freq x n_envs)"
    real = start + math.ceil((total - start) / chunk) * chunk if total > start else start
    if real != total:
        notes.append(f"note: {algo.upper()} collects {what}: n_timesteps {total} runs to {real} steps")
    if algo == "sac":
        ls = int(hp.get("learning_starts", 100))
        if real <= ls:
            notes.append(f"warning: n_timesteps {total} <= learning_starts {ls}: SAC only collects warm-up data and "
                         f"takes no gradient step; the model stays untrained")
    if 0 < cfg["eval_freq"] and real // cfg["eval_freq"] <= start // cfg["eval_freq"]:
        notes.append(f"warning: no evaluation before the end (eval_freq {cfg['eval_freq']} > the {real - start} "
                     f"steps to run): no best_model.zip from this session")
    return real, notes


def write_run_folder(run: RunPaths, cfg: dict[str, Any], command: str, new: bool) -> None:
    """Stage 5, once everything above has been validated: the run folder, ``config.yml`` for a new run,
    and the command line appended to ``command.txt``."""
    run.root.mkdir(parents=True, exist_ok=True)
    run.checkpoints.mkdir(exist_ok=True)
    if new:
        write_config(run.config, cfg)
    with open(run.command, "a") as fh:
        fh.write(command + "\n")


def learn_and_save(model, cfg: dict[str, Any], run: RunPaths, callbacks, stop, resumed: bool, progress: bool,
                   log_interval: int = -1, created: bool = False) -> int:
    """Stage 6: learn up to the config's ``n_timesteps``; then save the final model, its VecNormalize
    statistics and a checkpoint, or on Ctrl-C / SIGTERM a checkpoint to resume from. The exit code."""
    total = int(cfg["n_timesteps"])
    start = int(model.num_timesteps)
    remaining = total - start
    if remaining <= 0:
        print(f"[train] {run.root} already has {model.num_timesteps} >= {total} steps; nothing to do", flush=True)
        return 0
    real, notes = budget_notes(cfg, start)
    for note in notes:
        print(f"[train] {note}", file=sys.stderr if note.startswith("warning") else sys.stdout, flush=True)
    print(
        f"[train] {cfg['algo'].upper()} on {cfg['env_id']} {json.dumps(cfg['env_kwargs'])}: "
        f"{real - start} steps ({cfg.get('vec_env', 'dummy')} VecEnv of {cfg['n_envs']}) -> {run.root}",
        flush=True,
    )
    stop.install()
    t0 = time.perf_counter()
    learn_kw: dict[str, Any] = {} if log_interval is None or log_interval < 1 else {"log_interval": log_interval}
    try:
        model.learn(
            remaining,
            callback=callbacks,
            progress_bar=progress,
            reset_num_timesteps=not resumed,
            tb_log_name=cfg["algo"].upper(),
            **learn_kw,
        )
    except KeyboardInterrupt:
        stop.stop_requested = True  # second Ctrl-C: fall through to the checkpoint below
    except Exception as exc:  # noqa: BLE001 -- one line, and a run folder that is either resumable or gone
        return training_failed(exc, model, run, created)
    finally:
        stop.uninstall()
    wall = time.perf_counter() - t0
    write_timing(run, cfg["algo"], int(cfg.get("seed") or 0), wall, int(model.num_timesteps) - start, add=True)
    if stop.stop_requested:
        c = save_checkpoint(model, run.checkpoints)
        why = stop.signal_name or "SIGINT"
        print(
            f"[train] {why}: stopped at {model.num_timesteps} steps; checkpoint {c.model} saved; continue with: "
            f"python train.py --resume {run.root}",
            flush=True,
        )
        return EXIT_INTERRUPTED
    vn = save_model(model, run.model, run.vecnormalize)
    save_checkpoint(model, run.checkpoints)
    done = model.num_timesteps - start
    written = [str(run.model)] + ([str(vn)] if vn is not None else [])
    best = f"best model {run.best_model}" if run.best_model.is_file() else "no best model (no evaluation ran)"
    print(
        f"[train] done: {model.num_timesteps} steps in {wall:.0f} s "
        f"({done / max(wall, 1e-9):.0f} env-steps/s); final model {', '.join(written)}; {best}",
        flush=True,
    )
    return 0


def training_failed(exc: BaseException, model, run: RunPaths, created: bool) -> int:
    """One error line for an exception inside ``learn``; a new run folder without a checkpoint is removed
    (nothing to resume), otherwise the line names the checkpoint ``--resume`` continues from."""
    steps = int(getattr(model, "num_timesteps", 0))
    if "--debug" in sys.argv or int(getattr(model, "verbose", 0)) >= 2:
        traceback.print_exc()
    ckpts = checkpoints(run.checkpoints)
    if not ckpts and created:
        shutil.rmtree(run.root, ignore_errors=True)
        tail = f"{run.root} removed (it held no checkpoint)"
    elif ckpts:
        tail = f"continue from its checkpoint at {ckpts[0].steps} steps with: python train.py --resume {run.root}"
    else:
        tail = f"{run.root} holds no checkpoint"
    print_error(PROG, f"training failed at step {steps}: {type(exc).__name__}: {_first_line(exc)}; {tail}")
    return EXIT_FAILED


# --------------------------------------------------------------------------------------------------


def train(args) -> int:
    """Train (or resume) one run, stage by stage; the exit code. CLIError on bad input, before any file is
    written."""
    import torch

    if args.torch_threads < 1:
        raise CLIError(f"--torch-threads = {args.torch_threads} is out of range; allowed: integer >= 1")
    torch.set_num_threads(args.torch_threads)
    check_seed(args.seed)
    run, cfg, ckpts = open_run(args)
    resolved = copy.deepcopy(cfg)  # what config.yml records, whatever the builders do with cfg
    tb = str(run.tb) if args.tensorboard_log is None else (args.tensorboard_log or None)
    created = not run.root.exists()
    try:
        if ckpts:
            venv, eval_env, eval_vec, model, ckpt = load_checkpoint(cfg, run, ckpts, tb, args.device)
            print(f"[train] resuming {run.root} from {ckpt.model.name} ({ckpt.steps} steps)", flush=True)
        else:
            checked_hyperparameters(cfg)  # before building any env
            venv, eval_env, eval_vec = build_envs(cfg, run, None)
            model = build_model(cfg, venv, tb, device=args.device, verbose=args.verbose)
        callbacks, stop = build_callbacks(cfg, run, eval_env, eval_vec)
        write_run_folder(run, resolved, args.command, new=not ckpts)
    except BaseException:
        if created:  # e.g. the monitor files of envs built before a model that failed: no half-made folder
            shutil.rmtree(run.root, ignore_errors=True)
        raise
    return learn_and_save(model, cfg, run, callbacks, stop, resumed=bool(ckpts), progress=not args.no_progress,
                          log_interval=args.log_interval, created=created)
