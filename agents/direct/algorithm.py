"""CMA-ES direct policy search with the shape of an SB3 algorithm: :meth:`CMAES.learn`, :meth:`CMAES.predict`,
:meth:`CMAES.save`, :meth:`CMAES.load` (``train.py --algo cmaes`` is :mod:`agents.direct.cli` on top)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agents.config import write_config
from agents.direct.checkpoints import TrainState, resume_state
from agents.direct.config import validate
from agents.direct.policy import DirectPolicy, load_policy_file
from agents.direct.trainer import Trainer
from agents.rundir import RunPaths


class CMAES:
    """A CMA-ES search over the direct policy of ``config`` (a full run config: the defaults, a hyperparameter
    section and overrides, :func:`agents.direct.config.resolve_config`) in the run folder ``run_dir``.

    ``learn`` runs the generations (continuing from the folder's latest checkpoint, or from ``state``),
    writing the run folder as ``train.py --algo cmaes`` does; afterwards :attr:`policy` is the best policy
    found (``best_policy.json``), which ``predict`` acts with and ``save`` writes. ``load`` reads a policy file
    (or a run / shipped folder) for acting only.
    """

    def __init__(self, config: dict[str, Any] | None, run_dir: str | Path | None = None, backend: str = "local",
                 ray_address: str | None = None, ray_cpus: int | None = None, log=print):
        if config is not None:
            validate(config)
        self.config = config
        self.run = RunPaths(Path(run_dir)) if run_dir is not None else None
        self.backend, self.ray_address, self.ray_cpus, self.log = backend, ray_address, ray_cpus, log
        self.policy: DirectPolicy | None = None
        self.exit_code: int | None = None  #: of the last learn(): 0 done, 130 stopped by a signal

    def learn(self, max_minutes: float | None = None, state: TrainState | None = None,
              command: str | None = None, max_cpu_minutes: float | None = None) -> CMAES:
        run, cfg = self.run, self.config
        if state is None and run.checkpoints.is_dir():
            state = resume_state(run.checkpoints, warn=lambda m: self.log(f"[cmaes] {m}"))
        if state is not None and state.generation >= int(cfg["generations"]):  # nothing to do: change nothing
            self.log(f"[cmaes] {run.root} already has {state.generation} >= {cfg['generations']} generations; "
                     f"nothing to do")
            self.exit_code = 0
            if (run.root / "best_policy.json").is_file():
                self.policy = load_policy_file(run.root)
            return self
        trainer = Trainer(run, cfg, state, self.backend, self.ray_address, self.ray_cpus, log=self.log)
        run.root.mkdir(parents=True, exist_ok=True)
        run.checkpoints.mkdir(exist_ok=True)
        write_config(run.config, cfg)  # on a resume too: generations / checkpoint_every may have changed
        if state is not None:
            self.log(f"[cmaes] resuming {run.root} from generation {state.generation}")
        if command is not None:
            with open(run.command, "a") as fh:
                fh.write(command + "\n")
        self.exit_code = trainer.run(max_minutes, max_cpu_minutes)
        if (run.root / "best_policy.json").is_file():
            self.policy = load_policy_file(run.root)
        return self

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        if self.policy is None:
            raise RuntimeError("no policy yet: learn() or load() first")
        return self.policy.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)

    def save(self, path: str | Path) -> Path:
        """Write the policy file of :attr:`policy` (atomically)."""
        if self.policy is None:
            raise RuntimeError("no policy yet: learn() or load() first")
        return self.policy.save(path)

    @classmethod
    def load(cls, path: str | Path) -> CMAES:
        """A policy file, cmaes run folder or shipped folder, for acting (CLIError if there is none)."""
        algo = cls(None)
        algo.policy = load_policy_file(path)
        return algo
