"""Training wall time until a run first beats the best classical baseline at every paper WOB on
``DrillString-v0`` (issue 10's speed target), read from the run folder's own per-evaluation records.

* SB3 runs (train.py --algo sac|ppo): ``eval_progress.csv`` (:class:`agents.sb3.callbacks.PaperEvalCallback`):
  env steps, training wall time (evaluations included, earlier sessions of a resumed run added) and J at
  each ``eval_wob_kn`` (100 rpm, the deterministic policy). Older runs without it fall back to the
  TensorBoard scalars ``eval/J_<W>kN``, timed from the creation stamp of the event file (one session only).
* direct search (train.py --algo cmaes): ``progress.csv``, the generation's best candidate's J and ROP ratio
  on each training scenario (``J_best_<W>kN_100rpm``, ``rop_best_<W>kN_100rpm``) and the evaluation wall time
  so far (``wall_s``).

With ``record_paper`` a direct search also records its generation's best candidate on the paper cases
(``J_paper_<W>kN``, ``rop_paper_<W>kN``: the training env without its randomization, on the env's 100-s horizon
whatever the training horizon), which is then what is read.

A record beats the targets by the equal-ROP rule of :mod:`evaluation.wins` when ROP ratios are given
(:func:`first_beat`); SB3's records carry a per-WOB ROP ratio (``rop_<W>kN``) since issue 20 item 4, older
``eval_progress.csv`` files have none and the rule cannot be applied to them.

**On a suite, post hoc** (``python -m evaluation.time_to_beat --suite v0-test|rig-test [--limit N] RUN ...``,
:func:`suite_time_to_beat`): each run's snapshots (:func:`snapshots`: a direct search's
``snapshots/gen_<G>.json``, an SB3 run's ``checkpoints/ckpt_<N>_steps.zip`` timed from ``eval_progress.csv``) are
scored with the rivals (``observer-lqr-tuned``, the best classical; ``dynwob-tuned``, the best model-free) in one
run of the suite runner (:func:`evaluation.suites.run_suite`, the one episode loop), and each rival's verdict is
:func:`evaluation.suites.verdict` on that rival's rows and the snapshots': on ``v0-test`` a snapshot beats the
rival when it wins every case (the per-case rule of :mod:`evaluation.wins`) or, the softer column, on the IQM
(IQM J lower at a mean ROP ratio >= the rival's - 0.005); on ``rig-test`` when it wins on the randomized set's
mean. The first snapshot that beats gives the training wall and CPU time, else "never within N min" (N: the run's
training wall time).

The baseline targets are computed, not typed: :func:`baseline_rows` evaluates every classical baseline
(paper, tuned, industrial, model-based) through :mod:`evaluation.plan` on the same scenarios, :func:`best_of`
takes the lowest J per WOB among all (:data:`CLASSICAL`) or the model-free ones (:data:`MODEL_FREE`).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from baselines.registry import BASELINES
from drill_env.paper import TABLE3_WOBS_KN as PAPER_WOBS

#: every classical baseline of the registry (paper, tuned, industrial, model-based)
CLASSICAL = tuple(BASELINES)
#: the model-based classical baselines (observer + LQR on the FE model); the others are model-free
MODEL_BASED = ("observer-lqr", "observer-lqr-tuned")
MODEL_FREE = tuple(n for n in CLASSICAL if n not in MODEL_BASED)


def baseline_rows(wobs=PAPER_WOBS, rpm: float = 100.0, t_end: float = 100.0, names=CLASSICAL,
                  log=lambda *a, **k: None) -> dict[float, dict[str, tuple[float, float]]]:
    """{WOB kN: {baseline name: (J, ROP ratio)}} of the classical baselines on DrillString-v0 (default law,
    seed 0), through :mod:`evaluation.plan`."""
    from evaluation.plan import EvalPlan, resolve_policies
    from evaluation.run import evaluate

    specs = resolve_policies(list(names), "cpu")
    rows, _ = evaluate(specs, EvalPlan(wobs=list(wobs), rpms=[rpm], t_end=t_end), log=log)
    out: dict[float, dict[str, tuple[float, float]]] = {}
    for r in rows:
        out.setdefault(float(r["wob_kn"]), {})[r["policy"]] = (float(r["J"]), float(r["rop_ratio"]))
    return out


def best_of(rows: dict[float, dict[str, tuple[float, float]]], names=CLASSICAL
            ) -> dict[float, tuple[str, float, float]]:
    """{WOB kN: (name, J, ROP ratio)} of the least-J baseline among ``names`` at each WOB (:func:`baseline_rows`)."""
    best = {}
    for w, per in rows.items():
        cand = [(n, j, rop) for n, (j, rop) in per.items() if n in names and math.isfinite(j)]
        if cand:
            best[w] = min(cand, key=lambda x: x[1])
    return best


def best_baseline_j(wobs=PAPER_WOBS, rpm: float = 100.0, t_end: float = 100.0,
                    names=CLASSICAL, log=lambda *a, **k: None) -> dict[float, tuple[str, float]]:
    """{WOB kN: (baseline name, J)} of the best classical baseline on DrillString-v0 (default law, seed 0)."""
    return {w: (n, j) for w, (n, j, _) in best_of(baseline_rows(wobs, rpm, t_end, names, log), names).items()}


@dataclass
class Progress:
    """The per-evaluation record of one run: wall time (s), env steps and J per WOB at each point."""

    algo: str
    wall_s: list[float]
    env_steps: list[int]
    J: dict[float, list[float]]
    source: str
    env_id: str = "DrillString-v0"
    warm_started: bool = False
    #: the env kwargs of the records' episodes (horizon, law, initial state, ...): :func:`record_env_kwargs`
    env_kwargs: dict | None = None
    #: ROP ratio per WOB at each point (None: the records have none, e.g. SB3's)
    rop: dict[float, list[float]] | None = None


def record_env_kwargs(meta: dict, algo: str) -> dict:
    """The env kwargs the run scored its records on: a direct search its training env (``env_kwargs``), an
    SB3 run its evaluation env (:func:`agents.sb3.envs.eval_env_kwargs`: the paper scenario on its interface)."""
    env_kwargs = dict(meta.get("env_kwargs") or {})
    if algo == "cmaes":
        return env_kwargs
    from agents.sb3.envs import eval_env_kwargs

    return eval_env_kwargs({**meta, "env_kwargs": env_kwargs})


#: kwargs that do not change J of an episode (the agent's interface, reward-only penalties, the case itself)
_NOT_J = ("control_dt", "obs_mode", "torque_max_knm", "wob_offset_frac", "torque_penalty", "wob_penalty",
          "wob_kn", "rpm")


def unlike(p: Progress, t_end: float = 100.0, env_id: str = "DrillString-v0") -> str:
    """Why the run's records cannot be compared with the baselines' J (``env_id``, the env's defaults over
    ``t_end`` s: :func:`best_baseline_j`), or "" when they can: the env id, the horizon, the bit-rock law
    (``friction_source``) and every other kwarg that changes J must be the same."""
    from drill_env.env_config import EnvConfig

    if p.env_id != env_id:
        return f"trained on {p.env_id}, the baselines are scored on {env_id}"
    kw = dict(p.env_kwargs or {})
    horizon = float(kw.pop("t_end", EnvConfig.t_end))
    if not math.isclose(horizon, t_end):
        return f"its records are over {horizon:g} s, the baselines' over {t_end:g} s"
    defaults = EnvConfig()
    diff = []
    for k, v in kw.items():
        if k in _NOT_J:
            continue
        base = getattr(defaults, k, None)
        if v != base and not (k == "randomize" and not v):
            diff.append(f"{k}={v!r} (baselines: {base!r})")
    if diff:
        what = "law" if any(d.startswith("friction_source") for d in diff) else "env kwargs"
        return f"its records use other {what} than the baselines': " + ", ".join(diff)
    return ""


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def read_progress(run: Path, wobs=PAPER_WOBS, rpm: float = 100.0) -> Progress:
    """The run's records (see the module docstring); ValueError if the folder has none."""
    run = Path(run)
    meta = {}
    if (run / "config.yml").is_file():
        import yaml

        meta = yaml.safe_load((run / "config.yml").read_text()) or {}
    env_id, warm = str(meta.get("env_id", "DrillString-v0")), bool(meta.get("warm_started", False))
    p = _read_progress(run, wobs, rpm, meta)
    p.env_id, p.warm_started = env_id, warm
    p.env_kwargs = record_env_kwargs(meta, p.algo)
    if p.source.endswith("(paper record)"):  # scored on the training env without its randomization, over 100 s
        p.env_kwargs.pop("randomize", None)
        p.env_kwargs.pop("t_end", None)
    return p


def _read_progress(run: Path, wobs, rpm: float, meta: dict) -> Progress:
    if (run / "progress.csv").is_file():  # direct search
        rows = _read_csv(run / "progress.csv")
        if rows and rpm == 100.0 and all(rows[0].get(f"J_paper_{w:g}kN") not in (None, "") for w in wobs):
            # record_paper: the generation's best candidate on the paper cases, apart from the training scenarios
            return Progress("cmaes", [float(r["wall_s"]) for r in rows], [int(float(r["env_steps"])) for r in rows],
                            {w: [float(r[f"J_paper_{w:g}kN"]) for r in rows] for w in wobs},
                            "progress.csv (paper record)",
                            rop={w: [float(r[f"rop_paper_{w:g}kN"]) for r in rows] for w in wobs})
        key = {w: f"J_best_{w:g}kN_{rpm:g}rpm" for w in wobs}
        if rows and not all(k in rows[0] for k in key.values()):
            raise ValueError(f"{run}/progress.csv has no per-scenario J at {rpm:g} rpm (a run older than this "
                             "record)")
        rkey = {w: f"rop_best_{w:g}kN_{rpm:g}rpm" for w in wobs}
        has_rop = bool(rows) and all(rows[0].get(k) not in (None, "") for k in rkey.values())
        return Progress("cmaes", [float(r["wall_s"]) for r in rows], [int(float(r["env_steps"])) for r in rows],
                        {w: [float(r[key[w]]) for r in rows] for w in wobs}, "progress.csv",
                        rop={w: [float(r[rkey[w]]) for r in rows] for w in wobs} if has_rop else None)
    algo = str(meta.get("algo", "sb3"))
    if (run / "eval_progress.csv").is_file():
        rows = _read_csv(run / "eval_progress.csv")
        has_rop = bool(rows) and all(rows[0].get(f"rop_{w:g}kN") not in (None, "") for w in wobs)
        return Progress(algo, [float(r["train_wall_s"]) for r in rows], [int(r["num_timesteps"]) for r in rows],
                        {w: [float(r[f"J_{w:g}kN"]) for r in rows] for w in wobs}, "eval_progress.csv",
                        rop={w: [float(r[f"rop_{w:g}kN"]) for r in rows] for w in wobs} if has_rop else None)
    events = sorted((run / "tb").rglob("events.out.tfevents.*")) if (run / "tb").is_dir() else []
    if not events:
        raise ValueError(f"{run}: no progress.csv, eval_progress.csv or TensorBoard events")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ev = events[0]
    start = float(ev.name.split(".")[3])  # events.out.tfevents.<unix time>.<host>: written when learn() starts
    acc = EventAccumulator(str(ev.parent), size_guidance={"scalars": 0})
    acc.Reload()
    series = {w: acc.Scalars(f"eval/J_{w:g}kN") for w in wobs}
    n = min(len(s) for s in series.values())
    return Progress(algo, [series[wobs[0]][i].wall_time - start for i in range(n)],
                    [int(series[wobs[0]][i].step) for i in range(n)],
                    {w: [series[w][i].value for i in range(n)] for w in wobs}, "tensorboard (one session)")


def first_beat(p: Progress, targets: dict[float, float], rops: dict[float, float] | None = None
               ) -> tuple[float, int, int] | None:
    """(wall s, env steps, record index) of the first record with J < target at every WOB, or None. With the
    targets' ROP ratios ``rops``, the equal-ROP rule of :func:`evaluation.wins.wins` (J lower *and* ROP ratio >=
    the target's - 0.005) at every WOB; ValueError when the records have no ROP ratio."""
    from evaluation.wins import wins

    if rops is not None and p.rop is None:
        raise ValueError("the records have no ROP ratio per WOB: the equal-ROP rule cannot be applied")
    for i in range(len(p.wall_s)):
        if rops is None:
            ok = all(p.J[w][i] < targets[w] for w in targets)
        else:
            ok = all(wins(p.J[w][i], p.rop[w][i], targets[w], rops[w]) for w in targets)
        if ok:
            return p.wall_s[i], p.env_steps[i], i
    return None


def best_ratio(p: Progress, targets: dict[float, float]) -> float:
    """The lowest over the records of the worst ratio J / target over the WOBs (< 1: beaten somewhere)."""
    if not p.wall_s:
        return math.nan
    return min(max(p.J[w][i] / targets[w] for w in targets) for i in range(len(p.wall_s)))


# --------------------------------------------------------------------------------------------------
# on a suite, post hoc: the runs' snapshots scored by the suite runner

#: The rivals of :func:`suite_time_to_beat`: the best classical and the best model-free baseline of the suites.
SUITE_RIVALS = ("observer-lqr-tuned", "dynwob-tuned")


@dataclass
class Snapshot:
    """One policy of a run as it was during training: a file ``evaluate.py`` loads, and the run's clock then."""

    run: str
    label: str  #: "gen <G>" or "<N> steps"
    path: Path
    wall_s: float
    cpu_s: float | None
    env_steps: int


def _sb3_clock(run: Path) -> tuple[list[float], list[float], list[float] | None]:
    """(env steps, wall s, CPU s or None) of an SB3 run's evaluation records (``eval_progress.csv``)."""
    rows = _read_csv(run / "eval_progress.csv") if (run / "eval_progress.csv").is_file() else []
    if not rows:
        raise ValueError(f"{run}: no eval_progress.csv rows to time its checkpoints")
    steps = [float(r["num_timesteps"]) for r in rows]
    wall = [float(r["train_wall_s"]) for r in rows]
    cpu = [float(r["train_cpu_s"]) for r in rows] if rows[0].get("train_cpu_s") not in (None, "") else None
    return steps, wall, cpu


def snapshots(run: str | Path) -> list[Snapshot]:
    """The snapshots of a run folder, oldest first: a direct search's ``snapshots/gen_<G>.json`` (its clock in
    the file's ``snapshot``), else an SB3 run's checkpoint zips, each timed by the wall (and CPU) time of its
    ``eval_progress.csv`` interpolated linearly in env steps (a checkpoint and an evaluation fall on the same step
    when ``checkpoint_freq`` = ``eval_freq``). ValueError when the folder has neither."""
    import json

    import numpy as np

    from agents.direct.config import snapshot_files
    from agents.rundir import checkpoints

    run = Path(run)
    found = snapshot_files(run)
    if found:
        out = []
        for g, path in found:
            clock = json.loads(path.read_text()).get("snapshot") or {}
            out.append(Snapshot(str(run), f"gen {g}", path, float(clock.get("wall_s", math.nan)),
                                None if clock.get("cpu_s") is None else float(clock["cpu_s"]),
                                int(clock.get("env_steps", 0))))
        return out
    cks = checkpoints(run / "checkpoints")[::-1]
    if not cks:
        raise ValueError(f"{run}: no snapshots/gen_<G>.json (a direct search) or checkpoints/ckpt_<N>_steps.zip "
                         "(an SB3 run)")
    steps, wall, cpu = _sb3_clock(run)
    return [Snapshot(str(run), f"{c.steps} steps", c.model, float(np.interp(c.steps, steps, wall)),
                     None if cpu is None else float(np.interp(c.steps, steps, cpu)), int(c.steps)) for c in cks]


def thin(snaps: list[Snapshot], k: int | None) -> list[Snapshot]:
    """At most ``k`` of ``snaps``, evenly spaced in order, the first and the last kept (all when k is None)."""
    if k is None or len(snaps) <= k:
        return list(snaps)
    if k == 1:
        return [snaps[-1]]
    idx = sorted({round(i * (len(snaps) - 1) / (k - 1)) for i in range(k)})
    return [snaps[i] for i in idx]


def run_budget_s(run: str | Path) -> tuple[float | None, float | None]:
    """(wall s, CPU s) of a run's training (``timing.json``; CPU None when not recorded)."""
    from agents.rundir import read_timing

    t = read_timing(Path(run)) or {}
    w, c = t.get("wall_s"), t.get("cpu_s")
    return (None if w is None else float(w)), (None if c is None else float(c))


def suite_time_to_beat(runs: list[str], suite_name: str, limit: int | None = None, max_snapshots: int | None = None,
                       rivals=SUITE_RIVALS, env_id: str | None = None, log=print) -> dict:
    """Score every run's snapshots (:func:`snapshots`, :func:`thin`) with ``rivals`` on a suite in one run of
    :func:`evaluation.suites.run_suite`; per rival :func:`evaluation.suites.verdict` on the rival's and the
    snapshots' rows. Returns {"plan", "rivals": {name: its summary}, "snapshots": [per snapshot: its clock and
    per rival "beats" / "beats_iqm" / ratio], "runs": {run: {rival: first beating snapshot or None}}}."""
    from evaluation.plan import resolve_policies
    from evaluation.suites import run_suite, suite_plan, verdict

    plan = suite_plan(suite_name, env_id, limit)
    found = {r: snapshots(r) for r in runs}
    allsnaps = [s for r in runs for s in thin(found[r], max_snapshots)]
    specs = resolve_policies(list(rivals) + [str(s.path) for s in allsnaps], "cpu")
    keyed = {}
    for spec, s in zip(specs[len(rivals):], allsnaps, strict=True):
        spec.name = f"{s.run} @ {s.label}"
        keyed[spec.name] = s
    rows = run_suite(specs, plan, log=log)
    out = {"plan": plan.as_dict(), "rivals": {}, "snapshots": [], "runs": {}}
    per_snap = {name: {"run": s.run, "label": s.label, "wall_s": s.wall_s, "cpu_s": s.cpu_s,
                       "env_steps": s.env_steps} for name, s in keyed.items()}
    for rival in rivals:
        rspec = [sp for sp in specs if sp.name == rival]
        sub = [r for r in rows if r["policy"] == rival or r["policy"] in keyed]
        v = verdict([dict(r) for r in sub], rspec + specs[len(rivals):])
        if "randomized" in v["blocks"]:  # rig-test: the randomized set's mean
            per = {e["policy"]: e for e in v["blocks"]["randomized"]["policies"]}
            rv = per[rival]
            out["rivals"][rival] = {"J_mean": rv["J_mean"], "J_lo": rv["J_lo"], "J_hi": rv["J_hi"],
                                    "rop_ratio": rv["rop_ratio"]}
            for name in keyed:
                e = per[name]
                per_snap[name][rival] = {"beats": bool(e["wins"]), "J_mean": e["J_mean"], "rop_ratio": e["rop_ratio"],
                                         "ratio": e["J_ratio"]}
        else:  # v0 suites: every case, and the IQM with the mean ROP ratio
            from evaluation.wins import wins

            per = {e["policy"]: e for e in v["blocks"]["context"]["policies"]}
            rv = per[rival]
            out["rivals"][rival] = {"J_iqm": rv["J_iqm"], "J_mean": rv["J_mean"], "rop_ratio": rv["rop_ratio"]}
            for name in keyed:
                e = per[name]
                per_snap[name][rival] = {"beats": bool(v["passes"].get(name)), "cases_won": e["wins"],
                                         "cases": e["cases"], "J_iqm": e["J_iqm"], "rop_ratio": e["rop_ratio"],
                                         "ratio": e["J_iqm_ratio"],
                                         "beats_iqm": wins(e["J_iqm"], e["rop_ratio"], rv["J_iqm"], rv["rop_ratio"])}
    out["snapshots"] = list(per_snap.values())
    for r in runs:
        mine = [per_snap[n] for n, s in keyed.items() if s.run == r]
        out["runs"][r] = {"snapshots": len(found[r]), "scored": len(mine), "budget": run_budget_s(r)}
        for rival in rivals:
            for key in ("beats", "beats_iqm"):
                hit = next((m for m in mine if m[rival].get(key)), None)
                out["runs"][r][f"{rival}:{key}"] = hit
            out["runs"][r][f"{rival}:best_ratio"] = min((m[rival]["ratio"] for m in mine), default=math.nan)
    return out


def _when(hit: dict | None, budget: tuple[float | None, float | None]) -> str:
    if hit is None:
        w, c = budget
        return "never within " + (f"{w / 60:.1f} min" if w is not None else "the run") + \
            (f" ({c / 60:.1f} CPU-min)" if c is not None else "")
    cpu = f" / {hit['cpu_s']:.0f} CPU s" if hit.get("cpu_s") is not None else ""
    return f"{hit['label']}: {hit['wall_s']:.0f} s{cpu}"


def suite_table(res: dict) -> str:
    """The markdown table of :func:`suite_time_to_beat`: per run, per rival the first snapshot that beats it."""
    plan, rivals = res["plan"], list(res["rivals"])
    v0 = "J_iqm" in next(iter(res["rivals"].values()))
    lines = [f"suite {plan['suite']} on {plan['env_id']} ({plan['protocol']} version {plan['protocol_version']})"
             + (f"; {plan['subset']}" if plan["subset"] else "")]
    for rv, m in res["rivals"].items():
        if v0:
            lines.append(f"rival {rv}: IQM J {100 * m['J_iqm']:.2f} %, mean J {100 * m['J_mean']:.2f} %, "
                         f"mean ROP ratio {m['rop_ratio']:.3f}")
        else:
            lines.append(f"rival {rv}: randomized mean J {100 * m['J_mean']:.2f} % [{100 * m['J_lo']:.2f}, "
                         f"{100 * m['J_hi']:.2f}], mean ROP ratio {m['rop_ratio']:.3f}")
    lines.append("")
    rule = ("wins every case (evaluation/wins.py) | on the IQM (IQM J lower, mean ROP ratio >= the rival's - 0.005)"
            if v0 else "wins on the randomized set's mean (J lower, mean ROP ratio >= the rival's - 0.005)")
    cols = [f"first beats {rv}: {r}" for rv in rivals for r in (rule.split(" | ") if v0 else [rule])]
    lines.append("| run | snapshots scored | " + " | ".join(cols) + " | best " + (
        "IQM J" if v0 else "mean J") + " / rival's (" + ", ".join(rivals) + ") |")
    lines.append("|---|---:|" + "---|" * len(cols) + "---|")
    for run, r in res["runs"].items():
        cells = []
        for rv in rivals:
            for key in (("beats", "beats_iqm") if v0 else ("beats",)):
                cells.append(_when(r[f"{rv}:{key}"], r["budget"]))
        ratios = ", ".join(f"{r[f'{rv}:best_ratio']:.2f}" for rv in rivals)
        lines.append(f"| {run} | {r['scored']} of {r['snapshots']} | " + " | ".join(cells) + f" | {ratios} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    """``python -m evaluation.time_to_beat --suite NAME RUN ...``: the post-hoc time to beat on a suite."""
    import json

    from drill_env.cli import CLIError, OneLineErrorParser, guarded_main
    from drill_env.files import atomic_write_text, check_output_file

    p = OneLineErrorParser(prog="python -m evaluation.time_to_beat", description=main.__doc__)
    p.add_argument("runs", nargs="+", metavar="RUN", help="run folders (cmaes with snapshots/, or SB3 with "
                   "checkpoints/ and eval_progress.csv)")
    p.add_argument("--suite", required=True, choices=("v0-test", "rig-test", "paper", "v0-ood"))
    p.add_argument("--limit", type=int, help="the first N cases (rig-test: randomized episodes) of the suite")
    p.add_argument("--env", help="the suite's env id (rig-test: DrillStringRig-v1 by default)")
    p.add_argument("--max-snapshots", type=int, help="score at most this many snapshots per run, evenly spaced, "
                   "the first and last kept (default: all)")
    p.add_argument("--rivals", nargs="+", default=list(SUITE_RIVALS), help="the baselines to beat")
    p.add_argument("--out", help="write the table (.md) and the results (.json) beside it")

    def run(args) -> int:
        if args.max_snapshots is not None and args.max_snapshots < 1:
            raise CLIError(f"--max-snapshots = {args.max_snapshots} is out of range; allowed: integer >= 1")
        out = None if args.out is None else check_output_file(Path(args.out).with_suffix(".md"), "--out")
        try:
            res = suite_time_to_beat(args.runs, args.suite, args.limit, args.max_snapshots, tuple(args.rivals),
                                     args.env)
        except ValueError as exc:
            raise CLIError(str(exc)) from None
        table = suite_table(res)
        print(table)
        if out is not None:  # checked before the suite ran: a bad --out costs no evaluation
            out.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(out, table)
            atomic_write_text(out.with_suffix(".json"), json.dumps(res, indent=1, default=str) + "\n")
        return 0

    return guarded_main(p.prog, run, p.parse_args(argv))


if __name__ == "__main__":
    import sys

    sys.exit(main())
