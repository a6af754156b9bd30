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
import json
import math
import shutil
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from agents.config import (
    ON_POLICY,
    check_seed,
    write_config,
)
from agents.loading import quiet_load
from agents.rundir import (
    Checkpoint,
    RunPaths,
    checkpoints,
    first_line,
    save_checkpoint,
    save_model,
    set_aside,
    stamp,
    write_timing,
)
from agents.sb3.envs import (
    history_lags,
    make_eval_env,
    make_eval_vector_env,
    make_training_env,
    selection_seeds,
)
from agents.sb3.hyperparams import algo_class, algo_kwargs, check_hyperparameters
from agents.sb3.run_config import open_run
from drill_env.cli import EXIT_FAILED, EXIT_INTERRUPTED, CLIError, print_error

PROG = "train.py"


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
        if cfg["algo"] not in ("sac", "tqc"):
            raise CLIError(f"warmup is implemented for sac and tqc only, not {cfg['algo']}")
        from agents.sb3.warmup import with_pi_warmup

        Algo = with_pi_warmup(Algo)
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
    return set_aside([c.model, c.replay_buffer, c.vecnormalize])


_first_line = first_line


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
                seeds=selection_seeds(cfg),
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
    if algo in ON_POLICY:
        chunk = int(hp.get("n_steps", 2048)) * n_envs
        what = f"rollouts of n_steps x n_envs = {chunk} steps"
    else:
        tf = hp.get("train_freq", 1)
        chunk = (int(tf) if not isinstance(tf, (list, tuple)) or tf[1] == "step" else 1) * n_envs
        what = f"{chunk} steps at a time (train_freq x n_envs)"
    real = start + math.ceil((total - start) / chunk) * chunk if total > start else start
    if real != total:
        notes.append(f"note: {algo.upper()} collects {what}: n_timesteps {total} runs to {real} steps")
    if algo in ("sac", "tqc"):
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
    t0, c0 = time.perf_counter(), time.process_time()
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
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    write_timing(run, cfg["algo"], int(cfg.get("seed") or 0), wall, int(model.num_timesteps) - start, add=True,
                 cpu_s=cpu)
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
