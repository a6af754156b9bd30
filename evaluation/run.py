"""Every policy on every case of a plan (:mod:`evaluation.plan`): the episodes (:mod:`drill_env.rollout`,
batched on the env's native vector env where that gives the same episodes), one row of metrics per policy,
case and episode, and the means per case.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from drill_env import ENV_ID
from drill_env.metrics import METRIC_NAMES
from drill_env.rollout import episode_metrics, run_episode, run_episodes_vec

from .plan import EvalPlan, PolicySpec, open_case

#: At most this many sub-envs in one native vector env call (memory of the recorded trajectories).
MAX_BATCH = 64
#: The env's per-tick safe-RL cost channels (info keys, every id), recorded at every step and summed per
#: episode: ``cost`` = ``cost_reverse`` + ``cost_overspeed``, each tick's share of kernel steps in violation
#: (reverse table rotation; bit above 3 w_ref), so an episode's sum is a count of ticks in violation.
COST_NAMES = ("cost", "cost_reverse", "cost_overspeed")


def rollout(spec: PolicySpec, env_kwargs: dict[str, Any], seeds: list[int], deterministic: bool = True,
            env_id: str = ENV_ID, batched: bool = True, max_batch: int = MAX_BATCH):
    """Episodes of one policy on one case: (trajectories, control_dt). Each trajectory also holds the
    episode's ``omega_ref``, ``wob_ref`` and ``drawn`` scenario.

    ``batched``: the episodes run side by side on the env's native vector env
    (:func:`drill_env.rollout.run_episodes_vec`, one batched ``predict`` per tick, at most ``max_batch`` at a
    time, equal batches), each sub-env reset with the seed the single env would get: the same episodes,
    bitwise for the baselines and the direct-search policies; an SB3 agent's J differs by ~1e-8 (torch
    computes a batch of rows in float32 a little differently from one row). The drawn scenario of each seed
    is read from a single env reset with it (a reset draws the episode; no step is run). Else one episode at
    a time on a single env (:func:`drill_env.rollout.run_episode`)."""
    if batched:
        return _rollout_batched(spec, env_kwargs, seeds, deterministic, env_id, max_batch)
    env, policy = open_case(spec, env_kwargs, env_id)
    try:
        u = env.unwrapped
        trajs = []
        for s in seeds:
            traj = run_episode(env, policy, seed=s, deterministic=deterministic, step_keys=COST_NAMES)
            traj["drawn"] = drawn_scenario(u)
            traj["omega_ref"], traj["wob_ref"] = float(u.omega_ref), float(u.wob_ref)
            trajs.append(traj)
        dt = float(getattr(u, "control_dt", env_kwargs.get("control_dt", float("nan"))))
        return trajs, dt
    finally:
        env.close()


def _rollout_batched(spec: PolicySpec, env_kwargs: dict[str, Any], seeds: list[int], deterministic: bool,
                     env_id: str, max_batch: int):
    import gymnasium as gym

    from agents.envs import make_env

    n_batches = -(-len(seeds) // max_batch)
    n_envs = -(-len(seeds) // n_batches)  # equal batches: no padded sub-envs stepping for nothing
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
    try:
        policy = spec.controller(float(env_kwargs.get("wob_kn", venv.unwrapped.config.wob_kn)), venv)
        trajs = run_episodes_vec(venv, policy, seeds, deterministic=deterministic, step_keys=COST_NAMES)
        dt = float(venv.unwrapped.config.control_dt)
    finally:
        venv.close()
    env = make_env(env_kwargs, env_id)
    try:
        for s, traj in zip(seeds, trajs, strict=True):
            env.reset(seed=s)
            traj["drawn"] = drawn_scenario(env.unwrapped)
    finally:
        env.close()
    return trajs, dt


def cost_sums(traj: dict[str, Any]) -> dict[str, float]:
    """The episode's summed safe-RL cost (:data:`COST_NAMES`; NaN where the trajectory did not record it)."""
    return {k: float(np.sum(traj[k])) if k in traj else float("nan") for k in COST_NAMES}


def episode_row(traj: dict[str, Any]) -> dict[str, float]:
    """The metrics of one recorded episode as every table reports them: :func:`drill_env.rollout.episode_metrics`
    (J over the whole episode, the start-up / steady split) and the summed cost."""
    return {**episode_metrics(traj, traj["omega_ref"], traj["wob_ref"]), **cost_sums(traj)}


def drawn_scenario(u) -> dict[str, float]:
    """The episode's actual scenario (after any randomization): WOB_ref, omega_ref, friction scales."""
    sc = getattr(u, "scenario", None)
    fr = getattr(u, "friction", None)
    return {
        "drawn_wob_kn": float(sc.wob_kn) if sc is not None else float("nan"),
        "drawn_rpm": float(sc.rpm) if sc is not None else float("nan"),
        "drawn_initial_rpm": float(sc.initial_rpm) if sc is not None else float("nan"),
        "scale_a1": float(getattr(fr, "scale_a1", float("nan"))),
        "scale_a2": float(getattr(fr, "scale_a2", float("nan"))),
        "scale_beta": float(getattr(fr, "scale_beta", float("nan"))),
    }


def evaluate(specs: list[PolicySpec], plan: EvalPlan, log=print, rows: list | None = None, curves: dict | None = None,
             batched: bool = True):
    """Run every policy on every case; (one row per policy, case and episode, the trajectories of episode 0
    keyed by (policy, wob, rpm)). Given ``rows`` and ``curves``, fills those, so that a caller interrupted
    mid-way (KeyboardInterrupt) keeps every case that finished: the rows of a case are added when all its
    episodes are done. ``batched``: see :func:`rollout`. The caller has checked the plan
    (:func:`evaluation.plan.check_plan`)."""
    rows = [] if rows is None else rows
    curves = {} if curves is None else curves
    seeds = plan.seeds
    for spec in specs:
        for wob, rpm in plan.cases():
            t0 = time.perf_counter()
            trajs, dt = rollout(spec, plan.env_kwargs(spec, wob, rpm), seeds, plan.deterministic, plan.env_id, batched)
            case_rows = []
            for e, traj in enumerate(trajs):
                m = episode_row(traj)
                case_rows.append(
                    {
                        "policy": spec.name,
                        "wob_kn": wob,
                        "rpm": rpm,
                        "episode": e,
                        **m,
                        "control_dt": dt,
                        "seed": seeds[e],
                        "terminated": bool(traj["terminated"]),
                        **traj["drawn"],
                    }
                )
            rows.extend(case_rows)
            curves[(spec.name, wob, rpm)] = trajs[0]
            js = [r["J"] for r in rows[-len(trajs) :]]
            log(
                f"[eval] {spec.name:>12} WOB {wob:g} kN, {rpm:g} rpm: J = {100 * np.mean(js):.2f} % "
                f"({len(trajs)} ep, {time.perf_counter() - t0:.1f} s)"
            )
    return rows, curves


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Means over episodes per (policy, wob, rpm), in first-seen order."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["wob_kn"], r["rpm"]), []).append(r)
    out = []
    for (pol, wob, rpm), rs in groups.items():
        s = {"policy": pol, "wob_kn": wob, "rpm": rpm, "episodes": len(rs), "control_dt": rs[0]["control_dt"]}
        for k in (*METRIC_NAMES, *COST_NAMES):
            s[k] = float(np.mean([r.get(k, float("nan")) for r in rs]))
        s["J_std"] = float(np.std([r["J"] for r in rs]))
        out.append(s)
    return out
