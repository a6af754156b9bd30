"""CMA-ES checkpoints: the strategy's seeded sampler, the state a generation boundary needs to continue
(:class:`TrainState`, pickled), its files, and the state of a new run (generation 0's mean from ``init``)."""

from __future__ import annotations

import copy
import math
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.direct.config import (
    CKPT_FORMAT,
    CKPT_RE,
    init_sources,
)
from agents.direct.features import INITS, PolicyConfig, initial_params
from agents.direct.policy import load_policy_file
from agents.rundir import RunPaths, first_line, newest_usable, numbered_files
from drill_env.cli import CLIError
from drill_env.files import atomic_output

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
    """The checkpoint file of the most generations in ``ckpt_dir`` (None if there is none)."""
    found = numbered_files(ckpt_dir, CKPT_RE)
    return found[0][1] if found else None


def load_checkpoint_file(path: Path) -> TrainState:
    """A checkpoint file's state; CLIError naming the file if it cannot be read."""
    try:
        return TrainState.loads(Path(path).read_bytes())
    except Exception as exc:  # noqa: BLE001 -- any unpickling failure is a corrupt checkpoint for the user
        raise CLIError(f"{Path(path).name}: cannot load the checkpoint ({first_line(exc)})") from None


def resume_state(ckpt_dir: Path, warn=None) -> TrainState | None:
    """The state of the newest checkpoint in ``ckpt_dir`` that loads (:func:`agents.rundir.newest_usable`:
    newer unusable ones moved to ``unusable/`` with a warning each); None when there is no checkpoint,
    CLIError when none loads."""
    found = newest_usable([p for _, p in numbered_files(ckpt_dir, CKPT_RE)], load_checkpoint_file,
                          label=lambda p: p.name, warn=warn)
    return None if found is None else found[1]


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
    #: with a ``selection``: the policy of the lowest selection fitness (what best_policy.json holds)
    sel_params: np.ndarray | None = None
    sel_fitness: float = math.inf
    sel_J: list | None = None  #: J per selection episode of the selected policy
    sel_generation: int = 0
    sel_what: str = ""
    history: list[float] = field(default_factory=list)  #: best-so-far fitness after each generation
    wall_s: float = 0.0  #: training wall time over all invocations
    cpu_s: float = 0.0  #: training CPU time of the process (time.process_time) over all invocations
    env_steps: int = 0
    restart: int = 0  #: restarts done (:func:`restart_state`)
    large_popsize: int = 0  #: the popsize of the last large-population run (0: the first run's)
    evals_large: int = 0  #: candidate evaluations in the first and the large-population runs (BIPOP's budget)
    evals_small: int = 0  #: candidate evaluations in the small-population runs
    small_regime: bool = False  #: the current run is a BIPOP small-population one
    restart_generation: int = 0  #: the generation count at the last restart (the plateau rule counts from it)
    fitness_ref: list | None = None  #: fitness "relative": the start's J + penalties per training scenario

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
    for _, old in numbered_files(run.checkpoints, CKPT_RE)[keep:]:  # all but the newest ``keep``
        old.unlink(missing_ok=True)
    return path


def start_params(pcfg: PolicyConfig, init: str, seed: int, env_id: str | None = None) -> np.ndarray:
    """Generation 0's mean: :func:`agents.direct.features.initial_params` for zero / pi / dynwob, else the
    parameters of the direct policy at path ``init`` (a warm start from an earlier search), whose policy
    config must equal the run's; ``torque=SRC,wob=SRC`` takes each action's row of Theta from its own source
    (linear policies; e.g. an earlier search's torque law with the paper's dynamic-WOB law). ``env_id``: the run's
    env, whose tuned baselines the ``-tuned-env`` inits take."""
    srcs = init_sources(init)
    if srcs is not None:
        if pcfg.policy_class != "linear":
            raise CLIError(f"init = {init!r}: per-action sources need policy class linear")
        rows = start_params(pcfg, "zero", seed).reshape(pcfg.n_actions, -1)
        for a, src in srcs.items():
            if a not in pcfg.actions:
                raise CLIError(f"init = {init!r}: the policy has no {a} action (policy.actions {list(pcfg.actions)})")
            i = list(pcfg.actions).index(a)
            rows[i] = start_params(pcfg, src, seed, env_id).reshape(pcfg.n_actions, -1)[i]
        return rows.reshape(-1)
    if init in INITS:
        return initial_params(pcfg, init, seed=seed, env_id=env_id)
    pol = load_policy_file(init)
    if pol.config.to_dict() != pcfg.to_dict():
        raise CLIError(f"init = {init!r}: its policy config differs from the run's (policy: in the YAML); "
                       "a warm start needs the same features, schedule and class")
    return np.asarray(pol.params, dtype=np.float64).copy()


def sigma_stds(cfg: dict[str, Any], pcfg: PolicyConfig) -> np.ndarray | None:
    """cma's ``CMA_stds`` of ``sigma_scale`` (None without it): per parameter the factor of the first key that
    is part of its name, else 1."""
    sc = cfg.get("sigma_scale") or {}
    if not sc:
        return None
    return np.array([next((float(f) for k, f in sc.items() if k in name), 1.0) for name in pcfg.param_names()])


def _strategy(cfg: dict[str, Any], x0: np.ndarray, sigma0: float, popsize: int | None, seed: int,
              stds: np.ndarray | None = None):
    import cma

    # no log files, no console output, no termination by tolerances (the trainer's own criteria govern)
    opts = {"randn": SeededRandn(seed), "seed": math.nan, "verbose": -9, "verb_log": 0, "verb_disp": 0,
            "maxiter": math.inf,
            "tolx": 0, "tolfun": 0, "tolfunhist": 0, "tolstagnation": math.inf}
    if popsize is not None:
        opts["popsize"] = int(popsize)
    if stds is not None:
        opts["CMA_stds"] = stds
    opts.update(cfg.get("cma_options") or {})
    try:
        return cma.CMAEvolutionStrategy(x0, float(sigma0), opts)
    except Exception as exc:  # noqa: BLE001 -- cma checks its options with asserts, ValueError, TypeError...
        raise CLIError(f"cma_options = {cfg.get('cma_options')!r}: not accepted by cma ({type(exc).__name__}"
                       f"{': ' + str(exc).splitlines()[0] if str(exc).strip() else ''})") from None


def new_state(cfg: dict[str, Any], pcfg: PolicyConfig) -> TrainState:
    x0 = start_params(pcfg, cfg["init"], seed=cfg["seed"], env_id=cfg.get("env_id"))
    es = _strategy(cfg, x0, float(cfg["sigma0"]), cfg["popsize"], int(cfg["seed"]), sigma_stds(cfg, pcfg))
    return TrainState(es, 0, es.opts["randn"].state, large_popsize=int(es.popsize))


def restart_state(st: TrainState, cfg: dict[str, Any], pcfg: PolicyConfig) -> str:
    """Replace ``st.es`` by the next restart's strategy (IPOP / BIPOP); the best so far, the clock and the
    counters carry over. IPOP: popsize x ``incpopsize``, sigma0, from generation 0's mean (``restart_from``
    "start") or the best so far ("best"). BIPOP (Hansen 2009): a large-population (IPOP) restart while the
    large runs have used no more candidate evaluations than the small ones, else a small one: popsize
    floor(lam_def (lam_large / (2 lam_def))^(u^2)), sigma0 10^(-2u), u ~ U(0, 1) from the run's own
    generator. Returns a one-line description."""
    lam_def = int(cfg["popsize"]) if cfg["popsize"] is not None else 4 + int(3 * math.log(pcfg.n_params))
    st.restart += 1
    seed = int(cfg["seed"]) + 7919 * st.restart
    u = float(np.random.default_rng(seed).random())
    large = not cfg["bipop"] or st.evals_large <= st.evals_small
    if large:
        st.large_popsize = max(st.large_popsize, lam_def) * int(cfg["incpopsize"])
        popsize, sigma = st.large_popsize, float(cfg["sigma0"])
    else:
        popsize = max(2, int(lam_def * (st.large_popsize / (2.0 * lam_def)) ** (u * u)))
        sigma = float(cfg["sigma0"]) * 10.0 ** (-2.0 * u)
    st.small_regime = not large
    x0 = (np.asarray(st.best_params, dtype=np.float64) if cfg["restart_from"] == "best" and st.best_params is not None
          else start_params(pcfg, cfg["init"], seed=cfg["seed"], env_id=cfg.get("env_id")))
    st.es = _strategy(cfg, x0, sigma, popsize, seed, sigma_stds(cfg, pcfg))
    st.rng_state = st.es.opts["randn"].state
    where = "best so far" if cfg["restart_from"] == "best" else "start"
    return (f"restart {st.restart}/{cfg['restarts']} ({'large' if large else 'small'} population): popsize "
            f"{st.es.popsize}, sigma {sigma:.4g}, from the {where}")
