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
    for _, old in numbered_files(run.checkpoints, CKPT_RE)[keep:]:  # all but the newest ``keep``
        old.unlink(missing_ok=True)
    return path


def start_params(pcfg: PolicyConfig, init: str, seed: int) -> np.ndarray:
    """Generation 0's mean: :func:`agents.direct.features.initial_params` for zero / pi / dynwob, else the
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
    except Exception as exc:  # noqa: BLE001 -- cma checks its options with asserts, ValueError, TypeError...
        raise CLIError(f"cma_options = {cfg.get('cma_options')!r}: not accepted by cma ({type(exc).__name__}"
                       f"{': ' + str(exc).splitlines()[0] if str(exc).strip() else ''})") from None
    return TrainState(es, 0, es.opts["randn"].state)
