"""J*'s candidate replayed: its actor (:func:`actor_of`) and its start-up split on a single env
(:func:`startup_split`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.direct.evaluator import BatchEvaluator
from agents.direct.policy import load_policy_file

from .actors import PolicyActor, SpecialistActor
from .problem import REPO, Problem, _is_agent
from .search import _spec


def actor_of(result: dict[str, Any]):
    """(actor, row params (1, P)) that replay a result's J* candidate in :meth:`BatchEvaluator.evaluate`."""
    b, knots = result["best"], result["knots_s"]
    agent = next((s for s in result["starts"] if _is_agent(s)), None)
    m = len(knots) - 1
    off = np.asarray(b["knots"] or np.zeros(2 * m), dtype=float)[None, :]
    if b["base"] == "specialist" or b["stage"] == "specialist":
        cfg = load_policy_file(REPO / agent).config
        if b["stage"] == "specialist":
            return SpecialistActor(cfg, None, knots), np.asarray(b["params"])[None, :]
        return SpecialistActor(cfg, np.asarray(b["params"]), knots), off
    return PolicyActor(b["base"], knots, 0.01), off


class _Recorder:
    """An actor wrapper recording the bit speed of row 0 (for the start-up split)."""

    def __init__(self, actor):
        self.actor, self.actions = actor, []

    def start(self, env, n):
        return self.actor.start(env, n)

    def act(self, k, rows, obs, st):
        a = self.actor.act(k, rows, obs, st)
        self.actions.append(np.asarray(a[0], dtype=float).copy())
        return a


def startup_split(result: dict[str, Any]) -> dict[str, float]:
    """J*'s candidate replayed on a single env (:func:`drill_env.rollout.run_episode`): J, the ROP ratio and
    the contributions (percentage points of J) of the first 2 s and 5 s, and J_start, J_steady and J_start_share
(:func:`drill_env.metrics.j_split`)."""
    import gymnasium as gym

    import drill_env  # noqa: F401
    from drill_env import metrics
    from drill_env.rollout import run_episode

    p = Problem(**result["problem"])
    actor, rows = actor_of(result)
    agent = next((s for s in result["starts"] if _is_agent(s)), None)
    ev = BatchEvaluator(_spec(p, load_policy_file(REPO / agent).config.to_dict() if agent else {}, 0.0))
    rec = _Recorder(actor)
    try:
        r = ev.evaluate(rows, [p.seed], actor=rec)
    finally:
        ev.close()
    acts = np.asarray(rec.actions, dtype=np.float32)

    class Replay:
        def __init__(self):
            self.k = 0

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            a = acts[min(self.k, len(acts) - 1)]
            self.k += 1
            return a, None

    env = gym.make(p.env_id, **p.env_kwargs())
    try:
        traj = run_episode(env, Replay(), seed=p.seed)
    finally:
        env.close()
    t, wb, w_ref = traj["t"], traj["omega_bit"], float(traj["omega_ref"])
    dev = np.abs(wb - w_ref) / w_ref
    total = float(t[-1] - t[0])
    out = {"J_batched": float(r.J[0, 0]), "J_replay": float(metrics.deviation_index(t, wb, w_ref)),
           "rop_ratio_batched": float(r.rop[0, 0])}
    out.update({k: float(v) for k, v in metrics.j_split(t, wb, w_ref).items()})
    for s in (2.0, 5.0):
        sel = t <= s + 1e-9
        out[f"J_first_{s:g}s_points"] = float(np.trapezoid(dev[sel], t[sel]) / total)
    return out
