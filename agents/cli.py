"""``train.py``: one parser for every learner -- SAC / PPO (:mod:`agents.sb3.trainer`) and CMA-ES direct policy
search (:mod:`agents.direct.cli`) -- and ``main``, which hands the parsed arguments to the chosen family.

The shared flags (``--algo``, ``--env``, ``--env-kwargs``, ``-params``, ``-conf``, ``--seed``, ``--run-dir``,
``--resume``) mean the same for every learner. Each family's own flags are in its group of ``--help`` and
are refused, with one ``error:`` line, for the other family. ``--resume DIR`` without ``--algo`` continues
the run of the algorithm its ``config.yml`` names.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.config import ALGOS, add_kv_option
from agents.direct.config import ALGO as CMAES_ALGO
from agents.direct.config import BACKENDS
from agents.rundir import RunPaths, command_line
from agents.sb3.envs import VEC_ENV_KINDS
from drill_env import ENV_ID
from drill_env.cli import CLIError, OneLineErrorParser, guarded_main, print_error

PROG = "train.py"
DESCRIPTION = ("Train SAC or PPO (stable-baselines3), RecurrentPPO or TQC (sb3-contrib) or CMA-ES (direct policy "
               "search) on DrillString-v0, in a run "
               "folder that can be resumed.")
#: The groups of family-only flags in --help, and which learners they belong to.
SB3_GROUP, CMAES_GROUP = "SAC / PPO / RPPO / TQC (stable-baselines3, sb3-contrib)", "CMA-ES (--algo cmaes)"


def _sb3_arguments(g) -> None:
    g.add_argument("--gym-packages", nargs="*", default=[], metavar="MODULE",
                   help="extra modules to import first (they may register other env ids)")
    add_kv_option(g, "--eval-env-kwargs",
                  "override the paper scenario of the evaluation env (e.g. t_end=5 for a smoke test)")
    g.add_argument("-n", "--n-timesteps", "--timesteps", dest="timesteps", type=int, metavar="N",
                   help="total env steps (default: the YAML's n_timesteps; -1 too)")
    g.add_argument("--n-envs", type=int, metavar="N", help="parallel envs (default: the YAML's n_envs)")
    g.add_argument("-f", "--log-folder", metavar="DIR",
                   help="rl-zoo layout: the run folder is DIR/<algo>/<env id>_<N>, N the next free number")
    g.add_argument("--device", choices=("cpu", "cuda", "auto"), default="cpu", help="torch device")
    g.add_argument("--vec-env", choices=VEC_ENV_KINDS,
                   help="training VecEnv: native (the env's vector env; default where there is one), dummy, subproc")
    g.add_argument("--eval-freq", type=int, metavar="N",
                   help="env steps between paper-scenario evaluations (YAML eval_freq; -1: none)")
    g.add_argument("--eval-episodes", type=int, metavar="N",
                   help="episodes per evaluation, reset seeds seed..seed+N-1 (YAML eval_episodes, else 1)")
    g.add_argument("--n-eval-envs", type=int, metavar="N",
                   help="evaluation episodes run N at a time on the native vector env (YAML n_eval_envs, else 1)")
    g.add_argument("--save-freq", "--checkpoint-freq", dest="checkpoint_freq", type=int, metavar="N",
                   help="env steps between checkpoints (YAML checkpoint_freq; -1: only the final and interrupt ones)")
    g.add_argument("--log-interval", type=int, default=-1, metavar="N",
                   help="SB3 log interval (episodes for SAC, rollouts for PPO; -1: SB3's default)")
    g.add_argument("-tb", "--tensorboard-log", metavar="DIR",
                   help="TensorBoard folder (default: <run>/tb; '' for none)")
    g.add_argument("--torch-threads", type=int, default=1, metavar="N",
                   help="torch intra-op threads (1 is fastest for these small nets on a shared machine)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 log level")
    g.add_argument("--optimize", type=int, metavar="N_TRIALS",
                   help="Optuna search (TPE, seed --seed; median pruning) of N_TRIALS trials over the search space of "
                   "agents/sb3/optimize.py, then confirmation of the best on the full horizon; study and best.yml in "
                   "--run-dir (the same command resumes it)")
    g.add_argument("--optimize-timesteps", type=int, default=100_000, metavar="N",
                   help="env steps of each search trial (the short horizon)")
    g.add_argument("--optimize-seeds", type=int, default=1, metavar="K",
                   help="training seeds per search trial (--seed, --seed+1, ...); a trial's value is the worst of "
                   "their best selection scores (robust to a seed that fails)")
    g.add_argument("--confirm-top", type=int, default=3, metavar="K", help="trials confirmed on the full horizon")
    g.add_argument("--confirm-timesteps", type=int, metavar="N",
                   help="env steps of each confirmation run (default: the YAML's n_timesteps)")


def _cmaes_arguments(g) -> None:
    g.add_argument("--generations", type=int, metavar="N", help="total generations (default: the YAML's)")
    g.add_argument("--init", metavar="{zero,pi,dynwob,PATH}",
                   help="starting policy: zero (from scratch), pi (paper Table 3 PI, warm start), dynwob (paper "
                   "section 4.3, warm start) or PATH of a direct policy with the same policy config (warm start "
                   "from an earlier search); torque=SRC,wob=SRC takes each action's law from one of those "
                   "(linear policies); default: the YAML's")
    g.add_argument("--checkpoint-every", type=int, metavar="K", help="generations between checkpoints")
    g.add_argument("--max-minutes", type=float, metavar="M", help="stop (with a checkpoint) after M minutes")
    g.add_argument("--max-cpu-minutes", type=float, metavar="M",
                   help="stop (with a checkpoint) after M minutes of the process's CPU time (time.process_time; on a "
                   "shared machine the proxy for wall time on a quiet one); with --max-minutes, whichever comes first")
    g.add_argument("--backend", choices=BACKENDS, default="local", help="where a generation is evaluated")
    g.add_argument("--ray-address", metavar="ADDR", help="Ray cluster to join (default: start a local one)")
    g.add_argument("--ray-cpus", type=int, metavar="N", help="CPUs of the local Ray instance (default: all)")


def _family_group(p, title: str, add) -> dict[str, tuple[str, object]]:
    """Add a family's flags as a group whose values stay absent unless given; {dest: (flag, default)}."""
    g = p.add_argument_group(title)
    before = len(p._actions)
    add(g)
    out = {}
    for action in p._actions[before:]:
        out[action.dest] = (action.option_strings[-1] if action.dest != "timesteps" else "-n", action.default)
        if action.default not in (None, False, []) and action.help:  # --help still names the default
            action.help += f" (default: {action.default})"
        action.default = argparse.SUPPRESS
    return out


def build_parser() -> tuple[argparse.ArgumentParser, dict, dict]:
    """(the parser, {dest: (flag, default)} of the SAC / PPO flags, the same of the CMA-ES flags)."""
    p = OneLineErrorParser(prog=PROG, description=DESCRIPTION)
    p.add_argument("--algo", choices=(*ALGOS, CMAES_ALGO), help="algorithm (required unless --resume)")
    p.add_argument("--env", default=ENV_ID, help="gymnasium env id (the YAML section to read)")
    add_kv_option(p, "--env-kwargs", "env kwargs on top of the YAML's env_kwargs (values parsed as YAML: 0.1, true, "
                  "[1, 2]); for SAC / PPO an explicit wob_kn/rpm/initial_rpm replaces the YAML's randomization of it")
    add_kv_option(p, ("-params", "--params"), "override algorithm hyperparameters or trainer settings, e.g. "
                  "learning_starts=100 learning_rate:lin_1e-3 'policy_kwargs={net_arch: [16]}'; popsize=8 "
                  "'policy={class: mlp}' (cmaes)")
    p.add_argument("-conf", "--conf-file", "--hyperparams", dest="hyperparams", metavar="YAML",
                   help="hyperparameter YAML (default: agents/hyperparams/<algo>.yml)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the envs and the model (CMA-ES: of its sampler and the env resets), in [0, 2**31 - 1]")
    p.add_argument("--run-dir", metavar="DIR", help="run folder (default: runs/<algo>_<timestamp>)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its latest usable checkpoint")
    sb3 = _family_group(p, SB3_GROUP, _sb3_arguments)
    cma = _family_group(p, CMAES_GROUP, _cmaes_arguments)
    return p, sb3, cma


def run_algo(args) -> str | None:
    """The learner of the command line: ``--algo``, else the algorithm of the ``--resume`` run's config.yml
    (None when it cannot be read: the SB3 trainer reports that run)."""
    if args.algo or not args.resume:
        return args.algo
    import yaml

    try:
        cfg = yaml.safe_load(RunPaths(Path(args.resume)).config.read_text())
    except (OSError, yaml.YAMLError):
        return None
    return cfg.get("algo") if isinstance(cfg, dict) else None


def _settle(args, mine: dict, other: dict, other_name: str, algo: str | None) -> None:
    """Refuse the other family's flags; give this family's flags their defaults."""
    for dest, (flag, _) in other.items():
        if hasattr(args, dest) and dest not in mine:
            raise CLIError(f"{flag} is a {other_name} option; not with {f'--algo {algo}' if algo else 'this run'}")
    for dest, (_, default) in mine.items():
        if not hasattr(args, dest):
            setattr(args, dest, default)


def main(argv: list[str] | None = None) -> int:
    parser, sb3, cma = build_parser()
    args = parser.parse_args(argv)
    args.command = command_line(PROG, None if argv is None else list(argv))
    try:
        algo = run_algo(args)
        if algo == CMAES_ALGO:
            _settle(args, cma, sb3, "SAC / PPO", algo)
        else:
            _settle(args, sb3, cma, "CMA-ES", algo)
    except CLIError as exc:
        print_error(PROG, str(exc))
        return 2
    if algo == CMAES_ALGO:
        from agents.direct.cli import train as fn
    elif getattr(args, "optimize", None) is not None:
        from agents.sb3.optimize import optimize as fn
    else:
        from agents.sb3.trainer import train as fn
    return guarded_main(PROG, fn, args, interrupted="interrupted before training started; nothing saved")


if __name__ == "__main__":
    sys.exit(main())
