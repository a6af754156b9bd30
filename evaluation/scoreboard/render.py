"""What the scoreboard writes: the Markdown report and its tables, the per-episode CSV, the JSON board and
the plots (J per WOB with intervals; bit-rpm traces of the best agent against the best baseline)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from drill_env.metrics import METRIC_NAMES
from evaluation.plan import DRAWN_COLUMNS
from evaluation.report import BASELINE_KINDS, COST_SPLIT_COLUMNS, PERCENT, law_name, md_link
from evaluation.run import COST_NAMES

#: Columns of the (a) table after policy and WOB: (key, header, format); J-like keys are fractions.
AGENT_COLUMNS = (
    ("J", "J (%)", "{:.2f}"),
    ("J_ratio", "J / best classical", "{:.2f}"),
    ("J_star_ratio", "J / J*", "{:.2f}"),
    ("rop_ratio", "ROP ratio", "{:.3f}"),
    ("max_torque_knm", "peak torque (kN·m)", "{:.1f}"),
    ("min_table_rpm", "min table rpm", "{:.1f}"),
    ("min_bit_rpm", "min bit rpm", "{:.1f}"),
    ("max_torque_rate_knm_s", "peak \\|dT/dt\\| (kN·m/s)", "{:.0f}"),
    ("max_wob_rate_kn_s", "peak \\|dWOB/dt\\| (kN/s)", "{:.0f}"),
    *COST_SPLIT_COLUMNS,
)
CSV_COLUMNS = ("section", "env_id", "policy", "wob_kn", "rpm", "episode", "seed", *METRIC_NAMES, *COST_NAMES,
               "control_dt",
               "terminated", *DRAWN_COLUMNS)


def _seeds(n: int) -> str:
    return f"{n} seed" + ("" if n == 1 else "s")


def _fmt(fmt: str, v, scale: float = 1.0) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return fmt.format(v * scale)


def _pct(e: dict[str, float] | None) -> str:
    """An estimate {value, lo, hi} (fractions) as 'v [lo, hi]' in percent."""
    if not e or e.get("value") is None:
        return "–"
    if e.get("lo") is None:  # too few seeds for an interval
        return f"{100 * e['value']:.2f} [n/a]"
    return f"{100 * e['value']:.2f} [{100 * e['lo']:.2f}, {100 * e['hi']:.2f}]"


def _labels(board: dict[str, Any], env_key: str) -> dict[str, str]:
    """Policy name -> name with its tags (warm-started, trained on ...), for plot legends."""
    return {p["name"]: p["name"] + p.get(env_key, "") for p in board["policies"]}


def _cells(board: dict[str, Any], env_key: str) -> dict[str, str]:
    """Policy name -> its table cell: the name in code font, then its tags."""
    return {p["name"]: f"`{p['name']}`{p.get(env_key, '')}" for p in board["policies"]}


def _cell(cells: dict[str, str], name: str) -> str:
    return cells.get(name, f"`{name}`")


def _section(board: dict[str, Any], section: str) -> tuple[dict[str, Any], str]:
    """(the case section, its label key): ``"v0"`` or ``"rig"`` (the rig's nominal scenario)."""
    if section == "v0":
        return board["v0"], "label_v0"
    if section == "rig":
        return board["rig"]["nominal"], "label_rig"
    raise ValueError(f"section = {section!r} is not allowed; allowed: v0, rig")


def agent_table(board: dict[str, Any], agents_only: bool = False, section: str = "v0") -> str:
    """The per-case table (``section``: ``"v0"``, the (a) table at each paper WOB, or ``"rig"``, the nominal
    rig's) as Markdown: J, its ratio to the best classical baseline at that WOB (in bold) and to J* (the
    optimal-control reference from the J* cache; "–" where the cache lacks the problem), ROP ratio, plausibility
    and the J split, one row per policy and WOB; warm-started agents and agents trained on the other env are
    labelled. ``agents_only``: the agents and the best baseline of each WOB (the README's table). ``board`` is
    what :func:`evaluation.scoreboard.build_board` returns or ``scoreboard.json`` holds
    (:func:`evaluation.scoreboard.load_board`)."""
    sec, key = _section(board, section)
    cells_of = _cells(board, key)
    head = ["policy", "WOB (kN)"] + [h for _, h, _ in AGENT_COLUMNS] + [WINS_HEAD]
    lines = ["| " + " | ".join(head) + " |", "|---|---:|" + "---:|" * len(AGENT_COLUMNS) + "---|"]
    rows = sorted(sec["rows"], key=lambda r: float(r["wob_kn"]))  # stable: policy order within a WOB
    for r in rows:
        best = r["policy"] == r["best_baseline"]
        if agents_only and r["kind"] != "agent" and not best:
            continue
        name = _cell(cells_of, r["policy"])
        if best:
            name = f"**{name}** (best classical)"
        cells = [name, f"{float(r['wob_kn']):g}"]
        for k, _, fmt in AGENT_COLUMNS:
            cells.append(_fmt(fmt, r.get(k), 100.0 if k in PERCENT else 1.0))
        cells.append(_wins(r.get("wins")))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def jstar_note(sec: dict[str, Any]) -> str:
    """One paragraph under a section's tables: what J* is and where it comes from, or what the cache lacks."""
    parts = []
    if sec.get("jstar"):
        e = sec["jstar"]
        seeds = sorted({s for x in e for s in x["search_seeds"]})
        mins = sorted({x["minutes"] for x in e})
        parts.append("J* is the optimal-control reference of `python -m evaluation.optimal` (the best J found by a "
                     "finite search with an ROP ratio >= the best classical baseline's: an **upper bound** on the "
                     f"optimum), read from its cache ({', '.join(f'{m:g}' for m in mins)} min per problem, search "
                     f"seed(s) {', '.join(map(str, seeds))}); `J / J*` >= 1 unless a policy beats the search.")
        stale = [f"{x['wob_kn']:g}" for x in e if x["stale"]]
        if stale:
            parts.append(f"The cached J* at {', '.join(stale)} kN was made by other code than this checkout's "
                         "(stale).")
    if sec.get("jstar_missing"):
        parts.append(sec["jstar_missing"] + ".")
    return " ".join(parts) + "\n" if parts else ""


#: The column of the one rule for "wins" (:mod:`evaluation.wins`) against the best classical baseline.
WINS_HEAD = "wins vs best classical (J lower, ROP >= its - 0.005)"


def _wins(w) -> str:
    return "–" if w is None else ("**yes**" if w else "no")


def j_grid(rows: list[dict[str, Any]], labels: dict[str, str], wobs, jstar: list[dict[str, Any]] | None = None) -> str:
    """policy x WOB table of J % (ratio to the best classical baseline; with ``jstar``, the J* cache's entries of
    the section, a first row of J* and each cell's ratio to it)."""
    by = {(r["policy"], float(r["wob_kn"])): r for r in rows}
    names = list(dict.fromkeys(r["policy"] for r in rows))
    js = {float(e["wob_kn"]): e["J_star"] for e in jstar or []}
    lines = ["| policy | " + " | ".join(f"{w:g} kN" for w in wobs) + " |", "|---|" + "---:|" * len(wobs)]
    if js:
        lines.append("| J* (upper bound) | " + " | ".join(f"{100 * js[w]:.2f}" if w in js else "–" for w in wobs)
                     + " |")
    for n in names:
        cells = []
        for w in wobs:
            r = by.get((n, w))
            if r is None:
                cells.append("–")
                continue
            c = f"{100 * r['J']:.2f}" + (f" (x{r['J_ratio']:.2f})" if r.get("J_ratio") is not None else "")
            if js and r.get("J_star_ratio") is not None:
                c += f" [x{r['J_star_ratio']:.2f} J*]"
            cells.append(f"**{c}**" if r["policy"] == r.get("best_baseline") else c)
        lines.append(f"| {_cell(labels, n)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def randomized_table(rnd: dict[str, Any], labels: dict[str, str], wobs) -> str:
    lines = ["| policy | mean J (%) [95 % CI] | x best classical | IQM J (%) [95 % CI] | "
             + " | ".join(f"{w:g} kN mean [CI]" for w in wobs) + " | mean ROP ratio | wins on the set's mean |",
             "|---|---:|---:|---:|" + "---:|" * len(wobs) + "---:|---|"]
    for e in rnd["policies"]:
        name = _cell(labels, e["policy"])
        if e["policy"] == rnd["best_baseline"]:
            name = f"**{name}** (best classical)"
        per = [_pct(p["mean"]) for p in e["per_wob"]]
        lines.append(f"| {name} | {_pct(e['mean'])} | {_fmt('{:.2f}', e['J_ratio'])} | {_pct(e['iqm'])} | "
                     + " | ".join(per) + f" | {_fmt('{:.3f}', e.get('rop_ratio'))} | {_wins(e.get('wins'))} |")
    return "\n".join(lines) + "\n"


def randomized_plausibility(rnd: dict[str, Any], labels: dict[str, str]) -> str:
    """Means over the randomized episodes of ROP ratio and plausibility, pooled over the WOBs."""
    cols = [c for c in AGENT_COLUMNS if c[0] not in ("J", "J_ratio", "J_star_ratio")]
    lines = ["| policy | " + " | ".join(h for _, h, _ in cols) + " |", "|---|" + "---:|" * len(cols)]
    for e in rnd["policies"]:
        vals = [_fmt(fmt, float(np.mean([p["metrics"].get(k, float("nan")) for p in e["per_wob"]])),
                     100.0 if k in PERCENT else 1.0) for k, _, fmt in cols]
        lines.append(f"| {_cell(labels, e['policy'])} | " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


def seed_tables(seeds: dict[str, Any], wobs) -> list[str]:
    if not seeds["algos"]:
        out = [f"{seeds['message']}." if seeds["message"] else "No training-seed runs."]
    else:
        out = ["| algorithm | seeds | " + " | ".join(f"{w:g} kN IQM [CI] (x best)" for w in wobs)
               + " | all WOBs IQM [CI] | all WOBs mean ± sd | wall time per seed (s) |",
               "|---|---:|" + "---:|" * len(wobs) + "---:|---:|---:|"]
        for a in seeds["algos"]:
            per = [f"{_pct(p['iqm'])} (x{_fmt('{:.2f}', p['J_ratio'])})" for p in a["per_wob"]]
            o = a["overall"]
            walls = ", ".join(_fmt("{:.0f}", r.get("wall_s")) if r.get("wall_s") is not None else "n/a"
                              for r in a["runs"])
            warm = " (warm-started)" if any(r.get("warm_started") for r in a["runs"]) else ""
            out.append(f"| {a['algo']}{warm} | {a['n_seeds']} | " + " | ".join(per)
                       + f" | {_pct(o['iqm'])} | {100 * o['mean']:.2f} ± {100 * o['std']:.2f} | {walls} |")
        out += ["", "Per seed (J %, the policy file evaluated, training wall time and env steps from timing.json):",
                "", "| run | seed | " + " | ".join(f"{w:g} kN" for w in wobs) + " | evaluated | wall (s) | env steps |",
                "|---|---:|" + "---:|" * len(wobs) + "---|---:|---:|"]
        for a in seeds["algos"]:
            for r in a["runs"]:
                js = " | ".join(f"{100 * j:.2f}" for j in r["J"])
                wall = _fmt("{:.0f}", r.get("wall_s")) if r.get("wall_s") is not None else "n/a"
                steps = f"{r['env_steps']:,}" if r.get("env_steps") is not None else "n/a"
                out.append(f"| `{r['folder']}` | {r['seed']} | {js} | `{r.get('model', '')}` | {wall} | {steps} |")
    if seeds.get("unusable"):
        out.append("")
    for u in seeds.get("unusable", []):
        out.append(f"- `{u['folder']}` not evaluated: {u['reason']}")
    return out


def v0_rig_notes(board: dict[str, Any]) -> list[str]:
    """For every agent: its ratio to the best baseline on v0 against on the rig; an advantage on v0 that
    disappears on the rig is said so."""
    v0 = {(r["policy"], float(r["wob_kn"])): r for r in board["v0"]["rows"]}
    rig = {(r["policy"], float(r["wob_kn"])): r for r in board["rig"]["nominal"]["rows"]}
    rnd = {e["policy"]: e for e in board["rig"]["randomized"]["policies"]}
    notes = []
    for p in board["policies"]:
        if p["kind"] != "agent":
            continue
        parts, lost, kept = [], [], []
        for w in board["wobs"]:
            a, b = v0.get((p["name"], w)), rig.get((p["name"], w))
            if a is None or b is None or a["J_ratio"] is None or b["J_ratio"] is None:
                continue
            parts.append(f"{w:g} kN x{a['J_ratio']:.2f} → x{b['J_ratio']:.2f}")
            if a["J_ratio"] < 1.0 <= b["J_ratio"]:
                lost.append(f"{w:g}")
            elif a["J_ratio"] < 1.0:
                kept.append(f"{w:g}")
        if not parts:
            continue
        e = rnd.get(p["name"])
        tail = f"; randomized rig x{e['J_ratio']:.2f}" if e and e.get("J_ratio") is not None else ""
        verdict = ""
        if lost:
            verdict = f" **Its advantage on v0 disappears on the rig at {', '.join(lost)} kN.**"
        elif kept:
            verdict = f" It keeps its advantage on the rig at {', '.join(kept)} kN."
        else:
            verdict = " It does not beat the best classical baseline on v0 at any WOB."
        notes.append(f"- `{p['name']}` (trained on {p['trained_on']}): J / best classical, v0 → rig nominal: "
                     + "; ".join(parts) + tail + "." + verdict)
    return notes


def policy_lines(board: dict[str, Any]) -> list[str]:
    out = []
    for p in board["policies"]:
        if p["kind"] == "agent":
            tags = (" **warm-started**" if p["warm_started"] else "") + f", trained on {p['trained_on']}"
            out.append(f"- `{p['name']}`: {p['algo'].upper()} agent `{p['path']}`{tags}")
            continue
        out.append(f"- `{p['name']}`: {BASELINE_KINDS.get(p['name'], p['name'])}")
        designs = {sec: d for sec, d in (p.get("design") or {}).items() if d}
        texts = {t for d in designs.values() for t in d.values()}
        if len(texts) == 1:  # one design everywhere
            out[-1] += f": {texts.pop()}, at every WOB on both envs"
            continue
        if len(designs) == 2 and designs["v0"] == designs["rig"]:
            designs = {"v0 and rig": designs["v0"]}
        for sec, d in designs.items():
            out.append(f"  - {sec}: " + "; ".join(f"{float(w):g} kN: {t}" for w, t in d.items()))
    return out


def write_markdown(path: Path, board: dict[str, Any], out: Path, plots: list[str]) -> None:
    wobs = board["wobs"]
    s = board["settings"]

    def link(name: str) -> str:
        return md_link(out / name, path.parent)

    lw = ", ".join(f"{w:g}" for w in wobs)
    n = s["rig_episodes"]
    lines = [
        "# Scoreboard: learned controllers against the classical baselines", "",
        f"Command: `{board['command']}` ({board['wall_s']:.0f} s, {board['created']})", "",
        f"- Bit-rock law, the same for every policy and episode: {law_name(s['law'])} (`friction_source={s['law']}`).",
        f"- (a) `DrillString-v0`: WOB_ref {lw} kN, omega_ref {s['rpm']:g} rpm, {s['t_end']:g} s from the env's "
        "start, one deterministic episode each (reset seed 0).",
        f"- (b) `DrillStringRig-v0`: the nominal scenario (no randomization; inside the training box) at each WOB, "
        f"and {n} randomized episodes around each WOB (reset seeds {s['rig_seed']}..{s['rig_seed'] + n - 1}, "
        "rig-test's reserved test seeds (`drill_env.protocol`), no trainer's; the same draws for every "
        f"policy; WOB_ref and omega_ref are the case's, the rest drawn as `evaluate.py --env DrillStringRig-v0 "
        f"--randomize`: {s['rig_randomize']}); {len(wobs) * n} episodes per policy.",
        f"- (c) training seeds: the `<algo>_seed<k>` run folders of `{board['seeds']['dir']}` on (a)'s scenarios.",
        f"- Intervals: 95 % stratified bootstrap (`rliable`, percentile, {s['bootstrap_reps']} replications, "
        "strata = WOBs); IQM = interquartile mean. Ratios are J over the best classical baseline's J at the same "
        "WOB (below 1: the policy is better). Metrics: `drill_env.metrics` over the whole episode.",
        "", "## Headline", "", *[f"- {h}" for h in board["headline"]], "",
        "## (a) DrillString-v0, the paper's four WOBs", "",
        "J in % (ratio to the best classical baseline at that WOB, in bold; [ratio to J*]):", "",
        j_grid(board["v0"]["rows"], _cells(board, "label_v0"), wobs, board["v0"].get("jstar")),
        "With ROP ratio and plausibility (peak table torque, lowest table and bit speed, peak slew rates) and the "
        "J split (J_start: the first 5 s, J_steady: t >= 20 s, the share of J from the first 5 s):", "",
        agent_table(board), "", jstar_note(board["v0"]),
    ]
    if "J_v0.png" in plots:
        lines += [f"![J per WOB on DrillString-v0]({link('J_v0.png')})", ""]
    if "bit_rpm_v0.png" in plots:
        lines += [f"![bit rpm, best agent vs best baseline, v0]({link('bit_rpm_v0.png')})", ""]
    labels_rig = _cells(board, "label_rig")
    nominal = board["rig"]["nominal"]
    lines += ["## (b) DrillStringRig-v0", "", "### Nominal scenario (inside the training box)", "",
              j_grid(nominal["rows"], labels_rig, wobs, nominal.get("jstar")),
              "With ROP ratio, plausibility and the J split:", "", agent_table(board, section="rig"), "",
              jstar_note(nominal),
              f"### {n} randomized episodes around each WOB", "",
              randomized_table(board["rig"]["randomized"], labels_rig, wobs),
              "ROP ratio and plausibility, means over the randomized episodes:", "",
              randomized_plausibility(board["rig"]["randomized"], labels_rig)]
    notes = v0_rig_notes(board)
    if notes:
        lines += ["### v0 against the rig", "", *notes, ""]
    if "J_rig.png" in plots:
        lines += [f"![J per WOB on DrillStringRig-v0]({link('J_rig.png')})", ""]
    if "bit_rpm_rig.png" in plots:
        lines += [f"![bit rpm, best agent vs best baseline, rig nominal]({link('bit_rpm_rig.png')})", ""]
    lines += ["## (c) Training-seed spread (DrillString-v0)", "", *seed_tables(board["seeds"], wobs), ""]
    lines += ["## Policies", "", *policy_lines(board), "",
              f"Every number: [scoreboard.json]({link('scoreboard.json')}); every episode: "
              f"[scoreboard.csv]({link('scoreboard.csv')}).", ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def write_csv(path: Path, sections: list[tuple[str, str, list[dict[str, Any]]]]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(CSV_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for section, env_id, rows in sections:
            for r in rows:
                w.writerow({**r, "section": section, "env_id": env_id})


# --------------------------------------------------------------------------------------------------
# plots


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _log_y(ax) -> None:
    """Log-scale J axis with plain-number ticks at 1, 2, 5 x 10^k (percent)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    ax.set_yscale("log")
    ticks = [m * 10.0**k for k in range(-2, 4) for m in (1, 2, 5)]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="major", axis="y", alpha=0.3)


def _colors(board: dict[str, Any]) -> dict[str, Any]:
    """One color per policy and seed-spread algorithm, the same in every plot (tab10, tab20 past ten)."""
    import matplotlib

    keys = [p["name"] for p in board["policies"]] + [f"seeds:{a['algo']}" for a in board["seeds"]["algos"]]
    cmap = matplotlib.colormaps["tab10" if len(keys) <= 10 else "tab20"]
    return {k: cmap(i % cmap.N) for i, k in enumerate(keys)}


def plot_j_v0(path: Path, board: dict[str, Any]) -> None:
    """J per WOB on v0 for every policy (log scale); the seed-spread algorithms as IQM with 95 % intervals."""
    plt = _plt()
    wobs = board["wobs"]
    labels = _labels(board, "label_v0")
    colors = _colors(board)
    rows = board["v0"]["rows"]
    names = list(dict.fromkeys(r["policy"] for r in rows))
    algos = board["seeds"]["algos"]
    k = len(names) + len(algos)
    x = np.arange(len(wobs))
    width = 0.8 / max(k, 1)
    fig, ax = plt.subplots(figsize=(max(7.0, 1.9 * len(wobs) + 0.25 * k), 4.4))
    by = {(r["policy"], float(r["wob_kn"])): r for r in rows}
    kinds = {p["name"]: p["kind"] for p in board["policies"]}
    for i, n in enumerate(names):
        ys = [100 * by[(n, w)]["J"] if (n, w) in by else np.nan for w in wobs]
        agent = kinds.get(n) == "agent"
        ax.plot(x + (i - (k - 1) / 2) * width, ys, "s" if agent else "o", ms=6 if agent else 5,
                color=colors.get(n), mfc=None if agent else "none", label=labels.get(n, n))
    for j, a in enumerate(algos):
        i = len(names) + j
        v = np.array([100 * p["iqm"]["value"] for p in a["per_wob"]])
        lo = np.array([100 * (p["iqm"]["value"] if p["iqm"]["lo"] is None else p["iqm"]["lo"]) for p in a["per_wob"]])
        hi = np.array([100 * (p["iqm"]["value"] if p["iqm"]["hi"] is None else p["iqm"]["hi"]) for p in a["per_wob"]])
        ax.errorbar(x + (i - (k - 1) / 2) * width, v, yerr=[v - lo, hi - v], fmt="D", ms=5, capsize=3,
                    color=colors.get(f"seeds:{a['algo']}"),
                    label=f"{a['algo']}, {_seeds(a['n_seeds'])} (IQM"
                    + (", 95 % CI)" if a["overall"]["iqm"]["lo"] is not None else "; no CI below 3 seeds)"))
    _log_y(ax)
    ax.set_xticks(x, [f"{w:g} kN" for w in wobs])
    ax.set_ylabel("J (%)")
    ax.set_title(f"DrillString-v0, {board['settings']['rpm']:g} rpm: J per policy and WOB "
                 "(hollow: classical, filled: agents)", fontsize=10)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_j_rig(path: Path, board: dict[str, Any]) -> None:
    """Left: J at the rig's nominal scenario per WOB; right: mean J over the randomized episodes per WOB and
    pooled, with 95 % bootstrap intervals (log scale)."""
    plt = _plt()
    wobs = board["wobs"]
    labels = _labels(board, "label_rig")
    colors = _colors(board)
    nominal = board["rig"]["nominal"]["rows"]
    rnd = board["rig"]["randomized"]["policies"]
    names = list(dict.fromkeys([r["policy"] for r in nominal] + [e["policy"] for e in rnd]))
    kinds = {p["name"]: p["kind"] for p in board["policies"]}
    k = len(names)
    width = 0.8 / max(k, 1)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13.0, 4.4), sharey=True)
    by = {(r["policy"], float(r["wob_kn"])): r for r in nominal}
    er = {e["policy"]: e for e in rnd}
    x1, x2 = np.arange(len(wobs)), np.arange(len(wobs) + 1)
    for i, n in enumerate(names):
        agent = kinds.get(n) == "agent"
        style = {"fmt": "s" if agent else "o", "ms": 6 if agent else 5, "mfc": None if agent else "none"}
        off = (i - (k - 1) / 2) * width
        ys = [100 * by[(n, w)]["J"] if (n, w) in by else np.nan for w in wobs]
        a1.errorbar(x1 + off, ys, yerr=None, label=labels.get(n, n), color=colors.get(n), **style)
        e = er.get(n)
        if e is not None:
            ests = [p["mean"] for p in e["per_wob"]] + [e["mean"]]
            v = np.array([100 * m["value"] for m in ests])
            lo, hi = np.array([100 * m["lo"] for m in ests]), np.array([100 * m["hi"] for m in ests])
            a2.errorbar(x2 + off, v, yerr=[v - lo, hi - v], capsize=2, color=colors.get(n), **style)
    for ax in (a1, a2):
        _log_y(ax)
    a1.set_xticks(x1, [f"{w:g} kN" for w in wobs])
    a2.set_xticks(x2, [f"{w:g} kN" for w in wobs] + ["all"])
    a1.set_ylabel("J (%)")
    a1.set_title("DrillStringRig-v0, nominal scenario", fontsize=10)
    n_ep = rnd[0]["episodes_per_wob"] if rnd else 0
    a2.set_title(f"{n_ep} randomized episodes per WOB: mean J, 95 % bootstrap CI", fontsize=10)
    a2.legend(*a1.get_legend_handles_labels(), fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5),
              frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_traces(path: Path, curves: dict, picks: dict[float, list[tuple[str, str]]], rpm: float, title: str,
                colors: dict | None = None) -> None:
    """Bit speed vs time at each WOB for the picked policies (``picks[wob]``: (policy, legend label))."""
    plt = _plt()
    from drill_env.params import RAD_S_TO_RPM

    wobs = sorted(picks)
    if not wobs:  # no episode at all: an empty figure says so
        fig, ax = plt.subplots(figsize=(6, 2))
        ax.text(0.5, 0.5, "no episodes", ha="center", va="center")
        ax.set_axis_off()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return
    fig, axes = plt.subplots(1, len(wobs), figsize=(4.2 * len(wobs), 3.4), squeeze=False, sharey=True)
    for ax, w in zip(axes[0], wobs, strict=True):
        for name, label in picks[w]:
            tr = curves.get((name, w, rpm))
            if tr is not None:
                ax.plot(tr["t"], np.asarray(tr["omega_bit"]) * RAD_S_TO_RPM, lw=0.8, label=label,
                        color=(colors or {}).get(name))
        ax.axhline(rpm, color="k", lw=0.6, ls="--")
        ax.set_title(f"WOB {w:g} kN", fontsize=10)
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.3), frameon=False)
    axes[0][0].set_ylabel("bit speed (rpm)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def trace_picks(rows: list[dict[str, Any]], labels: dict[str, str]) -> dict[float, list[tuple[str, str]]]:
    """Per WOB: the best agent and the best classical baseline (legend: name and J)."""
    picks: dict[float, list[tuple[str, str]]] = {}
    for w in sorted({float(r["wob_kn"]) for r in rows}):
        at = [r for r in rows if float(r["wob_kn"]) == w]
        out = []
        for kind, what in (("agent", "best agent"), ("baseline", "best classical")):
            c = [r for r in at if r["kind"] == kind]
            if c:
                b = min(c, key=lambda r: r["J"])
                out.append((b["policy"], f"{labels.get(b['policy'], b['policy'])} ({what}), J {100 * b['J']:.2f} %"))
        picks[w] = out
    return picks


def write_plots(paths: dict[str, Path], board: dict[str, Any], curves_v0: dict, curves_rig: dict) -> None:
    """The four PNGs at ``paths`` (by their final names): J per WOB on v0 and on the rig, and the bit-rpm
    traces of the best agent against the best classical baseline on v0 and on the rig's nominal scenario."""
    rpm = board["settings"]["rpm"]
    plot_j_v0(paths["J_v0.png"], board)
    plot_j_rig(paths["J_rig.png"], board)
    colors = _colors(board)
    plot_traces(paths["bit_rpm_v0.png"], curves_v0, trace_picks(board["v0"]["rows"], _labels(board, "label_v0")),
                rpm, "DrillString-v0: bit speed of the best agent and the best classical baseline", colors)
    plot_traces(paths["bit_rpm_rig.png"], curves_rig,
                trace_picks(board["rig"]["nominal"]["rows"], _labels(board, "label_rig")), rpm,
                "DrillStringRig-v0, nominal scenario: bit speed of the best agent and the best classical baseline",
                colors)
