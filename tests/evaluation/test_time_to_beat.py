"""Time to beat the best classical baseline (evaluation/time_to_beat.py, benchmarks/bench_train.py --time-to-beat):
the records it reads are the runs' own, and the first record below every target is found."""

import csv
import json

import pytest

from evaluation.time_to_beat import Progress, best_ratio, first_beat, read_progress
from tests.agents.test_cmaes import TINY, tiny_run
from tests.conftest import run_main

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


def test_old_sb3_records_have_no_rop_and_new_ones_do(tmp_path):
    """eval_progress.csv without rop_<W>kN (runs before issue 20 item 4) reads with rop None; a tiny SAC run's
    records carry the per-WOB ROP ratio and the CPU time, so the equal-ROP rule applies to them."""
    from agents import cli as train
    from tests.agents.test_train import tiny_args

    with open(tmp_path / "eval_progress.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["num_timesteps", "train_wall_s", "J", "J_100kN", "J_120kN"])
        w.writeheader()
        w.writerow({"num_timesteps": 20, "train_wall_s": 6.0, "J": 0.1, "J_100kN": 0.04, "J_120kN": 0.03})
    (tmp_path / "config.yml").write_text("algo: sac\n")
    assert read_progress(tmp_path, wobs=(100.0, 120.0)).rop is None
    run = tmp_path / "sac"
    assert train.main(tiny_args("sac", run, timesteps=130)) == 0
    with open(run / "eval_progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and all(f"rop_{w}kN" in rows[0] for w in (100, 120, 140, 160)) and "train_cpu_s" in rows[0]
    assert 0.0 < float(rows[0]["train_cpu_s"]) and 0.0 < float(rows[0]["rop_100kN"]) < 2.0
    p = read_progress(run)
    assert p.rop is not None and p.rop[120.0][0] == pytest.approx(float(rows[0]["rop_120kN"]))
    lo = {w: 10.0 for w in p.J}
    assert first_beat(p, lo, {w: 0.0 for w in p.J}) is not None
    assert first_beat(p, lo, {w: 2.0 for w in p.J}) is None  # the ROP condition is applied


def test_sb3_checkpoints_are_timed_from_the_eval_records(tmp_path):
    from evaluation.time_to_beat import snapshots, thin

    (tmp_path / "checkpoints").mkdir()
    for n in (100, 300):
        (tmp_path / "checkpoints" / f"ckpt_{n}_steps.zip").write_bytes(b"")
    (tmp_path / "eval_progress.csv").write_text("num_timesteps,train_wall_s,J,train_cpu_s\n"
                                                "50,10.0,0.1,4.0\n150,30.0,0.1,8.0\n300,60.0,0.1,20.0\n")
    s = snapshots(tmp_path)
    assert [x.label for x in s] == ["100 steps", "300 steps"]
    assert [x.wall_s for x in s] == [20.0, 60.0] and [x.cpu_s for x in s] == [6.0, 20.0]
    assert [x.env_steps for x in s] == [100, 300]
    assert [x.label for x in thin(s * 3, 2)] == ["100 steps", "300 steps"]
    assert len(thin(s, None)) == 2
    with pytest.raises(ValueError, match="no snapshots"):
        snapshots(tmp_path / "checkpoints")


def _rows(policy, js, rops):
    from evaluation.run import COST_NAMES

    extra = {k: 0.0 for k in (*COST_NAMES, "J_start", "J_steady", "J_start_share", "min_table_rpm")}
    return [{"policy": policy, "case": f"c{i}", "block": "context", "seed": i, "J": j, "rop_ratio": r, **extra}
            for i, (j, r) in enumerate(zip(js, rops, strict=True))]


def test_suite_time_to_beat_finds_the_first_snapshot_that_wins_every_case(tmp_path, monkeypatch):
    """Per rival, the first snapshot (in training order) that wins every case by the equal-ROP rule; a snapshot
    that is lower on J but drills slower does not count; 'never' names the run's budget."""
    import evaluation.plan
    import evaluation.suites
    import evaluation.time_to_beat as ttb
    from evaluation.plan import PolicySpec

    run = tmp_path / "run"
    (run / "snapshots").mkdir(parents=True)
    (run / "timing.json").write_text(json.dumps({"wall_s": 600.0, "cpu_s": 300.0}))
    for g, w in ((3, 30.0), (7, 70.0), (9, 90.0)):
        (run / "snapshots" / f"gen_{g:05d}.json").write_text(json.dumps(
            {"snapshot": {"generation": g, "wall_s": w, "cpu_s": w / 2, "env_steps": 10 * g}}))
    perf = {  # (J per case, ROP ratio per case) of each snapshot; rivals: dynwob-tuned 0.10 / 0.95, lqr 0.03 / 0.98
        "gen 3": ([0.05, 0.05], [0.90, 0.90]),   # lower J, but at ROP 0.90 < 0.95 - 0.005
        "gen 7": ([0.05, 0.11], [0.95, 0.96]),   # loses case 1; its IQM (0.08) wins at mean ROP 0.955
        "gen 9": ([0.05, 0.06], [0.95, 0.95]),   # wins both cases against dynwob-tuned
    }
    rival = {"dynwob-tuned": ([0.10, 0.10], [0.95, 0.95]), "observer-lqr-tuned": ([0.03, 0.03], [0.98, 0.98])}

    def fake_resolve(names, device):
        return [PolicySpec(n, n) if n in rival else PolicySpec(n, "agent") for n in names]

    def fake_run_suite(specs, plan, log=None):
        out = []
        for sp in specs:
            js, rops = rival[sp.name] if sp.name in rival else perf[sp.name.split(" @ ")[1]]
            out += _rows(sp.name, js, rops)
        return out

    monkeypatch.setattr(evaluation.plan, "resolve_policies", fake_resolve)
    monkeypatch.setattr(evaluation.suites, "run_suite", fake_run_suite)
    res = ttb.suite_time_to_beat([str(run)], "v0-test", log=lambda *a: None)
    r = res["runs"][str(run)]
    assert r["dynwob-tuned:beats"]["label"] == "gen 9" and r["dynwob-tuned:beats"]["wall_s"] == 90.0
    assert r["dynwob-tuned:beats_iqm"]["label"] == "gen 7"
    assert r["observer-lqr-tuned:beats"] is None and r["observer-lqr-tuned:beats_iqm"] is None
    table = ttb.suite_table(res)
    assert "gen 9: 90 s / 45 CPU s" in table and "never within 10.0 min (5.0 CPU-min)" in table


@pytest.mark.slow
def test_suite_time_to_beat_end_to_end(tmp_path, capsys):
    """python -m evaluation.time_to_beat --suite: a tiny search's snapshots and the paper PI on the paper suite's
    first case through the suite runner; the table names the subset; bad input is one error line."""
    import evaluation.time_to_beat as ttb

    run = tmp_path / "run"
    assert tiny_run(run, 2) == 0
    out = tmp_path / "ttb" / "v0"
    assert ttb.main(["--suite", "paper", "--limit", "1", "--rivals", "pi", "--max-snapshots", "1", "--out", str(out),
                     str(run)]) == 0
    text = capsys.readouterr().out
    assert "subset: the first 1 of the suite's 4 cases" in text and "rival pi: IQM J" in text
    res = json.loads(out.with_suffix(".json").read_text())
    assert res["runs"][str(run)]["scored"] == 1 and len(res["snapshots"]) == 1
    assert (out.with_suffix(".md")).read_text() in text
    assert ttb.main(["--suite", "v0-test", "--max-snapshots", "0", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["python -m evaluation.time_to_beat: error: --max-snapshots = 0 is out of range; allowed: "
                   "integer >= 1"]
    assert ttb.main(["--suite", "v0-test", str(tmp_path)]) == 2
    assert "no snapshots/gen_<G>.json" in capsys.readouterr().err


def test_suite_cli_refuses_a_bad_out_or_flag_in_one_line_before_any_evaluation(tmp_path, monkeypatch):
    import evaluation.time_to_beat as ttb

    def no_run(*a, **k):
        raise AssertionError("the suite must not run")

    monkeypatch.setattr(ttb, "suite_time_to_beat", no_run)
    (tmp_path / "file").write_text("x")
    for argv, why in ((["--out", tmp_path / "file" / "t"], "--out "), (["--suite", "bogus"], "argument --suite")):
        p = run_main(ttb.main, "--suite", "v0-test", *argv, tmp_path)
        err = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(err) == 1, p.stderr  # one line, no usage block, no traceback
        assert err[0].startswith(f"python -m evaluation.time_to_beat: error: {why}"), err
