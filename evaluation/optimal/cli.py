"""``python -m evaluation.optimal``: J* of the given problems through the cache, and its table."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from drill_env import ENV_ID, RIG_ENV_ID
from drill_env.cli import CLIError, OneLineErrorParser, guarded_main

from .cache import run
from .problem import PAPER_WOBS, Problem

PROG = "python -m evaluation.optimal"
_DESCRIPTION = "An optimal-control reference J* per scenario (issue 18 item 1)."


def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(prog=PROG, description=_DESCRIPTION)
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
