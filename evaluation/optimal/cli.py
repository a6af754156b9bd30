"""``python -m evaluation.optimal``: J* of the given problems through the cache, and its table."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from drill_env import ENV_ID, RIG_ENV_ID, RIG_V1_ENV_ID
from drill_env.cli import CLIError, OneLineErrorParser, guarded_main
from drill_env.protocol import SUITES
from drill_env.startup import STARTUPS

from .cache import default_cache_dir, run
from .problem import PAPER_WOBS, Problem, suite_problems

PROG = "python -m evaluation.optimal"
_DESCRIPTION = "An optimal-control reference J* per scenario (issue 18 item 1)."


def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(prog=PROG, description=_DESCRIPTION)
    p.add_argument("--env", nargs="+", default=None, choices=[ENV_ID, RIG_ENV_ID, RIG_V1_ENV_ID],
                   help=f"env ids (default {ENV_ID}; with --suite one id, default the suite's as evaluate.py runs it: "
                        f"rig-test on {RIG_V1_ENV_ID})")
    p.add_argument("--suite", default=None, choices=tuple(SUITES),
                   help="the cases of a benchmark suite of drill_env.protocol (each case's env id, env kwargs and "
                        "reset seed) instead of --wob-kn / --rpm / --t-end / --seed / --startup")
    p.add_argument("--limit", type=int, default=None, metavar="N",
                   help="with --suite: its first N cases (rig-test: the first N randomized episodes and the four "
                        "nominal rows), as evaluate.py --suite --limit")
    p.add_argument("--wob-kn", nargs="+", type=float, default=list(PAPER_WOBS), help="WOB_ref, kN")
    p.add_argument("--rpm", type=float, default=100.0, help="omega_ref, rpm")
    p.add_argument("--t-end", type=float, default=100.0, help="episode length, s")
    p.add_argument("--minutes", type=float, default=3.0,
                   help="wall-time budget of the search per problem (after the starts)")
    p.add_argument("--startup", nargs="+", default=["on_bottom"], choices=list(STARTUPS),
                   help="the episode's start (drill_env.startup): the paper's on-bottom start, or off bottom")
    p.add_argument("--seed", type=int, default=0, help="reset seed of the episode (and CMA-ES seed by default)")
    p.add_argument("--search-seed", type=int, default=None,
                   help="CMA-ES seed (default: --seed; with --suite 0): another search of the same episode")
    p.add_argument("--popsize", type=int, default=None, help="CMA-ES population (default: cma's)")
    p.add_argument("--out", default=None,
                   help="folder of the cached results (default: <cache>/jstar beside the tuned baselines' cache, "
                        "$DRILL_ENV_CACHE or ~/.cache/drill_env)")
    return p


def table(results: list[dict[str, Any]]) -> str:
    """The Markdown table of results (J* and its split in %, the start-up's contributions in points of J)."""
    cases = any(r["problem"].get("suite") for r in results)
    lines = ["| " + ("case | " if cases else "") + "env | start | WOB kN | J* % | ROP | floor | best classical | "
             "its J % | J* / it | stage | J_start % | J_steady % | share | first 2 s pts | search seed | gens | "
             "wall s |",
             "|---" * (17 + cases) + "|"]
    for r in results:
        p, s = r["problem"], r["split"]
        bc = r["best_classical"]
        jc = r["starts"][bc]["J"] if bc else math.nan
        case = f"{Problem(**p).protocol_case().label} | " if p.get("suite") else ("-- | " if cases else "")
        lines.append(f"| {case}{p['env_id']} | {p.get('startup', 'on_bottom')} | {p['wob_kn']:g} | "
                     f"{100 * r['J_star']:.3f} | "
                     f"{r['rop_ratio']:.4f} | {r['rop_floor']:.4f} | {bc} | {100 * jc:.3f} | "
                     f"{r['J_star'] / jc:.3f} | {r['best']['stage']}:{r['best']['base']} | "
                     f"{100 * s['J_start']:.2f} | {100 * s['J_steady']:.3f} | {s['J_start_share']:.3f} | "
                     f"{100 * s['J_first_2s_points']:.3f} | {r.get('search_seed', p['seed'])} | "
                     f"{r['generations']['specialist']}+{r['generations']['refine']} | {r['wall_s']:.0f} |")
    return "\n".join(lines)


#: The options --suite replaces (their defaults, to tell whether one was given).
_SUITE_FIXES = {"wob_kn": list(PAPER_WOBS), "rpm": 100.0, "t_end": 100.0, "seed": 0, "startup": ["on_bottom"]}


def _problems(args) -> list[Problem]:
    """The problems of the command line: the paper-WOB grid, or with --suite the suite's cases."""
    if args.suite is None:
        if args.limit is not None:
            raise CLIError("--limit needs --suite")
        return [Problem(e, float(w), args.rpm, args.t_end, args.seed, st)
                for st in args.startup for e in (args.env or [ENV_ID]) for w in args.wob_kn]
    for k, default in _SUITE_FIXES.items():
        if getattr(args, k) != default:
            raise CLIError(f"--{k.replace('_', '-')} with --suite: the suite fixes its cases, seeds and env kwargs")
    if args.env is not None and len(args.env) != 1:
        raise CLIError(f"--env with --suite: one env id, got {len(args.env)}")
    return suite_problems(args.suite, args.env[0] if args.env else None, args.limit)


RIVAL = "observer-lqr-tuned"


def _pct(x: float) -> str:
    return f"{100 * x:.3f}" if math.isfinite(x) else "--"


def _classical_j(r: dict[str, Any]) -> dict[str, float]:
    return {k: v["J"] for k, v in r["starts"].items() if v.get("classical", True)}


def target_table(results: list[dict[str, Any]]) -> str:
    """The suite cases' J* against issue 16's targets (:data:`evaluation.wins.TARGETS`): per case the target line
    (the factor x the best classical start's J) beside J*, and on the set (IQM on v0-test, the randomized mean on
    rig-test) the factor x the best classical on that statistic. '' without suite cases. "target < J*": no
    action sequence the search found meets it (J* is an upper bound: not a proof that none does)."""
    from evaluation.suites import iqm
    from evaluation.wins import TARGETS

    rs = [r for r in results if r["problem"].get("suite") in TARGETS]
    if not rs:
        return ""
    lines = [f"| case | J* % | `{RIVAL}` J % | J* / it | best classical, J % | target | target J % | target < J* |",
             "|---|---:|---:|---:|---|---|---:|---|"]

    def row(label, js, jr, bc, bj, name, f):
        if f is None:  # a randomized episode: the target is on the set's mean
            tgt = "-- | -- | --"
        else:
            tgt = f"{f:g} x {name} | {_pct(f * bj)} | {'yes' if f * bj < js else 'no'}"
        lines.append(f"| {label} | {_pct(js)} | {_pct(jr)} | {js / jr:.3f} | `{bc}` {_pct(bj)} | {tgt} |")

    for name in dict.fromkeys(r["problem"]["suite"] for r in rs):
        tg = TARGETS[name]
        sets: dict[str, list[dict[str, Any]]] = {}
        for r in (r for r in rs if r["problem"]["suite"] == name):
            c = Problem(**r["problem"]).protocol_case()
            blk = "randomized" if c.context is None else ("nominal" if r["problem"]["env_id"] != ENV_ID else "case")
            sets.setdefault(blk, []).append(r)
            bc = r["best_classical"]
            row(c.label, r["J_star"], _classical_j(r).get(RIVAL, math.nan), bc, _classical_j(r)[bc], "its J",
                tg.get(blk))
        for blk, stat, fn in (("case", "iqm", iqm), ("randomized", "randomized mean", lambda x: sum(x) / len(x))):
            group = sets.get(blk, [])
            if stat not in tg or not group:
                continue
            names = set.intersection(*(set(_classical_j(r)) for r in group))
            per = {n: fn([_classical_j(r)[n] for r in group]) for n in names}
            bc = min(per, key=per.get)
            what = "IQM" if stat == "iqm" else "mean"
            label = f"**{what} over the {len(group)} {'cases' if blk == 'case' else 'episodes'}**"
            row(label, fn([r["J_star"] for r in group]), per.get(RIVAL, math.nan), bc, per[bc], f"its {what}",
                tg[stat])
    return "\n".join(lines)


def main_args(args) -> int:
    for name, v, lo in (("--minutes", args.minutes, 0.0), ("--t-end", args.t_end, 0.0), ("--rpm", args.rpm, 0.0)):
        if not (math.isfinite(v) and v > lo):
            raise CLIError(f"{name} = {v:g} is out of range; allowed: > {lo:g}")
    problems = _problems(args)
    search_seed = args.search_seed if args.search_seed is not None or args.suite is None else 0
    out = Path(args.out) if args.out else default_cache_dir()
    try:
        from tqdm import tqdm

        bar = tqdm(total=len(problems), file=sys.stderr, unit="problem", dynamic_ncols=True)
    except ImportError:
        bar = None
    results = []
    for p in problems:
        if bar is not None:
            bar.set_description_str(p.tag)
            log = lambda msg, b=bar: b.set_postfix_str(msg)  # noqa: E731
        else:
            log = None
        r = run(p, args.minutes, out, args.popsize, None, log, search_seed)
        results.append(r)
        msg = (f"{p.tag}: J* {100 * r['J_star']:.3f} % (ROP {r['rop_ratio']:.4f} >= {r['rop_floor']:.4f}; "
               f"best classical {r['best_classical']}; "
               f"{r['wall_s']:.0f} s){' (cached)' if r['from_cache'] else ''}")
        if bar is not None:
            bar.update(1)
            bar.write(msg)
        else:
            print(msg, file=sys.stderr)
    if bar is not None:
        bar.close()
    print(table(results))
    targets = target_table(results)
    if targets:
        print("\n" + targets)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return guarded_main(PROG, main_args, args)
