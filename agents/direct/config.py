"""CMA-ES direct policy search (``train.py --algo cmaes``): the trainer's settings -- defaults, the hyperparameter
YAML section, ``--params``, checks -- and the env and policy configs they give."""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path
from typing import Any

from agents.config import (
    check_seed,
    default_hyperparams_path,
    parse_kv,
    read_yaml_section,
)
from agents.direct.features import INITS, PolicyConfig
from agents.direct.policy import policy_file
from agents.rundir import numbered_files
from drill_env.cli import CLIError
from drill_env.files import display_path
from drill_env.protocol import SELECTIONS, TRAIN_RANDOMIZE, TRAINING_GRID, V0_ID, selection_cases

ALGO = "cmaes"
PROG = "train.py"
BACKENDS = ("local", "ray")
CKPT_RE = re.compile(r"^cma_gen_(\d+)\.pkl$")
CKPT_FORMAT = "drill_env.cmaes_checkpoint/1"
MEAN_POLICY_FILE = "mean_policy.json"
PROGRESS_FILE = "progress.csv"
#: A run's snapshots of best_policy.json (``gen_<G>.json``, :meth:`agents.direct.trainer.Trainer._snapshot`).
SNAPSHOT_DIR = "snapshots"
SNAPSHOT_RE = re.compile(r"^gen_(\d+)\.json$")
#: The trainer's config keys (a hyperparameter YAML section, ``--params``) and their defaults.
DEFAULTS: dict[str, Any] = {
    "generations": 100,
    "popsize": None,  # None: cma's default 4 + floor(3 ln P)
    "sigma0": 0.05,
    "init": "dynwob",
    "policy": {},
    "train_scenarios": {"wob_kn": [100.0, 120.0, 140.0, 160.0], "rpm": [80.0, 100.0, 120.0]},
    "env_kwargs": {},
    "penalties": {"torque_rate": 0.0, "wob_rate": 0.0, "rop_shortfall": 0.0, "rop_floor": 0.0},
    "eval_mean": True,
    "resample_seeds": False,
    "checkpoint_every": 1,
    "keep_checkpoints": 3,
    "plateau_generations": 0,
    "plateau_tol": 1e-4,
    "cma_options": {},
    # restarts (IPOP / BIPOP, Auger & Hansen 2005, Hansen 2009) when cma stops or the plateau rule fires
    "restarts": 0,  # how many
    "incpopsize": 2,  # IPOP: popsize x this at each large-population restart
    "bipop": False,  # BIPOP: alternate large-population and small-population (smaller sigma) restarts
    "restart_from": "start",  # "start": generation 0's mean (IPOP's own); "best": the best candidate so far
    # model selection on a protocol selection set (drill_env.protocol.SELECTIONS; null: the best training fitness)
    "selection": None,
    "selection_episodes": 16,
    "selection_every": 10,
    # every generation, the generation's best candidate also on the paper cases (the four paper WOBs, 100 rpm,
    # the env's nominal start and friction, the env's 100-s horizon whatever the training t_end):
    # progress.csv's J_paper_<W>kN / rop_paper_<W>kN, what the time to beat the baselines reads
    "record_paper": False,
    # per-parameter initial step sizes: sigma0 x the factor of the first key contained in the parameter's name
    # (agents.direct.features.PolicyConfig.param_names, e.g. {startup: 5, bias: 5}); cma's CMA_stds
    "sigma_scale": {},
    # the fitness over the training scenarios: "mean" of J + penalties, or "relative": the mean of each scenario's
    # J + penalties over the start's (generation 0's mean, scored once), so that every scenario counts by how much
    # it improves -- as "beats the baseline at every WOB" does -- not by its size
    "fitness": "mean",
}
PENALTY_KEYS = ("torque_rate", "wob_rate", "rop_shortfall", "rop_floor")


def snapshot_files(run_dir: str | Path) -> list[tuple[int, Path]]:
    """The snapshots of a cmaes run folder as (generations, path), oldest first (empty without any)."""
    return numbered_files(Path(run_dir) / SNAPSHOT_DIR, SNAPSHOT_RE)[::-1]


class Interrupted(Exception):
    """A stop was requested while a generation was being evaluated."""


# --------------------------------------------------------------------------------------------------
# config


def load_section(path: Path, env_id: str) -> dict[str, Any]:
    """The ``env_id`` section of a cmaes hyperparameter YAML, keys checked; CLIError otherwise."""
    section = read_yaml_section(path, env_id)
    check_keys(section, f"--hyperparams: {path} [{env_id}]")
    return section


def check_keys(d: dict[str, Any], where: str) -> None:
    unknown = sorted(set(d) - set(DEFAULTS))
    if unknown:
        raise CLIError(f"{where} has unknown key {unknown[0]!r}; allowed: {', '.join(DEFAULTS)}")


def scenarios_of(cfg: dict[str, Any]) -> list[tuple[float, ...]]:
    """The training scenarios: every WOB_ref (kN) with every omega_ref (rpm) -- and with every initial speed
    (rpm) when ``train_scenarios`` gives ``initial_rpm`` -- as (WOB, rpm) or (WOB, rpm, initial rpm) tuples.
    ``train_scenarios: train`` is every node of the protocol's training grid
    (:data:`drill_env.protocol.TRAINING_GRID`: 4 WOBs x 4 rpms x 3 initial speeds = 48)."""
    ts = cfg["train_scenarios"]
    if ts == TRAIN_RANDOMIZE:
        g = TRAINING_GRID
        ts = {"wob_kn": g.wob_kn, "rpm": g.rpm, "initial_rpm": g.initial_rpm}
    if not isinstance(ts, dict) or set(ts) - {"wob_kn", "rpm", "initial_rpm"} or not ts.get("wob_kn") \
            or not ts.get("rpm") or ("initial_rpm" in ts and not ts["initial_rpm"]):
        raise CLIError(f"train_scenarios = {ts!r} is not allowed; allowed: {TRAIN_RANDOMIZE!r} (the protocol's "
                       f"training grid) or {{wob_kn: [kN, ...], rpm: [rpm, ...]}}, optionally with initial_rpm: "
                       f"[rpm, ...]")
    try:
        if "initial_rpm" in ts:
            return [(float(w), float(r), float(i)) for w in ts["wob_kn"] for r in ts["rpm"] for i in ts["initial_rpm"]]
        return [(float(w), float(r)) for w in ts["wob_kn"] for r in ts["rpm"]]
    except (TypeError, ValueError):
        raise CLIError(f"train_scenarios = {ts!r}: WOBs and rpms must be numbers") from None


def grid_env_kwargs(cfg: dict[str, Any], env_id: str) -> dict[str, Any]:
    """The env kwargs of a config: with ``train_scenarios: train`` on ``DrillString-v0`` and no ``randomize``
    given, the grid's continuous part is added -- friction factors in [0.85, 1.15] drawn from each reset
    seed (``randomize: {friction_scale: 0.15}``); the rig draws its own."""
    kw = dict(cfg["env_kwargs"] or {})
    if cfg["train_scenarios"] == TRAIN_RANDOMIZE and env_id == V0_ID and "randomize" not in kw:
        kw["randomize"] = {"friction_scale": TRAINING_GRID.friction_scale}
    return kw


def selection_scenarios(cfg: dict[str, Any]) -> tuple[tuple[dict[str, Any], ...], list[int]]:
    """The selection set of a config (``selection``, ``selection_episodes``): per episode its reset options
    (``train-grid``: ``randomize="train"``; ``env-random``: none, the env's own randomization) and its reset
    seed from :data:`drill_env.protocol.SELECTION_SEEDS`; on the training env's horizon."""
    cases = selection_cases(cfg["selection"], cfg.get("env_id", V0_ID), int(cfg["selection_episodes"]))
    return (tuple({k: v for k, v in c.env_kwargs.items() if k != "t_end"} for c in cases),
            [c.seed for c in cases])


def scenario_options(sc: tuple[float, ...] | dict[str, Any]) -> dict[str, Any]:
    """The reset options of one scenario: a training scenario (:func:`scenarios_of`) pins its WOB_ref,
    omega_ref (and initial speed) -- what the env still randomizes (friction, lags) is drawn from the reset
    seed; a mapping (a selection case) is the options themselves."""
    if isinstance(sc, dict):
        return dict(sc)
    return dict(zip(("wob_kn", "rpm", "initial_rpm")[:len(sc)], sc, strict=True))


def validate(cfg: dict[str, Any]) -> None:
    """CLIError naming the first bad trainer setting."""

    def integer(key, lo):
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise CLIError(f"{key} = {v!r} is out of range; allowed: integer >= {lo}")

    integer("generations", 1)
    integer("checkpoint_every", 1)
    integer("keep_checkpoints", 1)
    integer("plateau_generations", 0)
    integer("restarts", 0)
    integer("incpopsize", 1)
    if not isinstance(cfg["bipop"], bool):
        raise CLIError(f"bipop must be true or false, got {cfg['bipop']!r}")
    if cfg["fitness"] not in ("mean", "relative"):
        raise CLIError(f"fitness = {cfg['fitness']!r} is not allowed; allowed: mean, relative")
    if cfg["restart_from"] not in ("start", "best"):
        raise CLIError(f"restart_from = {cfg['restart_from']!r} is not allowed; allowed: start, best")
    integer("selection_episodes", 1)
    integer("selection_every", 1)
    if cfg["selection"] is not None and cfg["selection"] not in SELECTIONS:
        raise CLIError(f"selection = {cfg['selection']!r} is not allowed; allowed: {', '.join(SELECTIONS)} (or null: "
                       f"the best training fitness)")
    if cfg["popsize"] is not None:
        integer("popsize", 2)
    for key in ("sigma0", "plateau_tol"):
        s = cfg[key]
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (math.isfinite(s) and s > 0):
            raise CLIError(f"{key} = {s!r} is out of range; allowed: number > 0")
    _check_init(cfg["init"])
    pen = cfg["penalties"] or {}
    if not isinstance(pen, dict) or set(pen) - set(PENALTY_KEYS):
        raise CLIError(f"penalties = {pen!r}: allowed keys {', '.join(PENALTY_KEYS)}")
    for k, v in pen.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
            raise CLIError(f"penalties.{k} = {v!r} is out of range; allowed: number >= 0")
    sc = cfg["sigma_scale"] or {}
    if not isinstance(sc, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                           and math.isfinite(v) and v > 0 for v in sc.values()):
        raise CLIError(f"sigma_scale = {sc!r}: expected {{name part: factor > 0, ...}}")
    for key in ("policy", "env_kwargs", "cma_options"):
        if not isinstance(cfg[key] or {}, dict):
            raise CLIError(f"{key} = {cfg[key]!r}: expected a mapping")
    for key in ("eval_mean", "resample_seeds", "record_paper"):
        if not isinstance(cfg[key], bool):
            raise CLIError(f"{key} must be true or false, got {cfg[key]!r}")
    scenarios_of(cfg)
    if "seed" in cfg:  # a run config (config.yml) also holds the seed and the env id
        check_seed(cfg["seed"], "seed")
    if "env_id" in cfg and not (isinstance(cfg["env_id"], str) and cfg["env_id"]):
        raise CLIError(f"env_id = {cfg['env_id']!r}: expected an env id such as DrillString-v0")


def resolve_config(args) -> dict[str, Any]:
    """The full config of a new run: the defaults, the YAML section, then the command-line overrides."""
    hp_path = Path(args.hyperparams) if args.hyperparams else default_hyperparams_path(ALGO)
    section = load_section(hp_path, args.env)
    over = parse_kv(args.params, "--params")
    check_keys(over, "--params")
    cfg = copy.deepcopy(DEFAULTS)
    for src in (section, over):
        for k, v in src.items():
            if k in ("policy", "penalties", "cma_options", "env_kwargs", "sigma_scale") and isinstance(v, dict):
                cfg[k] = {**(cfg[k] or {}), **v}
            else:
                cfg[k] = v
    cfg["env_kwargs"] = {**(cfg["env_kwargs"] or {}), **parse_kv(args.env_kwargs, "--env-kwargs")}
    if args.generations is not None:
        cfg["generations"] = args.generations
    if args.init is not None:
        cfg["init"] = args.init
    if args.checkpoint_every is not None:
        cfg["checkpoint_every"] = args.checkpoint_every
    cfg["env_kwargs"] = grid_env_kwargs(cfg, args.env)
    cfg["penalties"] = {k: float((cfg["penalties"] or {}).get(k, 0.0)) for k in PENALTY_KEYS} | {
        k: v for k, v in (cfg["penalties"] or {}).items() if k not in PENALTY_KEYS}
    validate(cfg)
    return {"algo": ALGO, "env_id": args.env, "seed": args.seed, "hyperparams_file": display_path(hp_path),
            "warm_started": cfg["init"] != "zero", **cfg}


def env_config(env_id: str, env_kwargs: dict[str, Any]):
    """The EnvConfig of the training env (validates the kwargs: CLIError naming the bad one)."""
    import gymnasium as gym

    import drill_env  # noqa: F401 -- registers the ids

    try:
        env = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", **env_kwargs)
    except gym.error.Error as exc:
        raise CLIError(f"env {env_id!r}: {exc}") from None
    except (ValueError, TypeError) as exc:
        raise CLIError(f"env kwargs {env_kwargs}: {exc}") from None
    try:
        return env.unwrapped.config if hasattr(env, "unwrapped") else env.config
    finally:
        env.close()


def check_scenarios(cfg: dict[str, Any], ec) -> None:
    """CLIError unless every training scenario is a valid reset of the env of ``ec`` (its EnvConfig): WOB_ref
    and omega_ref in the env's ranges (checked before the run folder exists, not at the first reset)."""
    for sc in scenarios_of(cfg):
        try:
            ec.with_options(scenario_options(sc))
        except (ValueError, TypeError) as exc:
            raise CLIError(f"train_scenarios: {exc}") from None


def policy_config(cfg: dict[str, Any]) -> PolicyConfig:
    """The policy of a run config, with the env interface (tick, torque range, WOB span) of its env; the
    training scenarios checked against that env (:func:`check_scenarios`)."""
    ec = env_config(cfg["env_id"], cfg["env_kwargs"])
    check_scenarios(cfg, ec)
    try:
        return PolicyConfig.from_dict({**(cfg["policy"] or {}), "control_dt": ec.control_dt,
                                       "torque_max_knm": ec.torque_max_knm, "wob_offset_frac": ec.wob_offset_frac,
                                       "obs_mode": ec.obs_mode})
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def init_sources(init: str) -> dict[str, str] | None:
    """``torque=SRC,wob=SRC`` (each action's row of Theta from its own source) as {action: SRC}; None for a
    single source."""
    if "=" not in str(init):
        return None
    out = {}
    for part in str(init).split(","):
        k, _, v = part.partition("=")
        out[k.strip()] = v.strip()
    return out


def _check_init(init: str) -> None:
    srcs = init_sources(init)
    for src in (srcs.values() if srcs else [init]):
        if src not in INITS and policy_file(src) is None:
            raise CLIError(f"init = {init!r} is not allowed; allowed: {', '.join(INITS)}, a direct policy (policy "
                           ".json, cmaes run folder or shipped folder) of the same policy config, or "
                           "torque=SRC,wob=SRC (each action's row from one of those)")
    if srcs and set(srcs) - set(("torque", "wob")):
        raise CLIError(f"init = {init!r}: per-action sources are named torque= and wob=")
