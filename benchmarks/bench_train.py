"""Training throughput of SAC and PPO on DrillString-v0: SB3 on the native vector env against SB3 on a
DummyVecEnv of single envs, and where the time goes; and (``--time-to-beat``) the wall time until each
algorithm's runs first beat the best classical baseline at all four paper WOBs.

    python benchmarks/bench_train.py [--steps 8000] [--control-dt 0.1] [--repeats 2]
    python benchmarks/bench_train.py --time-to-beat runs/scoreboard/*_seed* [--bare-rows 216] [--baselines-json PATH]

**Time to beat** (:mod:`evaluation.time_to_beat`): the targets are the lowest J of the classical baselines at 100
/ 120 / 140 / 160 kN, 100 rpm -- of all of them (paper, tuned, industrial, model-based ``observer-lqr-tuned``)
and of the model-free ones -- computed here through ``evaluation.plan``, with their ROP ratios for the
equal-ROP rule of ``evaluation/wins.py`` (a lower J at an ROP ratio >= the rival's - 0.005); each run
folder's own per-evaluation record (SB3: ``eval_progress.csv``, every ``eval_freq`` steps; cmaes:
``progress.csv``, every generation) gives the first point at which J is below the target at every WOB, its
training wall time (evaluations included) and env steps. For direct-search runs it also prints generations per
minute and env-steps/s during training, against the bare ``make_vec`` rate of the same number of rows measured
in the same invocation (``--bare-rows``, default 216 = (17 + 1) candidates x 12 scenarios).

For each algorithm, with the shipped hyperparameters (agents/hyperparams/<algo>.yml; SAC at its n_envs,
PPO at its n_envs), one ``learn()`` run is timed on each VecEnv -- ``dummy`` (SB3's DummyVecEnv of
``gymnasium.make`` envs, each in a Monitor: what train.py used to do) and ``native`` (the env's
``DrillStringVectorEnv`` behind :class:`agents.sb3.vec_adapter.GymnasiumVecEnv`, what train.py does now), both
behind VecNormalize, same seeds -- and the ratio of their env-steps/s is printed. Inside each run:

* **env**: time in the VecEnv's ``step`` (the simulator, Monitor and VecNormalize included);
* **updates**: time in ``model.train()`` (gradient steps);
* **rest**: policy inference while collecting, replay-buffer / rollout-buffer writes, callbacks, logging.

For reference the script also times the bare env (``env.step`` with random actions, no learning) at the
same control tick, and prints everything as env-steps/s and as shares of the ``learn()`` wall time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def bare_env_rate(control_dt: float, steps: int) -> float:
    import gymnasium as gym
    import numpy as np

    import drill_env  # noqa: F401

    env = gym.make("DrillString-v0", control_dt=control_dt, max_episode_steps=round(100 / control_dt))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, size=(steps, 2)).astype(np.float32)
    env.step(acts[0])
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def time_learn(algo: str, steps: int, control_dt: float, vec_env: str = "native") -> dict[str, float]:
    import torch
    from stable_baselines3 import PPO, SAC

    from agents.config import default_hyperparams_path, load_hyperparams
    from agents.sb3.envs import make_training_env
    from agents.sb3.hyperparams import algo_kwargs

    torch.set_num_threads(1)
    sec = load_hyperparams(default_hyperparams_path(algo))
    cfg = {
        "env_id": "DrillString-v0",
        "seed": 0,
        "n_envs": sec["n_envs"],
        "normalize": sec["normalize"],
        "env_kwargs": {**sec["env_kwargs"], "control_dt": control_dt},
        "hyperparameters": sec["hyperparameters"],
        "vec_env": vec_env,
    }
    hp = algo_kwargs(cfg["hyperparameters"])
    if algo == "sac":
        hp["learning_starts"] = min(hp.get("learning_starts", 100), steps // 10)
    venv = make_training_env(cfg)
    Algo = {"sac": SAC, "ppo": PPO}[algo]
    model = Algo(sec.get("policy", "MlpPolicy"), venv, seed=0, device="cpu", verbose=0, **hp)

    acc = {"env": 0.0, "updates": 0.0}
    step_wait = venv.step_wait

    def timed_step_wait():
        t = time.perf_counter()
        try:
            return step_wait()
        finally:
            acc["env"] += time.perf_counter() - t

    venv.step_wait = timed_step_wait
    # VecNormalize wraps the base VecEnv: time the outermost step (simulation + Monitor + normalization)
    model_train = model.train

    def timed_train(*a, **k):
        t = time.perf_counter()
        try:
            return model_train(*a, **k)
        finally:
            acc["updates"] += time.perf_counter() - t

    model.train = timed_train
    t0 = time.perf_counter()
    model.learn(steps, progress_bar=False)
    wall = time.perf_counter() - t0
    n = model.num_timesteps
    return {
        "steps": n,
        "wall": wall,
        "rate": n / wall,
        "env": acc["env"],
        "updates": acc["updates"],
        "rest": wall - acc["env"] - acc["updates"],
        "n_envs": cfg["n_envs"],
        "grad_steps": _grad_steps(model),
    }


def _grad_steps(model) -> int:
    """Minibatch gradient steps taken (SB3's PPO counts epochs in ``_n_updates``)."""
    n = int(getattr(model, "_n_updates", 0))
    if hasattr(model, "n_epochs"):
        per_epoch = -(-model.n_steps * model.n_envs // model.batch_size)
        return n * per_epoch
    return n


def time_to_beat(runs: list[str], bare_rows: int, baselines_json: str | None = None) -> int:
    import json

    from evaluation.time_to_beat import (
        CLASSICAL,
        MODEL_FREE,
        PAPER_WOBS,
        baseline_rows,
        best_of,
        best_ratio,
        first_beat,
        read_progress,
        unlike,
    )

    cached = Path(baselines_json) if baselines_json else None
    if cached is not None and cached.is_file():
        rows = {float(w): {n: tuple(v) for n, v in per.items()} for w, per in json.loads(cached.read_text()).items()}
        print(f"baselines' J and ROP ratio read from {cached} (written by an earlier --baselines-json run)")
    else:
        rows = baseline_rows()
        if cached is not None:
            cached.parent.mkdir(parents=True, exist_ok=True)
            cached.write_text(json.dumps({str(w): per for w, per in rows.items()}, indent=1) + "\n")
    rivals = {"best classical": best_of(rows, CLASSICAL), "best model-free": best_of(rows, MODEL_FREE)}
    for label, best in rivals.items():
        print(f"{label} baseline (DrillString-v0, eq. 6, 100 rpm; J, ROP ratio): "
              + ", ".join(f"{w:g} kN {best[w][0]} {100 * best[w][1]:.2f} % {best[w][2]:.3f}" for w in PAPER_WOBS))
    from bench_cmaes import bare_rate  # the one bare make_vec timing (this script's folder is on sys.path)

    bare = bare_rate(bare_rows, t_end=20.0)
    print(f"bare make_vec({bare_rows}): {bare:,.0f} env-steps/s")
    print("A record beats a rival when at every paper WOB its J is lower and its ROP ratio >= the rival's - 0.005 "
          "(evaluation/wins.py); 'J only' drops the ROP condition.")
    cols = [f"{label}: {rule}" for label in rivals for rule in ("equal-ROP", "J only")]
    print("| run | algo | records | " + " | ".join(f"first beats {c} (wall s, env steps)" for c in cols)
          + " | best worst-ratio J/target (" + ", ".join(rivals) + ") |")
    print("|---|---|---:|" + "---|" * len(cols) + "---:|")
    notes = []
    for run in runs:
        try:
            pr = read_progress(Path(run))
        except (ValueError, OSError, KeyError) as exc:
            print(f"| {run} | - | - | unreadable: {exc} |")
            continue
        reason = unlike(pr, t_end=100.0)  # like with like: the targets are J over 100 s (baseline_rows)
        if reason:
            print(f"| {run} | {pr.algo} | {len(pr.wall_s)} | n/a: {reason} |")
            continue
        if pr.warm_started:
            notes.append(f"{run} is warm-started (its start is a baseline or an earlier policy): its time to beat does "
                         "not measure learning from scratch")
        cells, ratios = [], []
        for best in rivals.values():
            targets = {w: best[w][1] for w in PAPER_WOBS}
            for rops in ({w: best[w][2] for w in PAPER_WOBS}, None):
                if rops is not None and pr.rop is None:
                    cells.append("n/a (no ROP records)")
                    continue
                hit = first_beat(pr, targets, rops)
                cells.append(f"never within {pr.wall_s[-1]:.0f} s" if hit is None else
                             f"record {hit[2] + 1}: {hit[0]:.0f} s, {hit[1]:,}")
            ratios.append(f"{best_ratio(pr, targets):.3f}")
        print(f"| {run} | {pr.algo} | {len(pr.wall_s)} | " + " | ".join(cells) + f" | {', '.join(ratios)} |")
        if pr.algo == "cmaes" and len(pr.wall_s) > 1:
            gens, wall_s, steps_n = len(pr.wall_s), pr.wall_s[-1], pr.env_steps[-1]
            rate = steps_n / max(wall_s, 1e-9)
            print(f"    {gens} generations in {wall_s:.0f} s: {60 * gens / wall_s:.1f} generations/min, "
                  f"{rate:,.0f} env-steps/s during training = {rate / bare:.2f} x the bare make_vec rate "
                  f"(records: {pr.source})")
        elif len(pr.wall_s) > 1:
            rate = pr.env_steps[-1] / max(pr.wall_s[-1], 1e-9)
            print(f"    {pr.env_steps[-1]:,} env steps in {pr.wall_s[-1]:.0f} s: {rate:,.0f} env-steps/s "
                  f"during training ({pr.source})")
    for n in notes:
        print(f"note: {n}")
    print("note: the bare rate is measured now, the training rates when the runs ran; on a shared machine compare "
          "them only when both were quiet (benchmarks/bench_cmaes.py times both in one run)")
    return 0


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--time-to-beat", nargs="+", metavar="RUN",
                   help="run folders: print the wall time until each first beats the best classical baseline at "
                   "all four paper WOBs (no training is done)")
    p.add_argument("--bare-rows", type=int, default=216, help="rows of the bare make_vec rate (--time-to-beat)")
    p.add_argument("--baselines-json", metavar="PATH", help="--time-to-beat: read the baselines' J and ROP ratio "
                   "from PATH if it exists, else compute them and write them there (they take minutes)")
    p.add_argument("--steps", type=int, default=8000, help="env steps per learn() run")
    p.add_argument("--control-dt", type=float, default=0.1)
    p.add_argument("--repeats", type=int, default=2,
                   help="learn() runs per algorithm and VecEnv, alternating dummy/native; the fastest is kept "
                   "(a shared machine's load comes and goes)")
    args = p.parse_args(argv)
    if args.time_to_beat:
        time_to_beat(args.time_to_beat, args.bare_rows, args.baselines_json)
        return
    bare = bare_env_rate(args.control_dt, 5000)
    print(f"bare env.step (random actions, control_dt {args.control_dt:g} s): {bare:,.0f} steps/s")
    for algo in ("sac", "ppo"):
        rates: dict[str, dict[str, float]] = {}
        for _ in range(max(1, args.repeats)):
            for kind in ("dummy", "native"):
                r = time_learn(algo, args.steps, args.control_dt, kind)
                if kind not in rates or r["wall"] < rates[kind]["wall"]:
                    rates[kind] = r
        for kind in ("dummy", "native"):
            r = rates[kind]
            w = r["wall"]
            print(
                f"{algo.upper()} on {kind:>6} VecEnv: learn() {r['steps']} env-steps in {w:.1f} s with "
                f"{r['n_envs']} env(s): {r['rate']:,.0f} env-steps/s; {r['grad_steps']} gradient steps "
                f"({r['grad_steps'] / w:,.0f}/s); the bare env is {bare / r['rate']:,.0f}x faster"
            )
            print(
                f"    env step {r['env']:.2f} s ({100 * r['env'] / w:.0f} %, "
                f"{r['steps'] / max(r['env'], 1e-9):,.0f} env-steps/s), gradient updates {r['updates']:.2f} s "
                f"({100 * r['updates'] / w:.0f} %), rest (inference, buffers, callbacks) {r['rest']:.2f} s "
                f"({100 * r['rest'] / w:.0f} %)"
            )
        d, n = rates["dummy"], rates["native"]
        print(
            f"{algo.upper()} native / dummy: training {n['rate'] / d['rate']:.2f}x env-steps/s; the VecEnv step "
            f"alone {d['env'] / max(n['env'], 1e-9):.1f}x faster"
        )


if __name__ == "__main__":
    main()
