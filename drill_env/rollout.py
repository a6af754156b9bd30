"""The one Python episode loop of the project: episodes of a policy on a single env or on a Gymnasium
vector env, recorded as trajectories, and their :mod:`drill_env.metrics` under one failed-episode rule.

- :func:`run_episode`: one episode on a single (non-vector) env;
- :func:`run_episodes_vec`: one episode per reset seed on a vector env (e.g. the native
  ``DrillStringVectorEnv``, one batched ``predict`` per tick), ``num_envs`` at a time;
- :func:`episode_metrics`: the metrics of a recorded episode, J over the whole episode;
- :func:`run_episodes`: ``num_envs`` seeded episodes on a new native vector env, metrics per episode as arrays;
- :func:`deviation_sums_vec`: one unrecorded episode per sub-env, the summed deviation of each (tuning searches).

A policy has SB3's ``predict(obs, state=None, episode_start=None, deterministic=True)``. A trajectory holds the
info channels :data:`TRAJ_KEYS` (the reset's, then every step's), ``reward``, ``terminated``, the episode's
targets ``omega_ref`` / ``wob_ref`` (after any randomization; on a vector env also
:data:`DRAWN_INFO`) and ``n_ticks`` (the horizon in ticks).

**A failed episode** (terminated: the state went non-finite) keeps its finite samples, and its J counts the
rest of the horizon as a bit standing still (deviation 1), as the env's failure reward does; an episode with
fewer than two finite samples has J = 1 and no other metric (NaN); the split of J (``SPLIT_NAMES``) of a
failed episode is NaN (the split of its finite part would not add up to its J). CMA-ES's batched population evaluator
(:class:`agents.direct.evaluator.BatchEvaluator`) accumulates J on the fly instead and is tested against this loop.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from drill_env.metrics import METRIC_NAMES, SPLIT_NAMES, compute

#: Trajectory channels an episode records for :func:`drill_env.metrics.compute` (info keys of the env).
TRAJ_KEYS = ("t", "omega_bit", "omega_table", "torque_table", "wob", "stuck")
#: Reset-info channels of the drawn targets a vector-env trajectory also keeps (kN, rpm).
DRAWN_INFO = ("wob_ref_kn", "rpm_ref")


def _n_ticks(env) -> int | None:
    cfg = getattr(getattr(env, "unwrapped", env), "config", None)
    return int(cfg.n_ticks) if cfg is not None and hasattr(cfg, "n_ticks") else None


def run_episode(env, policy, seed: int | None = None, deterministic: bool = True, options: dict | None = None,
                step_keys: tuple[str, ...] = (), on_step: Callable[[int, dict, bool], None] | None = None,
                ) -> dict[str, np.ndarray]:
    """Roll one episode of a single (non-vector) env; the trajectory (t = 0 included) as arrays.

    ``step_keys``: more info channels recorded at every step (not at the reset); ``on_step(k, info, done)``
    is called after the reset (k = 0) and after step k = 1, 2, ..., e.g. to draw a frame.
    """
    obs, info = env.reset(seed=seed, options=options)
    if on_step is not None:
        on_step(0, info, False)
    rows = {k: [info[k]] for k in TRAJ_KEYS} if all(k in info for k in TRAJ_KEYS) else {k: [] for k in TRAJ_KEYS}
    extra: dict[str, list] = {k: [] for k in step_keys}
    rewards = []
    state = None
    start = np.ones(1, dtype=bool)
    k = 0
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=deterministic)
        start = np.zeros(1, dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        k += 1
        rewards.append(reward)
        for key in TRAJ_KEYS:
            rows[key].append(info[key])
        for key in step_keys:
            extra[key].append(info[key])
        done = bool(terminated or truncated)
        if on_step is not None:
            on_step(k, info, done)
        if done:
            break
    traj = {key: np.asarray(v, dtype=float) for key, v in rows.items()}
    traj.update({key: np.asarray(v, dtype=float) for key, v in extra.items()})
    traj["reward"] = np.asarray(rewards, dtype=float)
    traj["terminated"] = np.asarray(bool(terminated))
    u = env.unwrapped
    if hasattr(u, "omega_ref") and hasattr(u, "wob_ref"):  # the episode's targets (after any randomization)
        traj["omega_ref"], traj["wob_ref"] = float(u.omega_ref), float(u.wob_ref)
    n_ticks = _n_ticks(env)
    if n_ticks is not None:
        traj["n_ticks"] = n_ticks
    return traj


def run_episodes_vec(venv, policy, seeds: list[int], deterministic: bool = True,
                     options: dict | None = None, step_keys: tuple[str, ...] = ()) -> list[dict[str, np.ndarray]]:
    """Episodes of ``policy`` on a Gymnasium vector env, up to ``venv.num_envs`` at a time: one trajectory per
    seed, as :func:`run_episode` records it on a single env (sub-env i of a batch is reset with its seed; the
    episodes of a batch run side by side; a sub-env is recorded until its episode ends). ``step_keys``: more
    info channels recorded at every step."""
    n = venv.num_envs
    u = getattr(venv, "unwrapped", venv)
    n_ticks = _n_ticks(venv)
    out: list[dict[str, np.ndarray]] = []
    for start in range(0, len(seeds), n):
        batch = list(seeds[start : start + n])
        k = len(batch)
        obs, info = venv.reset(seed=batch + [None] * (n - k), options=options)
        refs = [np.asarray(getattr(u, name, np.full(n, np.nan)), dtype=float) for name in ("omega_ref", "wob_ref")]
        rows = [{key: [info[key][i]] for key in TRAJ_KEYS} | {key: [] for key in step_keys} for i in range(k)]
        drawn = [{key: float(info[key][i]) for key in DRAWN_INFO if key in info} for i in range(k)]
        rewards: list[list[float]] = [[] for _ in range(k)]
        ended = np.zeros(n, dtype=bool)
        ended[k:] = True
        term_of = np.zeros(k, dtype=bool)
        state = None
        first = np.ones(n, dtype=bool)
        while not ended.all():
            action, state = policy.predict(obs, state=state, episode_start=first, deterministic=deterministic)
            first = np.zeros(n, dtype=bool)
            obs, reward, terminated, truncated, info = venv.step(np.asarray(action).reshape(n, -1))
            for i in np.flatnonzero(~ended[:k]):
                rewards[i].append(float(reward[i]))
                for key in TRAJ_KEYS + tuple(step_keys):
                    rows[i][key].append(info[key][i])
                if terminated[i] or truncated[i]:
                    ended[i] = True
                    term_of[i] = bool(terminated[i])
        for i in range(k):
            traj = {key: np.asarray(v, dtype=float) for key, v in rows[i].items()}
            traj["reward"] = np.asarray(rewards[i], dtype=float)
            traj["terminated"] = np.asarray(term_of[i])
            traj["omega_ref"], traj["wob_ref"] = float(refs[0][i]), float(refs[1][i])
            traj.update(drawn[i])
            if n_ticks is not None:
                traj["n_ticks"] = n_ticks
            out.append(traj)
    return out


def episode_metrics(traj: dict[str, np.ndarray], omega_ref: float | None = None,
                    wob_ref: float | None = None) -> dict[str, float]:
    """:func:`drill_env.metrics.compute` on a recorded episode (J over the whole episode), for the given
    targets or, by default, the episode's own (``traj["omega_ref"]``, ``traj["wob_ref"]``); a failed
    (terminated) episode under the rule of the module docstring."""
    omega_ref = float(traj["omega_ref"]) if omega_ref is None else omega_ref
    wob_ref = float(traj["wob_ref"]) if wob_ref is None else wob_ref
    one = {k: traj[k] for k in TRAJ_KEYS}
    failed = bool(traj.get("terminated", False))
    if failed:  # keep the finite samples only
        ok = np.isfinite(one["omega_bit"])
        one = {k: v[ok] for k, v in one.items()}
    t = one["t"]
    if t.size < 2:
        out = {k: float("nan") for k in METRIC_NAMES}
        out["J"] = 1.0
        return out
    m = compute(one, omega_ref, wob_ref, dt_window=float(t[-1] - t[0]))
    out = {k: float(m[k]) for k in METRIC_NAMES}
    if failed:  # the rest of the horizon as a bit at rest (deviation 1), as the failure reward
        n_ticks = traj.get("n_ticks", t.size - 1)
        horizon = n_ticks * (t[1] - t[0])
        out["J"] = (out["J"] * (t[-1] - t[0]) + (horizon - (t[-1] - t[0]))) / horizon
        for name in SPLIT_NAMES:  # the split of the finite part would not add up to the J above
            out[name] = float("nan")
    return out


def deviation_sums_vec(venv, policy, seeds: list[int]) -> tuple[np.ndarray, np.ndarray, int]:
    """One episode per sub-env of a vector env (``len(seeds) == num_envs``, all stepped together, nothing
    recorded): per row the sum over the episode's ticks of the reward's deviation term |w_b - w_ref| / w_ref
    (``-info["reward_deviation"]``, summed tick by tick in order), whether it failed (terminated: its sum
    stops there), and the horizon in ticks. Sum / ticks is the env's rectangle-rule J; for tuning searches
    over many rows, where :func:`run_episodes_vec`'s per-row recording would dominate."""
    n = venv.num_envs
    if len(seeds) != n:
        raise ValueError(f"deviation_sums_vec: {len(seeds)} seeds for {n} sub-envs")
    n_ticks = _n_ticks(venv)
    obs, _ = venv.reset(seed=[int(s) for s in seeds])
    total = np.zeros(n)
    failed = np.zeros(n, dtype=bool)
    first = np.ones(n, dtype=bool)
    for _ in range(n_ticks):
        action, _ = policy.predict(obs, episode_start=first)
        first = np.zeros(n, dtype=bool)
        obs, _, term, _, info = venv.step(np.asarray(action).reshape(n, -1))
        total += np.where(failed, 0.0, -info["reward_deviation"])
        failed |= term
    return total, failed, n_ticks


def run_episodes(policy, env_id: str = "DrillString-v0", num_envs: int = 1, seed: int = 0,
                 env_kwargs: dict[str, Any] | None = None, make_policy=None) -> dict[str, np.ndarray]:
    """Run ``num_envs`` episodes at once on the env's native vector env (reset seeds ``seed, seed + 1, ...``,
    one batched kernel call and one batched ``predict`` per tick); metrics per episode (arrays of shape
    (num_envs,)).

    ``policy`` has the batched SB3-style ``predict`` and may hold one parameter set per row; alternatively
    ``make_policy(venv)`` builds it from the vector env (e.g. ``lambda v: PIPolicy.for_env(v, kp=..., ki=...)``).
    Every sub-env shares the env kwargs; ``randomize`` gives the spread. Returns every
    :data:`~drill_env.metrics.METRIC_NAMES` entry plus ``failed`` (bool), ``wob_ref_kn`` and ``rpm_ref`` (the
    drawn scenario of each episode) and ``seed``.
    """
    import gymnasium as gym

    import drill_env  # noqa: F401  (registers the ids)

    venv = gym.make_vec(env_id, num_envs=num_envs, **(env_kwargs or {}))
    try:
        if make_policy is not None:
            policy = make_policy(venv)
        seeds = [seed + i for i in range(num_envs)]
        trajs = run_episodes_vec(venv, policy, seeds)
    finally:
        venv.close()
    ms = [episode_metrics(tr) for tr in trajs]
    out: dict[str, np.ndarray] = {name: np.array([m[name] for m in ms], dtype=float) for name in METRIC_NAMES}
    out["failed"] = np.array([bool(tr["terminated"]) for tr in trajs])
    out["wob_ref_kn"] = np.array([tr["wob_ref_kn"] for tr in trajs], dtype=float)
    out["rpm_ref"] = np.array([tr["rpm_ref"] for tr in trajs], dtype=float)
    out["seed"] = seed + np.arange(num_envs)
    return out


__all__ = ["TRAJ_KEYS", "episode_metrics", "run_episode", "run_episodes", "run_episodes_vec", "deviation_sums_vec"]
