"""Train SAC or PPO on DrillString-v0 (stable-baselines3), in a run folder that can be resumed.

Examples::

    python train.py --algo sac                                # agents/hyperparams/sac.yml, runs/sac_<time>
    python train.py --algo ppo --timesteps 200000 --n-envs 8 --env-kwargs control_dt=0.1 wob_kn=140
    python train.py --resume runs/sac_20250101-120000         # continue from the latest checkpoint

Ctrl-C (SIGINT) stops at the next env step and saves a checkpoint (with the replay buffer for SAC) that
``--resume`` continues from; the TensorBoard curve (``<run>/tb``) continues where it stopped. Exit code
130 after an interrupt, 2 on bad input (one ``error:`` line on stderr), 0 when training completes.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path
from typing import Any

from agents.runs import (
    ALGOS,
    ENV_ID,
    CLIError,
    OneLineErrorParser,
    RunPaths,
    command_line,
    default_hyperparams_path,
    latest_checkpoint,
    load_hyperparams,
    make_env,
    make_kwargs,
    normalize_kwargs,
    parse_kv,
    quiet_load,
    read_config,
    save_checkpoint,
    write_config,
)

#: Keys of the evaluation env that the paper scenario fixes (section 4.1), whatever the training env used.
PAPER_SCENARIO = {"wob_kn": 120.0, "rpm": 100.0, "initial_rpm": 70.0, "t_end": 100.0}



def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(
        prog="train.py",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--algo", choices=ALGOS, help="algorithm (required unless --resume)")
    p.add_argument("--env", default=ENV_ID, help="gymnasium env id (the YAML section to read)")
    p.add_argument(
        "--gym-packages",
        nargs="*",
        default=[],
        metavar="MODULE",
        help="extra modules to import first (they may register other env ids)",
    )
    p.add_argument(
        "--env-kwargs",
        nargs="*",
        metavar="KEY=VALUE",
        default=[],
        help="env kwargs on top of the YAML's env_kwargs (values parsed as YAML: 0.1, true, [1, 2])",
    )
    p.add_argument(
        "--eval-env-kwargs",
        nargs="*",
        metavar="KEY=VALUE",
        default=[],
        help="override the paper scenario of the evaluation env (e.g. t_end=5 for a smoke test)",
    )
    p.add_argument("--timesteps", type=int, help="total env steps (default: the YAML's n_timesteps)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, help="parallel envs (default: the YAML's n_envs)")
    p.add_argument("--hyperparams", help="YAML file (default: agents/hyperparams/<algo>.yml)")
    p.add_argument(
        "--params",
        nargs="*",
        metavar="KEY=VALUE",
        default=[],
        help="override algorithm hyperparameters, e.g. learning_starts=100 'policy_kwargs={net_arch: [16]}'",
    )
    p.add_argument("--run-dir", help="run folder (default: runs/<algo>_<timestamp>)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its latest checkpoint")
    p.add_argument("--device", choices=("cpu", "cuda", "auto"), default="cpu")
    p.add_argument("--eval-freq", type=int, help="env steps between paper-scenario evaluations (YAML eval_freq)")
    p.add_argument("--checkpoint-freq", type=int, help="env steps between checkpoints (YAML checkpoint_freq)")
    p.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch intra-op threads (1 is fastest for these small nets on a shared machine)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2))
    return p


# --------------------------------------------------------------------------------------------------


def resolve_config(args) -> dict[str, Any]:
    """The full config of a new run from the YAML section and the command-line overrides."""
    hp_path = Path(args.hyperparams) if args.hyperparams else default_hyperparams_path(args.algo)
    section = load_hyperparams(hp_path, args.env)
    cfg = copy.deepcopy(section)
    cfg["env_kwargs"] = {**(section.get("env_kwargs") or {}), **parse_kv(args.env_kwargs, "--env-kwargs")}
    cfg["hyperparameters"] = {**(section.get("hyperparameters") or {}), **parse_kv(args.params, "--params")}
    cfg["eval_env_kwargs"] = {
        **(section.get("eval_env_kwargs") or {}),
        **parse_kv(args.eval_env_kwargs, "--eval-env-kwargs"),
    }
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs
    if args.timesteps is not None:
        cfg["n_timesteps"] = args.timesteps
    if args.eval_freq is not None:
        cfg["eval_freq"] = args.eval_freq
    if args.checkpoint_freq is not None:
        cfg["checkpoint_freq"] = args.checkpoint_freq
    cfg.setdefault("n_timesteps", 100_000)
    cfg.setdefault("eval_freq", 10_000)
    cfg.setdefault("checkpoint_freq", 50_000)
    for key in ("n_envs", "n_timesteps", "eval_freq", "checkpoint_freq"):
        v = cfg[key]
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise CLIError(f"{key} = {v!r} is out of range; allowed: integer >= 1")
    return {
        "algo": args.algo,
        "env_id": args.env,
        "seed": args.seed,
        "hyperparams_file": _display_path(hp_path),
        **cfg,
    }


def _display_path(p: Path) -> str:
    """``p`` relative to the working directory when it is inside it (configs stay machine-independent)."""
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC

    return {"sac": SAC, "ppo": PPO}[algo]


def make_training_env(cfg: dict[str, Any], vecnormalize_path: Path | None = None):
    """SB3 VecEnv of ``n_envs`` monitored DrillString envs, behind VecNormalize when the config asks."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    make_env(cfg["env_kwargs"], cfg["env_id"]).close()  # validates the kwargs (one clear error line)
    venv = make_vec_env(
        cfg["env_id"],
        n_envs=cfg["n_envs"],
        seed=cfg["seed"],
        env_kwargs=make_kwargs(cfg["env_kwargs"], cfg["env_id"]),
    )
    gamma = cfg["hyperparameters"].get("gamma", 0.99)
    nkw = normalize_kwargs(cfg.get("normalize"), gamma)
    if nkw is not None:
        if vecnormalize_path is not None:
            venv = VecNormalize.load(str(vecnormalize_path), venv)
            venv.training = True
        else:
            venv = VecNormalize(venv, **nkw)
    return venv


def _policy_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    hp = dict(hp)
    pk = hp.get("policy_kwargs")
    if isinstance(pk, str):  # rl-zoo writes "dict(net_arch=[64, 64])"
        try:
            hp["policy_kwargs"] = eval(pk, {"__builtins__": {}}, {"dict": dict})  # noqa: S307
        except Exception:  # noqa: BLE001
            raise CLIError(f"policy_kwargs = {pk!r} is not a dict expression") from None
    return hp


def train(args) -> int:
    import importlib

    import torch

    def import_packages(mods):
        for mod in mods:
            try:
                importlib.import_module(mod)
            except ImportError as exc:
                raise CLIError(f"--gym-packages: cannot import {mod!r} ({exc})") from None

    torch.set_num_threads(max(1, args.torch_threads))

    resumed = args.resume is not None
    if resumed:
        run = RunPaths(Path(args.resume))
        if not run.root.is_dir():
            raise CLIError(f"--resume: no such run folder {args.resume!r}")
        cfg = read_config(run.config)
        import_packages(cfg.get("gym_packages") or [])
        if args.algo and args.algo != cfg.get("algo"):
            raise CLIError(f"--algo {args.algo} does not match the run's algorithm {cfg.get('algo')!r}")
        if args.timesteps is not None:
            cfg["n_timesteps"] = args.timesteps
        if args.env_kwargs or args.params or args.n_envs:
            raise CLIError("--resume continues the run's own config; --env-kwargs/--params/--n-envs not allowed")
        ckpt = latest_checkpoint(run.checkpoints)
        if ckpt is None:
            raise CLIError(f"--resume: no checkpoint in {str(run.checkpoints)!r}")
    else:
        if not args.algo:
            raise CLIError("--algo is required (sac or ppo) unless --resume is given")
        import_packages(args.gym_packages)
        cfg = resolve_config(args)
        if args.gym_packages:
            cfg["gym_packages"] = list(args.gym_packages)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        run = RunPaths(Path(args.run_dir) if args.run_dir else Path("runs") / f"{args.algo}_{stamp}")
        if run.config.exists():
            raise CLIError(f"--run-dir {str(run.root)!r} already holds a run; use --resume or another folder")
        ckpt = None

    algo = cfg["algo"]
    if algo not in ALGOS:
        raise CLIError(f"algo = {algo!r} is not allowed; allowed: {', '.join(ALGOS)}")
    resolved = copy.deepcopy(cfg)  # what config.yml records (SB3 edits policy_kwargs in place)
    hp = _policy_kwargs(copy.deepcopy(cfg.get("hyperparameters") or {}))

    venv = make_training_env(cfg, ckpt.vecnormalize if ckpt else None)
    eval_kwargs = {k: v for k, v in cfg["env_kwargs"].items() if k != "randomize"}
    eval_env = make_env({**eval_kwargs, **PAPER_SCENARIO, **(cfg.get("eval_env_kwargs") or {})}, cfg["env_id"])


    Algo = _algo_class(algo)
    warmup = cfg.get("warmup")
    if warmup:
        if algo != "sac":
            raise CLIError(f"warmup is implemented for sac only, not {algo}")
        from agents.warmup import PIWarmupSAC

        Algo = PIWarmupSAC
    if ckpt is not None:
        try:
            model = quiet_load(Algo, ckpt.model, env=venv, device=args.device, tensorboard_log=str(run.tb))
        except Exception as exc:  # noqa: BLE001
            raise CLIError(f"{ckpt.model}: cannot load checkpoint ({str(exc).splitlines()[0]})") from None
        if ckpt.replay_buffer is not None and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(ckpt.replay_buffer)
        print(f"[train] resuming {run.root} from {ckpt.model.name} ({ckpt.steps} steps)", flush=True)
    else:
        try:
            model = Algo(
                cfg.get("policy", "MlpPolicy"),
                venv,
                seed=cfg["seed"],
                device=args.device,
                tensorboard_log=str(run.tb),
                verbose=args.verbose,
                **hp,
            )
        except (TypeError, ValueError, AssertionError) as exc:
            raise CLIError(f"hyperparameters for {algo}: {exc}") from None
    if warmup:
        from agents.warmup import PIWarmup

        if not isinstance(warmup, dict) or set(warmup) - {"kp", "ki", "noise"}:
            raise CLIError(f"warmup = {warmup!r}: expected a mapping with keys kp, ki (ranges) and noise")
        model.warmup = PIWarmup(cfg["n_envs"], cfg["env_kwargs"], seed=cfg["seed"], **warmup)
    # the run folder is written only once everything above has been validated
    run.root.mkdir(parents=True, exist_ok=True)
    run.checkpoints.mkdir(exist_ok=True)
    if not resumed:
        write_config(run.config, resolved)
    with open(run.command, "a") as fh:
        fh.write(args.command + "\n")
    if args.device == "cuda" and str(model.device) == "cpu":
        print("[train] warning: CUDA not available, training on the CPU", file=sys.stderr)

    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    from agents.callbacks import PaperEvalCallback, StopOnSignal

    n_envs = cfg["n_envs"]
    stop = StopOnSignal()
    callbacks = CallbackList(
        [
            CheckpointCallback(
                save_freq=max(cfg["checkpoint_freq"] // n_envs, 1),
                save_path=str(run.checkpoints),
                name_prefix="ckpt",
                save_replay_buffer=True,
                save_vecnormalize=True,
            ),
            PaperEvalCallback(
                eval_env, cfg["eval_freq"], run.root, seed=cfg["seed"], verbose=1, wob_kn=cfg.get("eval_wob_kn")
            ),
            stop,
        ]
    )
    total = int(cfg["n_timesteps"])
    remaining = total - int(model.num_timesteps)
    if remaining <= 0:
        print(
            f"[train] {run.root} already has {model.num_timesteps} >= {total} steps; nothing to do",
            flush=True,
        )
        return 0
    print(
        f"[train] {algo.upper()} on {cfg['env_id']} {json.dumps(cfg['env_kwargs'])}: {remaining} steps -> {run.root}",
        flush=True,
    )
    stop.install()
    t0 = time.perf_counter()
    try:
        model.learn(
            remaining,
            callback=callbacks,
            progress_bar=not args.no_progress,
            reset_num_timesteps=not resumed,
            tb_log_name=algo.upper(),
        )
    except KeyboardInterrupt:
        stop.stop_requested = True  # second Ctrl-C: fall through to the checkpoint below
    finally:
        stop.uninstall()
    wall = time.perf_counter() - t0
    if stop.stop_requested:
        c = save_checkpoint(model, run.checkpoints)
        print(
            f"[train] interrupted at {model.num_timesteps} steps; checkpoint {c.model} saved; continue with: "
            f"python train.py --resume {run.root}",
            flush=True,
        )
        return 130
    model.save(run.model)
    vn = model.get_vec_normalize_env()
    if vn is not None:
        vn.save(str(run.vecnormalize))
    save_checkpoint(model, run.checkpoints)
    done = model.num_timesteps - (total - remaining)
    print(
        f"[train] done: {model.num_timesteps} steps in {wall:.0f} s "
        f"({done / max(wall, 1e-9):.0f} env-steps/s); "
        f"final model {run.model}, best model {run.best_model}",
        flush=True,
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.command = command_line("train.py", None if argv is None else list(argv))
    try:
        return train(args)
    except CLIError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("train.py: interrupted before training started; nothing saved", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
