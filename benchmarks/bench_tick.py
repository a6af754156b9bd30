"""The env tick against the bare kernel, and this checkout against another one, interleaved in one run.

    python benchmarks/bench_tick.py [--repeats 5] [--base /path/to/other/checkout] [--quick] [--json PATH]

Each repeat runs one measuring process per checkout (alternating which goes first, so that both see the
same machine load), each timing, after a warm-up:

* ``make_vec(id, N)`` for ``DrillString-v0``, ``DrillStringRig-v0`` (and ``DrillStringRig-v1`` where the
  checkout has it) at N = 64 and 1024 (random actions):
  env-steps/s (wall) and CPU us per env-step (all threads);
* the compiled tick alone (``_envstep.tick_serial``, 1024 envs, one thread): CPU us per env-step;
* the bare kernel (``simulate`` of 256 PI runs of ``--t-end`` s in one call, one thread, no env): CPU us
  per system-step of 10 ms -- the physics the tick wraps;
* ``gymnasium.make("DrillString-v0")`` against ``gymnasium.make("Pendulum-v1")``, alternating blocks:
  steps/s and their ratio.

Printed: medians over the repeats, and with ``--base`` the ratio this checkout / base per figure (median of
the per-repeat ratios). Other jobs on the machine change wall figures; the CPU figures and the interleaved
ratios are what compare.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
IDS = ("DrillString-v0", "DrillStringRig-v0", "DrillStringRig-v1")  # those a checkout registers


def _measure(quick: bool, t_end: float) -> dict:
    """One round of every figure in this process (the checkout on ``sys.path``)."""
    import gymnasium as gym
    import numpy as np

    import drill_env  # noqa: F401
    from drill_env import _envstep as es
    from drill_env.params import Controller, Scenario
    from drill_env.simulate import simulate

    scale = 0.25 if quick else 1.0
    out: dict = {}
    for env_id in [i for i in IDS if i in gym.registry]:
        for n, steps in ((64, 2000), (1024, 300)):
            steps = max(10, int(steps * scale))
            env = gym.make_vec(env_id, num_envs=n)
            env.reset(seed=0)
            acts = np.random.default_rng(0).uniform(-1, 1, (16, n, 2)).astype(np.float32)
            for k in range(20):
                env.step(acts[k % 16])
            w0, c0 = time.perf_counter(), time.process_time()
            for k in range(steps):
                env.step(acts[k % 16])
            w, c = time.perf_counter() - w0, time.process_time() - c0
            out[f"{env_id}/vec{n}/env_steps_per_s"] = steps * n / w
            out[f"{env_id}/vec{n}/cpu_us_per_env_step"] = c / (steps * n) * 1e6
            if n == 1024:  # the compiled tick alone, one thread
                b = env._batch
                nt = max(10, int(200 * scale))
                c0 = time.process_time()
                for k in range(nt):
                    b.action[...] = acts[k % 16]
                    es.tick_serial(*b._args)
                out[f"{env_id}/tick_serial/cpu_us_per_env_step"] = (time.process_time() - c0) / (nt * n) * 1e6
            env.close()
    rng = np.random.default_rng(0)
    nb = 256
    scs = [Scenario(wob_kn=float(w), t_end=t_end) for w in rng.choice([80.0, 100.0, 120.0, 140.0], nb)]
    cos = [Controller(kp=float(a), ki=float(b)) for a, b in
           zip(rng.uniform(100, 1000, nb), rng.uniform(0, 500, nb), strict=True)]
    simulate(scs[:2], cos[:2])
    import numba

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    c0 = time.process_time()
    simulate(scs, cos)
    out["kernel/cpu_us_per_system_step"] = (time.process_time() - c0) / (nb * round(t_end / 0.01)) * 1e6
    numba.set_num_threads(threads)
    envs = {"Pendulum-v1": gym.make("Pendulum-v1"), "DrillString-v0": gym.make("DrillString-v0")}
    acts1 = {}
    for k, e in envs.items():
        e.reset(seed=0)
        sp = e.action_space
        acts1[k] = np.random.default_rng(0).uniform(sp.low, sp.high, (4096, sp.shape[0])).astype(sp.dtype)
        e.step(acts1[k][0])
    blocks: dict[str, list] = {k: [] for k in envs}
    n_block = max(500, int(4000 * scale))
    for _ in range(5):
        for k, e in envs.items():
            a = acts1[k]
            w0 = time.perf_counter()
            for i in range(n_block):
                _, _, term, trunc, _ = e.step(a[i % 4096])
                if term or trunc:
                    e.reset()
            blocks[k].append(n_block / (time.perf_counter() - w0))
    out["single/DrillString-v0/steps_per_s"] = statistics.median(blocks["DrillString-v0"])
    out["single/Pendulum-v1/steps_per_s"] = statistics.median(blocks["Pendulum-v1"])
    out["single/ratio_vs_pendulum"] = statistics.median(
        d / p for d, p in zip(blocks["DrillString-v0"], blocks["Pendulum-v1"], strict=True))
    return out


def _run(checkout: Path, quick: bool, t_end: float) -> dict:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--t-end", str(t_end)]
    if quick:
        cmd.append("--quick")
    r = subprocess.run(cmd, cwd=checkout, env=env, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"error: the measuring process in {checkout} failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--base", type=Path, help="another checkout to time against, interleaved")
    p.add_argument("--quick", action="store_true", help="shorter runs (a smoke test)")
    p.add_argument("--t-end", type=float, default=100.0, help="horizon of the bare-kernel runs, s")
    p.add_argument("--json", metavar="PATH", help="also write every run as JSON")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        print(json.dumps(_measure(args.quick, args.t_end)))
        return {}
    if args.repeats < 1:
        p.error("--repeats must be >= 1")
    if args.base is not None and not (args.base / "drill_env").is_dir():
        p.error(f"--base {args.base} is not a checkout of this project (no drill_env/ in it)")
    checkouts = {"this": HERE} | ({"base": args.base.resolve()} if args.base else {})
    for c in checkouts.values():  # warm the numba caches
        _run(c, True, 1.0)
    load = os.getloadavg()[0]
    runs: dict[str, list[dict]] = {k: [] for k in checkouts}
    for r in range(args.repeats):
        order = list(checkouts) if r % 2 == 0 else list(reversed(checkouts))
        for k in order:
            runs[k].append(_run(checkouts[k], args.quick, args.t_end))
    print(f"load average (1 min) at start: {load:.2f}; {args.repeats} interleaved repeats, medians")
    keys = list(runs["this"][0])
    head = f"{'figure':<48}{'this':>12}" + (f"{'base':>12}{'this/base':>11}" if "base" in runs else "")
    print(head)
    summary: dict = {"load_avg_1min": load, "runs": runs, "median": {}}
    for key in keys:
        this = statistics.median(x[key] for x in runs["this"])
        line = f"{key:<48}{this:>12.3f}"
        summary["median"][key] = {"this": this}
        if "base" in runs and key in runs["base"][0]:
            base = statistics.median(x[key] for x in runs["base"])
            ratio = statistics.median(a[key] / b[key] for a, b in zip(runs["this"], runs["base"], strict=True))
            line += f"{base:>12.3f}{ratio:>11.2f}"
            summary["median"][key].update(base=base, ratio=ratio)
        print(line)
    for k in checkouts:
        kern = statistics.median(x["kernel/cpu_us_per_system_step"] for x in runs[k])
        for env_id in [i for i in IDS if f"{i}/tick_serial/cpu_us_per_env_step" in runs[k][0]]:
            tick = statistics.median(x[f"{env_id}/tick_serial/cpu_us_per_env_step"] for x in runs[k])
            print(f"{k}: {env_id} tick / kernel CPU per step: {tick / kern:.2f} (target <= 2)")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(summary, indent=1))
    return summary


if __name__ == "__main__":
    main()
