"""``train.py --algo cmaes``: the parser of the CMA-ES trainer, its run folder opened or resumed, and ``main``."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

from agents.config import (
    read_config,
)
from agents.direct.algorithm import CMAES
from agents.direct.checkpoints import TrainState, resume_state
from agents.direct.config import ALGO, DEFAULTS, resolve_config, validate
from agents.rundir import RunPaths
from drill_env.cli import CLIError

# --------------------------------------------------------------------------------------------------
# command line


def open_run(args) -> tuple[RunPaths, dict[str, Any], TrainState | None]:
    if args.resume is not None:
        run = RunPaths(Path(args.resume))
        if not run.root.is_dir():
            raise CLIError(f"--resume: no such run folder {args.resume!r}")
        cfg = read_config(run.config)
        if cfg.get("algo") != ALGO:
            raise CLIError(f"--resume: {args.resume!r} is not a cmaes run (algo {cfg.get('algo')!r})")
        if args.env_kwargs or args.params or args.init or args.hyperparams:
            raise CLIError("--resume continues the run's own config; --env-kwargs/--params/--init/--hyperparams "
                           "not allowed")
        missing = sorted(set(DEFAULTS) - set(cfg))
        if missing:
            raise CLIError(f"{run.config}: not a complete cmaes run config (no {missing[0]!r})")
        try:
            validate(cfg)
        except CLIError as exc:
            raise CLIError(f"{run.config}: {exc}") from None
        if args.generations is not None:
            cfg["generations"] = args.generations
        if args.checkpoint_every is not None:
            cfg["checkpoint_every"] = args.checkpoint_every
        validate(cfg)
        state = resume_state(run.checkpoints, warn=lambda m: print(f"[cmaes] {m}", file=sys.stderr, flush=True))
        if state is None:
            raise CLIError(f"--resume: no checkpoint in {str(run.checkpoints)!r}")
        return run, cfg, state
    if not args.algo:
        raise CLIError("--algo is required unless --resume is given")
    cfg = resolve_config(args)
    run = RunPaths(Path(args.run_dir) if args.run_dir else Path("runs") / f"{ALGO}_{time.strftime('%Y%m%d-%H%M%S')}")
    check_run_dir(run.root)
    if run.config.exists():
        raise CLIError(f"--run-dir {str(run.root)!r} already holds a run; use --resume or another folder")
    return run, cfg, None


def check_run_dir(root: Path) -> None:
    """CLIError unless ``root`` is, or can be made, a folder: neither it nor its nearest existing parent a file."""
    p = root
    while not p.exists() and p != p.parent:
        p = p.parent
    if p.exists() and not p.is_dir():
        what = "--run-dir" if p == root else f"--run-dir {str(root)!r}: its parent"
        raise CLIError(f"{what} {str(p)!r} is a file, not a folder")


def train(args, log=print) -> int:
    run, cfg, state = open_run(args)
    for flag, v in (("--max-minutes", args.max_minutes), ("--max-cpu-minutes", args.max_cpu_minutes)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise CLIError(f"{flag} = {v} is out of range; allowed: number > 0")
    if args.backend != "ray" and (args.ray_address or args.ray_cpus):
        raise CLIError("--ray-address / --ray-cpus need --backend ray")
    algo = CMAES(cfg, run.root, args.backend, args.ray_address, args.ray_cpus, log=log)
    return algo.learn(args.max_minutes, state=state, command=args.command,
                      max_cpu_minutes=args.max_cpu_minutes).exit_code
