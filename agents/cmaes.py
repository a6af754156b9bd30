"""Direct policy search with CMA-ES on the native vector env: ``python train.py --algo cmaes``.

Examples::

    python train.py --algo cmaes                                    # agents/hyperparams/cmaes.yml
    python train.py --algo cmaes --init zero --generations 50 --params popsize=12 'policy={class: mlp}'
    python train.py --algo cmaes --env-kwargs t_end=5 --generations 3 --run-dir runs/cmaes_smoke
    python train.py --algo cmaes --backend ray --ray-address auto   # a generation's chunks on a Ray cluster
    python train.py --resume runs/cmaes_20250101-120000 --generations 400

**What is searched.** The parameters of one direct policy (:mod:`agents.direct_policy`: linear on a feature
map of the surface observation with a short history, or a small MLP; optionally scheduled on WOB_ref and
omega_ref) for all training scenarios at once, with the ``cma`` package's ``CMAEvolutionStrategy``
(ask / tell).

**One batched call per generation.** A generation's candidates (plus the distribution mean, reported as
``J_mean_policy``), times the training scenarios, are the rows of ONE native vector env
(``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``): row c S + s runs candidate c on
scenario s. Each scenario's rows are started by one ``reset(options={"wob_kn", "rpm", "reset_mask"})`` (a
loop over the scenarios, not the candidates), then every tick is one :func:`agents.direct_policy.act` on
all rows -- parameters of shape (rows, P) -- and one ``step``. ``--backend ray`` splits the candidates into
chunks, each chunk the same batched evaluation in a Ray task (:class:`RayEvaluator`).

**Fitness** (lower is better): the mean over the training scenarios of J plus the optional penalties.
J is eq. (5) as ``evaluate.py`` reports it (the trapezoidal mean of |w_b - w_ref| / w_ref over the
samples t_0..t_N, :mod:`drill_env.metrics`), computed from the env's ``reward_deviation`` terms (the
rectangle-rule mean of the reward, -J_rect, plus the end correction (e_0 - e_N) / (2N)), so env reward
penalties never enter it. Penalties (``penalties`` in the config, default 0): ``torque_rate`` and
``wob_rate`` times the mean |change of the action| per tick of that channel; ``rop_shortfall`` times
max(0, ``rop_floor`` - ROP ratio), the ROP ratio mean(WOB w_b) / (WOB_ref w_ref) of the episode (rectangle
rule over the ticks; :func:`drill_env.metrics.rop_ratio` is its trapezoidal twin) -- so a policy cannot buy J
by drilling with less WOB (the issue 10 rule "ROP ratio >= the baseline's").

**Run folder** (the SB3 agents' layout, :mod:`agents.rundir`): ``config.yml``, ``command.txt`` (one line
per start / resume), ``tb/`` (TensorBoard: ``train/fitness_best``, ``train/fitness_mean``, ``train/J_best``,
``train/J_best_<W>kN`` (the generation's best candidate, mean over the training rpms), ``train/J_mean_policy``
and per WOB, ``train/J_best_so_far``, ``train/sigma``, ``time/*``), ``progress.csv`` (the same, one row a
generation), ``checkpoints/cma_gen_<G>.pkl`` (the pickled ``CMAEvolutionStrategy``, the generation count, the state
of its random generator (:class:`SeededRandn`, seeded with ``--seed``), the best so far; every ``checkpoint_every``
generations and on every stop), ``best_policy.json`` (the best candidate seen: the policy file that
``evaluate.py`` loads), ``mean_policy.json`` (the distribution mean at the last checkpoint), ``best.json``.

**Stopping.** After ``generations`` generations; ``--max-minutes`` of wall time in this invocation;
``plateau_generations`` generations without an improvement of the best fitness by ``plateau_tol``; or
cma's own termination criteria. SIGINT (Ctrl-C) and SIGTERM abort the running generation and write a
checkpoint of the state before it (``--resume`` re-runs it identically); exit code 130. A second signal
interrupts at once. Exit code 2 with one ``error:`` line on bad input.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import os
import pickle
import re
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.config import (
    add_kv_option,
    default_hyperparams_path,
    parse_kv,
    read_config,
    read_yaml_section,
    write_config,
)
from agents.direct_policy import (
    INITS,
    RUN_POLICY_FILE,
    DirectPolicy,
    PolicyConfig,
    act,
    initial_params,
    load_policy_file,
    new_history,
    policy_file,
)
from agents.rundir import RunPaths, append_csv_row, command_line, write_timing
from drill_env import ENV_ID
from drill_env.cli import EXIT_INTERRUPTED, CLIError, OneLineErrorParser, StopFlag, guarded_main
from drill_env.files import atomic_output, display_path

ALGO = "cmaes"
PROG = "train.py"
BACKENDS = ("local", "ray")
CKPT_RE = re.compile(r"^cma_gen_(\d+)\.pkl$")
CKPT_FORMAT = "drill_env.cmaes_checkpoint/1"
MEAN_POLICY_FILE = "mean_policy.json"
PROGRESS_FILE = "progress.csv"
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
}
PENALTY_KEYS = ("torque_rate", "wob_rate", "rop_shortfall", "rop_floor")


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


def scenarios_of(cfg: dict[str, Any]) -> list[tuple[float, float]]:
    """The (WOB_ref kN, omega_ref rpm) training scenarios: every WOB with every rpm."""
    ts = cfg["train_scenarios"]
    if not isinstance(ts, dict) or set(ts) - {"wob_kn", "rpm"} or not ts.get("wob_kn") or not ts.get("rpm"):
        raise CLIError(f"train_scenarios = {ts!r}: expected {{wob_kn: [kN, ...], rpm: [rpm, ...]}}")
    try:
        return [(float(w), float(r)) for w in ts["wob_kn"] for r in ts["rpm"]]
    except (TypeError, ValueError):
        raise CLIError(f"train_scenarios = {ts!r}: WOBs and rpms must be numbers") from None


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
    if cfg["popsize"] is not None:
        integer("popsize", 2)
    s = cfg["sigma0"]
    if isinstance(s, bool) or not isinstance(s, (int, float)) or not (math.isfinite(s) and s > 0):
        raise CLIError(f"sigma0 = {s!r} is out of range; allowed: number > 0")
    _check_init(cfg["init"])
    pen = cfg["penalties"] or {}
    if not isinstance(pen, dict) or set(pen) - set(PENALTY_KEYS):
        raise CLIError(f"penalties = {pen!r}: allowed keys {', '.join(PENALTY_KEYS)}")
    for k, v in pen.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
            raise CLIError(f"penalties.{k} = {v!r} is out of range; allowed: number >= 0")
    for key in ("policy", "env_kwargs", "cma_options"):
        if not isinstance(cfg[key] or {}, dict):
            raise CLIError(f"{key} = {cfg[key]!r}: expected a mapping")
    for key in ("eval_mean", "resample_seeds"):
        if not isinstance(cfg[key], bool):
            raise CLIError(f"{key} must be true or false, got {cfg[key]!r}")
    scenarios_of(cfg)


def resolve_config(args) -> dict[str, Any]:
    """The full config of a new run: the defaults, the YAML section, then the command-line overrides."""
    hp_path = Path(args.hyperparams) if args.hyperparams else default_hyperparams_path(ALGO)
    section = load_section(hp_path, args.env)
    over = parse_kv(args.params, "--params")
    check_keys(over, "--params")
    cfg = copy.deepcopy(DEFAULTS)
    for src in (section, over):
        for k, v in src.items():
            if k in ("policy", "penalties", "cma_options", "env_kwargs") and isinstance(v, dict):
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


def policy_config(cfg: dict[str, Any]) -> PolicyConfig:
    """The policy of a run config, with the env interface (tick, torque range, WOB span) of its env."""
    ec = env_config(cfg["env_id"], cfg["env_kwargs"])
    try:
        return PolicyConfig.from_dict({**(cfg["policy"] or {}), "control_dt": ec.control_dt,
                                       "torque_max_knm": ec.torque_max_knm, "wob_offset_frac": ec.wob_offset_frac,
                                       "obs_mode": ec.obs_mode})
    except ValueError as exc:
        raise CLIError(str(exc)) from None


# --------------------------------------------------------------------------------------------------
# the batched evaluation of a population


@dataclass(frozen=True)
class EvalSpec:
    """What every evaluation of a run shares (picklable, for Ray tasks)."""

    env_id: str
    env_kwargs: dict[str, Any]
    scenarios: tuple[tuple[float, float], ...]
    policy: dict[str, Any]
    penalties: dict[str, float] = field(default_factory=dict)
    parallel: bool | None = None  #: the vector env's numba threads (None: its own rule)

    def key(self) -> str:
        return json.dumps(asdict(self), sort_keys=True, default=str)


@dataclass
class EvalResult:
    """J and penalty per candidate and scenario, shape (C, S); env steps taken."""

    J: np.ndarray
    penalty: np.ndarray
    env_steps: int
    wall_s: float
    rop: np.ndarray | None = None  #: ROP ratio per candidate and scenario (rectangle rule)

    @property
    def fitness(self) -> np.ndarray:
        return (self.J + self.penalty).mean(axis=1)

    @staticmethod
    def concat(parts: list[EvalResult]) -> EvalResult:
        rop = None if any(p.rop is None for p in parts) else np.concatenate([p.rop for p in parts])
        return EvalResult(np.concatenate([p.J for p in parts]), np.concatenate([p.penalty for p in parts]),
                          sum(p.env_steps for p in parts), max((p.wall_s for p in parts), default=0.0), rop)


def j_index(sum_e, e0, e_last, n_ticks: int):
    """J of eq. (5) as :func:`drill_env.metrics.compute` defines it (trapezoidal on t_0..t_N) from the
    deviations e_k = |w_b - w_ref| / w_ref: ``sum_e`` = e_1 + ... + e_N (accumulated tick by tick), e_0 at the
    reset, e_N the last."""
    return (sum_e + 0.5 * (e0 - e_last)) / n_ticks


class BatchEvaluator:
    """Candidates x scenarios in one native vector env (kept between calls of the same size)."""

    def __init__(self, spec: EvalSpec):
        self.spec = spec
        self.policy = PolicyConfig.from_dict(spec.policy)
        self._env = None
        self._n = 0

    def env(self, n: int):
        if self._env is None or self._n != n:
            import gymnasium as gym

            import drill_env  # noqa: F401

            if self._env is not None:
                self._env.close()
            kw = dict(self.spec.env_kwargs)
            if self.spec.parallel is not None:
                kw["parallel"] = self.spec.parallel
            self._env = gym.make_vec(self.spec.env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
            self._n = n
        return self._env

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None

    def evaluate(self, params: np.ndarray, seeds: list[int], stop=None) -> EvalResult:
        """J (and penalties) of every candidate (rows of ``params``, shape (C, P)) on every scenario, all in one
        vector env; scenario s is reset with seed ``seeds[s]`` for every candidate. ``stop()`` is polled
        every 100 ticks; True raises :class:`Interrupted`."""
        t0 = time.perf_counter()
        params = np.atleast_2d(np.asarray(params, dtype=np.float64))
        c, s_n = params.shape[0], len(self.spec.scenarios)
        n = c * s_n
        env = self.env(n)
        scen = np.tile(np.arange(s_n), c)  # row r = candidate r // S on scenario r % S
        rows = np.repeat(params, s_n, axis=0)
        seed_rows = [int(seeds[s]) for s in scen]
        e0 = np.zeros(n)
        ref_power = np.zeros(n)  # WOB_ref w_ref of each row
        obs = None
        u = env.unwrapped if hasattr(env, "unwrapped") else env
        for s, (wob, rpm) in enumerate(self.spec.scenarios):
            mask = scen == s
            obs, info = env.reset(seed=seed_rows, options={"wob_kn": wob, "rpm": rpm, "reset_mask": mask})
            w_ref = u.omega_ref
            e0[mask] = np.abs(info["omega_bit"][mask] - w_ref[mask]) / w_ref[mask]
            ref_power[mask] = (u.wob_ref * w_ref)[mask]
        cfg = self.policy
        n_ticks = int(u.max_episode_steps)
        hist = new_history(cfg, n)
        sum_e = np.zeros(n)
        e_last = np.zeros(n)
        live = np.ones(n, dtype=bool)
        pen = self.spec.penalties or {}
        w_tq, w_wob = float(pen.get("torque_rate", 0.0)), float(pen.get("wob_rate", 0.0))
        rate = np.zeros((n, 2)) if (w_tq or w_wob) else None
        prev = None
        sum_power = np.zeros(n)  # sum over ticks of WOB w_b
        steps = 0
        for k in range(n_ticks):
            if stop is not None and k % 100 == 0 and stop():
                raise Interrupted
            a = act(cfg, rows, obs, hist)
            if rate is not None:
                if prev is not None:
                    rate += np.where(live[:, None], np.abs(a.astype(np.float64) - prev), 0.0)
                prev = a.astype(np.float64)
            obs, _, term, trunc, info = env.step(a)
            steps += int(live.sum())
            e = -info["reward_deviation"]
            sum_e = np.where(live, sum_e + e, sum_e)
            e_last = np.where(live, e, e_last)
            sum_power = np.where(live, sum_power + info["wob"] * info["omega_bit"], sum_power)
            live &= ~(term | trunc)
            if not live.any():
                break
        J = j_index(sum_e, e0, e_last, n_ticks).reshape(c, s_n)
        penalty = np.zeros((c, s_n))
        if rate is not None:
            penalty = ((w_tq * rate[:, 0] + w_wob * rate[:, 1]) / n_ticks).reshape(c, s_n)
        rop = (sum_power / n_ticks / ref_power).reshape(c, s_n)
        w_rop = float(pen.get("rop_shortfall", 0.0))
        if w_rop:
            penalty = penalty + w_rop * np.maximum(0.0, float(pen.get("rop_floor", 0.0)) - rop)
        return EvalResult(J, penalty, steps, time.perf_counter() - t0, rop)


def episode_j(env, policy, seed: int | None = None, options: dict | None = None) -> float:
    """J of one episode of ``policy`` (SB3 ``predict``) on a single env (:func:`drill_env.rollout.run_episode`),
    accumulated exactly as :meth:`BatchEvaluator.evaluate` does (the reference its batched evaluation is
    tested against)."""
    from drill_env.rollout import run_episode

    traj = run_episode(env, policy, seed=seed, options=options, step_keys=("reward_deviation",))
    w_ref = traj["omega_ref"]
    e0 = abs(traj["omega_bit"][0] - w_ref) / w_ref
    sum_e, e_last = np.float64(0.0), np.float64(0.0)
    for d in traj["reward_deviation"]:
        e_last = np.float64(-d)
        sum_e = sum_e + e_last
    return float(j_index(sum_e, e0, e_last, traj["n_ticks"]))


# --------------------------------------------------------------------------------------------------
# Ray: a generation's candidates in chunks, each one batched evaluation in a Ray task

_WORKER_EVALUATORS: dict[str, BatchEvaluator] = {}


def _ray_evaluate(spec: EvalSpec, params: np.ndarray, seeds: list[int]) -> EvalResult:
    """One Ray task: a chunk of candidates through :meth:`BatchEvaluator.evaluate` (one numba thread; the
    worker keeps its vector env between generations)."""
    import numba

    numba.set_num_threads(1)
    key = spec.key()
    ev = _WORKER_EVALUATORS.get(key)
    if ev is None:
        ev = _WORKER_EVALUATORS[key] = BatchEvaluator(spec)
    return ev.evaluate(params, seeds)


class RayEvaluator:
    """:class:`BatchEvaluator`'s interface with the candidates split into ``chunks`` Ray tasks.

    With no address a local Ray instance of ``num_cpus`` CPUs is started (and shut down by :meth:`close`);
    with ``address`` an existing cluster is joined (every node needs this project installed). The helpers
    of the sweep's Ray backend (:mod:`baselines.sweep.ray_backend`) import Ray and check the address.
    """

    def __init__(self, spec: EvalSpec, address: str | None = None, num_cpus: int | None = None,
                 chunks: int | None = None):
        import logging

        from baselines.sweep.ray_backend import check_reachable, require_ray

        try:
            ray = require_ray()
        except ImportError as exc:
            raise CLIError(str(exc)) from None
        self.ray = ray
        self.started = False
        if not ray.is_initialized():
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
            common = {"logging_level": logging.ERROR, "log_to_driver": False}
            if address:
                try:
                    check_reachable(address)
                except ConnectionError as exc:
                    raise CLIError(str(exc)) from None
                ray.init(address=address, **common)
            else:
                ray.init(num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False, **common)
            self.started = True
        spec = EvalSpec(**{**asdict(spec), "parallel": False})
        self.spec = spec
        self.policy = PolicyConfig.from_dict(spec.policy)
        self.chunks = int(chunks or max(1, int(ray.cluster_resources().get("CPU", 1))))
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_ray_evaluate)
        self._spec_ref = ray.put(spec)

    def evaluate(self, params: np.ndarray, seeds: list[int], stop=None) -> EvalResult:
        ray = self.ray
        t0 = time.perf_counter()
        params = np.atleast_2d(np.asarray(params, dtype=np.float64))
        parts = [idx for idx in np.array_split(np.arange(params.shape[0]), min(self.chunks, params.shape[0]))]
        refs = [self._remote.remote(self._spec_ref, params[idx], list(seeds)) for idx in parts]
        pending = list(refs)
        try:
            while pending:
                _, pending = ray.wait(pending, num_returns=len(pending), timeout=0.5)
                if pending and stop is not None and stop():
                    raise Interrupted
        except (Interrupted, KeyboardInterrupt):
            for r in pending:
                ray.cancel(r, force=True)
            raise
        res = EvalResult.concat(ray.get(refs))
        res.wall_s = time.perf_counter() - t0
        return res

    def close(self) -> None:
        if self.started:
            self.ray.shutdown()
            self.started = False


# --------------------------------------------------------------------------------------------------
# checkpoints


class SeededRandn:
    """cma's ``randn`` option: standard normals of shape ``(lam, N)`` from the run's own numpy Generator.

    cma samples every candidate through its ``randn`` option (by default the legacy global
    ``np.random.randn``). Giving it this object instead keeps the search's randomness out of numpy's global
    state, where anything else in the process could draw from it, and inside the pickled strategy, so that a
    checkpoint resumes the very same sequence of candidates.
    """

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)

    @property
    def state(self) -> dict:
        return copy.deepcopy(self.rng.bit_generator.state)

    @state.setter
    def state(self, value: dict) -> None:
        self.rng.bit_generator.state = copy.deepcopy(value)


def checkpoint_path(run: RunPaths, generation: int) -> Path:
    return run.checkpoints / f"cma_gen_{generation:05d}.pkl"


def latest_checkpoint(ckpt_dir: Path) -> Path | None:
    if not ckpt_dir.is_dir():
        return None
    gens = [(int(m.group(1)), p) for p in ckpt_dir.iterdir() if (m := CKPT_RE.match(p.name))]
    return max(gens)[1] if gens else None


def _atomic_write(path: Path, data: bytes) -> None:
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)


@dataclass
class TrainState:
    """Everything a generation boundary needs to continue: what a checkpoint holds."""

    es: Any
    generation: int  #: completed generations
    rng_state: dict  #: the bit-generator state of the strategy's sampler (:class:`SeededRandn`)
    best_params: np.ndarray | None = None
    best_fitness: float = math.inf
    best_J: list | None = None  #: J per scenario of the best
    best_generation: int = 0  #: 1-based generation of the best (0: none yet)
    best_what: str = ""  #: "candidate" or "distribution mean"
    history: list[float] = field(default_factory=list)  #: best-so-far fitness after each generation
    wall_s: float = 0.0  #: training wall time over all invocations
    env_steps: int = 0

    def dumps(self) -> bytes:
        d = dict(self.__dict__)
        d["es"] = self.es.pickle_dumps()
        d["format"] = CKPT_FORMAT
        return pickle.dumps(d)

    @classmethod
    def loads(cls, data: bytes) -> TrainState:
        d = pickle.loads(data)
        if not isinstance(d, dict) or d.pop("format", None) != CKPT_FORMAT:
            raise ValueError("not a cmaes checkpoint")
        d["es"] = pickle.loads(d["es"])
        randn = d["es"].opts.get("randn")
        if not isinstance(randn, SeededRandn):
            raise ValueError("the strategy does not sample from a SeededRandn")
        randn.state = d["rng_state"]  # (the pickled strategy holds the same state; this makes it explicit)
        return cls(**d)


def save_checkpoint(run: RunPaths, snapshot: bytes, generation: int, keep: int) -> Path:
    run.checkpoints.mkdir(parents=True, exist_ok=True)
    path = checkpoint_path(run, generation)
    _atomic_write(path, snapshot)
    gens = sorted(int(m.group(1)) for p in run.checkpoints.iterdir() if (m := CKPT_RE.match(p.name)))
    for g in gens[:-keep]:
        checkpoint_path(run, g).unlink(missing_ok=True)
    return path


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


def start_params(pcfg: PolicyConfig, init: str, seed: int) -> np.ndarray:
    """Generation 0's mean: :func:`agents.direct_policy.initial_params` for zero / pi / dynwob, else the
    parameters of the direct policy at path ``init`` (a warm start from an earlier search), whose policy
    config must equal the run's; ``torque=SRC,wob=SRC`` takes each action's row of Theta from its own source
    (linear policies; e.g. an earlier search's torque law with the paper's dynamic-WOB law)."""
    srcs = init_sources(init)
    if srcs is not None:
        if pcfg.policy_class != "linear":
            raise CLIError(f"init = {init!r}: per-action sources need policy class linear")
        rows = start_params(pcfg, "zero", seed).reshape(pcfg.n_actions, -1)
        for a, src in srcs.items():
            if a not in pcfg.actions:
                raise CLIError(f"init = {init!r}: the policy has no {a} action (policy.actions {list(pcfg.actions)})")
            i = list(pcfg.actions).index(a)
            rows[i] = start_params(pcfg, src, seed).reshape(pcfg.n_actions, -1)[i]
        return rows.reshape(-1)
    if init in INITS:
        return initial_params(pcfg, init, seed=seed)
    pol = load_policy_file(init)
    if pol.config.to_dict() != pcfg.to_dict():
        raise CLIError(f"init = {init!r}: its policy config differs from the run's (policy: in the YAML); "
                       "a warm start needs the same features, schedule and class")
    return np.asarray(pol.params, dtype=np.float64).copy()


def new_state(cfg: dict[str, Any], pcfg: PolicyConfig) -> TrainState:
    import cma

    x0 = start_params(pcfg, cfg["init"], seed=cfg["seed"])
    # no log files, no console output, no termination by tolerances (the trainer's own criteria govern)
    opts = {"randn": SeededRandn(int(cfg["seed"])), "seed": math.nan, "verbose": -9, "verb_log": 0, "verb_disp": 0,
            "maxiter": math.inf,
            "tolx": 0, "tolfun": 0, "tolfunhist": 0, "tolstagnation": math.inf}
    if cfg["popsize"] is not None:
        opts["popsize"] = int(cfg["popsize"])
    opts.update(cfg.get("cma_options") or {})
    try:
        es = cma.CMAEvolutionStrategy(x0, float(cfg["sigma0"]), opts)
    except (ValueError, TypeError) as exc:
        raise CLIError(f"cma_options: {exc}") from None
    return TrainState(es, 0, es.opts["randn"].state)


# --------------------------------------------------------------------------------------------------
# the training loop


def seeds_for(cfg: dict[str, Any], generation: int, n_scenarios: int) -> list[int]:
    """Reset seed of each training scenario in a generation (the same for every candidate: common random
    numbers); with ``resample_seeds`` new ones every generation."""
    base = int(cfg["seed"]) + (1000 * generation if cfg["resample_seeds"] else 0)
    return [base + s for s in range(n_scenarios)]


def _scenario_key(wob: float, rpm: float) -> str:
    return f"{wob:g}kN_{rpm:g}rpm"


def policy_meta(cfg: dict[str, Any], scenarios, generation: int, fitness: float, J, what: str) -> dict[str, Any]:
    return {
        "algo": ALGO,
        "env_id": cfg["env_id"],
        "what": what,
        "init": cfg["init"],
        "warm_started": cfg["init"] != "zero",
        "seed": cfg["seed"],
        "generation": generation,
        "fitness": float(fitness),
        "train_J": {_scenario_key(w, r): float(j) for (w, r), j in zip(scenarios, J, strict=True)} if J is not None
        else None,
        "env_kwargs": cfg["env_kwargs"],
    }


class Trainer:
    """One run: its folder, config, policy, evaluator, CMA state; :meth:`run` the generation loop."""

    def __init__(self, run: RunPaths, cfg: dict[str, Any], state: TrainState | None, backend: str,
                 ray_address: str | None = None, ray_cpus: int | None = None, log=print):
        self.run_paths = run
        self.cfg = cfg
        self.log = log
        self.pcfg = policy_config(cfg)
        self.scenarios = scenarios_of(cfg)
        self.state = state if state is not None else new_state(cfg, self.pcfg)
        if self.state.es.N != self.pcfg.n_params:
            raise CLIError(f"the checkpoint has {self.state.es.N} parameters, the policy of config.yml "
                           f"{self.pcfg.n_params}")
        self.spec = EvalSpec(cfg["env_id"], dict(cfg["env_kwargs"]), tuple(self.scenarios), self.pcfg.to_dict(),
                             dict(cfg["penalties"]))
        self.backend = backend
        if backend == "ray":
            self.evaluator = RayEvaluator(self.spec, ray_address, ray_cpus)
        else:
            self.evaluator = BatchEvaluator(self.spec)
        self.stop = StopFlag()
        self.writer = None

    # ---- outputs

    def _writer(self):
        if self.writer is None:
            from torch.utils.tensorboard import SummaryWriter

            purge = self.state.generation + 1 if self.state.generation > 0 else None
            self.writer = SummaryWriter(log_dir=str(self.run_paths.tb), purge_step=purge)
        return self.writer

    def _log_generation(self, g: int, res: EvalResult, pop: int, sigma: float, wall: float) -> dict[str, Any]:
        fit = res.fitness
        ib = int(np.argmin(fit[:pop]))
        wobs = sorted({w for w, _ in self.scenarios})
        row: dict[str, Any] = {
            "generation": g,
            "fitness_best": float(fit[ib]),
            "fitness_mean": float(fit[:pop].mean()),
            "J_best": float(res.J[ib].mean()),
            "J_best_so_far": float(self.state.best_fitness),
            "sigma": sigma,
        }
        if res.J.shape[0] > pop:
            row["J_mean_policy"] = float(res.J[pop].mean())
        for w in wobs:
            sel = [i for i, (ww, _) in enumerate(self.scenarios) if ww == w]
            row[f"J_best_{w:g}kN"] = float(res.J[ib, sel].mean())
            if res.rop is not None:
                row[f"rop_best_{w:g}kN"] = float(res.rop[ib, sel].mean())
            if res.J.shape[0] > pop:
                row[f"J_mean_policy_{w:g}kN"] = float(res.J[pop, sel].mean())
        for i, (ww, rr) in enumerate(self.scenarios):  # per scenario: what the time to beat the baselines reads
            row[f"J_best_{_scenario_key(ww, rr)}"] = float(res.J[ib, i])
        row["wall_s"] = self.state.wall_s
        row["gen_wall_s"] = wall
        row["env_steps"] = self.state.env_steps
        row["env_steps_per_s"] = res.env_steps / max(wall, 1e-9)
        w = self._writer()
        for k, v in row.items():
            if k != "generation":
                w.add_scalar(("time/" if k in ("wall_s", "gen_wall_s", "env_steps", "env_steps_per_s") else "train/")
                             + k, v, g)
        w.flush()
        append_csv_row(self.run_paths.root / PROGRESS_FILE, row)
        return row

    def _trim_progress(self) -> None:
        """On resume: drop progress rows of generations after the checkpoint (they are run again)."""
        path = self.run_paths.root / PROGRESS_FILE
        if not path.is_file():
            return
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        keep = [r for r in rows if int(r["generation"]) <= self.state.generation]
        if len(keep) != len(rows):
            with atomic_output(path) as tmp, open(tmp, "w", newline="") as fh:
                if keep:
                    wr = csv.DictWriter(fh, fieldnames=list(keep[0]))
                    wr.writeheader()
                    wr.writerows(keep)

    def _save_best(self) -> None:
        st = self.state
        if st.best_params is None:
            return
        meta = policy_meta(self.cfg, self.scenarios, st.best_generation, st.best_fitness, st.best_J,
                           f"best of the run: the {st.best_what or 'candidate'} of generation {st.best_generation}")
        DirectPolicy(self.pcfg, st.best_params, meta).save(self.run_paths.root / RUN_POLICY_FILE)
        best = {"generation": st.best_generation, "fitness": st.best_fitness,
                "J_mean": float(np.mean(st.best_J)), "train_J": meta["train_J"]}
        _atomic_write(self.run_paths.best_json, (json.dumps(best, indent=1) + "\n").encode())

    def _save_mean(self) -> None:
        es = self.state.es
        meta = policy_meta(self.cfg, self.scenarios, self.state.generation, math.nan, None, "distribution mean")
        DirectPolicy(self.pcfg, np.asarray(es.mean), meta).save(self.run_paths.root / MEAN_POLICY_FILE)

    # ---- the loop

    def run(self, max_minutes: float | None = None) -> int:
        st, cfg = self.state, self.cfg
        total = int(cfg["generations"])
        if st.generation >= total:
            self.log(f"[cmaes] {self.run_paths.root} already has {st.generation} >= {total} generations; "
                     f"nothing to do")
            return 0
        self._trim_progress()
        pop = st.es.popsize
        rows = (pop + int(cfg["eval_mean"])) * len(self.scenarios)
        self.log(f"[cmaes] {cfg['env_id']} {json.dumps(cfg['env_kwargs'])}: {self.pcfg.policy_class} policy, "
                 f"{self.pcfg.n_params} parameters, popsize {pop}, {len(self.scenarios)} scenarios -> "
                 f"{rows} rows per generation ({self.backend}), init {cfg['init']}"
                 f"{' (warm-started)' if cfg['init'] != 'zero' else ''}; generations {st.generation}..{total} "
                 f"-> {self.run_paths.root}")
        t_start = time.perf_counter()
        self.stop.install()
        snapshot, snap_gen = st.dumps(), st.generation
        reason = "done"
        try:
            while st.generation < total:
                t0 = time.perf_counter()
                X = np.asarray(st.es.ask(), dtype=np.float64)
                batch = np.vstack([X, np.asarray(st.es.mean, dtype=np.float64)[None]]) if cfg["eval_mean"] else X
                try:
                    res = self.evaluator.evaluate(batch, seeds_for(cfg, st.generation, len(self.scenarios)),
                                                  stop=self.stop)
                except (Interrupted, KeyboardInterrupt):
                    reason = "interrupted"
                    break
                fit = res.fitness
                st.es.tell(list(X), [float(f) for f in fit[:pop]])
                st.rng_state = st.es.opts["randn"].state
                improved = False
                for i in range(batch.shape[0]):
                    if fit[i] < st.best_fitness:
                        st.best_fitness, st.best_params = float(fit[i]), batch[i].copy()
                        st.best_J, st.best_generation = [float(j) for j in res.J[i]], st.generation + 1
                        st.best_what = "distribution mean" if i >= pop else "candidate"
                        improved = True
                wall = time.perf_counter() - t0
                st.wall_s += wall
                st.env_steps += res.env_steps
                st.history.append(st.best_fitness)
                row = self._log_generation(st.generation + 1, res, pop, float(st.es.sigma), wall)
                st.generation += 1
                if improved:
                    self._save_best()
                snapshot, snap_gen = st.dumps(), st.generation
                last = st.generation >= total
                if st.generation % int(cfg["checkpoint_every"]) == 0 or last:
                    save_checkpoint(self.run_paths, snapshot, st.generation, int(cfg["keep_checkpoints"]))
                    self._save_mean()
                    write_timing(self.run_paths, ALGO, int(cfg["seed"]), st.wall_s, st.env_steps,
                                 generations=st.generation)
                mp = f", mean policy {100 * row['J_mean_policy']:.2f} %" if "J_mean_policy" in row else ""
                self.log(f"[cmaes] gen {st.generation}/{total}: best {100 * row['fitness_best']:.2f} %, "
                         f"pop mean {100 * row['fitness_mean']:.2f} %{mp}, best so far "
                         f"{100 * st.best_fitness:.2f} %, sigma {row['sigma']:.4f}, {wall:.1f} s "
                         f"({row['env_steps_per_s']:.0f} env-steps/s)")
                if last:
                    break
                if self.stop():
                    reason = "interrupted"
                    break
                if max_minutes is not None and time.perf_counter() - t_start > 60.0 * max_minutes:
                    reason = "budget"
                    break
                pg = int(cfg["plateau_generations"])
                if pg and len(st.history) > pg and st.history[-pg - 1] - st.history[-1] < float(cfg["plateau_tol"]):
                    reason = "plateau"
                    break
                cma_stop = {k: v for k, v in st.es.stop().items() if k not in ("maxiter",)}
                if cma_stop:
                    reason = f"cma stop {cma_stop}"
                    break
        finally:
            self.stop.uninstall()
            if self.writer is not None:
                self.writer.close()
            self.evaluator.close()
        # every stop leaves the state at the last completed generation as a checkpoint
        ck = save_checkpoint(self.run_paths, snapshot, snap_gen, int(cfg["keep_checkpoints"]))
        self._save_best()
        wall = time.perf_counter() - t_start
        best = f"best fitness {100 * st.best_fitness:.2f} % (generation {st.best_generation})"
        if reason == "interrupted":
            what = self.stop.signal_name or "interrupt"
            self.log(f"[cmaes] {what}: stopped after {snap_gen} generations; checkpoint "
                     f"{ck} saved; {best}; continue with: python train.py --resume {self.run_paths.root}")
            return EXIT_INTERRUPTED
        self.log(f"[cmaes] {reason}: {st.generation} generations, {wall:.0f} s in this run ({st.wall_s:.0f} s of "
                 f"evaluation in all), {st.env_steps} env steps; {best}; policy "
                 f"{self.run_paths.root / RUN_POLICY_FILE}")
        return 0


# --------------------------------------------------------------------------------------------------
# command line


def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(prog=PROG, description="Direct policy search (CMA-ES) on DrillString-v0's native "
                           "vector env, in a run folder that can be resumed (train.py --algo cmaes).")
    p.add_argument("--algo", choices=(ALGO,), help="cmaes (required unless --resume)")
    p.add_argument("--env", default=ENV_ID, help="gymnasium env id (the YAML section to read)")
    add_kv_option(p, "--env-kwargs", "env kwargs on top of the YAML's env_kwargs (t_end=5, control_dt=0.02, ...)")
    add_kv_option(p, "--params", "override trainer settings, e.g. popsize=8 sigma0=0.1 'policy={class: mlp}'")
    p.add_argument("--hyperparams", metavar="YAML", help="YAML file (default: agents/hyperparams/cmaes.yml)")
    p.add_argument("--seed", type=int, default=0, help="seed of CMA-ES's sampler and of the env resets")
    p.add_argument("--generations", type=int, metavar="N", help="total generations (default: the YAML's)")
    p.add_argument("--init", metavar="{zero,pi,dynwob,PATH}",
                   help="starting policy: zero (from scratch), pi (paper Table 3 PI, warm start), dynwob (paper "
                   "section 4.3, warm start) or PATH of a direct policy with the same policy config (warm start "
                   "from an earlier search); torque=SRC,wob=SRC takes each action's law from one of those "
                   "(linear policies); default: the YAML's")
    p.add_argument("--checkpoint-every", type=int, metavar="K", help="generations between checkpoints")
    p.add_argument("--max-minutes", type=float, metavar="M", help="stop (with a checkpoint) after M minutes")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="where a generation is evaluated")
    p.add_argument("--ray-address", metavar="ADDR", help="Ray cluster to join (default: start a local one)")
    p.add_argument("--ray-cpus", type=int, metavar="N", help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--run-dir", metavar="DIR", help="run folder (default: runs/cmaes_<timestamp>)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its latest checkpoint")
    return p


def wants_cmaes(argv: list[str]) -> bool:
    """True when a train.py command line is for this trainer: ``--algo cmaes`` or ``--resume`` of a cmaes run."""
    argv = list(argv)
    for i, a in enumerate(argv):
        if a == "--algo" and i + 1 < len(argv) and argv[i + 1] == ALGO or a == f"--algo={ALGO}":
            return True
        val = argv[i + 1] if a == "--resume" and i + 1 < len(argv) else a[9:] if a.startswith("--resume=") else None
        if val is not None:
            try:
                cfg = yaml.safe_load((Path(val) / "config.yml").read_text())
                return isinstance(cfg, dict) and cfg.get("algo") == ALGO
            except (OSError, yaml.YAMLError):
                return False
    return False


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
        if args.generations is not None:
            cfg["generations"] = args.generations
        if args.checkpoint_every is not None:
            cfg["checkpoint_every"] = args.checkpoint_every
        validate(cfg)
        path = latest_checkpoint(run.checkpoints)
        if path is None:
            raise CLIError(f"--resume: no checkpoint in {str(run.checkpoints)!r}")
        try:
            state = TrainState.loads(path.read_bytes())
        except Exception as exc:  # noqa: BLE001 -- any unpickling failure is a corrupt checkpoint for the user
            raise CLIError(f"{path}: cannot load the checkpoint ({exc})") from None
        return run, cfg, state
    if not args.algo:
        raise CLIError("--algo is required unless --resume is given")
    cfg = resolve_config(args)
    run = RunPaths(Path(args.run_dir) if args.run_dir else Path("runs") / f"{ALGO}_{time.strftime('%Y%m%d-%H%M%S')}")
    if run.config.exists():
        raise CLIError(f"--run-dir {str(run.root)!r} already holds a run; use --resume or another folder")
    return run, cfg, None


def train(args, log=print) -> int:
    run, cfg, state = open_run(args)
    if args.max_minutes is not None and not (math.isfinite(args.max_minutes) and args.max_minutes > 0):
        raise CLIError(f"--max-minutes = {args.max_minutes} is out of range; allowed: number > 0")
    if args.backend != "ray" and (args.ray_address or args.ray_cpus):
        raise CLIError("--ray-address / --ray-cpus need --backend ray")
    trainer = Trainer(run, cfg, state, args.backend, args.ray_address, args.ray_cpus, log=log)
    run.root.mkdir(parents=True, exist_ok=True)
    run.checkpoints.mkdir(exist_ok=True)
    write_config(run.config, cfg)  # on a resume too: --generations / --checkpoint-every may have changed
    if state is not None:
        log(f"[cmaes] resuming {run.root} from generation {state.generation}")
    with open(run.command, "a") as fh:
        fh.write(args.command + "\n")
    return trainer.run(args.max_minutes)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.command = command_line(PROG, None if argv is None else list(argv))
    return guarded_main(PROG, train, args, interrupted="interrupted before training started; nothing saved")


if __name__ == "__main__":
    sys.exit(main())
