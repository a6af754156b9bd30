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
(:func:`first_beat`); SB3's records carry no per-WOB ROP ratio yet, so the rule cannot be applied to them.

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
        return Progress(algo, [float(r["train_wall_s"]) for r in rows], [int(r["num_timesteps"]) for r in rows],
                        {w: [float(r[f"J_{w:g}kN"]) for r in rows] for w in wobs}, "eval_progress.csv")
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
