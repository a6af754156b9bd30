"""The classical baselines side by side on one bit-rock law: ``python -m evaluation.baseline_table`` (also
``python -m baselines.table``, its alias for one release).

    python -m evaluation.baseline_table [--wob-kn 100 120 140 160] [--rpm 100] [--policies pi dynwob ...]
                                        [--rig-episodes 50] [--seed 0] [--no-rig] [--from-sweeps DIR ...]
                                        [--out results/baselines_table]

Every policy meets every scenario through the env (``gymnasium.make_vec("DrillString-v0", num_envs=1,
wob_kn=W, rpm=R, friction_source="eq6")``: eq. (6) of the instantaneous WOB, the env's one law for every
policy), from the paper's start, for the env's 100 s horizon. The tuned baselines are tuned (or read from
the cache) for each scenario first. Then, if ``DrillStringRig-v0`` is registered, the same on its nominal
scenario (``randomize=None``) and over ``--rig-episodes`` seeded randomized episodes (reset seeds
``seed .. seed + n - 1``; every policy meets the same draws; the tuned ones tuned for the nominal WOB_ref
and omega_ref, with the rig's nominal actuators). ``--from-sweeps`` adds SoftSpeed / Z-Torque with the
best detuning of a ``python -m baselines.sweep --baseline ...`` run at each WOB. The least J of each row
group is the best classical baseline, marked in bold.

Writes ``table.md`` (the Markdown tables) and ``table.json`` (every number) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from baselines.registry import BASELINES, check_name, describe, make_baseline
from drill_env.rollout import run_episodes

PROG = "python -m evaluation.baseline_table"
DEFAULT_POLICIES = ("pi", "dynwob", "pi-tuned", "dynwob-tuned", "softspeed", "ztorque")
COLUMNS = (  # (metric, header, scale, format)
    ("J", "J %", 100.0, "{:.2f}"),
    ("stick_fraction", "stick %", 100.0, "{:.1f}"),
    ("max_bit_rpm", "max bit rpm", 1.0, "{:.0f}"),
    ("rop_ratio", "ROP ratio", 1.0, "{:.3f}"),
    ("max_torque_knm", "peak torque kN m", 1.0, "{:.1f}"),
    ("min_table_rpm", "min table rpm", 1.0, "{:.0f}"),
    ("max_torque_rate_knm_s", "peak dT/dt kN m/s", 1.0, "{:.0f}"),
    ("max_wob_rate_kn_s", "peak dWOB/dt kN/s", 1.0, "{:.0f}"),
    ("J_start", "J_start %", 100.0, "{:.2f}"),  # the J split (drill_env.metrics.j_split): first 5 s,
    ("J_steady", "J_steady %", 100.0, "{:.2f}"),  # t >= 20 s,
    ("J_start_share", "J_start share", 1.0, "{:.2f}"),  # the share of J from the first 5 s
)


def evaluate(name: str, env_id: str, env_kwargs: dict, num_envs: int = 1, seed: int = 0, log=None,
             params: dict | None = None, label: str | None = None) -> dict:
    """Metrics of baseline ``name`` (with ``params``) over ``num_envs`` episodes (means, each episode's J)."""
    made = {}
    params = dict(params or {})
    if name.endswith("-tuned"):
        params["log"] = log

    def build(venv):
        made["policy"] = make_baseline(name, venv, **params)
        return made["policy"]

    t0 = time.perf_counter()
    m = run_episodes(None, env_id=env_id, num_envs=num_envs, seed=seed, env_kwargs=env_kwargs, make_policy=build)
    row = {k: float(np.mean(m[k])) for k, *_ in COLUMNS}
    row["J_episodes"] = [float(v) for v in m["J"]]
    row["J_std"] = float(np.std(m["J"]))
    row["failed"] = int(np.sum(m["failed"]))
    row["policy"] = label or name
    row["design"] = describe(name, made["policy"])
    row["wall_s"] = time.perf_counter() - t0
    return row


def markdown(title: str, rows: list[dict]) -> str:
    best = min(range(len(rows)), key=lambda i: rows[i]["J"])
    head = "| policy | " + " | ".join(h for _, h, _, _ in COLUMNS) + " |"
    lines = [f"**{title}**", "", head, "|" + "---|" * (len(COLUMNS) + 1)]
    for i, r in enumerate(rows):
        cells = [fmt.format(r[k] * s) for k, _, s, fmt in COLUMNS]
        if len(r["J_episodes"]) > 1:
            cells[0] += f" ± {100 * r['J_std']:.2f}"
        name = r["policy"]
        if i == best:
            name, cells[0] = f"**{name}** (best)", f"**{cells[0]}**"
        if r["failed"]:
            name += f" ({r['failed']} failed)"
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    from drill_env.cli import OneLineErrorParser, limited

    p = OneLineErrorParser(prog=prog, description=__doc__.split("\n\n")[0])
    p.add_argument("--wob-kn", type=limited("wob_kn"), nargs="+", default=[100.0, 120.0, 140.0, 160.0])
    p.add_argument("--rpm", type=limited("rpm"), default=100.0)
    p.add_argument("--t-end", type=limited("t_end"), default=100.0, help="episode horizon, s")
    p.add_argument("--policies", nargs="+", default=list(DEFAULT_POLICIES), metavar="NAME",
                   help=f"baselines, of: {', '.join(BASELINES)}")
    p.add_argument("--rig-episodes", type=int, default=50, help="randomized DrillStringRig-v0 episodes")
    p.add_argument("--no-rig", action="store_true", help="skip the DrillStringRig-v0 rows")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--from-sweeps", nargs="*", default=[], metavar="DIR",
                   help="folders of `python -m baselines.sweep --baseline softspeed|ztorque --law eq6` runs: adds a "
                        "row '<baseline>-swept' per folder with that sweep's best parameters at each WOB (the "
                        "120 kN panel's for the rig rows)")
    p.add_argument("--out", default="results/baselines_table")
    return p


def swept_parameters(folder: str | Path, rpm: float, t_end: float = 100.0,
                     wobs=None) -> tuple[str, dict[float, dict]]:
    """(baseline, {WOB kN: its best parameters}) from a sweep's summary.json (eq. 6 panels, ``t_end``, ``rpm``).

    ValueError naming the folder and the reason if the sweep is not a softspeed/ztorque one at ``rpm`` over
    ``t_end``, or (given ``wobs``) has a best point at none of them; a one-line warning for the WOBs it lacks."""
    s = json.loads((Path(folder) / "summary.json").read_text())
    if not isinstance(s, dict) or not isinstance(s.get("config"), dict) or not isinstance(s.get("panels"), list):
        raise ValueError(f"--from-sweeps {folder}: summary.json is not a sweep summary (no config and panels)")
    base, axes = s.get("baseline", "pi"), s.get("axes", ["kp", "ki"])
    cfg = s["config"]
    if base not in ("softspeed", "ztorque") or cfg.get("rpm") != rpm or cfg.get("t_end") != t_end:
        raise ValueError(f"--from-sweeps {folder}: need a softspeed or ztorque sweep at {rpm:g} rpm over {t_end:g} s, "
                         f"got baseline {base!r}, {cfg.get('rpm')} rpm, {cfg.get('t_end')} s")
    best = {}
    for p in s["panels"]:
        if p.get("law") == "eq6" and p.get("kw_kns") == 0 and p.get("optimum"):
            best[float(p["wob_kn"])] = {a: float(p["optimum"][a]) for a in axes}
    if wobs is not None:
        missing = [w for w in wobs if w not in best]
        have = ", ".join(f"{w:g}" for w in sorted(best)) or "none"
        why = f"its eq. (6) panels (kw 0) with a best point are at WOB {have} kN"
        if len(missing) == len(wobs):
            raise ValueError(f"--from-sweeps {folder}: no row: {why}, none of --wob-kn "
                             + " ".join(f"{w:g}" for w in wobs))
        if missing:
            print(f"{PROG}: warning: --from-sweeps {folder}: no {base}-swept row at "
                  + ", ".join(f"{w:g}" for w in missing) + f" kN: {why}", file=sys.stderr)
    return base, best


def check_env_kwargs(env_id: str, kw: dict) -> None:
    """ValueError (naming the field) if ``gymnasium.make(env_id, **kw)`` would refuse ``kw``: checked before any
    work by the env's own validation (:class:`drill_env.env_config.EnvConfig`)."""
    import gymnasium as gym

    import drill_env  # noqa: F401
    from drill_env.env_config import EnvConfig

    EnvConfig(**{**gym.spec(env_id).kwargs, **kw})


def main(argv=None, prog: str = PROG) -> int:
    from drill_env.cli import guarded_main

    args = build_parser(prog).parse_args(argv)
    return guarded_main(prog, _run, args, prog, interrupted="interrupted; nothing written")


def _run(args, prog: str) -> int:
    from drill_env.cli import CLIError
    from drill_env.files import check_output_dir

    try:
        for n in args.policies:
            check_name(n)
        if args.rig_episodes < 1 or args.seed < 0:
            raise ValueError("--rig-episodes must be >= 1 and --seed >= 0")
        check_env_kwargs("DrillString-v0", {"wob_kn": args.wob_kn[0], "rpm": args.rpm, "t_end": args.t_end})
    except ValueError as exc:
        raise CLIError(str(exc).splitlines()[0]) from None
    import gymnasium as gym

    import drill_env  # noqa: F401

    rig = not args.no_rig and "DrillStringRig-v0" in gym.registry
    if rig:
        try:
            check_env_kwargs("DrillStringRig-v0", {"randomize": None, "t_end": args.t_end})
        except ValueError as exc:
            raise CLIError(f"DrillStringRig-v0: {exc}".splitlines()[0] + " (or --no-rig)") from None
    try:
        wobs = sorted({*args.wob_kn, *([120.0] if rig else [])})  # the rig rows take the 120 kN panel's
        swept = [swept_parameters(f, args.rpm, args.t_end, wobs) for f in args.from_sweeps]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        msg = str(exc) if str(exc).startswith("--from-sweeps") else f"--from-sweeps: {exc}"
        raise CLIError(msg.splitlines()[0]) from None
    out = check_output_dir(args.out, "--out", create=True)

    def extra_rows(env_id: str, kw: dict, wob: float, **more) -> list[dict]:
        rows = []
        for base, best in swept:
            if wob in best:
                rows.append(evaluate(base, env_id, kw, params=best[wob], label=f"{base}-swept", **more))
        return rows

    groups: list[tuple[str, list[dict]]] = []
    for w in args.wob_kn:
        kw = {"wob_kn": w, "rpm": args.rpm, "friction_source": "eq6", "t_end": args.t_end}
        rows = [evaluate(n, "DrillString-v0", kw, log=print) for n in args.policies]
        rows += extra_rows("DrillString-v0", kw, w)
        groups.append((f"DrillString-v0, WOB {w:g} kN, {args.rpm:g} rpm, eq. (6) law", rows))
        print(markdown(groups[-1][0], rows) + "\n", flush=True)
    if rig:
        nominal = {"randomize": None, "t_end": args.t_end}
        rows = [evaluate(n, "DrillStringRig-v0", nominal, log=print) for n in args.policies]
        rows += extra_rows("DrillStringRig-v0", nominal, 120.0)
        groups.append(("DrillStringRig-v0, nominal scenario (120 kN, 100 rpm, randomize=None), eq. (6) law", rows))
        print(markdown(groups[-1][0], rows) + "\n", flush=True)
        rnd = {"t_end": args.t_end}
        rows = [evaluate(n, "DrillStringRig-v0", rnd, num_envs=args.rig_episodes, seed=args.seed, log=print)
                for n in args.policies]
        rows += extra_rows("DrillStringRig-v0", rnd, 120.0, num_envs=args.rig_episodes, seed=args.seed)
        groups.append((f"DrillStringRig-v0, {args.rig_episodes} randomized episodes (seeds {args.seed}.."
                       f"{args.seed + args.rig_episodes - 1}; mean ± sd of J), eq. (6) law", rows))
        print(markdown(groups[-1][0], rows) + "\n", flush=True)
    text = "# Classical baselines, one bit-rock law (eq. 6 of the instantaneous WOB)\n\n"
    text += "\n\n".join(markdown(t, r) for t, r in groups) + "\n\n"
    text += "Designs:\n\n" + "\n".join(
        f"- {t}: `{r['policy']}` {r['design']}" for t, rows in groups for r in rows
        if r["policy"] in ("pi-tuned", "dynwob-tuned", "softspeed", "ztorque", "softspeed-swept",
                           "ztorque-swept")) + "\n"
    (out / "table.md").write_text(text)
    (out / "table.json").write_text(json.dumps([{"title": t, "rows": r} for t, r in groups], indent=1))
    print(f"written: {out / 'table.md'}, {out / 'table.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
