"""The scoreboard's episodes, through :mod:`agents.evaluation` (the same plans, policies, rows and metrics as
``evaluate.py``): the paper's four WOBs on DrillString-v0, the rig's nominal scenario at each of them, and
the rig's randomized episodes around each one. The randomized episodes run side by side on the env's native
vector env (:func:`agents.episodes.run_episodes_vec`, one batched ``predict`` per tick), each sub-env reset
with the seed the single env would get, ~5x faster than one ``gym.make`` at a time: the same episodes, bitwise
for the baselines and the direct-search policies; an SB3 agent's J differs by ~1e-8 (torch computes a batch
of rows in float32 a little differently from one row).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from agents.episodes import episode_metrics, run_episodes_vec
from agents.evaluation import CASE_KEYS, EvalPlan, PolicySpec, drawn_scenario, evaluate
from drill_env import ENV_ID, RIG_ENV_ID
from drill_env.paper import TABLE3_WOBS_KN

#: The paper's WOB_ref values (kN), its omega_ref (rpm), horizon (s) and the one bit-rock law of every run.
WOBS = TABLE3_WOBS_KN
RPM = 100.0
T_END = 100.0
LAW = "eq6"
#: Sub-envs per native vector env call of the randomized episodes (memory of the recorded trajectories).
MAX_BATCH = 64


def rig_randomize() -> dict[str, Any]:
    """The rig's domain randomization around a case, as ``evaluate.py --env DrillStringRig-v0 --randomize``:
    the preset's draws with WOB_ref and omega_ref left to the case."""
    from drill_env.presets import RIG_RANDOMIZE

    return {k: v for k, v in RIG_RANDOMIZE.items() if k not in CASE_KEYS}


def v0_plan(t_end: float = T_END) -> EvalPlan:
    """(a): DrillString-v0, each paper WOB at 100 rpm, one deterministic episode (seed 0), eq. (6)."""
    return EvalPlan(wobs=list(WOBS), rpms=[RPM], t_end=t_end, extra={"friction_source": LAW}, env_id=ENV_ID)


def rig_nominal_plan(t_end: float = T_END) -> EvalPlan:
    """(b) nominal: DrillStringRig-v0 at each paper WOB without randomization."""
    return EvalPlan(wobs=list(WOBS), rpms=[RPM], t_end=t_end, extra={"friction_source": LAW}, env_id=RIG_ENV_ID,
                    randomize=None)


def rig_random_plan(episodes: int, t_end: float = T_END, seed: int = 0) -> EvalPlan:
    """(b) randomized: ``episodes`` seeded episodes (seeds seed..seed+episodes-1) around each paper WOB."""
    return EvalPlan(wobs=list(WOBS), rpms=[RPM], t_end=t_end, extra={"friction_source": LAW}, env_id=RIG_ENV_ID,
                    randomize=rig_randomize(), episodes=episodes, seed=seed)


class Progress:
    """A progress bar on stderr over (policy, case) units: tqdm when it is installed and ``enabled``, else
    one line per finished unit when ``enabled``; silent otherwise. With ``total`` 0, only section lines."""

    def __init__(self, total: int, enabled: bool = True):
        self.enabled, self.done, self.total = enabled, 0, total
        self._bar = None
        if enabled and total > 0:
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(total=total, file=sys.stderr, unit="case", dynamic_ncols=True, leave=False)

    def section(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_description_str(text)
        elif self.enabled:
            print(f"[scoreboard] {text}", file=sys.stderr, flush=True)

    def __call__(self, message: str = "") -> None:
        """One unit done (``message``: the evaluation's log line of it)."""
        self.done += 1
        if self._bar is not None:
            self._bar.update(1)
        elif self.enabled:
            print(f"[scoreboard] {self.done}/{self.total} {message.strip()}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def snapshot_notes(specs: list[PolicySpec]) -> dict[str, dict[float, str]]:
    """Each baseline's design line per WOB of the section just run, and forget them for the next section
    (the tuned gains differ between v0 and the rig)."""
    out = {s.name: dict(s.notes) for s in specs if s.kind != "agent"}
    for s in specs:
        s.notes.clear()
    return out


def run_section(specs: list[PolicySpec], plan: EvalPlan, progress, batched: bool = False):
    """Every policy on every case of ``plan``: (rows as :func:`agents.evaluation.evaluate` makes them, the
    trajectories of episode 0 by (policy, wob, rpm), the baselines' design lines). The caller has checked
    the plan (:func:`agents.evaluation.check_plan`)."""
    if not specs:
        return [], {}, {}
    snapshot_notes(specs)
    if batched:
        rows, curves = evaluate_batched(specs, plan, log=progress)
    else:
        rows, curves = evaluate(specs, plan, log=progress)
    return rows, curves, snapshot_notes(specs)


def evaluate_batched(specs: list[PolicySpec], plan: EvalPlan, log=print, max_batch: int = MAX_BATCH):
    """:func:`agents.evaluation.evaluate` on the native vector env: the same rows (policy, case, episode,
    metrics, control tick, seed, drawn scenario), ``max_batch`` episodes at a time. The drawn scenario of
    each seed is read from a single env reset with it (a reset draws the episode; no step is run)."""
    import gymnasium as gym

    from agents.envs import make_env

    rows: list[dict[str, Any]] = []
    curves: dict = {}
    seeds = plan.seeds
    n_batches = -(-len(seeds) // max_batch)
    n_envs = -(-len(seeds) // n_batches)  # equal batches: no padded sub-envs stepping for nothing
    for spec in specs:
        for wob, rpm in plan.cases():
            t0 = time.perf_counter()
            kw = plan.env_kwargs(spec, wob, rpm)
            venv = gym.make_vec(plan.env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kw)
            try:
                policy = spec.agent if spec.kind == "agent" else spec.controller(wob, venv)
                trajs = run_episodes_vec(venv, policy, seeds, deterministic=plan.deterministic)
                dt = float(venv.unwrapped.config.control_dt)
            finally:
                venv.close()
            env = make_env(kw, plan.env_id)
            try:
                drawn = []
                for s in seeds:
                    env.reset(seed=s)
                    drawn.append(drawn_scenario(env.unwrapped))
            finally:
                env.close()
            for e, (traj, d) in enumerate(zip(trajs, drawn, strict=True)):
                m = episode_metrics(traj, traj["omega_ref"], traj["wob_ref"])
                rows.append({"policy": spec.name, "wob_kn": wob, "rpm": rpm, "episode": e, **m, "control_dt": dt,
                             "seed": seeds[e], "terminated": bool(traj["terminated"]), **d})
            curves[(spec.name, wob, rpm)] = trajs[0]
            js = [r["J"] for r in rows[-len(trajs):]]
            log(f"[eval] {spec.name:>12} WOB {wob:g} kN, {rpm:g} rpm: J = {100 * np.mean(js):.2f} % "
                f"({len(trajs)} ep, {time.perf_counter() - t0:.1f} s)")
    return rows, curves
