"""Evaluate policies side by side on DrillString-v0: the paper's PI and dynamic-WOB baselines and SB3 agents.

Examples::

    python evaluate.py --policy pi dynwob agents/pretrained/sac --out results/eval_demo
    python evaluate.py --policy pi runs/sac_20250101-120000 --wob-kn 120 --episodes 4 --randomize

Every policy runs on exactly the same scenarios (WOB_ref, omega_ref, initial state, horizon) and reset
seeds. ``pi`` uses Table 3's gains for each WOB, ``dynwob`` section 4.3's gains and K_w. A saved agent is
run with the agent-interface env kwargs it was trained with (control tick, observation mode, action
scaling: ``env_kwargs`` of its ``config.yml``) and its VecNormalize statistics (frozen), on the evaluated
scenario. Metrics are drill_env.metrics over the whole episode.

Writes to ``--out``: ``results.csv`` (one row per policy, WOB, rpm, episode), ``table.md`` (means over
episodes), ``bit_rpm.png`` (bit speed vs time, one panel per WOB), ``J_bar.png`` and ``report.md``
linking them. Exit code 2 with one ``error:`` line on bad input.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.runs import (
    CLIError,
    LoadedAgent,
    OneLineErrorParser,
    check_spaces,
    command_line,
    load_agent,
    make_env,
    parse_kv,
)

BASELINES = ("pi", "dynwob", "fig6")
#: The paper's Figure 6 PI (K_p = 200 N m s, K_i = 100 N m; J = 81.5 % at 120 kN), the same at every WOB.
FIG6_GAINS = {"kp": 200.0, "ki": 100.0, "kw": 0.0}
DEFAULT_WOB_KN = (100.0, 120.0, 140.0, 160.0)
#: Domain randomization used by ``--randomize`` without values (passed as the env's ``randomize`` kwarg).
DEFAULT_RANDOMIZE: dict[str, Any] = {"friction_scale": 0.1}

DRAWN_COLUMNS = ("drawn_wob_kn", "drawn_rpm", "drawn_initial_rpm", "scale_a1", "scale_a2", "scale_beta")
TABLE_COLUMNS = (  # (metric, header, format)
    ("J", "J (%)", "{:.2f}"),
    ("stick_fraction", "stick fraction", "{:.3f}"),
    ("max_bit_rpm", "max bit rpm", "{:.1f}"),
    ("severity", "severity", "{:.3f}"),
    ("max_torque_knm", "max table torque (kN·m)", "{:.2f}"),
    ("mean_wob_kn", "mean WOB (kN)", "{:.1f}"),
    ("rop_ratio", "ROP ratio", "{:.3f}"),
)



def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(
        prog="evaluate.py",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--policy",
        nargs="+",
        required=True,
        metavar="POLICY",
        help="pi (Table 3 gains), dynwob (section 4.3), fig6 (Figure 6 PI: Kp 200, Ki 100), or a run folder, "
        "pretrained folder or model .zip (any mix)",
    )
    p.add_argument("--wob-kn", nargs="+", type=float, default=list(DEFAULT_WOB_KN), help="WOB_ref values, kN")
    p.add_argument("--rpm", nargs="+", type=float, default=[100.0], help="omega_ref values, rpm")
    p.add_argument("--episodes", type=int, default=1, help="episodes per policy and scenario")
    p.add_argument("--seed", type=int, default=0, help="reset seed of episode 0 (episode e uses seed + e)")
    p.add_argument(
        "--randomize",
        nargs="*",
        metavar="KEY=VALUE",
        default=None,
        help="domain randomization (the env's randomize kwarg); without values: "
        + ", ".join(f"{k}={v}" for k, v in DEFAULT_RANDOMIZE.items()),
    )
    p.add_argument("--t-end", type=float, default=100.0, help="episode horizon, s (the paper's 100 s)")
    p.add_argument(
        "--env-kwargs",
        nargs="*",
        metavar="KEY=VALUE",
        default=[],
        help="extra env kwargs for every policy (e.g. initial_rpm=70)",
    )
    p.add_argument("--out", help="output folder (default results/eval_<policies>)")
    p.add_argument("--stochastic", action="store_true", help="sample agents' actions instead of their mean")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument(
        "--report",
        metavar="MD",
        help="also write the report here (links relative to it), e.g. results/report.md for make demo",
    )
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"))
    return p


# --------------------------------------------------------------------------------------------------
# policies


@dataclass
class PolicySpec:
    name: str
    kind: str  #: "pi", "dynwob" or "agent"
    agent: LoadedAgent | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)  #: interface env kwargs (agents)

    def describe(self, wob_kn: float) -> str:
        if self.kind == "agent":
            a = self.agent
            return f"{a.algo.upper()} agent `{a.path}`, env kwargs {a.env_kwargs or '{}'}"
        from baselines import paper_gains

        g = FIG6_GAINS if self.kind == "fig6" else paper_gains(wob_kn, policy=self.kind)
        s = f"K_p = {g['kp']:g} N·m·s, K_i = {g['ki']:g} N·m"
        if self.kind == "dynwob":
            s += f", K_w = {g['kw']:g} kN·s/rad"
        return s

    def controller(self, wob_kn: float, env=None):
        """The policy object for one scenario (baselines: the paper's gains and ``env``'s action mapping)."""
        if self.kind == "agent":
            return self.agent
        from baselines import DynamicWOBPolicy, PIPolicy, paper_gains

        try:
            g = FIG6_GAINS if self.kind == "fig6" else paper_gains(wob_kn, policy=self.kind)
        except (ValueError, KeyError) as exc:
            raise CLIError(f"--policy {self.kind}: {exc}") from None
        if self.kind == "dynwob":
            cls, gains = DynamicWOBPolicy, g
        else:
            cls, gains = PIPolicy, {"kp": g["kp"], "ki": g["ki"]}
        return cls.for_env(env, **gains) if env is not None else cls(**gains)


def resolve_policies(names: list[str], device: str) -> list[PolicySpec]:
    specs: list[PolicySpec] = []
    used: set[str] = set()
    for name in names:
        if name in BASELINES:
            spec = PolicySpec(name, name)
        else:
            agent = load_agent(name, device=device)
            spec = PolicySpec(agent.name, "agent", agent, dict(agent.env_kwargs))
        base, k = spec.name, 2
        while spec.name in used:
            spec.name = f"{base}_{k}"
            k += 1
        used.add(spec.name)
        specs.append(spec)
    return specs


# --------------------------------------------------------------------------------------------------
# episodes


def rollout(spec: PolicySpec, env_kwargs: dict[str, Any], seeds: list[int], deterministic: bool = True):
    """Episodes of one policy on one scenario: (trajectories, omega_ref, wob_ref, control_dt)."""
    from agents.callbacks import run_episode

    env = make_env(env_kwargs)
    try:
        if spec.kind == "agent":
            check_spaces(spec.agent, env)
        policy = spec.controller(float(env_kwargs.get("wob_kn", 120.0)), env)
        u = env.unwrapped
        trajs = []
        for s in seeds:
            traj = run_episode(env, policy, seed=s, deterministic=deterministic)
            traj["drawn"] = _drawn_scenario(u)
            traj["omega_ref"], traj["wob_ref"] = float(u.omega_ref), float(u.wob_ref)
            trajs.append(traj)
        dt = float(getattr(u, "control_dt", env_kwargs.get("control_dt", float("nan"))))
        return trajs, float(u.omega_ref), float(u.wob_ref), dt
    finally:
        env.close()


def _drawn_scenario(u) -> dict[str, float]:
    """The episode's actual scenario (after any randomization): WOB_ref, omega_ref, friction scales."""
    sc = getattr(u, "scenario", None)
    fr = getattr(u, "friction", None)
    return {
        "drawn_wob_kn": float(sc.wob_kn) if sc is not None else float("nan"),
        "drawn_rpm": float(sc.rpm) if sc is not None else float("nan"),
        "drawn_initial_rpm": float(sc.initial_rpm) if sc is not None else float("nan"),
        "scale_a1": float(getattr(fr, "scale_a1", float("nan"))),
        "scale_a2": float(getattr(fr, "scale_a2", float("nan"))),
        "scale_beta": float(getattr(fr, "scale_beta", float("nan"))),
    }


def evaluate(
    specs: list[PolicySpec],
    wobs: list[float],
    rpms: list[float],
    episodes: int,
    seed: int,
    randomize: dict | None,
    t_end: float,
    extra: dict[str, Any],
    deterministic: bool = True,
    log=print,
):
    """Run everything; returns (rows for the CSV, trajectories of episode 0 keyed by (policy, wob, rpm))."""
    from agents.callbacks import episode_metrics

    rows: list[dict[str, Any]] = []
    curves: dict[tuple[str, float, float], dict[str, np.ndarray]] = {}
    seeds = [seed + e for e in range(episodes)]
    for spec in specs:
        for wob in wobs:
            for rpm in rpms:
                kw = {**spec.env_kwargs, **extra, "wob_kn": wob, "rpm": rpm, "t_end": t_end}
                if randomize:
                    kw["randomize"] = randomize
                t0 = time.perf_counter()
                trajs, w_ref, wob_ref, dt = rollout(spec, kw, seeds, deterministic)
                for e, traj in enumerate(trajs):
                    m = episode_metrics(traj, traj.get("omega_ref", w_ref), traj.get("wob_ref", wob_ref))
                    rows.append(
                        {
                            "policy": spec.name,
                            "wob_kn": wob,
                            "rpm": rpm,
                            "episode": e,
                            **m,
                            "control_dt": dt,
                            "seed": seeds[e],
                            "terminated": bool(traj["terminated"]),
                            **traj["drawn"],
                        }
                    )
                curves[(spec.name, wob, rpm)] = trajs[0]
                js = [r["J"] for r in rows[-len(trajs) :]]
                log(
                    f"[eval] {spec.name:>12} WOB {wob:g} kN, {rpm:g} rpm: J = {100 * np.mean(js):.2f} % "
                    f"({len(trajs)} ep, {time.perf_counter() - t0:.1f} s)"
                )
    return rows, curves


# --------------------------------------------------------------------------------------------------
# outputs


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Means over episodes per (policy, wob, rpm), in first-seen order."""
    from drill_env.metrics import METRIC_NAMES

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["wob_kn"], r["rpm"]), []).append(r)
    out = []
    for (pol, wob, rpm), rs in groups.items():
        s = {"policy": pol, "wob_kn": wob, "rpm": rpm, "episodes": len(rs), "control_dt": rs[0]["control_dt"]}
        for k in METRIC_NAMES:
            s[k] = float(np.mean([r[k] for r in rs]))
        s["J_std"] = float(np.std([r["J"] for r in rs]))
        out.append(s)
    return out


def markdown_table(summary: list[dict[str, Any]]) -> str:
    head = ["policy", "WOB (kN)", "rpm"] + [h for _, h, _ in TABLE_COLUMNS]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---"] * 3 + ["---:"] * len(TABLE_COLUMNS)) + "|",
    ]
    for s in summary:
        cells = [s["policy"], f"{s['wob_kn']:g}", f"{s['rpm']:g}"]
        for k, _, fmt in TABLE_COLUMNS:
            v = s[k] * (100.0 if k == "J" else 1.0)
            cells.append(fmt.format(v) if math.isfinite(v) else "nan")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    from drill_env.metrics import METRIC_NAMES

    cols = [
        "policy",
        "wob_kn",
        "rpm",
        "episode",
        *METRIC_NAMES,
        "control_dt",
        "seed",
        "terminated",
        *DRAWN_COLUMNS,
    ]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in cols})


def plot_bit_rpm(path: Path, curves, specs, wobs, rpms) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drill_env.params import RAD_S_TO_RPM

    nr, nc = len(rpms), len(wobs)
    fig, axes = plt.subplots(nr, nc, figsize=(4.2 * nc, 3.2 * nr), squeeze=False, sharex=True)
    for i, rpm in enumerate(rpms):
        for j, wob in enumerate(wobs):
            ax = axes[i][j]
            for spec in specs:
                tr = curves.get((spec.name, wob, rpm))
                if tr is not None:
                    ax.plot(tr["t"], tr["omega_bit"] * RAD_S_TO_RPM, lw=0.8, label=spec.name)
            ax.axhline(rpm, color="k", lw=0.6, ls="--")
            ax.set_title(f"WOB {wob:g} kN, {rpm:g} rpm", fontsize=10)
            if i == nr - 1:
                ax.set_xlabel("t (s)")
            if j == 0:
                ax.set_ylabel("bit speed (rpm)")
    axes[0][0].legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_j_bars(path: Path, summary, specs, wobs, rpms) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"{w:g} kN" + (f"\n{r:g} rpm" if len(rpms) > 1 else "") for r in rpms for w in wobs]
    x = np.arange(len(labels))
    width = 0.8 / max(len(specs), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(labels)), 3.8))
    by = {(s["policy"], s["wob_kn"], s["rpm"]): s for s in summary}
    for k, spec in enumerate(specs):
        vals = [100 * by[(spec.name, w, r)]["J"] for r in rpms for w in wobs]
        errs = [100 * by[(spec.name, w, r)]["J_std"] for r in rpms for w in wobs]
        bars = ax.bar(
            x + (k - (len(specs) - 1) / 2) * width,
            vals,
            width,
            yerr=errs if any(errs) else None,
            label=spec.name,
        )
        ax.bar_label(bars, fmt="%.1f", fontsize=7)
    ax.set_xticks(x, labels)
    ax.set_ylabel("J (%)")
    ax.set_title("Mean bit-speed deviation J (eq. 5) per policy and WOB")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def comparison_notes(summary, specs) -> list[str]:
    """Plain statements of where each agent stands against the baselines, per scenario."""
    by = {(s["policy"], s["wob_kn"], s["rpm"]): s for s in summary}
    notes = []
    base = [s for s in specs if s.kind != "agent"]
    for spec in specs:
        if spec.kind != "agent":
            continue
        for s in summary:
            if s["policy"] != spec.name:
                continue
            dwob = 100.0 * (s["mean_wob_kn"] / s["wob_kn"] - 1.0)
            parts = [
                f"J {100 * s['J']:.2f} %, mean WOB {s['mean_wob_kn']:.1f} kN ({dwob:+.1f} % of WOB_ref), "
                f"ROP ratio {s['rop_ratio']:.3f}"
            ]
            for b in base:
                r = by.get((b.name, s["wob_kn"], s["rpm"]))
                if r is None:
                    continue
                verdict = "better than" if s["J"] < r["J"] else "worse than"
                parts.append(f"{verdict} `{b.name}` (J {100 * r['J']:.2f} %, ROP ratio {r['rop_ratio']:.3f})")
            notes.append(f"- **{spec.name}** at {s['wob_kn']:g} kN / {s['rpm']:g} rpm: " + "; ".join(parts) + ".")
    return notes


def write_report(
    out: Path, summary, specs, wobs, rpms, args, command: str, plots: bool, path: Path | None = None
) -> Path:
    """Markdown report at ``path`` (default ``out/report.md``) linking the CSV and plots in ``out``."""
    import os

    path = Path(path) if path is not None else out / "report.md"
    path.parent.mkdir(parents=True, exist_ok=True)

    def link(name: str) -> str:
        return Path(os.path.relpath(out / name, path.parent)).as_posix()

    lines = [
        "# DrillString-v0: policies compared on the paper's scenarios",
        "",
        f"Command: `{command}`",
        "",
        f"Scenario: WOB_ref {', '.join(f'{w:g}' for w in wobs)} kN; "
        f"omega_ref {', '.join(f'{r:g}' for r in rpms)} rpm; "
        f"{args.t_end:g} s from free rotation at the env's initial speed (paper section 4.1); "
        f"{args.episodes} "
        f"episode(s) per case, reset seeds {args.seed}..{args.seed + args.episodes - 1}"
        + (f"; domain randomization {args.randomize_dict}" if args.randomize_dict else "; no randomization")
        + ". Metrics: `drill_env.metrics` over the whole episode (J is eq. 5 in percent).",
        "",
        "## Policies",
        "",
    ]
    for spec in specs:
        dts = sorted({s["control_dt"] for s in summary if s["policy"] == spec.name})
        if spec.kind == "agent":
            lines.append(
                f"- `{spec.name}`: {spec.describe(wobs[0])}; control tick {', '.join(f'{d:g}' for d in dts)} s"
            )
        else:
            gains = "; ".join(f"{w:g} kN: {spec.describe(w)}" for w in wobs)
            what = {
                "pi": "PI, Table 3 gains",
                "dynwob": "PI + dynamic WOB, section 4.3 gains",
                "fig6": "PI, Figure 6 gains",
            }[spec.kind]
            lines.append(f"- `{spec.name}` ({what}): {gains}; control tick {', '.join(f'{d:g}' for d in dts)} s")
    lines += [
        "",
        "## Results",
        "",
        markdown_table(summary),
        "",
        f"Per-episode rows: [results.csv]({link('results.csv')}). Lower WOB buys smoothness at the cost of drilling "
        "speed: compare mean WOB and ROP ratio (mean WOB·ω_b over WOB_ref·ω_ref) alongside J.",
        "",
    ]
    notes = comparison_notes(summary, specs)
    if notes:
        lines += ["## Where the agents stand", "", *notes, ""]
    if plots:
        lines += [
            "## Plots",
            "",
            f"![bit speed vs time]({link('bit_rpm.png')})",
            "",
            f"![J per policy and WOB]({link('J_bar.png')})",
            "",
        ]
    path.write_text("\n".join(lines))
    return path


# --------------------------------------------------------------------------------------------------


def run(args) -> int:
    if args.episodes < 1:
        raise CLIError(f"--episodes = {args.episodes} is out of range; allowed: integer >= 1")
    if not (math.isfinite(args.t_end) and args.t_end > 0):
        raise CLIError(f"--t-end = {args.t_end} is out of range; allowed: (0, inf) s")
    extra = parse_kv(args.env_kwargs, "--env-kwargs")
    for k in ("wob_kn", "rpm", "t_end", "randomize"):
        if k in extra:
            raise CLIError(f"--env-kwargs: set {k} with its own option, not through --env-kwargs")
    randomize = None
    if args.randomize is not None:
        randomize = parse_kv(args.randomize, "--randomize") or dict(DEFAULT_RANDOMIZE)
    args.randomize_dict = randomize
    specs = resolve_policies(args.policy, args.device)
    # fail fast: every (policy, WOB, rpm) env builds and every agent fits it, before any episode runs
    for spec in specs:
        for wob in args.wob_kn:
            for rpm in args.rpm:
                kw = {**spec.env_kwargs, **extra, "wob_kn": wob, "rpm": rpm, "t_end": args.t_end}
                if randomize:
                    kw["randomize"] = randomize
                env = make_env(kw)
                if spec.kind == "agent":
                    check_spaces(spec.agent, env)
                else:
                    spec.controller(wob, env)
                env.close()
    out = Path(args.out) if args.out else Path("results") / ("eval_" + "_".join(s.name for s in specs))
    out.mkdir(parents=True, exist_ok=True)
    rows, curves = evaluate(
        specs,
        args.wob_kn,
        args.rpm,
        args.episodes,
        args.seed,
        randomize,
        args.t_end,
        extra,
        deterministic=not args.stochastic,
    )
    summary = summarize(rows)
    table = markdown_table(summary)
    write_csv(out / "results.csv", rows)
    (out / "table.md").write_text(table)
    plots = not args.no_plots
    if plots:
        plot_bit_rpm(out / "bit_rpm.png", curves, specs, args.wob_kn, args.rpm)
        plot_j_bars(out / "J_bar.png", summary, specs, args.wob_kn, args.rpm)
    command = args.command
    report = write_report(out, summary, specs, args.wob_kn, args.rpm, args, command, plots)
    if args.report:
        extra_report = write_report(out, summary, specs, args.wob_kn, args.rpm, args, command, plots,
                                    path=Path(args.report))
        print(f"report: {extra_report}")
    print()
    print(table)
    print(
        f"written: {out / 'results.csv'}, {out / 'table.md'}, {report}"
        + (f", {out / 'bit_rpm.png'}, {out / 'J_bar.png'}" if plots else "")
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.command = command_line("evaluate.py", None if argv is None else list(argv))
    try:
        return run(args)
    except CLIError as exc:
        print(f"evaluate.py: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
