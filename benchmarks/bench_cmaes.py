"""Direct policy search (train.py --algo cmaes): generations per minute and env-steps/s during training,
against the bare ``make_vec`` rate, measured in the same run.

    python benchmarks/bench_cmaes.py [--generations 3] [--t-end 20] [--popsize 17] [--scenarios 12] [--repeats 5]
                                     [--ray] [--no-train]

Timings of the same number of vector-env rows R = (popsize + 1) x scenarios (the + 1 is the distribution
mean the trainer evaluates too), ``--repeats`` interleaved runs each (medians printed):

* **bare make_vec**: ``gymnasium.make_vec("DrillString-v0", num_envs=R, vectorization_mode=
  "vector_entry_point")`` stepped with a fixed action array for one episode (no policy, no resets inside);
* **batched evaluation**, two ways: :meth:`agents.direct.evaluator.BatchEvaluator.evaluate` of R rows
  (per-scenario resets, the policy at every tick, the J accumulation) with the policy compiled into the env
  tick (:mod:`agents.direct.compiled`, the default) and with ``compiled=False`` -- numpy ``act`` and
  ``env.step`` per tick, the path before the compiled policy (bitwise the same numbers);
* **training**: ``Trainer.run`` for a few generations in a temporary run folder (ask / tell, the evaluation,
  TensorBoard, checkpoints), as generations per minute and env-steps/s;
* with ``--ray``: one generation on a local Ray cluster of 1 and of 2 workers against the in-process
  evaluation (ratio and overhead per generation).

The ratios to the bare rate say what the policy, the bookkeeping and cma cost on top of the simulator. On a
shared machine run it when it is quiet; every number is from this one run.
"""

from __future__ import annotations

import argparse
import os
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


def evaluation_rate(popsize: int, scen, t_end: float, compiled: bool, ev=None) -> dict[str, float]:
    """One batched evaluation of popsize + 1 candidates x the scenarios: env-steps/s and wall s; for the numpy
    path (``compiled=False``: the per-tick loop of numpy ``act`` and ``env.step``, main's path before the
    compiled policy) also the time in the policy's forward pass and in the vector env's ``step``."""
    import numpy as np

    import agents.direct.evaluator as cm
    from agents.direct.features import PolicyConfig, initial_params

    cfg = PolicyConfig()
    x0 = initial_params(cfg, "dynwob")
    params = x0 + 0.01 * np.random.default_rng(0).standard_normal((popsize + 1, cfg.n_params))
    own = ev is None
    if own:
        ev = cm.BatchEvaluator(cm.EvalSpec("DrillString-v0", {"t_end": t_end}, tuple(scen), cfg.to_dict(), {}),
                               compiled=compiled)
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

    if not compiled:
        cm.act, env.step = timed_act, timed_step
    try:
        res = ev.evaluate(params, list(range(len(scen))))
    finally:
        cm.act = act
        if not compiled:
            del env.step
        if own:
            ev.close()
    return {"rate": res.env_steps / res.wall_s, "wall": res.wall_s, **acc,
            "step_rate": res.env_steps / max(acc["step"], 1e-9)}


def ray_generation(popsize: int, scen, t_end: float, repeats: int) -> None:
    """One generation's population evaluation in-process and on a local Ray cluster of 1 and of 2 workers (one
    numba thread each; the in-process one serial for 1 worker, numba's 2 threads for 2): median wall per
    generation over ``repeats`` after a warm-up generation, the ratio and Ray's overhead per generation."""
    import statistics

    import numpy as np

    import agents.direct.evaluator as cm
    from agents.direct.features import PolicyConfig, initial_params

    cfg = PolicyConfig()
    params = initial_params(cfg, "dynwob") + 0.01 * np.random.default_rng(0).standard_normal((popsize + 1,
                                                                                             cfg.n_params))
    seeds = list(range(len(scen)))
    rows = (popsize + 1) * len(scen)
    print(f"\nRay: one generation ({rows} rows, t_end {t_end:g} s), median of {repeats} after a warm-up")
    for workers in (1, 2):
        spec = cm.EvalSpec("DrillString-v0", {"t_end": t_end}, tuple(scen), cfg.to_dict(), {},
                           parallel=workers > 1)
        local = cm.BatchEvaluator(spec)
        ray_ev = cm.RayEvaluator(spec, num_cpus=workers)
        try:
            local.evaluate(params, seeds)
            ray_ev.evaluate(params, seeds)
            t_local, t_ray = [], []
            for r in range(repeats):
                pair = [(local, t_local), (ray_ev, t_ray)]
                for ev, out in (pair if r % 2 == 0 else pair[::-1]):
                    t0 = time.perf_counter()
                    ev.evaluate(params, seeds)
                    out.append(time.perf_counter() - t0)
        finally:
            ray_ev.close()
            local.close()
        lo, ra = statistics.median(t_local), statistics.median(t_ray)
        what = "serial" if workers == 1 else "numba's 2 threads"
        print(f"  {workers} worker{'s' if workers > 1 else ' '}: Ray {ra:6.3f} s/generation, in-process ({what}) "
              f"{lo:6.3f} s: ratio Ray / in-process {ra / lo:.2f}, overhead {1e3 * (ra - lo):+.0f} ms/generation "
              f"({rows * round(t_end / 0.01) / ra:,.0f} env-steps/s on Ray)")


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
    import statistics

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--generations", type=int, default=3, help="generations of the timed training")
    p.add_argument("--t-end", type=float, default=20.0, help="episode horizon, s (training uses 100)")
    p.add_argument("--popsize", type=int, default=17, help="candidates per generation (cma's default for 100 "
                   "parameters is 17)")
    p.add_argument("--scenarios", type=int, default=12, help="training scenarios (the first N of WOB x rpm)")
    p.add_argument("--repeats", type=int, default=5, help="runs of each timing (medians are printed)")
    p.add_argument("--ray", action="store_true", help="also time a generation on a local Ray cluster (1 and 2 "
                   "workers) against the in-process evaluation")
    p.add_argument("--no-train", action="store_true", help="skip the timed training")
    args = p.parse_args(argv)
    scen = scenarios(args.scenarios)
    rows = (args.popsize + 1) * len(scen)
    print(f"rows per generation: ({args.popsize} + 1) x {len(scen)} scenarios = {rows}; t_end {args.t_end:g} s "
          f"({round(args.t_end / 0.01)} ticks); load average {os.getloadavg()[0]:.2f}")
    evaluation_rate(args.popsize, scen, min(args.t_end, 1.0), True)  # compile / load the caches
    runs = {"bare": [], "numpy": [], "compiled": []}
    last = {}
    for r in range(args.repeats):
        order = ["bare", "numpy", "compiled"]
        for name in (order if r % 2 == 0 else order[::-1]):
            if name == "bare":
                runs[name].append(bare_rate(rows, args.t_end))
            else:
                last[name] = evaluation_rate(args.popsize, scen, args.t_end, name == "compiled")
                runs[name].append(last[name]["rate"])
    med = {k: statistics.median(v) for k, v in runs.items()}
    ratio = {k: statistics.median(x / b for x, b in zip(runs[k], runs["bare"], strict=True))
             for k in ("numpy", "compiled")}
    print(f"medians of {args.repeats} interleaved runs (load average now {os.getloadavg()[0]:.2f}):")
    print(f"bare make_vec({rows}) step, constant action:        {med['bare']:>10,.0f} env-steps/s")
    for name, label in (("numpy", "numpy act + env.step per tick (main)"), ("compiled", "compiled env + policy")):
        print(f"batched evaluation, {label + ':':<38}{med[name]:>10,.0f} env-steps/s  ({ratio[name]:.2f} x bare, "
              f"median of per-run ratios; {rows * round(args.t_end / 0.01) / med[name]:.2f} s a generation)")
    ev = last["numpy"]
    w = ev["wall"]
    print(f"    numpy path, last run: vector-env step {ev['step']:.2f} s ({100 * ev['step'] / w:.0f} %), policy "
          f"forward pass {ev['act']:.2f} s ({100 * ev['act'] / w:.0f} %), rest {w - ev['step'] - ev['act']:.2f} s")
    speedup = statistics.median(c / n for c, n in zip(runs["compiled"], runs["numpy"], strict=True))
    print(f"compiled / numpy evaluation: {speedup:.2f} x")
    if not args.no_train:
        tr = training_rate(args.popsize, scen, args.t_end, args.generations)
        print(f"training ({tr['gens']} generations, {tr['wall']:.1f} s):  {tr['steps_per_s']:>10,.0f} env-steps/s  "
              f"({tr['steps_per_s'] / med['bare']:.2f} x bare; {tr['eval_steps_per_s']:,.0f} inside the evaluations)")
        full = rows * 10000 / med["compiled"]
        print(f"generations per minute: {tr['gen_per_min']:.1f} at t_end {args.t_end:g} s (start-up included); about "
              f"{60 / full:.1f} at the 100 s training horizon (the evaluation's wall time scaled by the horizon)")
    if args.ray:
        ray_generation(args.popsize, scen, args.t_end, args.repeats)


if __name__ == "__main__":
    main()
