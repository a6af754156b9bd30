"""CMA-ES direct policy search: the batched evaluation of a population (candidates x scenarios in one native
vector env, :class:`BatchEvaluator`; chunks of it in Ray tasks, :class:`RayEvaluator`) and its single-env
reference :func:`episode_j` on :mod:`drill_env.rollout`."""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from agents.direct.config import Interrupted, scenario_options
from agents.direct.features import PolicyConfig, act, new_history
from drill_env.cli import CLIError

# --------------------------------------------------------------------------------------------------
# the batched evaluation of a population


@dataclass(frozen=True)
class EvalSpec:
    """What every evaluation of a run shares (picklable, for Ray tasks)."""

    env_id: str
    env_kwargs: dict[str, Any]
    #: per scenario: (WOB_ref kN, omega_ref rpm[, initial rpm]) pinned by the reset options, or a dict of options
    scenarios: tuple[tuple[float, ...] | dict[str, Any], ...]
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

    def evaluate(self, params: np.ndarray, seeds: list[int], stop=None, actor=None) -> EvalResult:
        """J (and penalties) of every candidate (rows of ``params``, shape (C, P)) on every scenario, all in one
        vector env; scenario s is reset with seed ``seeds[s]`` for every candidate. ``stop()`` is polled
        every 100 ticks; True raises :class:`Interrupted`.

        ``actor`` (default: the direct policy of the spec) replaces the policy: ``actor.start(env, n)`` gives
        the per-row state after the resets, ``actor.act(k, rows, obs, state)`` the actions (n, 2) at tick k
        (``rows``: each row's parameters) -- e.g. :mod:`evaluation.optimal`'s feed-forward on any policy."""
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
        for s, sc in enumerate(self.spec.scenarios):
            mask = scen == s
            obs, info = env.reset(seed=seed_rows, options={**scenario_options(sc), "reset_mask": mask})
            w_ref = u.omega_ref
            e0[mask] = np.abs(info["omega_bit"][mask] - w_ref[mask]) / w_ref[mask]
            ref_power[mask] = (u.wob_ref * w_ref)[mask]
        cfg = self.policy
        n_ticks = int(u.max_episode_steps)
        hist = new_history(cfg, n) if actor is None else actor.start(env, n)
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
            a = act(cfg, rows, obs, hist) if actor is None else actor.act(k, rows, obs, hist)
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


