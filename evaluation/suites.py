"""``evaluate.py --suite NAME``: every policy on exactly the cases of a benchmark suite of the declared protocol
(:mod:`drill_env.protocol`: env id, env kwargs, reset seed of each case), through :func:`evaluation.run.rollout`'s
batched path, with the verdict of the one rule for "wins" (:mod:`evaluation.wins`) against the best classical
baseline evaluated.

* ``paper``, ``v0-test``, ``v0-ood`` run on ``DrillString-v0`` (their cases' id); the tuned baselines are tuned
  on each case itself (its WOB, omega_ref, initial speed, friction factors, string length: the env's nominal
  scenario, :mod:`baselines.tuning` / :mod:`baselines.observer_lqr_tuning`).
* ``rig-test`` runs on ``DrillStringRig-v1`` by default (:data:`SUITE_ENV`): the rig that forbids what rigs
  forbid (the drive's anti-reverse), the protocol's cases otherwise unchanged; ``--env DrillStringRig-v0``
  runs them on the rig the shipped rig agents were trained on. A baseline's design on the randomized block is
  that of the env's nominal scenario (the rig's default 120 kN / 100 rpm with its lags, slew limits,
  anti-reverse, sensor noise and delay: ``observer-lqr-tuned`` and, after their kernel search,
  ``pi-tuned`` / ``dynwob-tuned`` are tuned through the env, on the mean J over three fixed noise seeds,
  :mod:`baselines.env_tuning`), the drawn targets reaching every policy through the observation; on the
  nominal rows it is that of the row's WOB.
* ``limit``: the first N cases of the suite (of the randomized block on ``rig-test``, the nominal rows all
  kept), labelled a subset in every output.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from drill_env import RIG_ENV_ID, RIG_V1_ENV_ID
from drill_env.cli import CLIError
from drill_env.metrics import METRIC_NAMES
from drill_env.protocol import PROTOCOL_NAME, PROTOCOL_VERSION, SUITES, Case, Suite
from drill_env.protocol import suite as get_suite

from .plan import DRAWN_COLUMNS, RIG_IDS, PolicySpec, open_case
from .run import COST_NAMES, episode_row, rollout
from .wins import ROP_TOLERANCE, best_rival, wins

#: The env id each suite runs on when ``--env`` is not given (default: the cases' own id).
SUITE_ENV = {"rig-test": RIG_V1_ENV_ID}
#: The ids a suite may be moved to with ``--env``: the rig suite between the rig versions; v0 suites stay on v0.
ALLOWED_ENVS = {"rig-test": (RIG_V1_ENV_ID, RIG_ENV_ID)}


def protocol_line() -> str:
    return f"protocol {PROTOCOL_NAME} version {PROTOCOL_VERSION}"


def block(case: Case) -> str:
    """``randomized`` (a rig episode drawn from its seed), ``nominal`` (the rig inside the training box) or
    ``context`` (a context of a v0 suite)."""
    if case.context is None:
        return "randomized"
    return "nominal" if case.env_id in RIG_IDS else "context"


@dataclass(frozen=True)
class SuitePlan:
    suite: Suite
    env_id: str
    cases: tuple[Case, ...]
    deterministic: bool = True
    limit: int | None = None

    @property
    def subset(self) -> str:
        """'' for the whole suite, else what the subset holds."""
        if self.limit is None or len(self.cases) == len(self.suite.cases):
            return ""
        n = sum(block(c) == "randomized" for c in self.suite.cases)
        if n:
            k = sum(block(c) == "randomized" for c in self.cases)
            return f"subset: the first {k} of the suite's {n} randomized episodes (all nominal rows)"
        return f"subset: the first {len(self.cases)} of the suite's {len(self.suite.cases)} cases"

    def as_dict(self) -> dict[str, Any]:
        return {"protocol": PROTOCOL_NAME, "protocol_version": PROTOCOL_VERSION, "suite": self.suite.name,
                "env_id": self.env_id, "cases": len(self.cases), "suite_cases": len(self.suite.cases),
                "subset": self.subset, "deterministic": self.deterministic}


def suite_plan(name: str, env_id: str | None = None, limit: int | None = None, deterministic: bool = True
               ) -> SuitePlan:
    """The cases of suite ``name`` on ``env_id`` (default :data:`SUITE_ENV`), the first ``limit`` of them;
    CLIError with one line on a bad name, id or limit."""
    try:
        s = get_suite(name)
    except ValueError as exc:
        raise CLIError(f"--suite: {exc}") from None
    allowed = ALLOWED_ENVS.get(s.name, (s.env_id,))
    env = env_id or SUITE_ENV.get(s.name, s.env_id)
    if env not in allowed:
        raise CLIError(f"--env {env} with --suite {s.name}: allowed: {', '.join(allowed)}")
    if limit is not None and limit < 1:
        raise CLIError(f"--limit = {limit} is out of range; allowed: integer >= 1")
    cases = tuple(replace(c, env_id=env) for c in s.cases)
    if limit is not None:
        rnd = [c for c in cases if block(c) == "randomized"]
        if rnd:
            cases = tuple(rnd[:limit]) + tuple(c for c in cases if block(c) != "randomized")
        else:
            cases = cases[:limit]
    return SuitePlan(s, env, cases, deterministic, limit)


def case_env_kwargs(spec: PolicySpec, case: Case, env_id: str) -> dict[str, Any]:
    """One policy's env kwargs on one case: its interface kwargs (an agent's), then the case's. On a rig id the
    20 ms sensor delay in this policy's ticks, as :meth:`evaluation.plan.EvalPlan.env_kwargs` gives it."""
    kw = {**spec.env_kwargs, **dict(case.env_kwargs)}
    if env_id in RIG_IDS and "sensor_delay_ticks" not in kw:
        from drill_env.env_config import EnvConfig
        from drill_env.presets import rig_sensor_delay_ticks

        kw["sensor_delay_ticks"] = rig_sensor_delay_ticks(kw.get("control_dt", EnvConfig.control_dt))
    return kw


def groups(plan: SuitePlan) -> list[tuple[dict[str, Any], list[Case]]]:
    """The cases that share env kwargs (a batch of seeds on one vector env), in suite order."""
    out: dict[str, tuple[dict[str, Any], list[Case]]] = {}
    for c in plan.cases:
        key = json.dumps(dict(c.env_kwargs), sort_keys=True, default=str)
        out.setdefault(key, (dict(c.env_kwargs), []))[1].append(c)
    return list(out.values())


def check_suite(specs: list[PolicySpec], plan: SuitePlan, log=None) -> None:
    """Fail fast: every (policy, case group) env builds and every agent fits it (a tuned baseline is tuned
    here, then read from its cache). Case by case, every policy on each: a run stopped during the tunings
    leaves the first cases tuned for every baseline (``--limit`` runs them from the cache)."""
    for _, cases in groups(plan):
        for spec in specs:
            t0 = time.perf_counter()
            env, _ = open_case(spec, case_env_kwargs(spec, cases[0], plan.env_id), plan.env_id)
            env.close()
            if log is not None and spec.is_baseline:
                what = cases[0].label if len(cases) == 1 else "the randomized episodes"
                log(f"[suite {plan.suite.name}] {spec.name} built for {what} in {time.perf_counter() - t0:.1f} s")


def run_suite(specs: list[PolicySpec], plan: SuitePlan, log=print, rows: list | None = None) -> list[dict[str, Any]]:
    """One row per (policy, case): the case, its seed and block, :func:`evaluation.run.episode_row`'s metrics
    and costs, the drawn scenario. ``rows`` is filled as groups finish (an interrupted run keeps them)."""
    rows = [] if rows is None else rows
    for spec in specs:
        for _, cases in groups(plan):
            t0 = time.perf_counter()
            kw = case_env_kwargs(spec, cases[0], plan.env_id)
            trajs, dt = rollout(spec, kw, [c.seed for c in cases], plan.deterministic, plan.env_id, batched=True)
            new = []
            for c, tr in zip(cases, trajs, strict=True):
                new.append({"suite": plan.suite.name, "env_id": plan.env_id, "policy": spec.name, "case": c.label,
                            "block": block(c), "in_training_box": c.in_training_box, "seed": c.seed,
                            **episode_row(tr), "control_dt": dt, "terminated": bool(tr["terminated"]),
                            **tr["drawn"]})
            rows.extend(new)
            what = cases[0].label if len(cases) == 1 else f"{len(cases)} episodes"
            log(f"[suite {plan.suite.name}] {spec.name:>18} {what}: J = {100 * np.mean([r['J'] for r in new]):.2f} % "
                f"({time.perf_counter() - t0:.1f} s)")
    return rows


# --------------------------------------------------------------------------------------------------
# verdicts


def _mean(rs, k) -> float:
    v = [r[k] for r in rs]
    return float(np.mean(v)) if v else float("nan")


def iqm(x) -> float:
    """Interquartile mean (the middle 50 %, scipy's trim_mean 0.25)."""
    from scipy.stats import trim_mean

    x = np.asarray(x, dtype=float)
    return float(trim_mean(x, 0.25)) if x.size else float("nan")


def verdict(rows: list[dict[str, Any]], specs: list[PolicySpec], reps: int = 2000) -> dict[str, Any]:
    """Per block: per case the best classical baseline and each non-baseline's win (:func:`evaluation.wins.wins`);
    on the randomized block the set's means with a 95 % bootstrap interval of the mean J, the best classical on
    the mean and each policy's win on it. ``passes`` per policy: every context case won (v0 suites), or the
    randomized mean won (rig-test); None where no classical baseline ran."""
    kinds = {s.name: s.is_baseline for s in specs}
    out: dict[str, Any] = {"rop_tolerance": ROP_TOLERANCE, "blocks": {}, "passes": {}}
    for blk in ("context", "nominal"):
        brs = [r for r in rows if r["block"] == blk]
        if not brs:
            continue
        cases = list(dict.fromkeys(r["case"] for r in brs))
        best = {c: best_rival([r for r in brs if r["case"] == c and kinds.get(r["policy"])]) for c in cases}
        for r in brs:
            b = best[r["case"]]
            r["best_classical"] = b["policy"] if b else None
            r["J_ratio"] = r["J"] / b["J"] if b and b["J"] > 0 else float("nan")
            r["wins"] = None if b is None or kinds.get(r["policy"]) else wins(r["J"], r["rop_ratio"], b["J"],
                                                                              b["rop_ratio"])
        per = []
        for s in specs:
            rs = [r for r in brs if r["policy"] == s.name]
            if not rs:
                continue
            e = {"policy": s.name, "baseline": s.is_baseline, "cases": len(rs), "J_mean": _mean(rs, "J"),
                 "J_iqm": iqm([r["J"] for r in rs]), **{k: _mean(rs, k) for k in _SUMMARY_KEYS}}
            ws = [r["wins"] for r in rs if r["wins"] is not None]
            e["wins"] = sum(ws) if ws else None
            e["ratios"] = [r["J_ratio"] for r in rs]
            per.append(e)
        bb = best_rival([{"J": e["J_iqm"], **e} for e in per if e["baseline"]])
        for e in per:
            e["J_iqm_ratio"] = e["J_iqm"] / bb["J_iqm"] if bb and bb["J_iqm"] > 0 else float("nan")
            if blk == "context" and not e["baseline"]:
                out["passes"][e["policy"]] = None if e["wins"] is None else e["wins"] == e["cases"]
        out["blocks"][blk] = {"cases": cases, "policies": per,
                              "best_classical_iqm": bb["policy"] if bb else None}
    rnd = [r for r in rows if r["block"] == "randomized"]
    if rnd:
        from .scoreboard.stats import interval

        per = []
        for s in specs:
            rs = sorted((r for r in rnd if r["policy"] == s.name), key=lambda r: r["seed"])
            if not rs:
                continue
            js = np.array([r["J"] for r in rs])
            ci = interval(js, "mean", reps).as_dict()
            per.append({"policy": s.name, "baseline": s.is_baseline, "episodes": len(rs), "J_mean": ci["value"],
                        "J_lo": ci["lo"], "J_hi": ci["hi"], "J_iqm": iqm(js),
                        **{k: _mean(rs, k) for k in _SUMMARY_KEYS}})
        bb = best_rival([{"J": e["J_mean"], **e} for e in per if e["baseline"]])
        for e in per:
            e["best_classical"] = bb["policy"] if bb else None
            e["J_ratio"] = e["J_mean"] / bb["J_mean"] if bb and bb["J_mean"] > 0 else float("nan")
            e["wins"] = None if bb is None or e["baseline"] else wins(e["J_mean"], e["rop_ratio"], bb["J_mean"],
                                                                      bb["rop_ratio"])
            if not e["baseline"]:
                out["passes"][e["policy"]] = e["wins"]
        out["blocks"]["randomized"] = {"policies": per, "best_classical": bb["policy"] if bb else None,
                                       "bootstrap_reps": reps}
    return out


_SUMMARY_KEYS = ("rop_ratio", *COST_NAMES, "J_start", "J_steady", "J_start_share", "min_table_rpm")


# --------------------------------------------------------------------------------------------------
# tables


def _f(v, fmt: str = "{:.2f}", scale: float = 1.0) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return fmt.format(v * scale) if isinstance(v, (int, float)) and math.isfinite(v) else "nan"


#: (key, header, format, scale) of the shared metric columns of every suite table.
COLUMNS = (
    ("rop_ratio", "ROP ratio", "{:.3f}", 1.0),
    ("cost", "cost (ticks)", "{:.1f}", 1.0),
    ("cost_reverse", "reverse", "{:.1f}", 1.0),
    ("cost_overspeed", "overspeed", "{:.1f}", 1.0),
    ("J_start", "J_start (%)", "{:.2f}", 100.0),
    ("J_steady", "J_steady (%)", "{:.2f}", 100.0),
    ("J_start_share", "J_start share", "{:.2f}", 1.0),
    ("min_table_rpm", "min table rpm", "{:.1f}", 1.0),
)


def case_table(rows: list[dict[str, Any]], blk: str) -> str:
    head = ["policy", "case", "J (%)", "J / best classical", *[h for _, h, _, _ in COLUMNS], "wins vs best classical"]
    lines = ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * (len(head) - 3) + "---|"]
    for r in rows:
        if r["block"] != blk:
            continue
        cells = [r["policy"], r["case"], _f(r["J"], scale=100.0), _f(r.get("J_ratio"))]
        cells += [_f(r[k], fmt, sc) for k, _, fmt, sc in COLUMNS]
        w = r.get("wins")
        cells.append("(classical)" if w is None and r.get("best_classical") else
                     f"{_f(w)} (vs {r.get('best_classical')})" if w is not None else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summary_table(v: dict[str, Any], blk: str) -> str:
    b = v["blocks"][blk]
    if blk == "randomized":
        head = ["policy", "episodes", "mean J (%) [95 % CI]", "IQM J (%)", f"J / {b['best_classical']}",
                *[f"mean {h}" for _, h, _, _ in COLUMNS], "passes (the set's mean)"]
    else:
        head = ["policy", "cases", "mean J (%)", "IQM J (%)", f"IQM / {b['best_classical_iqm']}'s",
                *[f"mean {h}" for _, h, _, _ in COLUMNS], "cases won vs best classical"]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 2) + "---|"]
    for e in b["policies"]:
        if blk == "randomized":
            cells = [e["policy"], str(e["episodes"]),
                     f"{_f(e['J_mean'], scale=100.0)} [{_f(e['J_lo'], scale=100.0)}, {_f(e['J_hi'], scale=100.0)}]",
                     _f(e["J_iqm"], scale=100.0), _f(e["J_ratio"])]
        else:
            cells = [e["policy"], str(e["cases"]), _f(e["J_mean"], scale=100.0), _f(e["J_iqm"], scale=100.0),
                     _f(e["J_iqm_ratio"])]
        cells += [_f(e[k], fmt, sc) for k, _, fmt, sc in COLUMNS]
        if e["baseline"]:
            cells.append("(classical)")
        elif blk == "randomized":
            cells.append(_f(e["wins"]))
        else:
            cells.append("–" if e["wins"] is None else f"{e['wins']}/{e['cases']}"
                         + (" (passes)" if e["wins"] == e["cases"] and blk == "context" else ""))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def tables(rows: list[dict[str, Any]], v: dict[str, Any], plan: SuitePlan) -> str:
    """The suite's Markdown tables, headed by the protocol's name and version and the suite."""
    out = [f"**{protocol_line()}**, suite `{plan.suite.name}` on `{plan.env_id}` ({len(plan.cases)} cases"
           + (f"; {plan.subset}" if plan.subset else "") + ")", ""]
    titles = {"randomized": "Randomized episodes (reserved test seeds)",
              "nominal": "Nominal rig at each paper WOB (inside the training box)",
              "context": "Per case"}
    for blk in ("randomized", "nominal", "context"):
        if blk not in v["blocks"]:
            continue
        out += [f"### {titles[blk]}", "", summary_table(v, blk), ""]
        if blk != "randomized":
            out += [case_table(rows, blk), ""]
    out.append(f"Wins (evaluation.wins): lower J and ROP ratio >= the rival's - {ROP_TOLERANCE}, against the best "
               "classical baseline evaluated (least J per case; on the randomized set, least mean J). cost: the "
               "episode's summed per-tick cost (ticks in violation: reverse table rotation + bit above 3 w_ref).")
    return "\n".join(out) + "\n"


CSV_COLUMNS = ("suite", "env_id", "policy", "case", "block", "in_training_box", "seed", *METRIC_NAMES, *COST_NAMES,
               "control_dt", "terminated", *DRAWN_COLUMNS, "best_classical", "J_ratio", "wins")


def write_csv(path, rows) -> None:
    import csv

    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(CSV_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in CSV_COLUMNS})


def write_json(path, rows, v, plan: SuitePlan, specs, command: str, wall_s: float) -> None:
    from drill_env.files import json_safe  # strict JSON: NaN -> null

    data = {**plan.as_dict(), "command": command, "wall_s": wall_s,
            "policies": [{"name": s.name, "kind": s.kind} for s in specs], "verdict": v, "rows": rows}
    path.write_text(json.dumps(json_safe(data), indent=1), encoding="utf-8")


def write_report(path, rows, v, plan: SuitePlan, specs, command: str, wall_s: float, partial: str = "") -> None:
    lines = [f"# Suite `{plan.suite.name}` ({protocol_line()})", "", f"Command: `{command}` ({wall_s:.0f} s)", ""]
    if partial:
        lines += [f"**Incomplete: {partial}.**", ""]
    if plan.subset:
        lines += [f"**A {plan.subset}.**", ""]
    lines += [f"{plan.suite.description}. Env `{plan.env_id}`; every policy on the same cases (env kwargs and "
              "reset seeds of `drill_env.protocol`).", "", "## Policies", ""]
    from .report import BASELINE_KINDS

    for s in specs:
        what = BASELINE_KINDS.get(s.kind, "agent" if s.kind == "agent" else s.kind)
        notes = "; ".join(dict.fromkeys(s.notes.values())) if s.is_baseline else s.describe(0.0)
        lines.append(f"- `{s.name}` ({what})" + (f": {notes}" if notes else ""))
    lines += ["", "## Results", "", tables(rows, v, plan), "", "Per-case rows: `results.csv`, all numbers: "
              "`results.json`."]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


__all__ = ["SUITE_ENV", "SuitePlan", "suite_plan", "run_suite", "check_suite", "verdict", "tables", "protocol_line",
           "SUITES"]
