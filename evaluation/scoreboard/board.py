"""The scoreboard's numbers from the evaluation rows: per section and WOB each policy's metrics, the best
classical baseline and every policy's ratio to it, the rig's randomized means / IQMs with bootstrap
intervals, the training-seed spread, and the headline. Everything is plain JSON-able data (the board)."""

from __future__ import annotations

from typing import Any

import numpy as np

from evaluation.run import summarize
from evaluation.wins import wins

from .stats import interval, mean_std

#: Metric columns of the plausibility part of the tables (drill_env.metrics names).
PLAUSIBILITY = ("max_torque_knm", "min_table_rpm", "min_bit_rpm", "max_torque_rate_knm_s", "max_wob_rate_kn_s")


def best_baselines(summary: list[dict[str, Any]], kinds: dict[str, str]) -> dict[float, dict[str, Any]]:
    """Per WOB: the classical baseline of least J (its summary row)."""
    best: dict[float, dict[str, Any]] = {}
    for s in summary:
        if kinds.get(s["policy"]) == "baseline":
            w = float(s["wob_kn"])
            if w not in best or s["J"] < best[w]["J"]:
                best[w] = s
    return best


def ratio(x: float, ref: float | None) -> float | None:
    return None if ref is None or not ref > 0 else float(x) / float(ref)


def case_section(rows, kinds: dict[str, str]) -> dict[str, Any]:
    """One row per (policy, WOB) (means over episodes, all metrics) with the best baseline at that WOB and
    the ratio of J to its J."""
    summary = summarize(rows)
    best = best_baselines(summary, kinds)
    out = []
    for s in summary:
        b = best.get(float(s["wob_kn"]))
        kind = kinds.get(s["policy"], "agent")
        out.append({**s, "kind": kind, "best_baseline": b["policy"] if b else None,
                    "best_baseline_J": b["J"] if b else None, "J_ratio": ratio(s["J"], b["J"] if b else None),
                    "wins": None if b is None or kind == "baseline" else wins(s["J"], s["rop_ratio"], b["J"],
                                                                              b["rop_ratio"])})
    return {"rows": out, "best_baseline": [{"wob_kn": w, "policy": b["policy"], "J": b["J"],
                                            "rop_ratio": b["rop_ratio"]} for w, b in sorted(best.items())]}


def add_jstar(section: dict[str, Any], env_id: str, wobs, rpm: float, t_end: float, cache_dir) -> None:
    """J* of each WOB read from the J* cache (:func:`evaluation.optimal.lookup`; nothing is searched here) into a
    case section: ``section["jstar"]`` one entry per WOB found, every row's ``J_star`` and ``J_star_ratio``
    (its J / J*: the best classical baseline's row gives best classical / J*), and ``section["jstar_missing"]``,
    one line naming the problems the cache lacks and the command that fills it (None when none is missing)."""
    from drill_env.files import display_path
    from evaluation.optimal import Problem, lookup, missing_message

    found: dict[float, Any] = {}
    missing = []
    for w in wobs:
        p = Problem(env_id, float(w), float(rpm), float(t_end))
        c = lookup(cache_dir, p)
        if c is None:
            missing.append(p)
        else:
            found[float(w)] = c
    section["jstar"] = [{"wob_kn": w, "J_star": c.J_star, "rop_ratio": c.rop_ratio, "best_classical": c.best_classical,
                         "search_seeds": list(c.search_seeds), "minutes": c.minutes, "stale": c.stale,
                         "path": display_path(c.path)} for w, c in sorted(found.items())]
    section["jstar_missing"] = missing_message(missing, cache_dir) if missing else None
    for r in section["rows"]:
        c = found.get(float(r["wob_kn"]))
        r["J_star"] = c.J_star if c else None
        r["J_star_ratio"] = ratio(r["J"], c.J_star) if c else None


def jstar_lines(title: str, sec: dict[str, Any]) -> list[str]:
    """The headline's J* line of a case section: J* per WOB with the best agent's and the best classical
    baseline's ratio to it; or the missing-cache line."""
    out = []
    if sec.get("jstar"):
        parts = []
        for e in sec["jstar"]:
            at = [r for r in sec["rows"] if float(r["wob_kn"]) == e["wob_kn"] and r.get("J_star_ratio") is not None]
            ags = [r for r in at if r["kind"] == "agent"]
            bc = [r for r in at if r["policy"] == r.get("best_baseline")]
            text = f"{e['wob_kn']:g} kN {100 * e['J_star']:.2f} %"
            if bc:
                text += f" (best classical x{bc[0]['J_star_ratio']:.2f}"
                if ags:
                    text += f", best agent x{min(r['J_star_ratio'] for r in ags):.2f}"
                text += ")"
            parts.append(text + (" [stale cache]" if e["stale"] else ""))
        out.append(f"{title}, J* (an upper bound on the optimum, evaluation.optimal's cache): " + "; ".join(parts))
    if sec.get("jstar_missing"):
        out.append(f"{title}: {sec['jstar_missing']}")
    return out


def score_matrix(rows, policy: str, wobs) -> np.ndarray:
    """J of ``policy``'s episodes as a (episodes, WOBs) matrix (episode order = seed order)."""
    cols = []
    for w in wobs:
        js = sorted((r["episode"], r["J"]) for r in rows if r["policy"] == policy and float(r["wob_kn"]) == w)
        cols.append([j for _, j in js])
    n = min((len(c) for c in cols), default=0)
    return np.array([c[:n] for c in cols], dtype=float).T


def randomized_section(rows, policies: list[str], kinds: dict[str, str], wobs, reps: int) -> dict[str, Any]:
    """Per policy over the randomized episodes: mean and IQM of J with 95 % stratified bootstrap intervals
    (strata: the WOBs), pooled and per WOB, the ratio of the mean to the best baseline's, and the means of
    every metric per WOB."""
    summary = {(s["policy"], float(s["wob_kn"])): s for s in summarize(rows)}
    entries = []
    for name in policies:
        m = score_matrix(rows, name, wobs)
        if m.size == 0:
            continue
        e: dict[str, Any] = {"policy": name, "kind": kinds.get(name, "agent"), "episodes_per_wob": int(m.shape[0]),
                             "mean": interval(m, "mean", reps).as_dict(), "iqm": interval(m, "iqm", reps).as_dict(),
                             "per_wob": []}
        for j, w in enumerate(wobs):
            e["per_wob"].append({"wob_kn": w, "mean": interval(m[:, j], "mean", reps).as_dict(),
                                 "iqm": interval(m[:, j], "iqm", reps).as_dict(),
                                 "metrics": {k: v for k, v in summary[(name, w)].items()
                                             if k not in ("policy", "wob_kn", "rpm")}})
        entries.append(e)
    base = [e for e in entries if e["kind"] == "baseline"]
    best = min(base, key=lambda e: e["mean"]["value"]) if base else None
    best_w = {}
    for j, w in enumerate(wobs):
        cands = [e for e in base if e["per_wob"][j]["mean"]["value"] is not None]
        best_w[w] = min(cands, key=lambda e: e["per_wob"][j]["mean"]["value"]) if cands else None
    def pooled_rop(e):  # equal episodes per WOB: the mean over the episodes
        return float(np.mean([p["metrics"]["rop_ratio"] for p in e["per_wob"]]))

    for e in entries:
        e["J_ratio"] = ratio(e["mean"]["value"], best["mean"]["value"] if best else None)
        e["rop_ratio"] = pooled_rop(e)
        e["wins"] = (None if best is None or e["kind"] == "baseline" else
                     wins(e["mean"]["value"], e["rop_ratio"], best["mean"]["value"], pooled_rop(best)))
        for j, w in enumerate(wobs):
            b = best_w[w]
            pw = e["per_wob"][j]
            pw["best_baseline"] = b["policy"] if b else None
            pw["J_ratio"] = ratio(pw["mean"]["value"], b["per_wob"][j]["mean"]["value"] if b else None)
    return {"policies": entries, "best_baseline": best["policy"] if best else None,
            "best_baseline_per_wob": [{"wob_kn": w, "policy": b["policy"] if b else None} for w, b in best_w.items()]}


#: the fewest training seeds a 95 % interval is given for (below: "n/a")
MIN_SEEDS_CI = 3


def seed_iqm(scores, n_seeds: int, reps: int) -> dict[str, Any]:
    """IQM of a seeds' score matrix with its 95 % interval; below :data:`MIN_SEEDS_CI` seeds lo and hi are None
    (printed "n/a": a bootstrap over one or two seeds is no interval)."""
    e = interval(scores, "iqm", reps).as_dict()
    return e if n_seeds >= MIN_SEEDS_CI else {**e, "lo": None, "hi": None}


def seed_section(rows, runs, failed: list[dict[str, str]], v0_best: dict[float, float], wobs, reps: int,
                 folder: str, message: str) -> dict[str, Any]:
    """Per algorithm: each seed's J at each WOB, IQM with 95 % stratified bootstrap interval per WOB and over
    all WOBs, mean +- sd, the IQM's ratio to the best baseline's J (from section a), and training wall time."""
    out: dict[str, Any] = {"dir": folder, "message": message, "unusable": failed, "algos": []}
    by_algo: dict[str, list] = {}
    for run in runs:
        by_algo.setdefault(run["algo"], []).append(run)
    for algo, rs in by_algo.items():
        m = np.vstack([score_matrix(rows, r["name"], wobs) for r in rs])  # (seeds, WOBs)
        for r, row in zip(rs, m, strict=True):
            r["J"] = [float(x) for x in row]
        entry: dict[str, Any] = {"algo": algo, "runs": rs, "n_seeds": len(rs), "per_wob": []}
        for j, w in enumerate(wobs):
            mu, sd = mean_std(m[:, j])
            iqm = seed_iqm(m[:, j], len(rs), reps)
            entry["per_wob"].append({"wob_kn": w, "iqm": iqm, "mean": mu, "std": sd,
                                     "J_ratio": ratio(iqm["value"], v0_best.get(w))})
        mu, sd = float(np.mean(m)), mean_std(m.mean(axis=1))[1]  # sd over seeds of each seed's mean J
        entry["overall"] = {"iqm": seed_iqm(m, len(rs), reps), "mean": mu, "std": sd}
        walls = [r["wall_s"] for r in rs if r.get("wall_s") is not None]
        entry["wall_s"] = {"mean": float(np.mean(walls)) if walls else None, "n": len(walls)}
        out["algos"].append(entry)
    return out


def headline(board: dict[str, Any]) -> list[str]:
    """The few lines the command prints at the end (and the report opens with)."""
    lines = []
    v0 = board["v0"]
    tags = {key: {p["name"]: p["name"] + p.get(key, "") for p in board["policies"]}
            for key in ("label_v0", "label_rig")}

    def best_agent(rows, w):
        ags = [r for r in rows if r["kind"] == "agent" and float(r["wob_kn"]) == w]
        return min(ags, key=lambda r: r["J"]) if ags else None

    for title, sec, key in (("DrillString-v0", v0, "label_v0"),
                            ("DrillStringRig-v0 nominal (inside the training box)", board["rig"]["nominal"],
                             "label_rig")):
        parts = []
        for b in sec["best_baseline"]:
            a = best_agent(sec["rows"], b["wob_kn"])
            if a is None:
                parts.append(f"{b['wob_kn']:g} kN: best baseline {b['policy']} {100 * b['J']:.2f} %")
                continue
            parts.append(f"{b['wob_kn']:g} kN: {tags[key].get(a['policy'], a['policy'])} {100 * a['J']:.2f} % vs "
                         f"{b['policy']} {100 * b['J']:.2f} % (x{a['J_ratio']:.2f}, ROP {a['rop_ratio']:.2f} vs "
                         f"{b['rop_ratio']:.2f})")
        if parts:
            lines.append(f"{title}: " + "; ".join(parts))
        lines += agent_counts(title, sec, tags[key])
        lines += jstar_lines(title, sec)
    rnd = board["rig"]["randomized"]
    ents = rnd["policies"]
    ags = [e for e in ents if e["kind"] == "agent"]
    bb = next((e for e in ents if e["policy"] == rnd["best_baseline"]), None)
    if ents:
        def est(e):
            m = e["mean"]
            name = tags["label_rig"].get(e["policy"], e["policy"])
            return f"{name} {100 * m['value']:.2f} % [{100 * m['lo']:.2f}, {100 * m['hi']:.2f}]"

        n = ents[0]["episodes_per_wob"]
        text = f"DrillStringRig-v0, {n} randomized episodes x {len(board['wobs'])} WOBs, mean J [95 % CI]: "
        if ags:
            a = min(ags, key=lambda e: e["mean"]["value"])
            text += f"best agent {est(a)}"
            if bb is not None:
                text += f" vs best baseline {est(bb)} (x{a['J_ratio']:.2f})"
        elif bb is not None:
            text += f"best baseline {est(bb)}"
        lines.append(text)
    seeds = board["seeds"]
    if seeds["algos"]:
        for a in seeds["algos"]:
            o = a["overall"]
            n = f"{a['n_seeds']} seed" + ("" if a["n_seeds"] == 1 else "s")
            ci = ("n/a" if o["iqm"]["lo"] is None else f"{100 * o['iqm']['lo']:.2f}, {100 * o['iqm']['hi']:.2f}")
            lines.append(f"training seeds, {a['algo']} ({n}): IQM J {100 * o['iqm']['value']:.2f} % "
                         f"[{ci}], mean {100 * o['mean']:.2f} ± {100 * o['std']:.2f} %")
    else:
        lines.append(seeds["message"] or "no training-seed runs")
    return lines


def agent_counts(title: str, sec: dict[str, Any], tags: dict[str, str]) -> list[str]:
    """One line per agent: at how many WOBs its J is below the best classical baseline's (and at most half
    of it), the range of its ratio, and at how many its ROP ratio is at least that baseline's."""
    best = {b["wob_kn"]: b for b in sec["best_baseline"]}
    out = []
    names = list(dict.fromkeys(r["policy"] for r in sec["rows"] if r["kind"] == "agent"))
    for n in names:
        rs = [r for r in sec["rows"] if r["policy"] == n and r["J_ratio"] is not None]
        if not rs:
            continue
        ratios = [r["J_ratio"] for r in rs]
        below = sum(x < 1.0 for x in ratios)
        half = sum(x <= 0.5 for x in ratios)
        rop = sum(r["rop_ratio"] >= best[r["wob_kn"]]["rop_ratio"] for r in rs if r["wob_kn"] in best)
        out.append(f"{title}, {tags.get(n, n)}: below the best classical J at {below}/{len(rs)} WOBs, at most half "
                   f"of it at {half}/{len(rs)} (x{min(ratios):.2f}-x{max(ratios):.2f}); ROP ratio >= the best "
                   f"classical's at {rop}/{len(rs)}")
    return out
