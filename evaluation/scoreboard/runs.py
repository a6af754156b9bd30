"""The scoreboard's episodes, through :mod:`evaluation.run` (the same plans, policies, rows and metrics as
``evaluate.py``): the paper's four WOBs on DrillString-v0, the rig's nominal scenario at each of them, and
the rig's randomized episodes around each one. The randomized episodes run side by side on the env's native
vector env (``evaluate(..., batched=True)``, as ``evaluate.py`` runs every case), ~5x faster than one
``gym.make`` at a time; the v0 and nominal rig cases run one episode at a time on a single env.
"""

from __future__ import annotations

import sys
from typing import Any

from drill_env import ENV_ID, RIG_ENV_ID
from drill_env.paper import TABLE3_WOBS_KN
from evaluation.plan import CASE_KEYS, EvalPlan, PolicySpec
from evaluation.run import evaluate

#: The paper's WOB_ref values (kN), its omega_ref (rpm), horizon (s) and the one bit-rock law of every run.
WOBS = TABLE3_WOBS_KN
RPM = 100.0
T_END = 100.0
LAW = "eq6"


def rig_test_seed() -> int:
    """The first reset seed of the randomized episodes: rig-test's reserved block (:mod:`drill_env.protocol`), not
    the trainers' seeds 0, 1, ... (the rig trainers reset their first episodes with those)."""
    from drill_env.protocol import suite

    return min(c.seed for c in suite("rig-test").cases if c.context is None)


def rig_seed_block() -> int:
    """How many seeds rig-test's randomized block holds from :func:`rig_test_seed` (before the nominal block)."""
    from drill_env.protocol import suite

    s = suite("rig-test")
    nominal = min(c.seed for c in s.cases if c.context is not None)
    return nominal - rig_test_seed()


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


def rig_random_plan(episodes: int, t_end: float = T_END, seed: int | None = None) -> EvalPlan:
    """(b) randomized: ``episodes`` seeded episodes (seeds seed..seed+episodes-1; default from
    :func:`rig_test_seed`, the protocol's reserved test seeds) around each paper WOB."""
    seed = rig_test_seed() if seed is None else seed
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
    """Every policy on every case of ``plan``: (rows as :func:`evaluation.run.evaluate` makes them, the
    trajectories of episode 0 by (policy, wob, rpm), the baselines' design lines). The caller has checked
    the plan (:func:`evaluation.plan.check_plan`)."""
    if not specs:
        return [], {}, {}
    snapshot_notes(specs)
    rows, curves = evaluate(specs, plan, log=progress, batched=batched)
    return rows, curves, snapshot_notes(specs)
