"""Direct policy search (train.py --algo cmaes): generations per minute and env-steps/s during training,
against the bare ``make_vec`` rate, measured in the same run.

    python benchmarks/bench_cmaes.py [--generations 3] [--t-end 20] [--popsize 17] [--scenarios 12]

Three timings of the same number of vector-env rows R = (popsize + 1) x scenarios (the + 1 is the
distribution mean the trainer evaluates too):

* **bare make_vec**: ``gymnasium.make_vec("DrillString-v0", num_envs=R, vectorization_mode=
  "vector_entry_point")`` stepped with a fixed action array for one episode (no policy, no resets inside);
* **batched evaluation**: :meth:`agents.direct.evaluator.BatchEvaluator.evaluate` of R rows (per-scenario resets, the
  policy's feature map and forward pass for all rows at every tick, the J accumulation);
* **training**: ``Trainer.run`` for a few generations in a temporary run folder (ask / tell, the evaluation,
  TensorBoard, checkpoints), as generations per minute and env-steps/s.

The ratios to the bare rate say what the policy, the bookkeeping and cma cost on top of the simulator. On a
shared machine run it when it is quiet; every number is from this one run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

WOBS = (100.0, 120.0, 140.0, 160.0)
RPMS = (80.0, 100.0, 120.0)


def bare_rate(rows: int, t_end: float) -> float:
    """env-steps/s of the native vector env of ``rows`` sub-envs, one episode, constant action."""
    import gymnasium as gym
    import numpy as np

    import drill_env  # noqa: F401

    env = gym.make_vec("DrillString-v0", num_envs=rows, vectorization_mode="vector_entry_point", t_end=t_end)
    env.reset(seed=0)
    a = np.zeros((rows, 2), dtype=np.float32)
    a[:, 0] = -0.5  # 10 kN m, the order of the paper PI's torque
    env.step(a)
    n = env.unwrapped.max_episode_steps - 1
    t0 = time.perf_counter()
    for _ in range(n):
        env.step(a)
    wall = time.perf_counter() - t0
    env.close()
    return rows * n / wall


def scenarios(n: int) -> list[tuple[float, float]]:
    grid = [(w, r) for w in WOBS for r in RPMS]
    if not 1 <= n <= len(grid):
        raise SystemExit(f"--scenarios must be in [1, {len(grid)}]")
    return grid[:n]


def evaluation_rate(popsize: int, scen, t_end: float) -> dict[str, float]:
    """One batched evaluation of popsize + 1 candidates x the scenarios: env-steps/s, wall s, and the time in
    the policy's forward pass (:func:`agents.direct.features.act`) and in the vector env's ``step``."""
    import numpy as np

    import agents.direct.evaluator as cm
    from agents.direct.features import PolicyConfig, initial_params

    cfg = PolicyConfig()
    x0 = initial_params(cfg, "dynwob")
    params = x0 + 0.01 * np.random.default_rng(0).standard_normal((popsize + 1, cfg.n_params))
    ev = cm.BatchEvaluator(cm.EvalSpec("DrillString-v0", {"t_end": t_end}, tuple(scen), cfg.to_dict(), {}))
    acc = {"act": 0.0, "step": 0.0}
    act = cm.act

    def timed_act(*a, **k):
        t = time.perf_counter()
        try:
            return act(*a, **k)
        finally:
            acc["act"] += time.perf_counter() - t

    env = ev.env((popsize + 1) * len(scen))
    step = env.step

    def timed_step(*a, **k):
        t = time.perf_counter()
        try:
            return step(*a, **k)
        finally:
            acc["step"] += time.perf_counter() - t

    cm.act, env.step = timed_act, timed_step
    try:
        res = ev.evaluate(params, list(range(len(scen))))
    finally:
        cm.act = act
        ev.close()
    return {"rate": res.env_steps / res.wall_s, "wall": res.wall_s, **acc,
            "step_rate": res.env_steps / max(acc["step"], 1e-9)}


def training_rate(popsize: int, scen, t_end: float, generations: int) -> dict[str, float]:
    """Trainer.run for ``generations`` generations in a temporary folder: rates from its own accounting."""
    import copy

    from agents.direct.config import DEFAULTS
    from agents.direct.trainer import Trainer
    from agents.rundir import RunPaths

    with tempfile.TemporaryDirectory() as tmp:
        cfg = copy.deepcopy(DEFAULTS)
        cfg.update({"algo": "cmaes", "env_id": "DrillString-v0", "seed": 0, "generations": generations,
                    "popsize": popsize, "sigma0": 0.01, "env_kwargs": {"t_end": t_end},
                    "train_scenarios": {"wob_kn": sorted({w for w, _ in scen}), "rpm": sorted({r for _, r in scen})},
                    "cma_options": {"CMA_diagonal": True}})
        run = RunPaths(Path(tmp) / "run")
        run.root.mkdir()
        tr = Trainer(run, cfg, None, "local", log=lambda *a: None)
        rows = (tr.state.es.popsize + 1) * len(tr.scenarios)
        t0 = time.perf_counter()
        tr.run()
        wall = time.perf_counter() - t0
        st = tr.state
        return {"rows": rows, "wall": wall, "gens": st.generation, "gen_per_min": 60 * st.generation / wall,
                "steps_per_s": st.env_steps / wall, "eval_steps_per_s": st.env_steps / st.wall_s}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--generations", type=int, default=3, help="generations of the timed training")
    p.add_argument("--t-end", type=float, default=20.0, help="episode horizon, s (training uses 100)")
    p.add_argument("--popsize", type=int, default=17, help="candidates per generation (cma's default for 100 "
                   "parameters is 17)")
    p.add_argument("--scenarios", type=int, default=12, help="training scenarios (the first N of WOB x rpm)")
    args = p.parse_args(argv)
    scen = scenarios(args.scenarios)
    rows = (args.popsize + 1) * len(scen)
    print(f"rows per generation: ({args.popsize} + 1) x {len(scen)} scenarios = {rows}; t_end {args.t_end:g} s "
          f"({round(args.t_end / 0.01)} ticks)")
    bare = bare_rate(rows, args.t_end)
    print(f"bare make_vec({rows}) step, constant action:   {bare:>10,.0f} env-steps/s")
    ev = evaluation_rate(args.popsize, scen, args.t_end)
    w = ev["wall"]
    print(f"batched evaluation (policy + resets + J):   {ev['rate']:>10,.0f} env-steps/s  ({ev['rate'] / bare:.2f} x "
          f"bare; {w:.1f} s a generation at this t_end)")
    print(f"    of which vector-env step {ev['step']:.2f} s ({100 * ev['step'] / w:.0f} %, {ev['step_rate']:,.0f} "
          f"env-steps/s under the policy's actions), policy forward pass {ev['act']:.2f} s "
          f"({100 * ev['act'] / w:.0f} %), rest {w - ev['step'] - ev['act']:.2f} s")
    tr = training_rate(args.popsize, scen, args.t_end, args.generations)
    print(f"training ({tr['gens']} generations, {tr['wall']:.1f} s):        {tr['steps_per_s']:>10,.0f} env-steps/s  "
          f"({tr['steps_per_s'] / bare:.2f} x bare; {tr['eval_steps_per_s']:,.0f} inside the evaluations)")
    full = ev["wall"] * 100.0 / args.t_end
    print(f"generations per minute: {tr['gen_per_min']:.1f} at t_end {args.t_end:g} s (start-up included); about "
          f"{60 / full:.1f} at the 100 s training horizon (the evaluation's wall time scaled by the horizon)")


if __name__ == "__main__":
    main()
