"""Time to beat the best classical baseline (evaluation/time_to_beat.py, benchmarks/bench_train.py --time-to-beat):
the records it reads are the runs' own, and the first record below every target is found."""

import csv
import json

import pytest

from evaluation.time_to_beat import Progress, best_ratio, first_beat, read_progress
from tests.agents.test_cmaes import TINY, tiny_run

TARGETS = {100.0: 0.05, 120.0: 0.06}


def test_first_beat_needs_every_wob_below_its_target():
    p = Progress("x", [10.0, 20.0, 30.0, 40.0], [1, 2, 3, 4],
                 {100.0: [0.04, 0.06, 0.049, 0.01], 120.0: [0.07, 0.05, 0.059, 0.01]}, "test")
    assert first_beat(p, TARGETS) == (30.0, 3, 2)
    assert best_ratio(p, TARGETS) == pytest.approx(max(0.01 / 0.05, 0.01 / 0.06))
    never = Progress("x", [1.0], [1], {100.0: [0.05], 120.0: [0.01]}, "test")  # equal is not below
    assert first_beat(never, TARGETS) is None


def test_sb3_eval_progress_is_read(tmp_path):
    with open(tmp_path / "eval_progress.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["num_timesteps", "train_wall_s", "J", "J_100kN", "J_120kN"])
        w.writeheader()
        w.writerow({"num_timesteps": 20000, "train_wall_s": 61.5, "J": 0.1, "J_100kN": 0.2, "J_120kN": 0.1})
        w.writerow({"num_timesteps": 40000, "train_wall_s": 130.0, "J": 0.03, "J_100kN": 0.04, "J_120kN": 0.03})
    (tmp_path / "config.yml").write_text("algo: sac\n")
    p = read_progress(tmp_path, wobs=(100.0, 120.0))
    assert p.algo == "sac" and first_beat(p, TARGETS) == (130.0, 40000, 1)


def test_cmaes_progress_has_the_per_scenario_J_it_reads(tmp_path):
    run = tmp_path / "run"
    assert tiny_run(run, 2) == 0
    p = read_progress(run, wobs=(120.0, 160.0))
    best = json.loads((run / "best.json").read_text())
    assert p.algo == "cmaes" and len(p.wall_s) == 2 and p.wall_s[1] > p.wall_s[0]
    # the record of the generation whose best candidate is the run's best equals best.json's training J
    g = best["generation"] - 1
    for w in (120.0, 160.0):
        assert p.J[w][g] == pytest.approx(best["train_J"][f"{w:g}kN_100rpm"], rel=1e-12)
    # the per-WOB columns are there for every training WOB, not only the last
    with open(run / "progress.csv", newline="") as fh:
        header = next(csv.reader(fh))
    for w in (120, 160):
        for col in (f"J_best_{w}kN", f"rop_best_{w}kN", f"J_mean_policy_{w}kN"):
            assert col in header, col


def test_a_folder_without_records_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="no progress.csv"):
        read_progress(tmp_path)


def test_timing_adds_up_over_resumed_sessions(tmp_path):
    """timing.json (what the scoreboard reports as training wall time): a resumed SB3 run adds its session."""
    from agents.rundir import RunPaths, read_timing, write_timing

    run = RunPaths(tmp_path)
    assert read_timing(tmp_path) is None
    write_timing(run, "sac", 3, 10.0, 100)
    write_timing(run, "sac", 3, 5.5, 40, add=True)
    assert read_timing(tmp_path) == {"algo": "sac", "seed": 3, "wall_s": 15.5, "env_steps": 140}
    write_timing(run, "sac", 3, 10.0, 100, cpu_s=4.0)  # the process CPU time adds up too
    write_timing(run, "sac", 3, 5.5, 40, add=True, cpu_s=2.5)
    assert read_timing(tmp_path) == {"algo": "sac", "seed": 3, "wall_s": 15.5, "env_steps": 140, "cpu_s": 6.5}
    write_timing(run, "cmaes", 3, 2.0, 7, generations=1)  # the direct search writes its running totals
    assert read_timing(tmp_path) == {"algo": "cmaes", "seed": 3, "wall_s": 2.0, "env_steps": 7, "generations": 1}
    (tmp_path / "timing.json").write_text("not json")
    assert read_timing(tmp_path) is None


def test_the_equal_rop_rule_needs_the_rop_too():
    """With the targets' ROP ratios a record beats them only where its ROP ratio >= the target's - 0.005."""
    p = Progress("x", [10.0, 20.0], [1, 2], {100.0: [0.04, 0.03], 120.0: [0.05, 0.05]}, "test",
                 rop={100.0: [0.90, 0.96], 120.0: [0.97, 0.955]})
    rops = {100.0: 0.96, 120.0: 0.96}
    assert first_beat(p, TARGETS) == (10.0, 1, 0)  # J only
    assert first_beat(p, TARGETS, rops) == (20.0, 2, 1)  # record 1 drills slower at 100 kN
    assert first_beat(p, TARGETS, {100.0: 0.96, 120.0: 0.961}) is None  # 0.955 < 0.961 - 0.005
    with pytest.raises(ValueError, match="no ROP ratio"):
        first_beat(Progress("x", [1.0], [1], {100.0: [0.01], 120.0: [0.01]}, "test"), TARGETS, rops)


def test_cmaes_paper_record_is_read(tmp_path):
    """record_paper: the generation's best candidate on the paper cases, read in preference to the training
    scenarios (here none at 100 kN), with its ROP ratios."""
    run = tmp_path / "run"
    assert tiny_run(run, 2, *TINY[2:], "record_paper=true") == 0
    p = read_progress(run)
    assert p.source == "progress.csv (paper record)" and sorted(p.J) == [100.0, 120.0, 140.0, 160.0]
    assert p.rop is not None and all(0.0 < r[0] < 2.0 for r in p.rop.values()) and len(p.wall_s) == 2
