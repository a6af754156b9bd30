"""The J split (issue 18: J_start over the first 5 s, J_steady over t >= 20 s, the share of J from the first 5 s)
in every output: evaluate.py's results.csv and table.md, the baseline table, the sweep's CSV, summary and printed
table -- each the split of drill_env.metrics (J_start_share = J_start x 5 s / (J x T) holds in each)."""

from __future__ import annotations

import csv
import json

import pytest

from drill_env import ENV_ID
from tests.conftest import run_main

T_END = 25.0  # past 20 s: J_steady is defined


def _identity(J: float, j_start: float, share: float) -> None:
    assert 0.0 < share < 1.0
    assert share == pytest.approx(j_start * 5.0 / (J * T_END), rel=2e-3)


def test_evaluate_results_and_table_carry_the_split(tmp_path):
    import evaluate

    out = tmp_path / "ev"
    r = run_main(evaluate.main, "--policy", "pi", "--wob-kn", "120", "--t-end", T_END, "--no-plots", "--out", out)
    assert r.returncode == 0, r.stderr
    (row,) = list(csv.DictReader(open(out / "results.csv")))
    _identity(float(row["J"]), float(row["J_start"]), float(row["J_start_share"]))
    assert float(row["J_steady"]) < float(row["J_start"])
    md = (out / "table.md").read_text()
    assert "J_start (%)" in md and "J_steady (%)" in md and "J_start share" in md
    assert f"{100 * float(row['J_start']):.2f}" in md


def test_baseline_table_carries_the_split():
    from evaluation import baseline_table as T

    row = T.evaluate("pi", ENV_ID, {"wob_kn": 120.0, "t_end": T_END})
    _identity(row["J"], row["J_start"], row["J_start_share"])
    assert {"J_start", "J_steady", "J_start_share"} <= {k for k, *_ in T.COLUMNS}


def test_sweep_csv_summary_and_table_carry_the_split(tmp_path):
    from baselines import sweep

    out = tmp_path / "sw"
    r = run_main(sweep.main, "--wob-kn", "120", "--kp", "600:700:2", "--ki", "100:200:2", "--t-end", T_END,
                 "--kw", "0", "--out", out, "--no-plots")
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert len(rows) == 4
    for row in rows:
        _identity(float(row["J"]), float(row["J_start"]), float(row["J_start_share"]))
    o = json.loads((out / "summary.json").read_text())["panels"][0]["optimum"]
    _identity(o["J"], o["J_start"], o["J_start_share"])
    assert "Jstart[%]" in r.stdout and f"{100 * o['J_start']:.2f}" in r.stdout
    assert f"{o['J_start_share']:.2f}" in r.stdout
