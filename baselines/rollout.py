"""Episodes of a baseline through the env's native vector env, and their :mod:`drill_env.metrics`.

One call of :func:`run_episodes` steps N sub-envs together (``gymnasium.make_vec(env_id, num_envs=N)``, one
batched kernel call per tick) with one batched ``predict`` per tick: the policy sees the (B, n_obs)
observation and may hold one parameter set per row (arrays of shape (N,)). Every sub-env shares the env
kwargs; ``randomize`` gives the spread, the reset seeds ``seed, seed + 1, ...`` make it reproducible.

Metrics are those of :func:`drill_env.metrics.compute` on the recorded info channels (reset info, then every
step's), J over the whole episode, as ``evaluate.py`` reports them. A sub-env whose state went non-finite
(terminated) keeps the samples up to its failure and is flagged ``failed``; its J counts the rest of the
horizon as a bit standing still (deviation 1), as the env's failure reward does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drill_env.metrics import METRIC_NAMES, SPLIT_NAMES, compute

#: Info channels recorded for the metrics.
TRAJ_KEYS = ("t", "omega_bit", "omega_table", "torque_table", "wob", "stuck")


def run_episodes(policy, env_id: str = "DrillString-v0", num_envs: int = 1, seed: int = 0,
                 env_kwargs: dict[str, Any] | None = None, make_policy=None) -> dict[str, np.ndarray]:
    """Run ``num_envs`` episodes at once; metrics per episode (arrays of shape (num_envs,)).

    ``policy`` has the batched SB3-style ``predict``; alternatively ``make_policy(venv)`` builds it from the
    vector env (e.g. ``lambda v: PIPolicy.for_env(v, kp=..., ki=...)``). Returns every
    :data:`~drill_env.metrics.METRIC_NAMES` entry plus ``failed`` (bool), ``wob_ref_kn`` and ``rpm_ref``
    (the drawn scenario of each episode) and ``seed``.
    """
    import gymnasium as gym

    import drill_env  # noqa: F401  (registers the ids)

    venv = gym.make_vec(env_id, num_envs=num_envs, **(env_kwargs or {}))
    try:
        if make_policy is not None:
            policy = make_policy(venv)
        obs, info = venv.reset(seed=seed)
        n = num_envs
        rec = {k: [np.asarray(info[k], dtype=float)] for k in TRAJ_KEYS}
        wob_ref = np.asarray(info["wob_ref_kn"], dtype=float) * 1e3
        omega_ref = np.asarray(info["rpm_ref"], dtype=float) * (2.0 * np.pi / 60.0)
        done = np.zeros(n, dtype=bool)
        failed = np.zeros(n, dtype=bool)
        ended_at = np.full(n, -1)
        start = np.ones(n, dtype=bool)
        k = 0
        while not done.all():
            act, _ = policy.predict(obs, episode_start=start)
            start[:] = False
            obs, _, term, trunc, info = venv.step(act)
            k += 1
            for key in TRAJ_KEYS:
                rec[key].append(np.asarray(info[key], dtype=float))
            new = (np.asarray(term) | np.asarray(trunc)) & ~done
            failed |= np.asarray(term) & ~done
            ended_at[new] = k
            done |= new
        n_ticks = venv.unwrapped.config.n_ticks if hasattr(venv.unwrapped, "config") else k
    finally:
        venv.close()
    traj = {key: np.stack(v, axis=1) for key, v in rec.items()}  # (n, k + 1)
    out: dict[str, np.ndarray] = {name: np.empty(n) for name in METRIC_NAMES}
    for i in range(n):
        m = ended_at[i] + 1
        one = {key: traj[key][i, :m] for key in TRAJ_KEYS}
        if failed[i]:  # keep the finite samples only
            ok = np.isfinite(one["omega_bit"])
            one = {key: v[ok] for key, v in one.items()}
        t = one["t"]
        if t.size < 2:
            for name in METRIC_NAMES:
                out[name][i] = np.nan
            out["J"][i] = 1.0
            continue
        mi = compute(one, omega_ref[i], wob_ref[i], dt_window=float(t[-1] - t[0]))
        for name in METRIC_NAMES:
            out[name][i] = float(mi[name])
        if failed[i]:  # the rest of the horizon as a bit at rest (deviation 1), as the failure reward
            dt = t[1] - t[0]
            horizon = n_ticks * dt
            out["J"][i] = (out["J"][i] * (t[-1] - t[0]) + (horizon - (t[-1] - t[0]))) / horizon
            for name in SPLIT_NAMES:  # the split of the finite part would not add up to the J above
                out[name][i] = np.nan
    out["failed"] = failed
    out["wob_ref_kn"] = wob_ref * 1e-3
    out["rpm_ref"] = omega_ref * 60.0 / (2.0 * np.pi)
    out["seed"] = seed + np.arange(n)
    return out


__all__ = ["run_episodes", "TRAJ_KEYS"]
