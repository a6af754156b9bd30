"""Issue 17's targets for trained agents, read from an ``evaluate.py`` run at the paper WOBs.

    python evaluate.py --policy runs/final/ppo_seed0 runs/final/ppo_seed1 runs/final/ppo_seed2 pi dynwob-tuned \\
        observer-lqr-tuned --no-plots --out results/ppo_final_paper
    python benchmarks/ppo_targets.py results/ppo_final_paper/results.csv pi

For every policy that is not a classical baseline: its J at each WOB, whether it is below the paper's PI
(``--pi``, the baseline named ``pi``), and whether it wins against the best classical baseline evaluated at
that WOB under the one wins rule (:func:`evaluation.wins.wins`: lower J and ROP ratio >= the rival's - 0.005),
with the ROP ratios side by side.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    from baselines.registry import BASELINES
    from evaluation.wins import best_rival, wins

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results", type=Path, help="an evaluate.py results.csv")
    p.add_argument("--pi", default="pi", help="the paper's PI baseline's name in the table")
    p.add_argument("--vs", nargs="*", default=[], metavar="NAME",
                   help="classical baselines to count wins against one by one as well (e.g. dynwob-tuned)")
    args = p.parse_args(argv)
    rows = defaultdict(dict)  # policy -> wob -> row
    with open(args.results) as fh:
        for r in csv.DictReader(fh):
            wob = r.get("wob_kn") or r["drawn_wob_kn"]  # a --wob-kn run, or a --suite paper run's drawn WOB
            rows[r["policy"]][float(wob)] = {"J": float(r["J"]), "rop_ratio": float(r["rop_ratio"]),
                                                     "policy": r["policy"]}
    classical = [name for name in rows if name in BASELINES]
    agents = [name for name in rows if name not in BASELINES]
    wobs = sorted({w for name in rows for w in rows[name]})
    print("| policy | " + " | ".join(f"{w:g} kN: J % (PI; best classical, ROP)" for w in wobs)
          + " | below PI | wins vs best classical |" + "".join(f" wins vs {v} |" for v in args.vs))
    print("|---|" + "---|" * len(wobs) + "---:|---:|" + "---:|" * len(args.vs))
    for a in agents:
        cells, below, won = [], 0, 0
        for w in wobs:
            me = rows[a][w]
            pi = rows[args.pi][w]["J"] if args.pi in rows else float("nan")
            rival = best_rival([rows[c][w] for c in classical if w in rows[c]])
            ok_pi = me["J"] < pi
            ok_w = rival is not None and wins(me["J"], me["rop_ratio"], rival["J"], rival["rop_ratio"])
            below += ok_pi
            won += ok_w
            cells.append(f"{100 * me['J']:.2f} ({100 * pi:.2f}; {rival['policy']} {100 * rival['J']:.2f}, ROP "
                         f"{me['rop_ratio']:.3f} vs {rival['rop_ratio']:.3f}){' win' if ok_w else ''}")
        vs = [sum(wins(rows[a][w]["J"], rows[a][w]["rop_ratio"], rows[v][w]["J"], rows[v][w]["rop_ratio"])
                  for w in wobs) for v in args.vs]
        print(f"| {a} | " + " | ".join(cells) + f" | {below}/{len(wobs)} | {won}/{len(wobs)} |"
              + "".join(f" {n}/{len(wobs)} |" for n in vs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
