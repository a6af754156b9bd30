"""What ``evaluate.py`` writes: the per-episode CSV, the Markdown table of means, the bit-speed and J plots,
and the Markdown report linking them."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.plan import DRAWN_COLUMNS, EvalPlan, PolicySpec

#: The safety cost and J-split columns every table ends with (evaluate's tables and the scoreboard's).
COST_SPLIT_COLUMNS = (
    ("cost", "cost (ticks)", "{:.1f}"),
    ("cost_reverse", "cost: reverse", "{:.1f}"),
    ("cost_overspeed", "cost: overspeed", "{:.1f}"),
    ("J_start", "J_start (%)", "{:.2f}"),
    ("J_steady", "J_steady (%)", "{:.2f}"),
    ("J_start_share", "J_start share", "{:.2f}"),
)
TABLE_COLUMNS = (  # (metric, header, format)
    ("J", "J (%)", "{:.2f}"),
    ("stick_fraction", "stick fraction", "{:.3f}"),
    ("max_bit_rpm", "max bit rpm", "{:.1f}"),
    ("severity", "severity", "{:.3f}"),
    ("max_torque_knm", "max table torque (kN·m)", "{:.2f}"),
    ("mean_wob_kn", "mean WOB (kN)", "{:.1f}"),
    ("rop_ratio", "ROP ratio", "{:.3f}"),
    *COST_SPLIT_COLUMNS,
)
#: Columns shown in percent (fractions in the data).
PERCENT = ("J", "J_start", "J_steady")


#: How the report names each classical baseline (:mod:`baselines.registry`).
BASELINE_KINDS = {
    "pi": "PI, Table 3 gains",
    "dynwob": "PI + dynamic WOB, section 4.3 gains",
    "fig6": "PI, Figure 6 gains",
    "pi-tuned": "PI tuned on the kernel for the case's nominal scenario and law",
    "dynwob-tuned": "PI + dynamic WOB tuned on the kernel for the case's nominal scenario and law",
    "softspeed": "SoftSpeed impedance-tuned PI (Kyllingstad & Nessjoen 2009)",
    "ztorque": "Z-Torque / soft-torque feedback (Dwars 2015; Javanmardi & Gaspard 1992)",
    "observer-lqr": "Kalman filter + scheduled LQR on the FE model (model-based)",
    "observer-lqr-tuned": "Kalman filter + scheduled LQR, knobs tuned through the env for the case's nominal scenario",
}


def markdown_table(summary: list[dict[str, Any]]) -> str:
    head = ["policy", "WOB (kN)", "rpm"] + [h for _, h, _ in TABLE_COLUMNS]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---"] * 3 + ["---:"] * len(TABLE_COLUMNS)) + "|",
    ]
    for s in summary:
        cells = [s["policy"], f"{s['wob_kn']:g}", f"{s['rpm']:g}"]
        for k, _, fmt in TABLE_COLUMNS:
            v = s.get(k, float("nan")) * (100.0 if k in PERCENT else 1.0)
            cells.append(fmt.format(v) if math.isfinite(v) else "nan")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    from drill_env.metrics import METRIC_NAMES
    from evaluation.run import COST_NAMES

    cols = [
        "policy",
        "wob_kn",
        "rpm",
        "episode",
        *METRIC_NAMES,
        *COST_NAMES,
        "control_dt",
        "seed",
        "terminated",
        *DRAWN_COLUMNS,
    ]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in cols})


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
    handles, labels = axes[0][0].get_legend_handles_labels()  # one legend beside the panels, not over a trace
    fig.legend(handles, labels, fontsize=8, loc="center left", bbox_to_anchor=(1.0, 0.5), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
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
    missing = {"J": float("nan"), "J_std": 0.0}  # a case an interrupted run did not reach
    for k, spec in enumerate(specs):
        vals = [100 * by.get((spec.name, w, r), missing)["J"] for r in rpms for w in wobs]
        errs = [100 * by.get((spec.name, w, r), missing)["J_std"] for r in rpms for w in wobs]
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
    """Plain statements of where each agent (or user policy) stands against the baselines, per scenario, and
    whether it wins against the best classical baseline under the one rule (:mod:`evaluation.wins`)."""
    from evaluation.wins import ROP_TOLERANCE, best_rival, wins

    by = {(s["policy"], s["wob_kn"], s["rpm"]): s for s in summary}
    notes = []
    base = [s for s in specs if s.is_baseline]
    for spec in specs:
        if spec.is_baseline:
            continue
        for s in summary:
            if s["policy"] != spec.name:
                continue
            dwob = 100.0 * (s["mean_wob_kn"] / s["wob_kn"] - 1.0)
            parts = [
                f"J {100 * s['J']:.2f} %, mean WOB {s['mean_wob_kn']:.1f} kN ({dwob:+.1f} % of WOB_ref), "
                f"ROP ratio {s['rop_ratio']:.3f}"
            ]
            rivals = [r for r in (by.get((b.name, s["wob_kn"], s["rpm"])) for b in base) if r is not None]
            for r in rivals:
                verdict = "better than" if s["J"] < r["J"] else "worse than"
                parts.append(f"{verdict} `{r['policy']}` (J {100 * r['J']:.2f} %, ROP ratio {r['rop_ratio']:.3f})")
            best = best_rival(rivals)
            if best is not None:
                ok = wins(s["J"], s["rop_ratio"], best["J"], best["rop_ratio"])
                parts.append(f"{'wins' if ok else 'does not win'} against the best classical `{best['policy']}` "
                             f"(lower J and ROP ratio >= its - {ROP_TOLERANCE})")
            notes.append(f"- **{spec.name}** at {s['wob_kn']:g} kN / {s['rpm']:g} rpm: " + "; ".join(parts) + ".")
    return notes


def law_name(source: str) -> str:
    """How the report names the env's ``friction_source``."""
    return {
        "eq6": "eq. (6) of the instantaneous WOB",
        "table2": "the Table 2 constants of WOB_ref (the paper's law for its constant-WOB PI runs)",
    }.get(source, repr(source))


def md_link(target: Path, start: Path) -> str:
    """The Markdown link target of ``target`` from a file in folder ``start``: relative, POSIX, and
    percent-encoded (spaces, non-ASCII, parentheses...) so that every Markdown renderer resolves it."""
    import os
    from urllib.parse import quote

    rel = Path(os.path.relpath(Path(target).resolve(), Path(start).resolve())).as_posix()
    return quote(rel, safe="/-_.~")


def write_report(
    out: Path,
    summary,
    specs: list[PolicySpec],
    plan: EvalPlan,
    command: str,
    plots: bool,
    path: Path | None = None,
    *,
    warnings: list[str] | None = None,
    partial: str = "",
    animations: list[Path] | None = None,
) -> Path:
    """Markdown report at ``path`` (default ``out/report.md``) linking the CSV and plots in ``out``; links are
    relative to the report's folder and percent-encoded (:func:`md_link`), so a temporary file written beside
    the final one has the same links.
    ``warnings`` (e.g. an agent run off its training interface) are listed at the top; ``partial`` says what
    an interrupted run did not do."""
    wobs, rpms = plan.wobs, plan.rpms
    path = Path(path) if path is not None else out / "report.md"
    path.parent.mkdir(parents=True, exist_ok=True)

    def link(name: str) -> str:
        return md_link(out / name, path.parent)

    lines = [
        f"# {plan.env_id}: policies compared on the same scenarios",
        "",
        f"Command: `{command}`",
        "",
    ]
    if partial:
        lines += [f"**Incomplete: {partial}.**", ""]
    if warnings:
        lines += ["## Warnings", "", *[f"- **{w}**" for w in warnings], ""]
    lines += [
        f"Scenario: WOB_ref {', '.join(f'{w:g}' for w in wobs)} kN; "
        f"omega_ref {', '.join(f'{r:g}' for r in rpms)} rpm; "
        f"{plan.t_end:g} s from free rotation at the env's initial speed (paper section 4.1); "
        f"{plan.episodes} "
        f"episode(s) per case, reset seeds {plan.seed}..{plan.seed + plan.episodes - 1}"
        + (f"; domain randomization {plan.randomize}" if plan.randomize else "; no randomization")
        + f". Bit-rock law, the same for every policy: {law_name(plan.extra.get('friction_source', 'eq6'))}"
        + ". Metrics: `drill_env.metrics` over the whole episode (J is eq. 5 in percent).",
        "",
        "## Policies",
        "",
    ]
    for spec in specs:
        dts = sorted({s["control_dt"] for s in summary if s["policy"] == spec.name})
        if not spec.is_baseline:
            lines.append(
                f"- `{spec.name}`: {spec.describe(wobs[0])}; control tick {', '.join(f'{d:g}' for d in dts)} s"
            )
        else:
            gains = "; ".join(f"{w:g} kN: {spec.describe(w)}" for w in wobs)
            what = BASELINE_KINDS.get(spec.kind, spec.kind)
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
    if animations:
        lines += ["## Episode animations", ""]
        lines += [f"![episode animation]({md_link(a, path.parent)})" for a in animations]
        lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
