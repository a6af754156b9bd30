"""An optimal-control reference J* per scenario (issue 18 item 1): ``python -m evaluation.optimal``.

Given one known scenario (env id, WOB_ref, omega_ref, the reset seed, 100 s, the paper's on-bottom start) the
search looks for the action sequence with the lowest J (eq. 5) whose ROP ratio is at least the best classical
baseline's there. Every action goes through the env's own action map and actuators (``DrillString-v0``; the
nominal ``DrillStringRig-v0``, whose slew limits and sensor delay make it another problem).

**Three stages**, all evaluated by the direct search's batched evaluator (:class:`agents.direct.evaluator.
BatchEvaluator`: candidates as rows of one native vector env):

1. *Starts*: the known policies of :data:`STARTS` (the tuned classical baselines and the shipped direct agent
   of the env) on the scenario. The best classical one sets the ROP floor.
2. *Specialist*: CMA-ES (the ``cma`` package) on the direct agent's policy parameters, on this scenario alone,
   warm-started from the shipped agent (``agents/pretrained/cmaes_v0_rop`` / ``cmaes_rig``), fitness J +
   :data:`ROP_WEIGHT` x max(0, floor - ROP ratio) (the direct search's ``rop_shortfall`` rule).
3. *Open-loop refinement*: on top of the best feasible feedback policy so far (a start or the specialist),
   piecewise-linear offsets of the two actions on the knots :data:`KNOTS_S` (zero at the last, 5 s, and
   after), a = clip(a_policy + offset, -1, 1) -- then the env's map (torque 0..T_max, WOB_ref (1 + frac a))
   and actuators -- optimised by CMA-ES with the feedback part fixed. All-zero knots are the feedback policy
   itself, bit for bit. The search's fitness is the first :data:`REFINE_HORIZON_S` (J there, and no less ROP
   there than the feedback policy's own); its :data:`VERIFY` best candidates are then run on the full episode.

The best feasible candidate ever evaluated is J*: the search never returns worse than its best start. **J* is
an upper bound on the true optimum** (the best J found by a finite search, not a proof of optimality).

**Cache.** One JSON per problem in ``--out``, named by the env, WOB and a key over the env settings, the
budget, the seed and a fingerprint of the code (this module, the direct search, the baselines' and kernel's
sources and the start policies' files); a second run with the same key reads it. Problems are written one by
one (atomically), so an interrupted run resumes at the first missing problem.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from agents.direct.evaluator import BatchEvaluator, EvalSpec
from agents.direct.policy import DirectPolicy, load_policy_file
from drill_env import ENV_ID, RIG_ENV_ID
from drill_env.cli import CLIError, OneLineErrorParser, guarded_main
from drill_env.files import atomic_write_text

PROG = "python -m evaluation.optimal"
PAPER_WOBS = (100.0, 120.0, 140.0, 160.0)
REPO = Path(__file__).resolve().parents[1]
#: The known policies each search starts from: classical baselines by name, agents by folder.
STARTS: dict[str, tuple[str, ...]] = {
    ENV_ID: ("observer-lqr-tuned", "dynwob-tuned", "agents/pretrained/cmaes_v0_rop"),
    RIG_ENV_ID: ("observer-lqr-tuned", "dynwob-tuned", "agents/pretrained/cmaes_rig"),
}
#: Knot times (s) of the open-loop offsets; the offset is zero at the last knot and after it.
KNOTS_S = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0)
#: Weight of the ROP shortfall in the fitness (a candidate below the floor is never taken as J*).
ROP_WEIGHT = 10.0
#: Fraction of the budget for the specialist (the rest for the open-loop refinement).
SPECIALIST_SHARE = 0.2
SIGMA_SPECIALIST = 0.02
SIGMA_KNOTS = 0.05
#: The refinement's search horizon (s): its knots end at 5 s and the feedback has settled by then; the
#: :data:`VERIFY` best are then run on the full episode (J* counts full-episode evaluations only).
REFINE_HORIZON_S = 20.0
VERIFY = 12
CODE_FILES = ("evaluation/optimal.py", "agents/direct/evaluator.py", "agents/direct/features.py",
              "agents/direct/policy.py")


# --------------------------------------------------------------------------------------------------
# problems and actors


@dataclass(frozen=True)
class Problem:
    env_id: str
    wob_kn: float
    rpm: float = 100.0
    t_end: float = 100.0
    seed: int = 0  #: the reset seed of the episode (the rig's sensor noise)

    def env_kwargs(self) -> dict[str, Any]:
        kw: dict[str, Any] = {"wob_kn": self.wob_kn, "rpm": self.rpm, "t_end": self.t_end}
        if self.env_id == RIG_ENV_ID:  # the nominal rig, its 20 ms sensor delay (as evaluate.py runs it)
            from drill_env.env_config import EnvConfig
            from drill_env.presets import rig_sensor_delay_ticks

            kw["randomize"] = None
            kw["sensor_delay_ticks"] = rig_sensor_delay_ticks(EnvConfig.control_dt)
        return kw


def _is_agent(name: str) -> bool:
    from baselines.registry import BASELINES

    return name not in BASELINES


class PolicyActor:
    """A known policy (a baseline built for the evaluator's vector env, or a direct policy) on every row, plus
    the open-loop offsets of each row's parameters (``rows`` (n, 2 m): torque knots, then WOB knots, m =
    len(knots) - 1) interpolated at t = k dt: a = clip(a_policy + offset, -1, 1). Rows of zeros are the
    policy itself."""

    def __init__(self, name: str, knots_s=KNOTS_S, control_dt: float = 0.01):
        self.name, self.dt = name, float(control_dt)
        self.knots = np.asarray(knots_s, dtype=float)
        self.policy = None

    @property
    def n_params(self) -> int:
        return 2 * (self.knots.size - 1)

    def start(self, env, n: int):
        if _is_agent(self.name):
            self.policy = load_policy_file(REPO / self.name if not Path(self.name).is_absolute() else self.name)
            self.policy.reset()
        else:
            from baselines.registry import make_baseline

            self.policy = make_baseline(self.name, env, **({"log": None} if "tuned" in self.name else {}))
        return {"state": None, "start": np.ones(n, dtype=bool)}

    def weights(self, k: int) -> np.ndarray | None:
        """Hat-function weights (m,) of the free knots at t = k dt; None past the last knot."""
        t = k * self.dt
        if t >= self.knots[-1]:
            return None
        i = int(np.searchsorted(self.knots, t, side="right")) - 1
        f = (t - self.knots[i]) / (self.knots[i + 1] - self.knots[i])
        w = np.zeros(self.knots.size)
        w[i], w[i + 1] = 1.0 - f, f
        return w[:-1]

    def offsets(self, k: int, rows: np.ndarray) -> np.ndarray | None:
        w = self.weights(k)
        if w is None or rows.shape[1] == 0:
            return None
        m = self.knots.size - 1
        return np.stack([rows[:, :m] @ w, rows[:, m: 2 * m] @ w], axis=1)

    def act(self, k: int, rows: np.ndarray, obs, st) -> np.ndarray:
        a, st["state"] = self.policy.predict(obs, state=st["state"], episode_start=st["start"])
        st["start"] = np.zeros_like(st["start"])
        off = self.offsets(k, rows)
        if off is None:
            return a
        return np.clip(np.asarray(a, dtype=np.float64) + off, -1.0, 1.0).astype(np.float32)


class StartsActor:
    """Several known policies side by side, row i the policy ``names[i]`` (the starts in one batched episode)."""

    def __init__(self, names, control_dt: float = 0.01):
        self.actors = [PolicyActor(n, KNOTS_S, control_dt) for n in names]

    def start(self, env, n: int):
        assert n == len(self.actors)
        return [a.start(env, 1) for a in self.actors]

    def act(self, k: int, rows: np.ndarray, obs, states) -> np.ndarray:
        return np.concatenate([a.act(k, rows[i: i + 1], obs[i: i + 1], st)
                               for i, (a, st) in enumerate(zip(self.actors, states, strict=True))])


class SpecialistActor(PolicyActor):
    """The direct policy of ``config`` with each row's parameters (the specialist's candidates) plus the open-loop
    offsets of ``knots`` (the refinement on top of a fixed specialist: ``fixed`` its parameters)."""

    def __init__(self, config, fixed: np.ndarray | None = None, knots_s=KNOTS_S):
        super().__init__("specialist", knots_s, config.control_dt)
        self.config, self.fixed = config, fixed

    def start(self, env, n: int):
        from agents.direct.features import new_history

        return new_history(self.config, n)

    def act(self, k: int, rows: np.ndarray, obs, hist) -> np.ndarray:
        from agents.direct.features import act

        if self.fixed is None:
            return act(self.config, rows, obs, hist)
        a = act(self.config, self.fixed, obs, hist)
        off = self.offsets(k, rows)
        if off is None:
            return a
        return np.clip(np.asarray(a, dtype=np.float64) + off, -1.0, 1.0).astype(np.float32)


# --------------------------------------------------------------------------------------------------
# the search


@dataclass
class Best:
    J: float = math.inf
    rop: float = math.nan
    stage: str = ""
    base: str = ""
    params: list[float] = field(default_factory=list)  #: the specialist's parameters (if its base)
    knots: list[float] = field(default_factory=list)  #: the open-loop offsets (2 m; empty: none)


def _spec(problem: Problem, policy_cfg: dict[str, Any], floor: float) -> EvalSpec:
    pen = {"rop_shortfall": ROP_WEIGHT, "rop_floor": floor} if floor > 0 else {}
    return EvalSpec(problem.env_id, problem.env_kwargs(), ((problem.wob_kn, problem.rpm),), policy_cfg, pen)


def _cma(x0: np.ndarray, sigma: float, seed: int, popsize: int | None):
    import cma

    opts = {"seed": seed + 1, "verbose": -9, "CMA_diagonal": x0.size > 60}
    if popsize:
        opts["popsize"] = popsize
    return cma.CMAEvolutionStrategy(x0, sigma, opts)


def _search(ev: BatchEvaluator, actor, x0: np.ndarray, sigma: float, deadline: float, problem: Problem,
            floor: float, best: Best, stage: str, base: str, popsize: int | None, tick=None,
            fixed: np.ndarray | None = None) -> tuple[Best, int, float]:
    """CMA-ES from ``x0`` until ``deadline`` (time.monotonic; at least one generation); ``best`` updated with
    every feasible candidate (ROP ratio >= ``floor``). Returns (best, generations, the last generation's wall s)."""
    es = _cma(x0, sigma, problem.seed, popsize)
    gens, wall = 0, 0.0
    while (gens == 0 or time.monotonic() < deadline) and not es.stop():
        xs = es.ask()
        t = time.monotonic()
        res = ev.evaluate(np.asarray(xs), [problem.seed], actor=actor)
        wall = time.monotonic() - t
        es.tell(xs, [float(f) for f in res.fitness])
        gens += 1
        for i in range(len(xs)):
            J, rop = float(res.J[i, 0]), float(res.rop[i, 0])
            if rop >= floor and J < best.J:
                x = [float(v) for v in xs[i]]
                if fixed is None and stage == "specialist":
                    best = Best(J, rop, stage, base, x, [])
                else:
                    best = Best(J, rop, stage, base, [float(v) for v in fixed] if fixed is not None else [], x)
        if tick is not None:
            tick(f"{stage} gen {gens} J* {100 * best.J:.3f} %")
    return best, gens, wall


def _refine(ev: BatchEvaluator, actor, m: int, deadline: float, problem: Problem, floor: float, best: Best,
            base: str, popsize: int | None, pcfg: dict[str, Any], tick=None, fixed: np.ndarray | None = None,
            full_wall: float | None = None):
    """The open-loop refinement: CMA-ES on the knots with the fitness of the first :data:`REFINE_HORIZON_S`
    (the knots end at 5 s; J there + the ROP shortfall below the base's own ROP ratio over that window), then
    the :data:`VERIFY` best candidates on the full episode, where only J and the full ROP floor count.
    Returns (best, generations, candidates verified)."""
    short = min(REFINE_HORIZON_S, problem.t_end)
    ps = Problem(problem.env_id, problem.wob_kn, problem.rpm, short, problem.seed)
    ev_s = BatchEvaluator(_spec(ps, pcfg, 0.0))
    archive: list[tuple[float, list[float]]] = []
    try:
        t_full = time.monotonic()
        r0 = ev_s.evaluate(np.zeros((1, 2 * m)), [problem.seed], actor=actor)
        floor_s = float(r0.rop[0, 0])
        ev_s.spec = _spec(ps, pcfg, floor_s)
        # time for the full-episode batch of VERIFY rows: one full generation's, else this window's scaled up
        reserve = (full_wall if full_wall else 3.0 * (time.monotonic() - t_full) * problem.t_end / short) + 5.0
        es = _cma(np.zeros(2 * m), SIGMA_KNOTS, problem.seed, popsize)
        gens = 0
        while (gens == 0 or time.monotonic() < deadline - reserve) and not es.stop():
            xs = es.ask()
            res = ev_s.evaluate(np.asarray(xs), [problem.seed], actor=actor)
            fit = [float(f) for f in res.fitness]
            es.tell(xs, fit)
            gens += 1
            archive += [(f, [float(v) for v in x]) for f, x, r in zip(fit, xs, res.rop[:, 0], strict=True)
                        if r >= floor_s]
            archive = sorted(archive, key=lambda a: a[0])[:VERIFY]
            if tick is not None:
                tick(f"refine gen {gens} J(0-{short:g} s) {100 * (archive[0][0] if archive else math.nan):.3f} %"
                     f" (base {100 * r0.J[0, 0]:.3f} %)")
    finally:
        ev_s.close()
    if not archive:
        return best, gens, 0
    xs = np.asarray([x for _, x in archive])
    res = ev.evaluate(xs, [problem.seed], actor=actor)
    for i in range(xs.shape[0]):
        J, rop = float(res.J[i, 0]), float(res.rop[i, 0])
        if rop >= floor and J < best.J:
            best = Best(J, rop, "refine", base, [float(v) for v in fixed] if fixed is not None else [],
                        [float(v) for v in xs[i]])
    return best, gens, int(xs.shape[0])


def solve(problem: Problem, minutes: float, starts: tuple[str, ...] | None = None, popsize: int | None = None,
          log=None) -> dict[str, Any]:
    """J* of one problem with ``minutes`` of wall time for the search after the starts' evaluation (module
    docstring); a JSON-ready dict."""
    t0 = time.monotonic()
    starts = STARTS[problem.env_id] if starts is None else starts
    agent = next((s for s in starts if _is_agent(s)), None)
    agent_policy: DirectPolicy | None = load_policy_file(REPO / agent) if agent else None
    pcfg = agent_policy.config.to_dict() if agent_policy else {}
    ev = BatchEvaluator(_spec(problem, pcfg, 0.0))
    m = len(KNOTS_S) - 1
    start_rows = {}
    try:
        r = ev.evaluate(np.zeros((len(starts), 2 * m)), [problem.seed], actor=StartsActor(starts, ev.policy.control_dt))
        for i, name in enumerate(starts):
            start_rows[name] = {"J": float(r.J[i, 0]), "rop_ratio": float(r.rop[i, 0]),
                                "classical": not _is_agent(name)}
            if log:
                log(f"start {name}: J {100 * r.J[i, 0]:.3f} %, ROP {r.rop[i, 0]:.4f}")
        t_starts = time.monotonic() - t0
        deadline = time.monotonic() + 60.0 * minutes
        classical = {k: v for k, v in start_rows.items() if v["classical"]}
        best_classical = min(classical, key=lambda k: classical[k]["J"]) if classical else None
        floor = classical[best_classical]["rop_ratio"] if best_classical else 0.0
        ev.spec = _spec(problem, pcfg, floor)
        best = Best()
        for name, r in start_rows.items():
            if r["rop_ratio"] >= floor and r["J"] < best.J:
                best = Best(r["J"], r["rop_ratio"], "start", name)
        gens = {"specialist": 0, "refine": 0, "verified": 0}
        full_wall = None
        if agent_policy is not None:
            share = SPECIALIST_SHARE * (deadline - time.monotonic())
            best, gens["specialist"], full_wall = _search(ev, SpecialistActor(agent_policy.config), agent_policy.params,
                                               SIGMA_SPECIALIST, time.monotonic() + share, problem, floor, best,
                                               "specialist", agent, popsize, log)
        if best.stage == "specialist":
            actor = SpecialistActor(agent_policy.config, np.asarray(best.params), KNOTS_S)
            fixed = np.asarray(best.params)
        else:
            actor = PolicyActor(best.base, KNOTS_S, ev.policy.control_dt)
            fixed = None
        base = best.base if best.stage != "specialist" else "specialist"
        best, gens["refine"], gens["verified"] = _refine(ev, actor, m, deadline, problem, floor, best, base,
                                                         popsize, pcfg, log, fixed, full_wall)
    finally:
        ev.close()
    return {"problem": asdict(problem), "J_star": best.J, "rop_ratio": best.rop, "rop_floor": floor,
            "best_classical": best_classical, "starts": start_rows, "best": asdict(best),
            "knots_s": list(KNOTS_S), "generations": gens, "starts_wall_s": t_starts,
            "wall_s": time.monotonic() - t0}


# --------------------------------------------------------------------------------------------------
# replay and the start-up split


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
    the contributions (percentage points of J) of the first 2 s and 5 s (:mod:`drill_env.metrics`)."""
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
    for s in (2.0, 5.0):
        sel = t <= s + 1e-9
        out[f"J_first_{s:g}s_points"] = float(np.trapezoid(dev[sel], t[sel]) / total)
    return out


# --------------------------------------------------------------------------------------------------
# cache and command line


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    from drill_env._jit import source_fingerprint

    h = hashlib.sha256(source_fingerprint().encode())
    for rel in CODE_FILES:
        h.update((REPO / rel).read_bytes())
    for f in sorted((REPO / "baselines").glob("*.py")):
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_path(out: Path, problem: Problem, minutes: float, popsize: int | None,
               starts: tuple[str, ...] | None) -> tuple[Path, dict[str, Any]]:
    starts = STARTS[problem.env_id] if starts is None else starts
    files = {s: hashlib.sha256((REPO / s / "policy.json").read_bytes()).hexdigest()[:12]
             for s in starts if _is_agent(s)}
    settings = {"problem": asdict(problem), "env_kwargs": problem.env_kwargs(), "minutes": float(minutes),
                "popsize": popsize, "starts": list(starts), "start_files": files, "code": code_fingerprint(),
                "knots_s": list(KNOTS_S), "rop_weight": ROP_WEIGHT,
                "refine_horizon_s": REFINE_HORIZON_S, "verify": VERIFY}
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]
    tag = "v0" if problem.env_id == ENV_ID else "rig"
    return out / f"jstar_{tag}_{problem.wob_kn:g}kN_{problem.rpm:g}rpm_{key}.json", settings


def run(problem: Problem, minutes: float, out: Path, popsize: int | None = None,
        starts: tuple[str, ...] | None = None, log=None) -> dict[str, Any]:
    """:func:`solve` through the cache: the stored result if the key matches, else solved and stored."""
    path, settings = cache_path(out, problem, minutes, popsize, starts)
    if path.is_file():
        try:
            d = json.loads(path.read_text())
            if d.get("settings") == settings:
                return {**d, "from_cache": True}
        except ValueError:
            pass
    res = solve(problem, minutes, starts, popsize, log)
    res["split"] = startup_split(res)
    res["settings"] = settings
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(res, indent=1) + "\n")
    return {**res, "from_cache": False}


def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=[ENV_ID], choices=[ENV_ID, RIG_ENV_ID], help="env ids")
    p.add_argument("--wob-kn", nargs="+", type=float, default=list(PAPER_WOBS), help="WOB_ref, kN")
    p.add_argument("--rpm", type=float, default=100.0, help="omega_ref, rpm")
    p.add_argument("--t-end", type=float, default=100.0, help="episode length, s")
    p.add_argument("--minutes", type=float, default=3.0,
                   help="wall-time budget of the search per problem (after the starts)")
    p.add_argument("--seed", type=int, default=0, help="reset seed of the episode and CMA-ES seed")
    p.add_argument("--popsize", type=int, default=None, help="CMA-ES population (default: cma's)")
    p.add_argument("--out", default="results/jstar", help="folder of the cached results")
    return p


def table(results: list[dict[str, Any]]) -> str:
    lines = ["| env | WOB kN | J* % | ROP | floor | best start | J start % | first 2 s pts | first 5 s pts | "
             "stage | gens | wall s |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        p, s = r["problem"], r["split"]
        bs = min(r["starts"], key=lambda k: r["starts"][k]["J"])
        lines.append(f"| {p['env_id']} | {p['wob_kn']:g} | {100 * r['J_star']:.3f} | {r['rop_ratio']:.4f} | "
                     f"{r['rop_floor']:.4f} | {bs} | {100 * r['starts'][bs]['J']:.3f} | "
                     f"{100 * s['J_first_2s_points']:.3f} | {100 * s['J_first_5s_points']:.3f} | "
                     f"{r['best']['stage']}:{r['best']['base']} | {r['generations']['specialist']}+"
                     f"{r['generations']['refine']} | {r['wall_s']:.0f} |")
    return "\n".join(lines)


def main_args(args) -> int:
    for name, v, lo in (("--minutes", args.minutes, 0.0), ("--t-end", args.t_end, 0.0), ("--rpm", args.rpm, 0.0)):
        if not (math.isfinite(v) and v > lo):
            raise CLIError(f"{name} = {v:g} is out of range; allowed: > {lo:g}")
    problems = [Problem(e, float(w), args.rpm, args.t_end, args.seed) for e in args.env for w in args.wob_kn]
    out = Path(args.out)
    try:
        from tqdm import tqdm

        bar = tqdm(total=len(problems), file=sys.stderr, unit="problem", dynamic_ncols=True)
    except ImportError:
        bar = None
    results = []
    for p in problems:
        if bar is not None:
            bar.set_description_str(f"{p.env_id} {p.wob_kn:g} kN")
            log = lambda msg, b=bar: b.set_postfix_str(msg)  # noqa: E731
        else:
            log = None
        r = run(p, args.minutes, out, args.popsize, None, log)
        results.append(r)
        msg = (f"{p.env_id} {p.wob_kn:g} kN: J* {100 * r['J_star']:.3f} % (ROP {r['rop_ratio']:.4f} >= "
               f"{r['rop_floor']:.4f}){' (cached)' if r['from_cache'] else ''}")
        if bar is not None:
            bar.update(1)
            bar.write(msg)
        else:
            print(msg, file=sys.stderr)
    if bar is not None:
        bar.close()
    print(table(results))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return guarded_main(PROG, main_args, args)


if __name__ == "__main__":
    sys.exit(main())
