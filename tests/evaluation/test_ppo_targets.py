"""benchmarks/ppo_targets.py (issue 17): the per-WOB targets table read from an `evaluate.py --suite paper`
results.csv (WOB in `drawn_wob_kn`), with wins counted against each `--vs` rival under the one wins rule."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _module():
    spec = importlib.util.spec_from_file_location("ppo_targets", ROOT / "benchmarks" / "ppo_targets.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_suite_csv_below_pi_and_wins_per_rival(tmp_path, capsys):
    rows = [("agent", 100, 0.05, 1.00), ("agent", 120, 0.06, 0.90),  # 120 kN: lower J, but ROP too low
            ("pi", 100, 0.06, 0.95), ("pi", 120, 0.10, 0.95),
            ("dynwob-tuned", 100, 0.04, 0.97), ("dynwob-tuned", 120, 0.07, 0.96)]
    path = tmp_path / "results.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["suite", "policy", "case", "J", "rop_ratio", "drawn_wob_kn"])
        for p, wob, j, rop in rows:
            w.writerow(["paper", p, f"{wob} kN", j, rop, wob])
    assert _module().main([str(path), "--vs", "pi", "dynwob-tuned"]) == 0
    line = next(r for r in capsys.readouterr().out.splitlines() if r.startswith("| agent |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    # below the PI at both WOBs; the best classical is dynwob-tuned at both (no win); vs pi a win at 100 kN only
    assert cells[-4:] == ["2/2", "0/2", "1/2", "0/2"]
