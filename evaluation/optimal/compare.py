"""Every baseline and shipped agent against J* (issue 18): ``python -m evaluation.optimal.compare``.

For each env (``DrillString-v0``, the nominal ``DrillStringRig-v0``) and start (on / off bottom) it runs
``evaluate.py`` on the paper's four WOBs with every classical baseline of the registry and every folder of
``agents/pretrained`` (``--reuse``: an existing ``<out>/<env>_<start>/results.csv`` is read instead), reads J* of
each problem from the J* cache (:func:`evaluation.optimal.lookup`; nothing is searched) and writes to ``--out``:

* ``compare.md``: per env, start and WOB, J* with the best classical baseline and the best agent and their ratios
  to it, ``observer-lqr-tuned`` against ``dynwob-tuned``; every policy whose J is below J* (at an ROP ratio at
  least J*'s floor, the search is too weak there; below it, a lower J bought with ROP); which part of J (the
  start, J_start over the first 5 s, or the steady state, J_steady over t >= 20 s) each agent wins against the
  best classical baseline; and the full split table (J, ROP ratio, J_start, J_steady, the share of J from the
  first 5 s, J / J*) of every policy;
* ``compare.json``: the same numbers.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

from drill_env import ENV_ID, RIG_ENV_ID
from drill_env.cli import CLIError, OneLineErrorParser, guarded_main
from drill_env.files import atomic_write_text

from .cache import default_cache_dir, lookup
from .problem import CLASSICAL, PAPER_WOBS, REPO, Problem

PROG = "python -m evaluation.optimal.compare"
ENVS = (ENV_ID, RIG_ENV_ID)
STARTS = ("on_bottom", "off_bottom")
#: The rule of "wins" (:mod:`evaluation.wins`): an ROP ratio at least the rival's minus this; a policy below J*
#: at an ROP ratio >= J*'s floor minus this is a failure of the search.
ROP_TOL = 0.005
#: J below J* by less than this (relative) is a tie: the batched search and evaluate.py's single env sum the same
#: episode in another order.
J_RTOL = 1e-6


def agents() -> list[str]:
    """The shipped agents' folders (relative to the repository), sorted."""
    return sorted(f"agents/pretrained/{p.name}" for p in (REPO / "agents" / "pretrained").iterdir()
                  if p.is_dir() and not p.name.startswith((".", "_")))


def run_dir(out: Path, env_id: str, startup: str) -> Path:
    return out / f"{env_id}_{startup}"


def evaluate_command(env_id: str, startup: str, folder: Path) -> list[str]:
    """``evaluate.py``'s argv for one env and start (every baseline, every shipped agent)."""
    return ["--policy", *CLASSICAL, *agents(), "--env", env_id, "--env-kwargs", f"startup={startup}", "--no-plots",
            "--out", str(folder)]


def read_rows(folder: Path) -> list[dict[str, Any]]:
    with open(folder / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    num = ("wob_kn", "J", "rop_ratio", "J_start", "J_steady", "J_start_share")
    return [{**r, **{k: float(r[k]) for k in num}} for r in rows]


def _classical(name: str) -> bool:
    return name in CLASSICAL


def parts_won(a: dict[str, Any], b: dict[str, Any]) -> str:
    """Which part of J the policy ``a`` has lower than ``b``: "start", "steady", "both" or "neither"."""
    s, t = a["J_start"] < b["J_start"], a["J_steady"] < b["J_steady"]
    return "both" if s and t else "start" if s else "steady" if t else "neither"


def case(rows: list[dict[str, Any]], env_id: str, startup: str, wob: float, cache: Path) -> dict[str, Any]:
    """One problem: J*, the best classical baseline and agent, every policy's ratio and split."""
    at = [r for r in rows if r["wob_kn"] == wob]
    c = lookup(cache, Problem(env_id, wob, startup=startup))
    js = c.J_star if c else math.nan
    classical = [r for r in at if _classical(r["policy"])]
    ags = [r for r in at if not _classical(r["policy"])]
    bc = min(classical, key=lambda r: (r["J"], CLASSICAL.index(r["policy"]))) if classical else None  # ties: J*'s
    ba = min(ags, key=lambda r: r["J"]) if ags else None
    by = {r["policy"]: r for r in at}
    floor = bc["rop_ratio"] if bc else math.nan
    fair = [r for r in ags if bc and r["rop_ratio"] >= floor - ROP_TOL]
    bf = min(fair, key=lambda r: r["J"]) if fair else None
    table = []
    for r in at:
        table.append({"policy": r["policy"], "classical": _classical(r["policy"]), "J": r["J"],
                      "rop_ratio": r["rop_ratio"], "J_start": r["J_start"], "J_steady": r["J_steady"],
                      "J_start_share": r["J_start_share"], "J_over_jstar": r["J"] / js if c else None,
                      "below_jstar": bool(c) and r["J"] < js * (1 - J_RTOL),
                      "below_jstar_feasible": bool(c) and r["J"] < js * (1 - J_RTOL)
                      and r["rop_ratio"] >= c.rop_floor - ROP_TOL,
                      "parts_won": parts_won(r, bc) if bc and not _classical(r["policy"]) else None})
    return {"env_id": env_id, "startup": startup, "wob_kn": wob,
            "J_star": js if c else None, "jstar_rop_ratio": c.rop_ratio if c else None,
            "jstar_floor": c.rop_floor if c else None, "jstar_seeds": list(c.search_seeds) if c else [],
            "jstar_minutes": c.minutes if c else None, "jstar_stale": c.stale if c else None,
            "jstar_best_classical": c.best_classical if c else None,
            "best_classical": bc["policy"] if bc else None, "best_classical_J": bc["J"] if bc else None,
            "best_classical_rop": floor,
            "best_agent": ba["policy"] if ba else None, "best_agent_J": ba["J"] if ba else None,
            "best_agent_rop": ba["rop_ratio"] if ba else None,
            "best_fair_agent": bf["policy"] if bf else None, "best_fair_agent_J": bf["J"] if bf else None,
            "best_fair_agent_wins": bool(bf and bf["J"] < bc["J"]),
            "observer_lqr_tuned_J": by["observer-lqr-tuned"]["J"] if "observer-lqr-tuned" in by else None,
            "dynwob_tuned_J": by["dynwob-tuned"]["J"] if "dynwob-tuned" in by else None,
            "policies": table}


def _p(v, nd: int = 2) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{100 * v:.{nd}f}"


def _x(v) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.2f}"


def _env(env_id: str) -> str:
    return "v0" if env_id == ENV_ID else "rig"


def summary_table(cases: list[dict[str, Any]]) -> str:
    """Per problem: J*, the best classical baseline, the best agent (any ROP ratio) and the best agent at an ROP
    ratio >= the best classical's - 0.005 (the wins rule), each with its ratio to J*."""
    lines = ["| env | start | WOB kN | J* % | best classical | J % | / J* | best agent | J % | its ROP (classical's) "
             "| / J* | best agent at ROP >= classical's - 0.005 | J % | / J* | observer-lqr-tuned % | dynwob-tuned % |",
             "|---|---|---:|---:|---|---:|---:|---|---:|---|---:|---|---:|---:|---:|---:|"]

    def ratio(v, js):
        return v / js if v is not None and js else None

    for c in cases:
        js = c["J_star"]
        fair = f"`{c['best_fair_agent']}`" if c["best_fair_agent"] else "none"
        lines.append(
            f"| {_env(c['env_id'])} | {c['startup'].replace('_', '-')} | {c['wob_kn']:g} | {_p(js, 3)} | "
            f"`{c['best_classical']}` | {_p(c['best_classical_J'])} | {_x(ratio(c['best_classical_J'], js))} | "
            f"`{c['best_agent']}` | {_p(c['best_agent_J'])} | "
            f"{c['best_agent_rop']:.3f} ({c['best_classical_rop']:.3f}) | {_x(ratio(c['best_agent_J'], js))} | "
            f"{fair} | {_p(c['best_fair_agent_J'])} | "
            f"{_x(ratio(c['best_fair_agent_J'], js))} | {_p(c['observer_lqr_tuned_J'])} | {_p(c['dynwob_tuned_J'])} |")
    return "\n".join(lines) + "\n"


def below_lines(cases: list[dict[str, Any]]) -> list[str]:
    out = []
    for c in cases:
        for r in c["policies"]:
            if r["below_jstar"]:
                what = ("**at an ROP ratio >= J*'s floor - 0.005: the search is too weak here**"
                        if r["below_jstar_feasible"] else
                        f"at ROP {r['rop_ratio']:.3f} < J*'s floor {c['jstar_floor']:.3f} - 0.005 (a lower J bought "
                        "with ROP: not comparable)")
                out.append(f"- {_env(c['env_id'])} {c['startup']} {c['wob_kn']:g} kN: `{r['policy']}` "
                           f"{_p(r['J'], 3)} % < J* {_p(c['J_star'], 3)} %, {what}")
    return out or ["- none: no policy has a J below J* at any problem."]


def parts_table(cases: list[dict[str, Any]]) -> str:
    """Per agent, env and start: at how many WOBs it has the lower J_start / J_steady than the best classical."""
    names = sorted({r["policy"] for c in cases for r in c["policies"] if not r["classical"]})
    lines = ["| agent | " + " | ".join(f"{_env(e)} {s.replace('_', '-')}" for e in ENVS for s in STARTS) + " |",
             "|---|" + "---|" * (len(ENVS) * len(STARTS))]
    for n in names:
        cells = []
        for e in ENVS:
            for s in STARTS:
                won = [r["parts_won"] for c in cases if c["env_id"] == e and c["startup"] == s
                       for r in c["policies"] if r["policy"] == n]
                k = len(won)
                st = sum(w in ("start", "both") for w in won)
                ss = sum(w in ("steady", "both") for w in won)
                cells.append(f"start {st}/{k}, steady {ss}/{k}" if k else "–")
        lines.append(f"| `{n}` | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def split_table(cases: list[dict[str, Any]]) -> str:
    lines = ["| env | start | WOB kN | policy | J % | ROP ratio | J_start % | J_steady % | share | J / J* | "
             "parts won vs best classical |", "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---|"]
    for c in cases:
        for r in c["policies"]:
            name = f"`{r['policy']}`" + (" (best classical)" if r["policy"] == c["best_classical"] else "")
            lines.append(f"| {_env(c['env_id'])} | {c['startup'].replace('_', '-')} | {c['wob_kn']:g} | {name} | "
                         f"{_p(r['J'])} | {r['rop_ratio']:.3f} | {_p(r['J_start'])} | {_p(r['J_steady'])} | "
                         f"{r['J_start_share']:.2f} | {_x(r['J_over_jstar'])} | {r['parts_won'] or ''} |")
    return "\n".join(lines) + "\n"


def jstar_note(cases: list[dict[str, Any]], cache: Path) -> str:
    have = [c for c in cases if c["J_star"] is not None]
    missing = [f"{_env(c['env_id'])} {c['startup']} {c['wob_kn']:g} kN" for c in cases if c["J_star"] is None]
    seeds = sorted({s for c in have for s in c["jstar_seeds"]})
    mins = sorted({c["jstar_minutes"] for c in have})
    text = (f"J*: `python -m evaluation.optimal` (cache `{cache}`; {', '.join(f'{m:g}' for m in mins)} min of "
            f"search per problem, search seed(s) {', '.join(map(str, seeds))}; per problem the lowest J* over its "
            "cached searches). J* is the best J a finite search found with an ROP ratio at least the best classical "
            "baseline's: an **upper bound** on the optimum, not the optimum.")
    stale = [f"{_env(c['env_id'])} {c['startup']} {c['wob_kn']:g}" for c in have if c["jstar_stale"]]
    if stale:
        text += f" Stale (made by other code): {', '.join(stale)}."
    if missing:
        text += f" **Not in the cache:** {', '.join(missing)}."
    return text + "\n"


def build(out: Path, cache: Path, reuse: bool, log=print) -> list[dict[str, Any]]:
    from evaluation.cli import main as evaluate_main

    cases = []
    for e in ENVS:
        for s in STARTS:
            folder = run_dir(out, e, s)
            if not (reuse and (folder / "results.csv").is_file()):
                log(f"{PROG}: evaluate.py {' '.join(evaluate_command(e, s, folder))}")
                rc = evaluate_main(evaluate_command(e, s, folder))
                if rc != 0:
                    raise CLIError(f"evaluate.py failed on {e} {s} (exit {rc})")
            rows = read_rows(folder)
            cases += [case(rows, e, s, w, cache) for w in PAPER_WOBS]
    return cases


def write(out: Path, cases: list[dict[str, Any]], cache: Path, command: str) -> Path:
    md = ["# Every baseline and agent against J*", "", f"Command: `{command}`; episodes: `evaluate.py` (the "
          "commands in each `<env>_<start>/report.md`), 100 rpm, 100 s, seed 0, the nominal rig.", "",
          jstar_note(cases, cache), "## J*, the best classical baseline and the best agent", "", summary_table(cases),
          "## Below J*", "", *below_lines(cases), "",
          "## Which part each agent wins against the best classical baseline (lower J_start / lower J_steady)", "",
          parts_table(cases), "## The split of every policy", "", split_table(cases)]
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "compare.json", json.dumps(cases, indent=1) + "\n")
    path = out / "compare.md"
    atomic_write_text(path, "\n".join(md))
    return path


def build_parser() -> OneLineErrorParser:
    p = OneLineErrorParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="results/jstar_compare", help="output folder (and the evaluate.py runs)")
    p.add_argument("--jstar-cache", default=None, help="the J* cache (default: python -m evaluation.optimal's)")
    p.add_argument("--reuse", action="store_true", help="read existing <out>/<env>_<start>/results.csv")
    return p


def main_args(args) -> int:
    out = Path(args.out)
    cache = Path(args.jstar_cache) if args.jstar_cache else default_cache_dir()
    cases = build(out, cache, args.reuse, log=lambda m: print(m, file=sys.stderr))
    path = write(out, cases, cache, args.command)
    print(summary_table(cases))
    print("\n".join(below_lines(cases)))
    print(f"written: {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    import shlex

    args = build_parser().parse_args(argv)
    args.command = shlex.join(["python", "-m", "evaluation.optimal.compare",
                               *(sys.argv[1:] if argv is None else argv)])
    return guarded_main(PROG, main_args, args)


if __name__ == "__main__":
    sys.exit(main())
