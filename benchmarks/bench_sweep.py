"""Benchmark: the paper's Figure 7 sweep (4 WOB x 41 x 41 = 6,724 simulations of 100 s) with the batched
kernel, against the naive approach (one scipy reference simulation per grid point), in the same run.

    python benchmarks/bench_sweep.py [--n-ref 3] [--seed 0] [--out results/bench_sweep]

The naive time is extrapolated from ``--n-ref`` reference (solve_ivp, rtol 1e-3) simulations at grid points
drawn at random (seeded) from the sweep's grid. Prints the wall times, the per-simulation times and the
ratio; target: sweep <= 60 s on a 2-core machine. The machine may be shared: the load average is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from baselines.sweep import SweepConfig, format_table, run_sweep, write_outputs  # noqa: E402
from drill_env.params import Controller, Scenario  # noqa: E402
from drill_env.simulate import simulate, warm_up  # noqa: E402

TARGET_S = 60.0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n-ref", type=int, default=3, help="reference (scipy) simulations to time")
    p.add_argument("--seed", type=int, default=0, help="seed for picking the reference grid points")
    p.add_argument("--out", default="results/bench_sweep", help="where the sweep's CSV/JSON/PNGs go")
    args = p.parse_args(argv)

    cfg = SweepConfig()  # the default: WOB 80/100/120/140 kN, K_p 0:1000:41, K_i 0:500:41, 100 rpm, 100 s
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (1 min)")
    print(f"sweep: {len(cfg.panels)} panels x {cfg.kp.n} x {cfg.ki.n} = {cfg.n_points} simulations of "
          f"{cfg.t_end:g} s, kernel dt = {cfg.as_dict()['dt']} s")

    t0 = time.perf_counter()
    warm_up()
    t_warm = time.perf_counter() - t0
    c0 = time.process_time()
    res = run_sweep(cfg, progress=False)
    cpu_sweep = time.process_time() - c0
    t_sweep = res.wall_s
    t1 = time.perf_counter()
    summary = write_outputs(res, args.out)
    t_write = time.perf_counter() - t1
    print(format_table(summary))
    total = t_sweep + t_write
    per_fast = t_sweep / res.n_done
    print(f"\nfast sweep: {t_sweep:.1f} s for {res.n_done} simulations ({1e3 * per_fast:.2f} ms each, "
          f"{res.n_failed} failed); + {t_write:.1f} s writing CSV/JSON/PNGs = {total:.1f} s "
          f"(kernel load {t_warm:.1f} s not counted)")
    ncpu = os.cpu_count() or 1
    print(f"fast sweep CPU time: {cpu_sweep:.1f} s, all threads ({1e3 * cpu_sweep / res.n_done:.2f} ms CPU "
          f"per simulation) -> {cpu_sweep / ncpu:.1f} s wall if the {ncpu} cores were idle "
          f"(measured wall / ideal = {t_sweep / (cpu_sweep / ncpu):.2f})")

    rng = np.random.default_rng(args.seed)
    pts = res.points
    picks = rng.choice(pts["kp"].size, size=args.n_ref, replace=False)
    ref_times, ref_cpu, rows = [], [], []
    for i in picks:
        sc = Scenario(wob_kn=float(pts["wob_kn"][i]), rpm=cfg.rpm, t_end=cfg.t_end)
        co = Controller(kp=float(pts["kp"][i]), ki=float(pts["ki"][i]), kw_kns=float(pts["kw"][i]))
        tr, cr = time.perf_counter(), time.process_time()
        traj = simulate(sc, co, integrator="reference")
        dt_ref = time.perf_counter() - tr
        ref_cpu.append(time.process_time() - cr)
        j_ref = float(traj.metrics(dt_window=cfg.t_end)["J"][0])
        ref_times.append(dt_ref)
        rows.append({"wob_kn": sc.wob_kn, "kp": co.kp, "ki": co.ki, "J_reference": j_ref,
                     "J_fast": float(res.metrics["J"][i]), "wall_s": dt_ref})
        print(f"reference: WOB {sc.wob_kn:g} kN, K_p {co.kp:g}, K_i {co.ki:g}: {dt_ref:.1f} s "
              f"(J {100 * j_ref:.2f} % vs fast {100 * res.metrics['J'][i]:.2f} %)")
    per_ref = statistics.mean(ref_times)
    naive = per_ref * cfg.n_points
    print(f"\nnaive (reference integrator, one point after the other): {per_ref:.1f} s per simulation "
          f"(median {statistics.median(ref_times):.1f}) x {cfg.n_points} = {naive / 3600:.1f} h")
    print(f"ratio naive / fast sweep = {naive / t_sweep:,.0f}x wall; CPU per simulation: reference "
          f"{statistics.mean(ref_cpu):.1f} s vs fast {cpu_sweep / res.n_done * 1e3:.2f} ms = "
          f"{statistics.mean(ref_cpu) / (cpu_sweep / res.n_done):,.0f}x")
    verdict = "PASS" if total <= TARGET_S else "FAIL"
    print(f"target: Figure 7 sweep <= {TARGET_S:g} s wall -> {total:.1f} s  {verdict}")
    out = Path(args.out)
    (out / "bench.json").write_text(json.dumps({
        "n_sims": cfg.n_points, "sweep_s": t_sweep, "write_s": t_write, "total_s": total,
        "per_sim_ms": 1e3 * per_fast, "sweep_cpu_s": cpu_sweep, "reference": rows,
        "reference_cpu_per_sim_s": statistics.mean(ref_cpu), "reference_per_sim_s": per_ref,
        "naive_extrapolated_s": naive, "ratio": naive / t_sweep, "target_s": TARGET_S,
        "pass": total <= TARGET_S,
        "load_average_1min": os.getloadavg()[0], "cpus": os.cpu_count(), "dt": cfg.as_dict()["dt"],
    }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
