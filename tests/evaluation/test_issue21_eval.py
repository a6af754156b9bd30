"""Issue 21, the evaluation side: like-with-like time to beat (5), --randomize against --wob-kn (7), one error
line from the baseline table (10 a/b, 14e), scoreboard seeds (13), unknown policy names (14c), SIGTERM (15),
cosmetics (16 a/b/c/f). Each test fails before its fix."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import one_line, run_main

ROOT = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------------------------------
# 10 a/b, 14e, 16a: the baseline table


def table(*args):
    from evaluation.baseline_table import main

    return run_main(lambda argv: main(argv, prog="python -m baselines.table"), *args)


def test_table_t_end_not_a_multiple_of_the_tick_is_one_line(tmp_path):
    p = table("--t-end", "0.005", "--policies", "pi", "--no-rig", "--out", tmp_path / "o")
    assert p.returncode == 2
    assert "whole multiple of control_dt" in one_line(p.stderr) and not (tmp_path / "o").exists()


def test_table_out_is_a_file_is_one_line(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    p = table("--out", f, "--policies", "pi")
    assert p.returncode == 2 and "--out" in one_line(p.stderr) and "not a folder" in p.stderr


def _sweep(folder: Path, wobs=(160.0,), baseline="softspeed", rpm=100.0, t_end=100.0) -> Path:
    folder.mkdir()
    panels = [{"law": "eq6", "kw_kns": 0, "wob_kn": w, "optimum": {"kp": 1.0, "ki": 1.0}} for w in wobs]
    summary = {"baseline": baseline, "axes": ["kp", "ki"], "config": {"rpm": rpm, "t_end": t_end}, "panels": panels}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def test_table_from_sweeps_that_matches_no_wob_says_which_and_why(tmp_path):
    sweep = _sweep(tmp_path / "sw")
    p = table("--from-sweeps", sweep, "--wob-kn", "100", "--no-rig", "--policies", "pi", "--out", tmp_path / "o")
    assert p.returncode == 2
    line = one_line(p.stderr)
    assert str(sweep) in line and "160 kN" in line and "100" in line


@pytest.mark.parametrize("text", ["[]", "null", "{\"config\": 3}", "{trunc"])
def test_table_from_sweeps_hostile_summary_is_one_line(tmp_path, text):
    (tmp_path / "sw").mkdir()
    (tmp_path / "sw" / "summary.json").write_text(text)
    p = table("--from-sweeps", tmp_path / "sw", "--no-rig", "--policies", "pi", "--out", tmp_path / "o")
    assert p.returncode == 2 and "--from-sweeps" in one_line(p.stderr)


def test_table_console_tables_are_separated_by_a_blank_line(tmp_path):
    p = table("--t-end", "0.01", "--wob-kn", "100", "120", "--no-rig", "--policies", "pi", "--out", tmp_path / "o")
    assert p.returncode == 0, p.stderr
    assert "|\n\n**DrillString-v0, WOB 120 kN" in p.stdout


# --------------------------------------------------------------------------------------------------
# 5: time to beat compares like with like


def _cmaes_record(run: Path, env_kwargs: str, env_id: str = "DrillString-v0") -> Path:
    run.mkdir()
    (run / "config.yml").write_text(f"algo: cmaes\nenv_id: {env_id}\nseed: 0\nenv_kwargs: {env_kwargs}\n")
    cols = ["generation", "wall_s", "env_steps"] + [f"J_best_{w}kN_100rpm" for w in (100, 120, 140, 160)]
    (run / "progress.csv").write_text(",".join(cols) + "\n1,10,1000,0.01,0.01,0.01,0.01\n")
    return run


@pytest.mark.parametrize(("env_kwargs", "env_id", "says"), [
    ("{t_end: 300}", "DrillString-v0", "over 300 s, the baselines' over 100 s"),
    ("{t_end: 100, friction_source: table2}", "DrillString-v0", "other law"),
    ("{initial_rpm: 90}", "DrillString-v0", "initial_rpm=90"),
    ("{}", "DrillStringRig-v0", "trained on DrillStringRig-v0"),
])
def test_time_to_beat_refuses_records_unlike_the_baselines(tmp_path, env_kwargs, env_id, says):
    from evaluation.time_to_beat import read_progress, unlike

    p = read_progress(_cmaes_record(tmp_path / "r", env_kwargs, env_id))
    assert says in unlike(p, t_end=100.0)


def test_time_to_beat_accepts_like_records(tmp_path):
    from evaluation.time_to_beat import read_progress, unlike

    assert unlike(read_progress(_cmaes_record(tmp_path / "r", "{t_end: 100, control_dt: 0.1}"))) == ""
    sac = tmp_path / "sac"
    sac.mkdir()  # an SB3 run scores its evaluations on the paper scenario (100 s) whatever its training horizon
    (sac / "config.yml").write_text("algo: sac\nenv_id: DrillString-v0\nenv_kwargs: {control_dt: 0.1, t_end: 20}\n")
    (sac / "eval_progress.csv").write_text("num_timesteps,train_wall_s,J_100kN,J_120kN,J_140kN,J_160kN\n"
                                           "100,1.0,0.1,0.1,0.1,0.1\n")
    assert unlike(read_progress(sac)) == ""
    (sac / "config.yml").write_text("algo: sac\nenv_kwargs: {control_dt: 0.1}\neval_env_kwargs: {t_end: 50}\n")
    assert "over 50 s" in unlike(read_progress(sac))


# --------------------------------------------------------------------------------------------------
# 7, 16c, 16f: evaluate.py


def evaluate_cli(*args):
    from evaluation.cli import main

    return run_main(main, *args)


@pytest.mark.parametrize("draw", ["wob_kn=[100,100]", "rpm=[60,80]"])
def test_randomized_case_keys_are_refused(tmp_path, draw):
    p = evaluate_cli("--policy", "pi", "--randomize", draw, "--wob-kn", "120", "--t-end", "1", "--no-plots",
                     "--out", tmp_path / "o")
    assert p.returncode == 2 and "--randomize" in one_line(p.stderr) and not (tmp_path / "o").exists()


def test_scoreboard_flag_is_in_the_help():
    p = evaluate_cli("--help")
    assert p.returncode == 0 and "--scoreboard" in p.stdout


def test_interrupted_table_md_is_marked_incomplete(tmp_path, monkeypatch):
    import dataclasses

    import evaluation.cli as cli

    real = cli.evaluate

    def first_case_then_ctrl_c(specs, plan, rows, curves):
        real(specs, dataclasses.replace(plan, wobs=plan.wobs[:1]), rows=rows, curves=curves)
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "evaluate", first_case_then_ctrl_c)
    p = evaluate_cli("--policy", "pi", "--wob-kn", "100", "120", "--t-end", "0.1", "--no-plots", "--out",
                     tmp_path / "o")
    assert p.returncode == 130
    table = (tmp_path / "o" / "table.md").read_text()
    assert table.startswith("**Incomplete: interrupted after 1 of 2")
    assert "Incomplete" in (tmp_path / "o" / "report.md").read_text()


# --------------------------------------------------------------------------------------------------
# 13: the scoreboard's training seeds come from the runs' configs


class _Quiet:
    def section(self, *a):
        pass


def test_seed_runs_read_the_seed_from_config_and_refuse_duplicates(tmp_path):
    import shutil

    from evaluation.scoreboard.cli import load_seed_specs
    from evaluation.scoreboard.runs import v0_plan

    shipped = ROOT / "agents" / "pretrained" / "cmaes_v0"
    for name, seed in (("cmaes_seed0", 0), ("cmaes_seed1", 0), ("cmaes_seed7", 3), ("cmaes_seed2", None)):
        (tmp_path / name).mkdir()
        shutil.copy(shipped / "policy.json", tmp_path / name / "policy.json")
        if seed is not None:
            text = (shipped / "config.yml").read_text().replace("seed: 0", f"seed: {seed}")
            (tmp_path / name / "config.yml").write_text(text)
    specs, records, unusable, _ = load_seed_specs(tmp_path, set(), "cpu", v0_plan(1.0), _Quiet())
    assert [(r["folder"], r["seed"]) for r in records] == [("cmaes_seed0", 0), ("cmaes_seed7", 3)]
    why = {u["folder"]: u["reason"] for u in unusable}
    assert "duplicates cmaes_seed0" in why["cmaes_seed1"] and "no training seed" in why["cmaes_seed2"]


def test_fewer_than_three_seeds_have_no_interval():
    from evaluation.scoreboard import board as B
    from evaluation.scoreboard.render import seed_tables

    wobs = [100.0, 120.0]
    rows = [{"policy": f"s{k}", "wob_kn": w, "episode": 0, "J": 0.1 + 0.01 * k} for k in range(3) for w in wobs]

    def section(n):
        runs = [{"algo": "cmaes", "name": f"s{k}", "seed": k, "folder": f"cmaes_seed{k}"} for k in range(n)]
        return B.seed_section(rows, runs, [], {100.0: 0.2, 120.0: 0.2}, wobs, 200, "d", "")

    one, three = section(1), section(3)
    assert one["algos"][0]["overall"]["iqm"]["lo"] is None and one["algos"][0]["per_wob"][0]["iqm"]["hi"] is None
    assert "[n/a]" in "\n".join(seed_tables(one, wobs))
    assert three["algos"][0]["overall"]["iqm"]["lo"] is not None
    assert "[n/a]" not in "\n".join(seed_tables(three, wobs))
    board = {"v0": {"best_baseline": [], "rows": []}, "rig": {"nominal": {"best_baseline": [], "rows": []},
             "randomized": {"policies": []}}, "policies": [], "seeds": one, "wobs": wobs}
    assert any("[n/a]" in ln for ln in B.headline(board))


# --------------------------------------------------------------------------------------------------
# 14c: an unknown --policy lists what there is and the likely meant one


@pytest.mark.parametrize(("name", "meant"), [("cmaes_v0", "did you mean agents/pretrained/cmaes_v0?"),
                                             ("PI", "did you mean pi?"), ("softsped", "did you mean softspeed?")])
def test_unknown_policy_lists_baselines_and_shipped_agents(name, meant):
    import contextlib

    with contextlib.chdir(ROOT):
        p = evaluate_cli("--policy", name, "--t-end", "1", "--no-plots")
    line = one_line(p.stderr)
    assert p.returncode == 2 and meant in line
    assert "baselines: pi, dynwob" in line and "shipped agents: agents/pretrained/cmaes_rig" in line


def test_the_scoreboard_finds_the_shipped_agents():
    from evaluation.scoreboard.discover import PRETRAINED, shipped_agents

    assert PRETRAINED == ROOT / "agents" / "pretrained"
    assert "cmaes_v0" in [d.name for d in shipped_agents()]


# --------------------------------------------------------------------------------------------------
# 15: SIGTERM is Ctrl-C for every CLI (drill_env.cli.sigterm_as_interrupt): one line, exit 130


def test_scoreboard_sigterm_is_one_line_and_130(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    err = tmp_path / "err"
    with open(err, "w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "evaluation.scoreboard", "--quick", "--baselines", "pi",
                                 "--agents", "agents/pretrained/cmaes_v0", "--out", str(tmp_path / "o")],
                                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=fh,
                                env={**os.environ, "PYTHONPATH": str(ROOT)})
        try:
            deadline = time.time() + 120
            while "DrillString-v0:" not in err.read_text() and time.time() < deadline and proc.poll() is None:
                time.sleep(0.2)  # the episodes of (a) have started
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 130, err.read_text()
    assert err.read_text().rstrip().endswith("python -m evaluation.scoreboard: interrupted; nothing written")


def _sigterm_self(*a, **k):
    import os
    import signal

    os.kill(os.getpid(), signal.SIGTERM)
    raise AssertionError("SIGTERM did not interrupt")


@pytest.mark.parametrize("cli", ["evaluate", "train", "scoreboard", "table", "sweep", "simulate"])
def test_every_cli_takes_sigterm_as_ctrl_c(cli, monkeypatch, tmp_path):
    """The work of each CLI receives SIGTERM: the CLI prints one line and exits 130 (not 143, no message)."""
    import agents.cli
    import agents.direct.cli
    import baselines.sweep.cli
    import drill_env.simulate_cli
    import evaluation.baseline_table
    import evaluation.cli
    import evaluation.scoreboard.cli

    mains = {"evaluate": (evaluation.cli, "run", evaluation.cli.main, ["--policy", "pi"]),
             "train": (agents.direct.cli, "train", agents.cli.main,
                       ["--algo", "cmaes", "--run-dir", str(tmp_path / "r")]),
             "scoreboard": (evaluation.scoreboard.cli, "run", evaluation.scoreboard.cli.main, []),
             "table": (evaluation.baseline_table, "_run", evaluation.baseline_table.main, []),
             "sweep": (baselines.sweep.cli, "_prepare", baselines.sweep.cli.main, ["--out", str(tmp_path / "s")]),
             "simulate": (drill_env.simulate_cli, "run_cli", drill_env.simulate_cli.main, [])}
    module, work, main, argv = mains[cli]
    monkeypatch.setattr(module, work, _sigterm_self)
    p = run_main(main, *argv)
    assert p.returncode == 130 and "interrupted" in one_line(p.stderr), p.stderr
