"""Speed of the fast kernel against the scipy reference, and of one big batch.

    python benchmarks/bench_simulate.py [--repeats 3] [--batch 1000] [--reference-cases 4]

Prints, in one run: the reference and fast wall time per 100-s simulation on the Table 3 cases (median of
``--repeats`` runs of the fast path; the reference runs once per case: it takes seconds), their ratio, and
the wall time of ``--batch`` different 100-s simulations (random gains and WOB) in one kernel call, and
through the chunked metrics path that sweeps use.
Targets (issue 2): ratio >= 200, 1000 simulations <= 10 s on a 2-core machine.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from drill_env.paper import PAPER_CASES
from drill_env.params import Controller, Scenario
from drill_env.simulate import simulate, simulate_metrics, warm_up


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=3, help="repeats of each fast timing (median reported)")
    p.add_argument("--batch", type=int, default=1000, help="size of the one-call batch")
    p.add_argument("--reference-cases", type=int, default=4, help="how many Table 3 cases the reference runs")
    args = p.parse_args()

    warm_up()
    cases = [c for c in PAPER_CASES if c.kw_kns == 0.0][: args.reference_cases]
    print(f"{'case':<28} {'reference s':>12} {'fast s':>10} {'ratio':>8}  J ref / fast (%)")
    ratios = []
    for c in cases:
        sc, co = Scenario(wob_kn=c.wob_kn), Controller(kp=c.kp, ki=c.ki, kw_kns=c.kw_kns)
        t0 = time.perf_counter()
        ref = simulate(sc, co, integrator="reference")
        t_ref = time.perf_counter() - t0
        fast_times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            fast = simulate(sc, co)
            fast_times.append(time.perf_counter() - t0)
        t_fast = statistics.median(fast_times)
        ratios.append(t_ref / t_fast)
        print(f"{c.label:<28} {t_ref:>12.2f} {t_fast:>10.4f} {t_ref / t_fast:>8.0f}  "
              f"{100 * ref.metrics()['J'][0]:.2f} / {100 * fast.metrics()['J'][0]:.2f}")
    print(f"median speed-up of the fast kernel over the reference: {statistics.median(ratios):.0f}x "
          f"(target >= 200x)")

    rng = np.random.default_rng(0)
    n = args.batch
    scs = [Scenario(wob_kn=float(w)) for w in rng.choice([80.0, 100.0, 120.0, 140.0], n)]
    cos = [Controller(kp=float(a), ki=float(b)) for a, b in zip(rng.uniform(100, 1000, n), rng.uniform(0, 500, n),
                                                                strict=True)]
    walls, walls_metrics = [], []
    for _ in range(args.repeats):
        tr = simulate(scs, cos)  # one kernel call for the whole batch; wall_s excludes set-up
        walls.append(tr.wall_s)
        t0 = time.perf_counter()
        m = simulate_metrics(scs, cos)  # chunked kernel calls + metrics: what sweeps pay
        walls_metrics.append(time.perf_counter() - t0)
        del tr
    w, wm = statistics.median(walls), statistics.median(walls_metrics)
    print(f"{n} different 100-s simulations in one kernel call: median {w:.2f} s wall ({1e3 * w / n:.2f} ms each; "
          f"target <= 10 s for 1000)")
    print(f"the same through simulate_metrics (chunks of 256, metrics included): median {wm:.2f} s; "
          f"failed runs: {int((m['status'] != 0).sum())}")


if __name__ == "__main__":
    main()
