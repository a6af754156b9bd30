"""Evaluate policies side by side on DrillString-v0 or DrillStringRig-v0: classical baselines and agents.

Examples::

    python evaluate.py --policy pi dynwob agents/pretrained/sac --out results/eval_demo
    python evaluate.py --policy pi runs/sac_20250101-120000 --wob-kn 120 --episodes 4 --randomize
    python evaluate.py --env DrillStringRig-v0 --policy pi dynwob softspeed --episodes 25 --randomize

Every policy runs on exactly the same scenarios (WOB_ref, omega_ref, initial state, horizon), reset seeds
and bit-rock law (the env's: eq. 6 of the instantaneous WOB unless ``--env-kwargs friction_source=table2``;
the report names it). Baselines (:mod:`baselines.registry`): ``pi`` uses Table 3's gains for each WOB,
``dynwob`` section 4.3's gains and K_w, ``fig6`` the Figure 6 PI, ``pi-tuned`` / ``dynwob-tuned`` gains tuned
on the kernel for each case's nominal scenario and law (cached), ``softspeed`` and ``ztorque`` the
industrial impedance controllers. On ``DrillStringRig-v0`` the ``--wob-kn`` / ``--rpm`` case is the nominal
scenario (no randomization); ``--randomize`` without values draws the rig's domain randomization around it
(friction, actuator lags, initial speed; WOB_ref and omega_ref stay the case's). A saved agent is
run with the agent-interface env kwargs it was trained with (control tick, observation mode, action
scaling: ``env_kwargs`` of its ``config.yml``) and its VecNormalize statistics (frozen), on the evaluated
scenario. Metrics are drill_env.metrics over the whole episode.

Writes to ``--out``: ``results.csv`` (one row per policy, WOB, rpm, episode), ``table.md`` (means over
episodes), ``bit_rpm.png`` (bit speed vs time, one panel per WOB), ``J_bar.png`` and ``report.md``
linking them, as one set (temporary files, then renamed; a file of an older run that this one does not
write is removed). Output paths are checked before any episode runs. With ``--render out.gif`` (or
``.mp4`` where ffmpeg is installed) each policy's first episode is also written as an animation: twist
along the depth, bit and table rpm, table torque and WOB.

An agent keeps the interface it was trained with: ``--env-kwargs`` may not change its ``control_dt``,
``obs_mode``, ``torque_max_knm`` or ``wob_offset_frac`` (``--allow-interface-change`` runs it anyway and
says so at the top of the report), and a bare ``model.zip`` with no training settings (no ``config.yml``
beside it; every zip ``train.py`` writes carries its own) is refused unless ``--allow-bare-model``.

This is the rl-baselines3-zoo ``enjoy`` of the project: ``python -m rl_zoo3.enjoy --algo sac --env
DrillString-v0 -f runs/...`` corresponds to ``python evaluate.py --policy runs/<run> --render
episode.gif`` (deterministic actions unless ``--stochastic``; ``--episodes``, ``--seed`` as in zoo).

**Suites** (``--suite paper|v0-test|v0-ood|rig-test``, :mod:`drill_env.protocol`): every policy on exactly the
suite's cases (env id, env kwargs, reset seed of each), batched on the native vector env; ``rig-test`` runs on
``DrillStringRig-v1`` (the anti-reverse rig) unless ``--env DrillStringRig-v0``; ``--limit N`` runs the first N
cases (randomized episodes on rig-test), labelled a subset. The protocol's name and version head the printed
tables and every file (``results.csv``, ``table.md``, ``report.md``, ``results.json``). Each table says which
agents win against the best classical baseline evaluated (:mod:`evaluation.wins`: lower J and ROP ratio >= the
rival's - 0.005; per case on the v0 suites, on the randomized set's mean on rig-test).
``--policy my_package.module:MyPolicy`` scores your own controller: an importable object with SB3's
``predict(obs, state=None, episode_start=None, deterministic=True)`` (a class is instantiated with no arguments).

Exit codes: 0 done; 2 with one ``error:`` line on bad input, before any episode; 130 on Ctrl-C or
SIGTERM, with one line, after writing the cases that finished (the report says it is incomplete).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from agents.config import add_kv_option, check_seed, parse_kv
from agents.rundir import command_line
from drill_env.cli import EXIT_INTERRUPTED, CLIError, OneLineErrorParser, guarded_main, sigterm_as_interrupt
from drill_env.files import atomic_outputs, check_output_dir, check_output_file
from evaluation.animation import animation_paths, check_animation_path, render_policies
from evaluation.plan import BASELINES, CASE_KEYS, ENV_IDS, EvalPlan, check_plan, resolve_policies
from evaluation.report import markdown_table, plot_bit_rpm, plot_j_bars, write_csv, write_report
from evaluation.run import evaluate, summarize
from evaluation.suites import SUITES

PROG = "evaluate.py"
DEFAULT_WOB_KN = (100.0, 120.0, 140.0, 160.0)
#: Domain randomization used by ``--randomize`` without values (passed as the env's ``randomize`` kwarg).
DEFAULT_RANDOMIZE: dict[str, Any] = {"friction_scale": 0.1}


def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--policy",
        nargs="+",
        action="extend",
        required=True,
        metavar="POLICY",
        help="a classical baseline (baselines.registry: " + ", ".join(BASELINES) + "; the tuned ones are tuned "
        "for each case); a run folder, pretrained folder, policy file, model .zip or rl-zoo run folder; or "
        "module.path:Name, an importable object with stable-baselines3's predict(obs, state, episode_start, "
        "deterministic) (a class is instantiated with no arguments) -- any mix; the flag may be repeated",
    )
    p.add_argument("--env", default=None, choices=ENV_IDS,
                   help="the paper's ideal model, or the rig variant (actuator lags, sensors, randomization); "
                   f"default {ENV_IDS[0]}, with --suite the suite's id (rig-test: DrillStringRig-v1)")
    p.add_argument("--suite", choices=tuple(SUITES), default=None,
                   help="run the benchmark suite of drill_env.protocol (its cases, env kwargs and seeds) instead "
                   "of --wob-kn / --rpm / --episodes / --seed / --randomize / --t-end")
    p.add_argument("--limit", type=int, default=None, metavar="N",
                   help="with --suite: only the first N cases (rig-test: randomized episodes), labelled a subset")
    p.add_argument(
        "--wob-kn", nargs="+", type=float, metavar="KN", default=list(DEFAULT_WOB_KN), help="WOB_ref values, kN"
    )
    p.add_argument("--rpm", nargs="+", type=float, metavar="RPM", default=[100.0], help="omega_ref values, rpm")
    p.add_argument("--episodes", type=int, default=1, metavar="N", help="episodes per policy and scenario")
    p.add_argument("--seed", type=int, default=0, help="reset seed of episode 0 (episode e uses seed + e)")
    add_kv_option(
        p,
        "--randomize",
        "domain randomization (the env's randomize kwarg); without values: "
        + ", ".join(f"{k}={v}" for k, v in DEFAULT_RANDOMIZE.items())
        + " on DrillString-v0, the rig's randomization around each case on DrillStringRig-v0",
        none_when_absent=True,
    )
    p.add_argument("--t-end", type=float, default=100.0, metavar="S", help="episode horizon, s (the paper's 100 s)")
    add_kv_option(p, "--env-kwargs", "extra env kwargs for every policy (e.g. initial_rpm=70)")
    p.add_argument("--out", metavar="DIR", help="output folder (default results/eval_<policies>)")
    p.add_argument("--stochastic", action="store_true", help="sample agents' actions instead of their mean")
    p.add_argument("--no-plots", action="store_true", help="no bit_rpm.png / J_bar.png")
    p.add_argument(
        "--report",
        metavar="MD",
        help="also write the report here (links relative to it), e.g. results/report.md for make demo",
    )
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"), help="torch device of the agents")
    p.add_argument(
        "--render",
        metavar="FILE",
        help="also write an animation of each policy's first episode (first WOB and rpm): .gif, or .mp4 with "
        "ffmpeg; several policies give FILE_<policy>.gif",
    )
    p.add_argument(
        "--allow-interface-change",
        action="store_true",
        help="run agents even when --env-kwargs changes control_dt, obs_mode, torque_max_knm or "
        "wob_offset_frac from their training values (warned in the report)",
    )
    p.add_argument(
        "--allow-bare-model",
        action="store_true",
        help="run a model.zip that has no training settings on the env defaults (warned in the report)",
    )
    p.add_argument("--scoreboard", action="store_true",
                   help="run the scoreboard instead (every agent against every baseline); the other flags are "
                   "its own: see evaluate.py --scoreboard --help")
    return p


def plan_from_args(args) -> EvalPlan:
    """The scenarios, seeds and env kwargs of the command line, checked; CLIError on bad input."""
    if args.episodes < 1:
        raise CLIError(f"--episodes = {args.episodes} is out of range; allowed: integer >= 1")
    check_seed(args.seed)
    check_seed(args.seed + args.episodes - 1, "--seed + --episodes - 1")
    if not (math.isfinite(args.t_end) and args.t_end > 0):
        raise CLIError(f"--t-end = {args.t_end} is out of range; allowed: (0, inf) s")
    for flag, values in (("--wob-kn", args.wob_kn), ("--rpm", args.rpm)):
        twice = sorted({v for v in values if values.count(v) > 1})
        if twice:
            raise CLIError(f"{flag}: {', '.join(f'{v:g}' for v in twice)} given twice (each case runs once)")
    extra = parse_kv(args.env_kwargs, "--env-kwargs")
    for k in ("wob_kn", "rpm", "t_end", "randomize"):
        if k in extra:
            raise CLIError(f"--env-kwargs: set {k} with its own option, not through --env-kwargs")
    randomize = None
    if args.randomize is not None:
        randomize = parse_kv(args.randomize, "--randomize") or default_randomize(args.env or ENV_IDS[0])
        for k, flag in (("wob_kn", "--wob-kn"), ("rpm", "--rpm")):
            if k in randomize:  # the rows are labelled by the case: a drawn WOB_ref / omega_ref would belie them
                raise CLIError(f"--randomize: set {k} with {flag}, not through --randomize (each row is labelled "
                               f"by its {flag} case)")
    return EvalPlan(
        wobs=list(args.wob_kn),
        rpms=list(args.rpm),
        episodes=args.episodes,
        seed=args.seed,
        t_end=args.t_end,
        randomize=randomize,
        extra=extra,
        deterministic=not args.stochastic,
        allow_interface_change=args.allow_interface_change,
        allow_bare_model=args.allow_bare_model,
        env_id=args.env or ENV_IDS[0],
    )


def default_randomize(env_id: str) -> dict[str, Any]:
    """``--randomize`` without values: friction scales on v0; on the rig, its preset randomization with
    WOB_ref and omega_ref left to the case (episodes drawn around the nominal scenario)."""
    if env_id != ENV_IDS[0]:
        from drill_env.presets import RIG_RANDOMIZE

        return {k: v for k, v in RIG_RANDOMIZE.items() if k not in CASE_KEYS}
    return dict(DEFAULT_RANDOMIZE)


OUTPUT_FILES = ("results.csv", "table.md", "report.md", "bit_rpm.png", "J_bar.png")


def run(args) -> int:
    """Check everything, run every policy on every case, write the outputs; the exit code."""
    if args.suite is not None:
        return run_suite_cli(args)
    if args.limit is not None:
        raise CLIError("--limit needs --suite")
    args.env = args.env or ENV_IDS[0]
    plan = plan_from_args(args)
    specs = resolve_policies(args.policy, args.device)
    out = Path(args.out) if args.out else Path("results") / ("eval_" + "_".join(s.name for s in specs))
    check_output_dir(out, "--out")
    report_path = None
    if args.report:
        report_path = check_output_file(args.report, "--report", suffixes=("md",), default_suffix=".md")
    render_paths: list[Path] = []
    if args.render:
        render_paths = animation_paths(check_animation_path(args.render), [s.name for s in specs])
    warnings = check_plan(specs, plan)
    for w in warnings:
        print(f"{PROG}: warning: {w}", file=sys.stderr)

    rows: list = []
    curves: dict = {}
    partial = ""
    animations: list[Path] = []
    with sigterm_as_interrupt():
        try:
            evaluate(specs, plan, rows=rows, curves=curves)
        except KeyboardInterrupt:
            done = len({(r["policy"], r["wob_kn"], r["rpm"]) for r in rows})
            partial = f"interrupted after {done} of {len(specs) * len(plan.cases())} (policy, case) runs"
        if not rows:
            print(f"{PROG}: interrupted before any case finished; nothing written", file=sys.stderr)
            return EXIT_INTERRUPTED
        if render_paths and not partial:
            try:
                animations = render_policies(specs, plan, render_paths)
            except KeyboardInterrupt:
                partial = "interrupted while writing the animations (the results are complete)"
                animations = [p for p in render_paths if p.is_file()]
    written = write_outputs(out, rows, curves, specs, plan, args, warnings, partial, report_path, animations)
    print("written: " + ", ".join(str(p) for p in [*written, *animations]))
    if partial:
        print(f"{PROG}: {partial}; what finished is in {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def write_outputs(out: Path, rows, curves, specs, plan, args, warnings, partial, report_path, animations):
    """Write the files of ``--out`` (and ``--report``) as one set, removing files of an older run that this
    one does not write; print the table; the paths written."""
    summary = summarize(rows)
    table = markdown_table(summary)
    plots = not args.no_plots
    out.mkdir(parents=True, exist_ok=True)
    if report_path is not None:
        report_path.parent.mkdir(parents=True, exist_ok=True)
    names = ["results.csv", "table.md", "report.md"] + (["bit_rpm.png", "J_bar.png"] if plots else [])
    finals = [out / n for n in names] + ([report_path] if report_path is not None else [])
    stale = [out / n for n in OUTPUT_FILES if n not in names]
    kw = {"warnings": warnings, "partial": partial, "animations": animations}
    with atomic_outputs(finals, remove=stale) as temps:
        tmp = dict(zip(names, temps, strict=False))
        write_csv(tmp["results.csv"], rows)
        tmp["table.md"].write_text((f"**Incomplete: {partial}.**\n\n" if partial else "") + table, encoding="utf-8")
        if plots:
            plot_bit_rpm(tmp["bit_rpm.png"], curves, specs, plan.wobs, plan.rpms)
            plot_j_bars(tmp["J_bar.png"], summary, specs, plan.wobs, plan.rpms)
        write_report(out, summary, specs, plan, args.command, plots, path=tmp["report.md"], **kw)
        if report_path is not None:
            write_report(out, summary, specs, plan, args.command, plots, path=temps[-1], **kw)
    print()
    print(table)
    return finals


#: Options a suite fixes itself (their defaults, to tell whether one was given).
SUITE_FIXED = ("wob_kn", "rpm", "episodes", "seed", "randomize", "t_end", "env_kwargs", "render")
SUITE_FILES = ("results.csv", "table.md", "report.md", "results.json")


def run_suite_cli(args) -> int:
    """``--suite NAME``: the suite's cases for every policy, its tables and verdict, written to ``--out``."""
    import time

    from evaluation.suites import check_suite, protocol_line, run_suite, suite_plan, tables, verdict, write_json
    from evaluation.suites import write_csv as suite_csv
    from evaluation.suites import write_report as suite_report

    defaults = build_parser().parse_args(["--policy", "pi"])
    for k in SUITE_FIXED:
        if getattr(args, k) != getattr(defaults, k):
            raise CLIError(f"--{k.replace('_', '-')} with --suite: the suite fixes its cases, seeds and env kwargs "
                           "(use --limit for a subset)")
    plan = suite_plan(args.suite, args.env, args.limit, deterministic=not args.stochastic)
    specs = resolve_policies(args.policy, args.device)
    out = Path(args.out) if args.out else Path("results") / f"suite_{args.suite}"
    check_output_dir(out, "--out")
    print(f"{protocol_line()}: suite {plan.suite.name} on {plan.env_id}, {len(plan.cases)} cases"
          + (f" ({plan.subset})" if plan.subset else ""))
    t0 = time.perf_counter()
    check_suite(specs, plan, log=lambda m: print(m, file=sys.stderr))
    print(f"[suite] checked (and tuned) in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    rows: list = []
    partial = ""
    with sigterm_as_interrupt():
        try:
            run_suite(specs, plan, log=lambda m: print(m, file=sys.stderr), rows=rows)
        except KeyboardInterrupt:
            partial = f"interrupted after {len(rows)} (policy, case) rows"
        if not rows:
            print(f"{PROG}: interrupted before any case finished; nothing written", file=sys.stderr)
            return EXIT_INTERRUPTED
    wall = time.perf_counter() - t0
    done = [s for s in specs if any(r["policy"] == s.name for r in rows)]
    v = verdict(rows, done)
    text = tables(rows, v, plan)
    out.mkdir(parents=True, exist_ok=True)
    finals = [out / n for n in SUITE_FILES]
    stale = [out / n for n in OUTPUT_FILES if n not in SUITE_FILES]
    with atomic_outputs(finals, remove=stale) as temps:
        tmp = dict(zip(SUITE_FILES, temps, strict=True))
        suite_csv(tmp["results.csv"], rows)
        tmp["table.md"].write_text(text, encoding="utf-8")
        suite_report(tmp["report.md"], rows, v, plan, done, args.command, wall, partial)
        write_json(tmp["results.json"], rows, v, plan, done, args.command, wall)
    print()
    print(text)
    print(f"wall time {wall:.0f} s; written: " + ", ".join(str(p) for p in finals))
    if partial:
        print(f"{PROG}: {partial}; what finished is in {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def main(argv: list[str] | None = None) -> int:
    given = sys.argv[1:] if argv is None else list(argv)
    if "--scoreboard" in given:  # the scoreboard (evaluation.scoreboard): every agent against every baseline
        from .scoreboard import main as scoreboard_main

        given.remove("--scoreboard")
        return scoreboard_main(given, prog=f"{PROG} --scoreboard")
    args = build_parser().parse_args(argv)
    args.command = command_line(PROG, None if argv is None else list(argv))
    return guarded_main(PROG, run, args, interrupted="interrupted; nothing written")


if __name__ == "__main__":
    sys.exit(main())
