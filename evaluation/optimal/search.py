"""J*'s search (:func:`solve`): the starts, the CMA-ES specialist and the open-loop refinement."""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from agents.direct.evaluator import BatchEvaluator, EvalSpec
from agents.direct.policy import DirectPolicy, load_policy_file

from .actors import PolicyActor, SpecialistActor, StartsActor
from .problem import (
    KNOTS_S,
    REFINE_HORIZON_S,
    REPO,
    ROP_WEIGHT,
    SIGMA_KNOTS,
    SIGMA_SPECIALIST,
    SPECIALIST_SHARE,
    VERIFY,
    Problem,
    _is_agent,
)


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
    return EvalSpec(problem.env_id, problem.env_kwargs(), (problem.scenario(),), policy_cfg, pen)


def _cma(x0: np.ndarray, sigma: float, seed: int, popsize: int | None):
    import cma

    opts = {"seed": seed + 1, "verbose": -9, "CMA_diagonal": x0.size > 60}
    if popsize:
        opts["popsize"] = popsize
    return cma.CMAEvolutionStrategy(x0, sigma, opts)


def _search(ev: BatchEvaluator, actor, x0: np.ndarray, sigma: float, deadline: float, problem: Problem,
            floor: float, best: Best, stage: str, base: str, popsize: int | None, tick=None,
            fixed: np.ndarray | None = None, cma_seed: int = 0) -> tuple[Best, int, float]:
    """CMA-ES from ``x0`` until ``deadline`` (time.monotonic; at least one generation); ``best`` updated with
    every feasible candidate (ROP ratio >= ``floor``). Returns (best, generations, the last generation's wall s)."""
    es = _cma(x0, sigma, cma_seed, popsize)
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
            full_wall: float | None = None, cma_seed: int = 0):
    """The open-loop refinement: CMA-ES on the knots with the fitness of the first :data:`REFINE_HORIZON_S`
    (the knots end at 5 s; J there + the ROP shortfall below the base's own ROP ratio over that window), then
    the :data:`VERIFY` best candidates on the full episode, where only J and the full ROP floor count.
    Returns (best, generations, candidates verified)."""
    short = min(REFINE_HORIZON_S, problem.t_end)
    ps = replace(problem, t_end=short)
    ev_s = BatchEvaluator(_spec(ps, pcfg, 0.0))
    archive: list[tuple[float, list[float]]] = []
    try:
        t_full = time.monotonic()
        r0 = ev_s.evaluate(np.zeros((1, 2 * m)), [problem.seed], actor=actor)
        floor_s = float(r0.rop[0, 0])
        ev_s.spec = _spec(ps, pcfg, floor_s)
        # time for the full-episode batch of VERIFY rows: one full generation's, else this window's scaled up
        reserve = (full_wall if full_wall else 3.0 * (time.monotonic() - t_full) * problem.t_end / short) + 5.0
        es = _cma(np.zeros(2 * m), SIGMA_KNOTS, cma_seed, popsize)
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
          log=None, search_seed: int | None = None) -> dict[str, Any]:
    """J* of one problem with ``minutes`` of wall time for the search after the starts' evaluation (package
    docstring); a JSON-ready dict. ``search_seed``: CMA-ES's seed (default: the problem's reset seed), so a
    second search of the same episode is another seed."""
    t0 = time.monotonic()
    cma_seed = problem.seed if search_seed is None else int(search_seed)
    starts = problem.starts() if starts is None else starts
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
                                               "specialist", agent, popsize, log, cma_seed=cma_seed)
        if best.stage == "specialist":
            actor = SpecialistActor(agent_policy.config, np.asarray(best.params), KNOTS_S)
            fixed = np.asarray(best.params)
        else:
            actor = PolicyActor(best.base, KNOTS_S, ev.policy.control_dt)
            fixed = None
        base = best.base if best.stage != "specialist" else "specialist"
        best, gens["refine"], gens["verified"] = _refine(ev, actor, m, deadline, problem, floor, best, base,
                                                         popsize, pcfg, log, fixed, full_wall, cma_seed)
    finally:
        ev.close()
    return {"problem": problem.as_dict(), "J_star": best.J, "rop_ratio": best.rop, "rop_floor": floor,
            "best_classical": best_classical, "starts": start_rows, "best": asdict(best),
            "knots_s": list(KNOTS_S), "search_seed": cma_seed, "generations": gens, "starts_wall_s": t_starts,
            "wall_s": time.monotonic() - t0}
