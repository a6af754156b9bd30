"""``python -m evaluation.scoreboard`` (also ``python evaluate.py --scoreboard``): the command line."""

from __future__ import annotations

import datetime as _dt
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from drill_env import ENV_ID, RIG_ENV_ID
from drill_env.cli import CLIError, OneLineErrorParser, guarded_main
from drill_env.files import atomic_outputs, check_output_dir, display_path, json_safe
from evaluation.plan import BASELINES, PolicySpec, check_plan, resolve_policies

from . import board as B
from . import render as R
from .discover import PRETRAINED, agent_info, seed_runs, shipped_agents
from .runs import (
    LAW,
    RPM,
    T_END,
    WOBS,
    Progress,
    rig_nominal_plan,
    rig_random_plan,
    rig_randomize,
    rig_seed_block,
    rig_test_seed,
    run_section,
    v0_plan,
)
from .stats import DEFAULT_REPS

PROG = "python -m evaluation.scoreboard"
DEFAULT_OUT = "results/scoreboard"
DEFAULT_SEED_RUNS = "runs/scoreboard"
DEFAULT_RIG_EPISODES = 100
QUICK_T_END, QUICK_RIG_EPISODES = 10.0, 3
OUTPUTS = ("scoreboard.md", "scoreboard.json", "scoreboard.csv")
PLOTS = ("J_v0.png", "J_rig.png", "bit_rpm_v0.png", "bit_rpm_rig.png")

DESCRIPTION = """\
Every shipped agent against every classical baseline, in one Markdown report with plots:
(a) DrillString-v0 at the paper's WOBs 100/120/140/160 kN, 100 rpm, 100 s, under the env's one law (eq. 6);
(b) DrillStringRig-v0: the nominal scenario at each WOB, and N seeded randomized episodes around each WOB
(reset seeds from rig-test's reserved test range of drill_env.protocol, never a trainer's; the rig's
randomization as evaluate.py --env DrillStringRig-v0 --randomize; the nominal rig is inside the training
box); mean and IQM of J with 95 % stratified bootstrap intervals (rliable); (c) the training-seed spread of
each algorithm from the <algo>_seed<k> run folders of --seed-runs (IQM with 95 % bootstrap intervals, mean +-
sd, wall time from each run's timing.json). Every ratio is to the best classical baseline at the same WOB."""

EPILOG = """\
Writes to --out: scoreboard.md (the report), scoreboard.json (every number), scoreboard.csv (every episode),
J_v0.png, J_rig.png, bit_rpm_v0.png, bit_rpm_rig.png, as one set. Agents are labelled warm-started (their
config.yml's warm_started, else their README) and by the env they were trained on (config.yml env_id, or a
folder name ending in _rig). The tuned baselines are tuned (or read from their cache) for each scenario
first; a new horizon (--quick) means a new tuning. The default run took 4 min on the 2-core machine
with a training job beside it (the 400 randomized episodes per policy run batched on the native vector env)."""


def build_parser(prog: str = PROG) -> OneLineErrorParser:
    p = OneLineErrorParser(prog=prog, description=DESCRIPTION, epilog=EPILOG)
    p.add_argument("--agents", nargs="*", metavar="PATH", default=None,
                   help="saved agents (pretrained / run folders, policy files, model zips) "
                        f"(default: every folder of {os.path.relpath(PRETRAINED)})")
    p.add_argument("--baselines", nargs="*", metavar="NAME", default=None,
                   help=f"classical baselines, of: {', '.join(BASELINES)} (default: all)")
    p.add_argument("--rig-episodes", type=int, metavar="N", default=None,
                   help=f"randomized DrillStringRig-v0 episodes around each WOB (default: {DEFAULT_RIG_EPISODES}; "
                        f"{QUICK_RIG_EPISODES} with --quick)")
    p.add_argument("--seed-runs", metavar="DIR", default=DEFAULT_SEED_RUNS,
                   help="folder of <algo>_seed<k> train.py run folders (a missing one is one line in the report)")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT, help="output folder")
    p.add_argument("--bootstrap-reps", type=int, metavar="N", default=DEFAULT_REPS,
                   help="bootstrap replications of every interval")
    p.add_argument("--no-plots", action="store_true", help="no PNGs")
    p.add_argument("--quick", action="store_true",
                   help=f"a smoke run: {QUICK_T_END:g} s episodes, {QUICK_RIG_EPISODES} randomized rig episodes")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--jstar-cache", metavar="DIR", default=None,
                   help="the J* cache read for the J / J* columns (python -m evaluation.optimal's --out; default: "
                        "its default, <cache>/jstar); nothing is searched, a missing problem is one line")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"), help="torch device of the agents")
    return p


def check_args(args) -> dict[str, Any]:
    """The run's settings from the command line; CLIError (one line naming what is allowed) on bad input."""
    n = args.rig_episodes if args.rig_episodes is not None else (QUICK_RIG_EPISODES if args.quick
                                                                 else DEFAULT_RIG_EPISODES)
    if n < 1:
        raise CLIError(f"--rig-episodes = {n} is out of range; allowed: integer >= 1")
    if n > rig_seed_block():
        raise CLIError(f"--rig-episodes = {n} is out of range; allowed: integer in [1, {rig_seed_block()}] (the "
                       "reserved test seeds of rig-test's randomized block)")
    if args.bootstrap_reps < 1:
        raise CLIError(f"--bootstrap-reps = {args.bootstrap_reps} is out of range; allowed: integer >= 1")
    baselines = list(BASELINES) if args.baselines is None else list(args.baselines)
    for b in baselines:
        if b not in BASELINES:
            raise CLIError(f"--baselines {b}: unknown baseline; allowed: {', '.join(BASELINES)}")
    if len(set(baselines)) < len(baselines):
        raise CLIError("--baselines: a baseline is given twice")
    agents = [Path(a) for a in args.agents] if args.agents is not None else shipped_agents()
    if not baselines and not agents:
        raise CLIError("nothing to compare: --baselines and --agents are both empty; give at least one policy")
    check_output_dir(args.out, "--out")
    return {"law": LAW, "rpm": RPM, "wobs": list(WOBS), "t_end": QUICK_T_END if args.quick else T_END,
            "rig_episodes": n, "rig_seed": rig_test_seed(), "rig_randomize": rig_randomize(),
            "bootstrap_reps": args.bootstrap_reps,
            "quick": bool(args.quick), "baselines": baselines, "agents": agents}


def policy_entry(spec: PolicySpec, info, designs: dict[str, dict]) -> dict[str, Any]:
    if spec.kind == "agent":
        return {"name": spec.name, "kind": "agent", "algo": spec.agent.algo, "path": display_path(info.path),
                "trained_on": info.trained_on, "warm_started": info.warm_started,
                "label_v0": info.label(ENV_ID), "label_rig": info.label(RIG_ENV_ID)}
    return {"name": spec.name, "kind": "baseline", "algo": "classical", "path": None, "trained_on": None,
            "warm_started": False, "label_v0": "", "label_rig": "",
            "design": {sec: {f"{w:g}": t for w, t in d.get(spec.name, {}).items()} for sec, d in designs.items()}}


def load_seed_specs(folder: Path, used: set[str], device: str, plan, progress):
    """(specs, run records, unusable runs, message) of the training-seed runs in ``folder``; a run that
    cannot be loaded or run on (a)'s scenarios is listed as unusable (with the reason), not an error."""
    runs, message = seed_runs(folder)
    specs, records, unusable = [], [], []
    seen: dict[tuple[str, int], str] = {}
    for r in runs:
        if r.seed is None:
            unusable.append({"folder": r.path.name, "reason": "its config.yml gives no training seed (the folder "
                             "name is not read as one)"})
            continue
        if (r.algo, r.seed) in seen:
            unusable.append({"folder": r.path.name, "reason": f"seed {r.seed} (config.yml) duplicates "
                             f"{seen[r.algo, r.seed]}: each seed counts once"})
            continue
        try:
            (spec,) = resolve_policies([str(r.path)], device)
            progress.section(f"checking {r.path.name}")
            check_plan([spec], plan)
        except CLIError as exc:
            unusable.append({"folder": r.path.name, "reason": str(exc)})
            continue
        base, k = spec.name, 2
        while spec.name in used:
            spec.name, k = f"{base}_{k}", k + 1
        used.add(spec.name)
        seen[r.algo, r.seed] = r.path.name
        info = agent_info(r.path)
        t = r.timing or {}
        records.append({"algo": r.algo, "seed": r.seed, "folder": r.path.name, "name": spec.name,
                        "path": display_path(r.path), "trained_on": info.trained_on, "warm_started": info.warm_started,
                        "wall_s": _num(t.get("wall_s")), "env_steps": _int(t.get("env_steps")),
                        "model": _model_file(spec.agent.path, r.path)})
        specs.append(spec)
    if runs and not specs:
        message = f"no usable training-seed run in {display_path(folder)} ({len(runs)} folder(s), none loadable)"
    return specs, records, unusable, message


def _model_file(model: Path, run: Path) -> str:
    """The file an agent was loaded from, relative to its run folder where it is inside it."""
    try:
        return str(Path(model).resolve().relative_to(Path(run).resolve()))
    except ValueError:
        return display_path(model)


def _num(v):
    try:
        return float(v) if v is not None else None
    except (TypeError, ValueError):
        return None


def _int(v):
    try:
        return int(v) if v is not None else None
    except (TypeError, ValueError):
        return None


def run(args) -> int:
    t0 = time.perf_counter()
    s = check_args(args)
    out = Path(args.out)
    try:
        specs = resolve_policies(s["baselines"] + [str(a) for a in s["agents"]], args.device)
    except CLIError as exc:  # only an agent can fail to load
        raise CLIError(f"--agents: {exc}") from None
    infos = {sp.name: agent_info(a) for sp, a in zip(specs[len(s["baselines"]):], s["agents"], strict=True)}
    kinds = {sp.name: ("agent" if sp.kind == "agent" else "baseline") for sp in specs}
    plans = {"v0": v0_plan(s["t_end"]), "rig_nominal": rig_nominal_plan(s["t_end"]),
             "rig_randomized": rig_random_plan(s["rig_episodes"], s["t_end"], s["rig_seed"])}
    progress = Progress(0, enabled=not args.no_progress)
    progress.section("checking policies (and tuning the tuned baselines where not cached)")
    for plan in plans.values():  # fail fast: every env builds and every agent fits it, before any episode
        check_plan(specs, plan)
    seed_dir = Path(args.seed_runs)
    seed_specs, seed_records, unusable, seed_message = load_seed_specs(
        seed_dir, {sp.name for sp in specs}, args.device, plans["v0"], progress)
    progress.close()
    progress = Progress(len(WOBS) * (3 * len(specs) + len(seed_specs)), enabled=not args.no_progress)
    try:
        progress.section("(a) DrillString-v0")
        rows_a, curves_a, design_v0 = run_section(specs, plans["v0"], progress)
        progress.section("(b) rig nominal")
        rows_n, curves_n, design_rig = run_section(specs, plans["rig_nominal"], progress)
        progress.section("(b) rig randomized")
        rows_r, _, _ = run_section(specs, plans["rig_randomized"], progress, batched=True)
        progress.section("(c) training seeds")
        rows_c, _, _ = run_section(seed_specs, plans["v0"], progress)
    finally:
        progress.close()

    reps = s["bootstrap_reps"]
    board: dict[str, Any] = {
        "command": args.command, "created": _dt.datetime.now().isoformat(timespec="seconds"),
        "settings": {k: v for k, v in s.items() if k not in ("agents", "baselines")},
        "wobs": list(WOBS),
        "policies": [policy_entry(sp, infos.get(sp.name), {"v0": design_v0, "rig": design_rig}) for sp in specs],
        "v0": B.case_section(rows_a, kinds),
        "rig": {"nominal": B.case_section(rows_n, kinds),
                "randomized": B.randomized_section(rows_r, [sp.name for sp in specs], kinds, list(WOBS), reps)},
    }
    from evaluation.optimal import default_cache_dir

    jdir = Path(args.jstar_cache) if args.jstar_cache else default_cache_dir()
    B.add_jstar(board["v0"], ENV_ID, WOBS, RPM, s["t_end"], jdir)
    B.add_jstar(board["rig"]["nominal"], RIG_ENV_ID, WOBS, RPM, s["t_end"], jdir)
    v0_best = {b["wob_kn"]: b["J"] for b in board["v0"]["best_baseline"]}
    board["seeds"] = B.seed_section(rows_c, seed_records, unusable, v0_best, list(WOBS), reps, display_path(seed_dir),
                                    seed_message)
    board["headline"] = B.headline(board)
    board["wall_s"] = time.perf_counter() - t0
    write_outputs(out, board, not args.no_plots, curves_a, curves_n,
                  [("v0", ENV_ID, rows_a), ("rig_nominal", RIG_ENV_ID, rows_n),
                   ("rig_randomized", RIG_ENV_ID, rows_r), ("seed_runs", ENV_ID, rows_c)])
    print("\n".join(board["headline"]))
    print(f"report: {out / 'scoreboard.md'}")
    return 0


def write_outputs(out: Path, board, plots: bool, curves_a, curves_n, csv_sections) -> list[Path]:
    """All the files of ``--out`` as one set (temporary files, then renamed); PNGs of an older run that this
    one does not make are removed."""
    out.mkdir(parents=True, exist_ok=True)
    names = list(OUTPUTS) + (list(PLOTS) if plots else [])
    finals = [out / n for n in names]
    with atomic_outputs(finals, remove=[out / n for n in PLOTS if n not in names]) as temps:
        tmp = dict(zip(names, temps, strict=True))
        if plots:
            R.write_plots(tmp, board, curves_a, curves_n)
        R.write_csv(tmp["scoreboard.csv"], csv_sections)
        tmp["scoreboard.json"].write_text(json.dumps(json_safe(board), indent=1, allow_nan=False) + "\n")
        # the report is written under its temporary name, but links to the final names beside it
        R.write_markdown(tmp["scoreboard.md"], board, out, [n for n in names if n.endswith(".png")])
    return finals


def main(argv: list[str] | None = None, prog: str = PROG) -> int:
    args = build_parser(prog).parse_args(argv)
    given = sys.argv[1:] if argv is None else list(argv)
    args.command = shlex.join([*shlex.split(prog if prog.startswith("python ") else f"python {prog}"), *given])
    return guarded_main(prog, run, args, interrupted="interrupted; nothing written")
