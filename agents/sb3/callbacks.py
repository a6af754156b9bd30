"""SB3 callbacks of ``train.py``: evaluation on the paper scenario (drill_env.metrics), checkpoints on multiples
of their period, and a clean stop on Ctrl-C / SIGTERM."""

from __future__ import annotations

import json
import math
import signal
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.predictor import SB3OnRaw, live_normalizer
from agents.rundir import RunPaths, append_csv_row, read_timing, save_checkpoint, save_model
from drill_env.cli import StopFlag
from drill_env.files import atomic_output
from drill_env.metrics import METRIC_NAMES
from drill_env.rollout import episode_metrics, run_episode, run_episodes_vec

#: per-evaluation rows of a run (:meth:`PaperEvalCallback._log_progress`)
EVAL_PROGRESS_FILE = "eval_progress.csv"


class PaperEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps, run the paper scenario and log drill_env.metrics to TensorBoard.

    Evaluations happen at the first step at or past each multiple of ``eval_freq`` (also after a resume:
    20000, 40000, ... whatever step the run was resumed at). Logged under ``eval/``: SB3's EvalCallback
    scalars ``eval/mean_reward``, ``eval/std_reward`` and ``eval/mean_ep_length`` (raw env rewards), J as
    a fraction and ``eval/J_percent``, stick fraction, max bit rpm, mean WOB, ROP ratio, ..., with a
    TensorBoard custom-scalars layout grouping them. Each evaluation is appended to ``evaluations.npz``
    (EvalCallback's ``timesteps``, ``results``, ``ep_lengths``, plus ``J``). Saves the model with the
    lowest eval J as ``best_model.zip`` (and its VecNormalize statistics as ``best_vecnormalize.pkl``), its
    metrics in ``best.json``.

    ``n_episodes`` episodes (reset seeds ``seed``, ``seed + 1``, ...) per evaluation, run ``n_eval_envs`` at a
    time on the env's native vector env when ``n_eval_envs > 1`` (``vector_env``). With ``wob_kn`` (a list
    of WOB_ref values, kN) the policy is also run at each of them, logging ``eval/J_<W>kN`` and their mean
    ``eval/J_mean``, and the best model is the one with the lowest J_mean.

    With ``seeds`` (a protocol selection set, :func:`agents.sb3.envs.selection_seeds`: reset seeds from
    :data:`drill_env.protocol.SELECTION_SEEDS` of an evaluation env that draws its contexts, e.g.
    ``randomize="train"``) the episodes are those resets, with no reset options and no ``wob_kn`` list:
    ``eval/J`` is their mean J and selects the best model.
    """

    def __init__(
        self,
        eval_env,
        eval_freq: int,
        run_root: Path,
        n_episodes: int = 1,
        seed: int = 0,
        verbose: int = 0,
        wob_kn: list[float] | None = None,
        vector_env=None,
        history_lags: tuple[int, ...] = (),
        seeds: list[int] | None = None,
    ):
        super().__init__(verbose)
        self.history_lags = tuple(history_lags)
        self.seeds = None if seeds is None else [int(s) for s in seeds]
        if self.seeds is not None and wob_kn:
            raise ValueError("PaperEvalCallback: selection seeds and wob_kn are exclusive")
        self.wob_kn = [float(w) for w in (wob_kn or [])]
        self.paper_wob_kn = float(eval_env.unwrapped.scenario.wob_kn)
        self.select_key = "J_mean" if self.wob_kn else "J"
        self.eval_env = eval_env
        self.vector_env = vector_env
        self.eval_freq = int(eval_freq)
        self.run = RunPaths(Path(run_root))
        self.n_episodes = int(n_episodes)
        self.seed = seed
        self.best_j = math.inf
        self._last_eval = 0
        self._layout_done = False
        self.history: dict[str, list] = {"timesteps": [], "results": [], "ep_lengths": [], "J": []}
        self.n_evaluations = 0
        self.last_metrics: dict[str, float] | None = None
        if self.run.best_json.is_file():
            try:
                self.best_j = float(json.loads(self.run.best_json.read_text())[self.select_key])
            except (ValueError, KeyError, TypeError):
                pass

    def _on_training_start(self) -> None:
        self._last_eval = self.num_timesteps
        self._load_history(self.num_timesteps)
        self._t0, self._c0 = time.perf_counter(), time.process_time()
        self._wall_before = self._cpu_before = 0.0  # training wall / CPU time of earlier sessions (timing.json)
        timing = read_timing(self.run.root) or {}
        try:
            self._wall_before = float(timing.get("wall_s", 0.0))
            self._cpu_before = float(timing.get("cpu_s", 0.0))
        except (ValueError, TypeError):
            pass

    def _log_progress(self, m: dict[str, float]) -> None:
        """One row of ``eval_progress.csv``: env steps, training wall time so far (s, evaluations included), J and
        ROP ratio of the evaluation, J and ROP ratio per evaluation WOB (``J_<W>kN``, ``rop_<W>kN``: the equal-ROP
        rule of :func:`evaluation.time_to_beat.first_beat`) and the process CPU time so far (``train_cpu_s``) --
        what benchmarks/bench_train.py reads for the time to beat the baselines. (Runs older than the ROP and CPU
        columns have J only.)"""
        row = {"num_timesteps": int(self.num_timesteps),
               "train_wall_s": self._wall_before + time.perf_counter() - getattr(self, "_t0", time.perf_counter()),
               "J": m["J"], **{f"J_{w:g}kN": m[f"J_{w:g}kN"] for w in self.wob_kn},
               "rop_ratio": m["rop_ratio"], **{f"rop_{w:g}kN": m[f"rop_{w:g}kN"] for w in self.wob_kn},
               "train_cpu_s": getattr(self, "_cpu_before", 0.0) + time.process_time()
               - getattr(self, "_c0", time.process_time())}
        append_csv_row(self.run.root / EVAL_PROGRESS_FILE, row)

    def _load_history(self, upto: int) -> None:
        """Evaluations of earlier sessions of this run, up to step ``upto`` (later ones were of training lost
        to a crash; the run continues from its checkpoint)."""
        path = self.run.evaluations
        if not path.is_file():
            return
        try:
            with np.load(path) as data:
                old = {k: data[k] for k in self.history if k in data.files}
        except Exception:  # noqa: BLE001 -- a damaged history is started anew, not fatal
            return
        if "timesteps" not in old:
            return
        keep = old["timesteps"] <= upto
        for k in self.history:
            if k in old and len(old[k]) == len(keep):
                self.history[k] = [row for row, ok in zip(old[k].tolist(), keep, strict=True) if ok]
        n = len(self.history["timesteps"])
        if any(len(v) != n for v in self.history.values()):
            self.history = {k: [] for k in self.history}

    def _add_layout(self) -> None:
        if self._layout_done:
            return
        self._layout_done = True
        from stable_baselines3.common.logger import TensorBoardOutputFormat

        for fmt in self.logger.output_formats:
            if isinstance(fmt, TensorBoardOutputFormat):
                fmt.writer.add_custom_scalars(
                    {
                        "drill (paper scenario)": {
                            "J and stick fraction": ["Multiline", ["eval/J", "eval/stick_fraction"]],
                            "mean WOB (kN)": ["Multiline", ["eval/mean_wob_kn"]],
                            "ROP ratio": ["Multiline", ["eval/rop_ratio"]],
                            "max bit rpm": ["Multiline", ["eval/max_bit_rpm"]],
                            "mean reward": ["Multiline", ["eval/mean_reward"]],
                        }
                    }
                )

    def _episodes(self, wob_kn: float) -> list[dict[str, np.ndarray]]:
        policy = SB3OnRaw(self.model, live_normalizer(self.model), self.history_lags)
        if self.seeds is not None:  # a selection set: the env draws each episode's context from its seed
            seeds, options = self.seeds, None
        else:
            seeds, options = [self.seed + ep for ep in range(self.n_episodes)], {"wob_kn": wob_kn}
        if self.vector_env is not None:
            return run_episodes_vec(self.vector_env, policy, seeds, options=options)
        return [run_episode(self.eval_env, policy, seed=s, options=options) for s in seeds]

    def _evaluate_at(self, wob_kn: float) -> tuple[dict[str, float], list[dict[str, np.ndarray]]]:
        trajs = self._episodes(wob_kn)
        ms = [episode_metrics(tr) for tr in trajs]
        return {k: float(np.mean([m[k] for m in ms])) for k in METRIC_NAMES}, trajs

    def evaluate(self) -> dict[str, float]:
        """Metrics on the paper scenario, plus ``J_<W>kN``, ``rop_<W>kN`` and ``J_mean`` over ``wob_kn`` if given, and
        the episodes' returns (``mean_reward``, ``std_reward``, ``mean_ep_length``, ``returns``, ``lengths``)."""
        m, trajs = self._evaluate_at(self.paper_wob_kn)
        returns = [float(np.sum(tr["reward"])) for tr in trajs]
        lengths = [len(tr["reward"]) for tr in trajs]
        if self.wob_kn:
            js = []
            for w in self.wob_kn:
                mw = m if w == self.paper_wob_kn else self._evaluate_at(w)[0]
                j, m[f"rop_{w:g}kN"] = mw["J"], mw["rop_ratio"]
                m[f"J_{w:g}kN"] = j
                js.append(j)
            m["J_mean"] = float(np.mean(js))
        m["mean_reward"] = float(np.mean(returns))
        m["std_reward"] = float(np.std(returns))
        m["mean_ep_length"] = float(np.mean(lengths))
        m["returns"], m["lengths"] = returns, lengths
        return m

    def _due(self) -> bool:
        return self.num_timesteps // self.eval_freq > self._last_eval // self.eval_freq

    def _on_step(self) -> bool:
        if not self._due():
            return True
        self._last_eval = self.num_timesteps
        self._add_layout()
        m = self.evaluate()
        returns, lengths = m.pop("returns"), m.pop("lengths")
        self.n_evaluations += 1
        self.last_metrics = m  # what a watcher reads (train.py --optimize: the pruner)
        for k, v in m.items():
            self.logger.record(f"eval/{k}", v)
        self.logger.record("eval/J_percent", 100.0 * m["J"])
        self._save_history(returns, lengths, m["J"])
        self._log_progress(m)
        if m[self.select_key] < self.best_j:
            self.best_j = m[self.select_key]
            save_model(self.model, self.run.best_model, self.run.best_vecnormalize)
            self.run.best_json.write_text(json.dumps({**m, "num_timesteps": int(self.num_timesteps)}))
        self.logger.record(f"eval/best_{self.select_key}", self.best_j)
        if self.verbose:
            per_wob = "".join(f"  {w:g} kN: {100 * m[f'J_{w:g}kN']:.1f} %" for w in self.wob_kn)
            print(
                f"[eval] {self.num_timesteps} steps: J = {100 * m['J']:.2f} %"
                f"  mean WOB {m['mean_wob_kn']:.1f} kN  ROP ratio {m['rop_ratio']:.3f}"
                + (f" |{per_wob}  mean {100 * m['J_mean']:.2f} %" if self.wob_kn else "")
                + f"  (best {self.select_key} {100 * self.best_j:.2f} %)",
                flush=True,
            )
        self.logger.dump(self.num_timesteps)
        return True

    def _save_history(self, returns: list[float], lengths: list[int], j: float) -> None:
        h = self.history
        h["timesteps"].append(int(self.num_timesteps))
        h["results"].append(list(returns))
        h["ep_lengths"].append(list(lengths))
        h["J"].append(float(j))
        with atomic_output(self.run.evaluations) as tmp:
            with open(tmp, "wb") as fh:  # np.savez on a path would append ".npz" to the temporary name
                np.savez(fh, **{k: np.asarray(v) for k, v in h.items()})


class PeriodicCheckpoint(BaseCallback):
    """A checkpoint (model, replay buffer, VecNormalize statistics: :func:`agents.rundir.save_checkpoint`)
    at the first step at or past each multiple of ``save_freq`` env steps -- after a resume too. ``save_freq``
    -1 (rl-zoo's default) saves none (the final and the interrupt checkpoints are saved anyway)."""

    def __init__(self, save_freq: int, ckpt_dir: Path, verbose: int = 0):
        super().__init__(verbose)
        self.save_freq = int(save_freq)
        self.ckpt_dir = Path(ckpt_dir)
        self._last = 0

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.save_freq > 0 and self.num_timesteps // self.save_freq > self._last // self.save_freq:
            self._last = self.num_timesteps
            c = save_checkpoint(self.model, self.ckpt_dir)
            if self.verbose:
                print(f"[train] checkpoint {c.model}", flush=True)
        return True


class StopOnSignal(BaseCallback):
    """Turn the first SIGINT (Ctrl-C) or SIGTERM (``kill``) into a clean stop of ``learn()`` at the next env
    step; a second one interrupts at once (:class:`drill_env.cli.StopFlag`)."""

    def __init__(self, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)):
        super().__init__(0)
        self.flag = StopFlag(signals)

    @property
    def stop_requested(self) -> bool:
        return self.flag.requested

    @stop_requested.setter
    def stop_requested(self, value: bool) -> None:
        self.flag.requested = bool(value)

    @property
    def signal_name(self) -> str:
        return self.flag.signal_name

    def install(self) -> StopOnSignal:
        self.flag.install()
        return self

    def uninstall(self) -> None:
        self.flag.uninstall()

    def _on_step(self) -> bool:
        return not self.flag.requested

