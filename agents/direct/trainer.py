"""Direct policy search with CMA-ES on the native vector env: ``python train.py --algo cmaes``.

Examples::

    python train.py --algo cmaes                                    # agents/hyperparams/cmaes.yml
    python train.py --algo cmaes --init zero --generations 50 --params popsize=12 'policy={class: mlp}'
    python train.py --algo cmaes --env-kwargs t_end=5 --generations 3 --run-dir runs/cmaes_smoke
    python train.py --algo cmaes --backend ray --ray-address auto   # a generation's chunks on a Ray cluster
    python train.py --resume runs/cmaes_20250101-120000 --generations 400

**What is searched.** The parameters of one direct policy (:mod:`agents.direct.features`: linear on a feature
map of the surface observation with a short history, or a small MLP; optionally scheduled on WOB_ref and
omega_ref) for all training scenarios at once, with the ``cma`` package's ``CMAEvolutionStrategy``
(ask / tell).

**One batched call per generation.** A generation's candidates (plus the distribution mean, reported as
``J_mean_policy``), times the training scenarios, are the rows of ONE native vector env
(``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``): row c S + s runs candidate c on
scenario s. Each scenario's rows are started by one ``reset(options={"wob_kn", "rpm", "reset_mask"})`` (a
loop over the scenarios, not the candidates), then every tick is one :func:`agents.direct.features.act` on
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

**Selection** (``selection: train-grid`` or ``env-random``, :data:`drill_env.protocol.SELECTIONS`; default
null: ``best_policy.json`` is the best training fitness seen). Every ``selection_every`` generations and at the
last one, the generation's best candidate, the distribution mean and the best training fitness so far are scored
on ``selection_episodes`` episodes reset with seeds from :data:`drill_env.protocol.SELECTION_SEEDS` (train-grid:
contexts of the training grid drawn by ``randomize="train"``; env-random: the env's own randomization) on the
training horizon, with the training penalties; ``best_policy.json`` is the lowest selection fitness, ``best.json``
says which and keeps the training best beside it. Never a test seed. Its wall time and env steps count in the
run's.

**Run folder** (the SB3 agents' layout, :mod:`agents.rundir`): ``config.yml``, ``command.txt`` (one line
per start / resume), ``tb/`` (TensorBoard: ``train/fitness_best``, ``train/fitness_mean``, ``train/J_best``,
``train/J_best_<W>kN`` (the generation's best candidate, mean over the training rpms), ``train/J_mean_policy``
and per WOB, ``train/fitness_best_so_far`` and ``train/J_best_so_far`` (the fitness and the mean J of the best
candidate so far; in runs older than issue 21 the ``J_best_so_far`` column held that fitness and there was no
``fitness_best_so_far``), ``train/sigma``, ``time/*``), ``progress.csv`` (the same, one row a
generation), ``checkpoints/cma_gen_<G>.pkl`` (the pickled ``CMAEvolutionStrategy``, the generation count, the state
of its random generator (:class:`SeededRandn`, seeded with ``--seed``), the best so far; every ``checkpoint_every``
generations and on every stop), ``best_policy.json`` (the best candidate seen: the policy file that
``evaluate.py`` loads), ``mean_policy.json`` (the distribution mean at the last checkpoint), ``best.json``,
``snapshots/gen_<G>.json`` (``best_policy.json`` each time it changes, after G generations, with the run's wall
time, process CPU time and env steps then under ``snapshot``: what :mod:`evaluation.time_to_beat` scores post hoc
on a suite).

**Stopping.** After ``generations`` generations; ``--max-minutes`` of wall time or ``--max-cpu-minutes`` of the
process's CPU time (``time.process_time``: on a shared machine, the proxy for wall time on a quiet one) in this
invocation;
``plateau_generations`` generations without an improvement of the best fitness by ``plateau_tol``; or
cma's own termination criteria. SIGINT (Ctrl-C) and SIGTERM abort the running generation and write a
checkpoint of the state before it (``--resume`` re-runs it identically); exit code 130. A second signal
interrupts at once. Exit code 2 with one ``error:`` line on bad input.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

import numpy as np

from agents.direct.checkpoints import TrainState, _atomic_write, new_state, restart_state, save_checkpoint
from agents.direct.config import (
    ALGO,
    MEAN_POLICY_FILE,
    PROGRESS_FILE,
    SNAPSHOT_DIR,
    Interrupted,
    policy_config,
    scenarios_of,
    selection_scenarios,
    snapshot_files,
)
from agents.direct.evaluator import BatchEvaluator, EvalResult, EvalSpec, RayEvaluator
from agents.direct.policy import RUN_POLICY_FILE, DirectPolicy
from agents.rundir import RunPaths, append_csv_row, read_csv_rows, write_csv_rows, write_timing
from drill_env.cli import EXIT_INTERRUPTED, CLIError, StopFlag

# --------------------------------------------------------------------------------------------------
# the training loop


def seeds_for(cfg: dict[str, Any], generation: int, n_scenarios: int) -> list[int]:
    """Reset seed of each training scenario in a generation (the same for every candidate: common random
    numbers); with ``resample_seeds`` new ones every generation."""
    base = int(cfg["seed"]) + (1000 * generation if cfg["resample_seeds"] else 0)
    return [base + s for s in range(n_scenarios)]


def _scenario_key(wob: float, rpm: float, initial_rpm: float | None = None) -> str:
    return f"{wob:g}kN_{rpm:g}rpm" + ("" if initial_rpm is None else f"_from{initial_rpm:g}rpm")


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
        "train_J": {_scenario_key(*sc): float(j) for sc, j in zip(scenarios, J, strict=True)} if J is not None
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
        self.sel_evaluator, self.sel_seeds = None, []
        if cfg.get("selection"):  # model selection on the protocol's selection seeds, in this process
            sel_scen, self.sel_seeds = selection_scenarios(cfg)
            self.sel_evaluator = BatchEvaluator(EvalSpec(cfg["env_id"], dict(cfg["env_kwargs"]), sel_scen,
                                                         self.pcfg.to_dict(), dict(cfg["penalties"])))
        self.paper_evaluator = None
        if cfg.get("record_paper"):  # the paper cases: the training env without its randomization, 100 s
            from drill_env.paper import TABLE3_WOBS_KN

            kw = {k: v for k, v in cfg["env_kwargs"].items() if k not in ("randomize", "t_end")}  # paper horizon
            self.paper_evaluator = BatchEvaluator(EvalSpec(cfg["env_id"], kw, tuple((w, 100.0) for w in TABLE3_WOBS_KN),
                                                           self.pcfg.to_dict(), dict(cfg["penalties"])))
        self.backend = backend
        if backend == "ray":
            self.evaluator = RayEvaluator(self.spec, ray_address, ray_cpus)
        else:
            self.evaluator = BatchEvaluator(self.spec)
        self.stop = StopFlag()
        self.writer = None
        self._last_snapshot: bytes | None = None  # the parameters of the newest snapshot (None: not read yet)

    # ---- outputs

    def _writer(self):
        if self.writer is None:
            from torch.utils.tensorboard import SummaryWriter

            purge = self.state.generation + 1 if self.state.generation > 0 else None
            self.writer = SummaryWriter(log_dir=str(self.run_paths.tb), purge_step=purge)
        return self.writer

    def _fitness(self, res: EvalResult) -> np.ndarray:
        """The fitness of each candidate: ``res.fitness``, or with ``fitness: relative`` the mean over the
        scenarios of (J + penalty) / the start's (:attr:`TrainState.fitness_ref`)."""
        if self.cfg.get("fitness", "mean") == "relative":
            return ((res.J + res.penalty) / np.asarray(self.state.fitness_ref)[None, :]).mean(axis=1)
        return res.fitness

    def _fitness_reference(self) -> None:
        """fitness "relative": score the start (generation 0's mean) once on the training scenarios."""
        st = self.state
        if self.cfg.get("fitness", "mean") != "relative" or st.fitness_ref is not None:
            return
        from agents.direct.checkpoints import start_params

        x0 = start_params(self.pcfg, self.cfg["init"], seed=self.cfg["seed"], env_id=self.cfg.get("env_id"))
        t0, c0 = time.perf_counter(), time.process_time()
        res = self.evaluator.evaluate(x0[None], seeds_for(self.cfg, 0, len(self.scenarios)), stop=self.stop)
        st.wall_s += time.perf_counter() - t0
        st.cpu_s += time.process_time() - c0
        st.env_steps += res.env_steps
        st.fitness_ref = [max(float(v), 1e-3) for v in (res.J + res.penalty)[0]]
        self.log(f"[cmaes] fitness relative to the start ({self.cfg['init']}): its mean J + penalties "
                 f"{100 * float(np.mean(st.fitness_ref)):.2f} % over {len(self.scenarios)} scenarios")

    def _log_generation(self, g: int, res: EvalResult, pop: int, sigma: float, wall: float,
                        paper: EvalResult | None = None) -> dict[str, Any]:
        fit = self._fitness(res)
        ib = int(np.argmin(fit[:pop]))
        wobs = sorted({sc[0] for sc in self.scenarios})
        row: dict[str, Any] = {
            "generation": g,
            "fitness_best": float(fit[ib]),
            "fitness_mean": float(fit[:pop].mean()),
            "J_best": float(res.J[ib].mean()),
            "fitness_best_so_far": float(self.state.best_fitness),
            "J_best_so_far": float(np.mean(self.state.best_J)) if self.state.best_J else math.nan,
            "sigma": sigma,
        }
        if res.J.shape[0] > pop:
            row["J_mean_policy"] = float(res.J[pop].mean())
        for w in wobs:
            sel = [i for i, sc in enumerate(self.scenarios) if sc[0] == w]
            row[f"J_best_{w:g}kN"] = float(res.J[ib, sel].mean())
            if res.rop is not None:
                row[f"rop_best_{w:g}kN"] = float(res.rop[ib, sel].mean())
            if res.J.shape[0] > pop:
                row[f"J_mean_policy_{w:g}kN"] = float(res.J[pop, sel].mean())
        for i, sc in enumerate(self.scenarios):  # per scenario: what the time to beat the baselines reads
            row[f"J_best_{_scenario_key(*sc)}"] = float(res.J[ib, i])
            if res.rop is not None:
                row[f"rop_best_{_scenario_key(*sc)}"] = float(res.rop[ib, i])
        if paper is not None:
            for i, sc in enumerate(self.paper_evaluator.spec.scenarios):
                row[f"J_paper_{sc[0]:g}kN"] = float(paper.J[0, i])
                row[f"rop_paper_{sc[0]:g}kN"] = float(paper.rop[0, i])
        row["restart"] = self.state.restart
        row["popsize"] = pop
        row["wall_s"] = self.state.wall_s
        row["cpu_s"] = self.state.cpu_s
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
        header, rows = read_csv_rows(path)
        try:
            n_lines = len(path.read_text().splitlines()) - 1
        except (OSError, UnicodeDecodeError):
            n_lines = -1

        def gen(r):
            try:
                return int(r.get("generation", ""))
            except (TypeError, ValueError):
                return None

        keep = [r for r in rows if (g := gen(r)) is not None and g <= self.state.generation]
        bad = n_lines - sum(gen(r) is not None for r in rows)
        if bad or "generation" not in header:
            self.log(f"[cmaes] warning: {path}: {max(bad, 1)} unreadable row(s) (truncated or corrupt) dropped")
        if len(keep) != n_lines:
            if keep and "generation" in header:
                write_csv_rows(path, header, keep)
            else:
                path.unlink()

    def _select(self, candidates: list[tuple[str, np.ndarray]]) -> dict[str, float]:
        """Score ``candidates`` ((what, params)) on the selection set; keep the lowest selection fitness in the
        state. Interrupted propagates (the generation is re-run on resume)."""
        st = self.state
        t0, c0 = time.perf_counter(), time.process_time()
        res = self.sel_evaluator.evaluate(np.vstack([p for _, p in candidates]), self.sel_seeds, stop=self.stop)
        st.wall_s += time.perf_counter() - t0  # selection is part of the training's wall time
        st.cpu_s += time.process_time() - c0
        st.env_steps += res.env_steps
        fit = res.fitness
        for i, (what, params) in enumerate(candidates):
            if fit[i] < st.sel_fitness:
                st.sel_fitness, st.sel_params = float(fit[i]), params.copy()
                st.sel_J, st.sel_generation, st.sel_what = [float(j) for j in res.J[i]], st.generation, what
        return {"selection_fitness_best": float(fit.min()), "selection_fitness_best_so_far": st.sel_fitness}

    def _snapshot(self, pol: DirectPolicy) -> None:
        """``snapshots/gen_<G>.json``: the policy ``best_policy.json`` now holds, when it differs from the last
        snapshot, with the run's clock (``snapshot``: generations, wall_s, cpu_s, env_steps) -- what
        :mod:`evaluation.time_to_beat` scores post hoc."""
        st = self.state
        if self._last_snapshot is None:
            found = snapshot_files(self.run_paths.root)
            self._last_snapshot = DirectPolicy.load(found[-1][1]).params.tobytes() if found else b""
        if pol.params.tobytes() == self._last_snapshot:
            return
        folder = self.run_paths.root / SNAPSHOT_DIR
        folder.mkdir(exist_ok=True)
        clock = {"generation": st.generation, "wall_s": st.wall_s, "cpu_s": st.cpu_s, "env_steps": st.env_steps}
        DirectPolicy(pol.config, pol.params, {**pol.meta, "snapshot": clock}).save(
            folder / f"gen_{st.generation:05d}.json")
        self._last_snapshot = pol.params.tobytes()

    def _trim_snapshots(self) -> None:
        """On resume: drop snapshots of generations after the checkpoint (they are run again)."""
        for g, path in snapshot_files(self.run_paths.root):
            if g > self.state.generation:
                path.unlink(missing_ok=True)

    def _save_best(self) -> None:
        st = self.state
        if st.sel_params is not None:  # selected on the selection set
            meta = {**policy_meta(self.cfg, self.scenarios, st.sel_generation, math.nan, None,
                                  f"selected on {self.cfg['selection']} (selection seeds): the {st.sel_what} of "
                                  f"generation {st.sel_generation}"),
                    "selection": self.cfg["selection"], "selection_fitness": st.sel_fitness,
                    "selection_seeds": [int(self.sel_seeds[0]), int(self.sel_seeds[-1])]}
            pol = DirectPolicy(self.pcfg, st.sel_params, meta)
            pol.save(self.run_paths.root / RUN_POLICY_FILE)
            self._snapshot(pol)
            best = {"generation": st.sel_generation, "selection": self.cfg["selection"],
                    "selection_fitness": st.sel_fitness, "selection_J_mean": float(np.mean(st.sel_J)),
                    "what": st.sel_what, "train_best": {"generation": st.best_generation, "fitness": st.best_fitness}}
            _atomic_write(self.run_paths.best_json, (json.dumps(best, indent=1) + "\n").encode())
            return
        if st.best_params is None:
            return
        meta = policy_meta(self.cfg, self.scenarios, st.best_generation, st.best_fitness, st.best_J,
                           f"best of the run: the {st.best_what or 'candidate'} of generation {st.best_generation}")
        pol = DirectPolicy(self.pcfg, st.best_params, meta)
        pol.save(self.run_paths.root / RUN_POLICY_FILE)
        self._snapshot(pol)
        best = {"generation": st.best_generation, "fitness": st.best_fitness,
                "J_mean": float(np.mean(st.best_J)), "train_J": meta["train_J"]}
        _atomic_write(self.run_paths.best_json, (json.dumps(best, indent=1) + "\n").encode())

    def _save_mean(self) -> None:
        es = self.state.es
        meta = policy_meta(self.cfg, self.scenarios, self.state.generation, math.nan, None, "distribution mean")
        DirectPolicy(self.pcfg, np.asarray(es.mean), meta).save(self.run_paths.root / MEAN_POLICY_FILE)

    # ---- the loop

    def run(self, max_minutes: float | None = None, max_cpu_minutes: float | None = None) -> int:
        st, cfg = self.state, self.cfg
        total = int(cfg["generations"])
        if st.generation >= total:
            self.log(f"[cmaes] {self.run_paths.root} already has {st.generation} >= {total} generations; "
                     f"nothing to do")
            return 0
        self._trim_progress()
        self._trim_snapshots()
        pop = st.es.popsize
        rows = (pop + int(cfg["eval_mean"])) * len(self.scenarios)
        self.log(f"[cmaes] {cfg['env_id']} {json.dumps(cfg['env_kwargs'])}: {self.pcfg.policy_class} policy, "
                 f"{self.pcfg.n_params} parameters, popsize {pop}, {len(self.scenarios)} scenarios -> "
                 f"{rows} rows per generation ({self.backend}), init {cfg['init']}"
                 f"{' (warm-started)' if cfg['init'] != 'zero' else ''}; generations {st.generation}..{total} "
                 f"-> {self.run_paths.root}")
        t_start, c_start = time.perf_counter(), time.process_time()
        self.stop.install()
        snapshot, snap_gen = st.dumps(), st.generation
        reason = "done"
        try:
            try:
                self._fitness_reference()
            except (Interrupted, KeyboardInterrupt):
                reason = "interrupted"
                total = st.generation  # (no generation is run)
            while st.generation < total:
                t0, c0 = time.perf_counter(), time.process_time()
                X = np.asarray(st.es.ask(), dtype=np.float64)
                batch = np.vstack([X, np.asarray(st.es.mean, dtype=np.float64)[None]]) if cfg["eval_mean"] else X
                try:
                    res = self.evaluator.evaluate(batch, seeds_for(cfg, st.generation, len(self.scenarios)),
                                                  stop=self.stop)
                except (Interrupted, KeyboardInterrupt):
                    reason = "interrupted"
                    break
                fit = self._fitness(res)
                st.es.tell(list(X), [float(f) for f in fit[:pop]])
                if st.small_regime:
                    st.evals_small += pop
                else:
                    st.evals_large += pop
                st.rng_state = st.es.opts["randn"].state
                improved = False
                for i in range(batch.shape[0]):
                    if fit[i] < st.best_fitness:
                        st.best_fitness, st.best_params = float(fit[i]), batch[i].copy()
                        st.best_J, st.best_generation = [float(j) for j in res.J[i]], st.generation + 1
                        st.best_what = "distribution mean" if i >= pop else "candidate"
                        improved = True
                paper = None
                if self.paper_evaluator is not None:  # part of the training's wall time, like an SB3 evaluation
                    try:
                        paper = self.paper_evaluator.evaluate(X[int(np.argmin(fit[:pop]))][None], [0] * 4,
                                                              stop=self.stop)
                    except (Interrupted, KeyboardInterrupt):
                        reason = "interrupted"
                        break
                wall = time.perf_counter() - t0
                st.wall_s += wall
                st.cpu_s += time.process_time() - c0
                st.env_steps += res.env_steps
                st.history.append(st.best_fitness)
                row = self._log_generation(st.generation + 1, res, pop, float(st.es.sigma), wall, paper)
                st.generation += 1
                if self.sel_evaluator is not None and (st.generation % int(cfg["selection_every"]) == 0
                                                       or st.generation >= total):
                    cands = [("candidate", X[int(np.argmin(fit[:pop]))]), ("distribution mean", np.asarray(st.es.mean))]
                    cands.append(("best training fitness", st.best_params))
                    try:
                        sel = self._select(cands)
                    except (Interrupted, KeyboardInterrupt):
                        reason = "interrupted"
                        break
                    improved = True
                    sel_msg = (f"[cmaes] selection on {cfg['selection']}: best "
                               f"{100 * sel['selection_fitness_best']:.2f} %, best so far "
                               f"{100 * sel['selection_fitness_best_so_far']:.2f} % (generation "
                               f"{st.sel_generation}, {st.sel_what})")
                else:
                    sel_msg = ""
                if improved:
                    self._save_best()
                snapshot, snap_gen = st.dumps(), st.generation
                last = st.generation >= total
                if st.generation % int(cfg["checkpoint_every"]) == 0 or last:
                    save_checkpoint(self.run_paths, snapshot, st.generation, int(cfg["keep_checkpoints"]))
                    self._save_mean()
                    write_timing(self.run_paths, ALGO, int(cfg["seed"]), st.wall_s, st.env_steps,
                                 generations=st.generation, cpu_s=st.cpu_s)
                mp = f", mean policy J {100 * row['J_mean_policy']:.2f} %" if "J_mean_policy" in row else ""
                self.log(f"[cmaes] gen {st.generation}/{total}: fitness best {100 * row['fitness_best']:.2f} %, "
                         f"pop mean {100 * row['fitness_mean']:.2f} %{mp}, best so far: fitness "
                         f"{100 * st.best_fitness:.2f} %, J {100 * row['J_best_so_far']:.2f} %, "
                         f"sigma {row['sigma']:.4f}, {wall:.1f} s "
                         f"({row['env_steps_per_s']:.0f} env-steps/s)")
                if sel_msg:
                    self.log(sel_msg)
                if last:
                    break
                if self.stop():
                    reason = "interrupted"
                    break
                if max_minutes is not None and time.perf_counter() - t_start > 60.0 * max_minutes:
                    reason = "budget"
                    break
                if max_cpu_minutes is not None and time.process_time() - c_start > 60.0 * max_cpu_minutes:
                    reason = "CPU budget"
                    break
                pg = int(cfg["plateau_generations"])
                since = st.generation - st.restart_generation
                stop = ""
                if pg and since > pg and st.history[-pg - 1] - st.history[-1] < float(cfg["plateau_tol"]):
                    stop = "plateau"
                cma_stop = {k: v for k, v in st.es.stop().items() if k not in ("maxiter",)}
                if cma_stop:
                    stop = f"cma stop {cma_stop}"
                if stop and st.restart < int(cfg["restarts"]):
                    self.log(f"[cmaes] {stop} after generation {st.generation}: "
                             f"{restart_state(st, cfg, self.pcfg)}")
                    st.restart_generation = st.generation
                    pop = st.es.popsize
                    snapshot = st.dumps()  # the restarted state, so that a resume continues from it
                    save_checkpoint(self.run_paths, snapshot, st.generation, int(cfg["keep_checkpoints"]))
                elif stop:
                    reason = stop
                    break
        finally:
            self.stop.uninstall()
            if self.writer is not None:
                self.writer.close()
            self.evaluator.close()
            if self.paper_evaluator is not None:
                self.paper_evaluator.close()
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
                 f"evaluation in all, {st.cpu_s:.0f} s of process CPU), {st.env_steps} env steps; {best}; policy "
                 f"{self.run_paths.root / RUN_POLICY_FILE}")
        return 0


