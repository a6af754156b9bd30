"""Issue 21, the learners' side: bad settings refused before the run folder exists, the cmaes resume past an
unusable checkpoint, a no-op resume, J and fitness under their own names, ship's whole-folder swap, the one
lag-to-ticks rule, and one test per loader of a file (policy.json, model zip, config.yml, checkpoints,
progress.csv): truncated, wrong type, NaN, wrong shape -> recovered from or refused in one line naming the file.
"""

from __future__ import annotations

import csv
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents import cli as train
from agents.config import lag_in_ticks
from agents.direct.checkpoints import TrainState, latest_checkpoint
from agents.loading import load_agent
from agents.ship import main as ship_main
from agents.ship import ship
from drill_env.cli import CLIError
from tests.conftest import one_line, run_main

ROOT = Path(__file__).resolve().parents[2]
PRETRAINED = ROOT / "agents" / "pretrained"
#: one scenario, 0.5 s episodes, 4 candidates, a rate penalty so that the fitness is not J
TINY = ["--env-kwargs", "t_end=0.5", "--params", "popsize=4", "train_scenarios={wob_kn: [120], rpm: [100]}",
        "penalties={torque_rate: 1.0}"]


def tiny(run_dir: Path, generations: int, *extra) -> object:
    return run_main(train.main, "--algo", "cmaes", "--run-dir", run_dir, "--generations", generations, *TINY, *extra)


@pytest.fixture(scope="module")
def cmaes_run(tmp_path_factory) -> Path:
    """A finished 3-generation cmaes run (copy it before changing it)."""
    run = tmp_path_factory.mktemp("cmaes") / "run"
    p = tiny(run, 3)
    assert p.returncode == 0, p.stderr
    return run


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# ---------------------------------------------------------------------------------------------------
# item 3, 10c: bad settings before the run folder exists


@pytest.mark.parametrize("params, says", [
    ("train_scenarios={wob_kn: [500], rpm: [100]}", "train_scenarios: wob_kn = 500.0 kN is out of range"),
    ("train_scenarios={wob_kn: [120], rpm: [1000]}", "train_scenarios: rpm"),
    ("plateau_tol=abc", "plateau_tol = 'abc' is out of range"),
    ("plateau_tol=.nan", "plateau_tol = nan is out of range"),
    ("cma_options={CMA_mu: abc}", "cma_options"),
])
def test_cmaes_bad_setting_is_one_line_and_leaves_no_run_folder(tmp_path, params, says):
    run = tmp_path / "r"
    p = run_main(train.main, "--algo", "cmaes", "--run-dir", run, "--generations", 1, "--env-kwargs", "t_end=0.5",
                 "--params", params)
    assert p.returncode == 2
    line = [ln for ln in p.stderr.splitlines() if ln.startswith("train.py")]  # (cma may warn about 'abc')
    assert len(line) == 1 and "Traceback" not in p.stderr and says in line[0], p.stderr
    assert not run.exists()


@pytest.mark.parametrize("where", ["file", "parent_is_file"])
def test_cmaes_run_dir_that_is_a_file_is_one_line(bad_out, where):
    p = run_main(train.main, "--algo", "cmaes", "--run-dir", bad_out(where), "--generations", 1, *TINY)
    assert p.returncode == 2
    assert "is a file, not a folder" in one_line(p.stderr)


# ---------------------------------------------------------------------------------------------------
# items 11, 12: resume


def test_cmaes_resume_falls_back_past_a_truncated_newest_checkpoint(cmaes_run, tmp_path):
    run = copy_run(cmaes_run, tmp_path / "run")
    newest = latest_checkpoint(run / "checkpoints")
    assert newest.name == "cma_gen_00003.pkl"
    newest.write_bytes(newest.read_bytes()[:100])
    p = run_main(train.main, "--resume", run, "--generations", 4)
    assert p.returncode == 0, p.stderr
    assert "cma_gen_00003.pkl is unusable" in p.stderr and "continuing from cma_gen_00002.pkl" in p.stderr
    assert (run / "checkpoints" / "unusable" / "cma_gen_00003.pkl").is_file()
    assert TrainState.loads(latest_checkpoint(run / "checkpoints").read_bytes()).generation == 4
    gens = [int(r["generation"]) for r in csv.DictReader(open(run / "progress.csv"))]
    assert gens == [1, 2, 3, 4]  # generation 3 was run again, its old row replaced


@pytest.mark.parametrize("damage", ["truncated", "not a checkpoint"])
def test_cmaes_resume_with_no_usable_checkpoint_is_one_line(cmaes_run, tmp_path, damage):
    run = copy_run(cmaes_run, tmp_path / "run")
    for f in (run / "checkpoints").glob("cma_gen_*.pkl"):
        f.write_bytes(f.read_bytes()[:50] if damage == "truncated" else pickle.dumps([1, 2]))
    p = run_main(train.main, "--resume", run, "--generations", 4)
    assert p.returncode == 2
    line = one_line(p.stderr)
    assert "no usable checkpoint" in line and "cma_gen_00003.pkl" in line
    assert not (run / "checkpoints" / "unusable").exists()  # nothing moved


def test_noop_resume_changes_nothing(cmaes_run, tmp_path):
    run = copy_run(cmaes_run, tmp_path / "run")
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    p = run_main(train.main, "--resume", run, "--generations", 2)
    assert p.returncode == 0, p.stderr
    assert "nothing to do" in p.stdout
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before


# ---------------------------------------------------------------------------------------------------
# item 6: J and fitness under their own names


def test_progress_logs_J_and_fitness_of_the_best_under_their_own_names(cmaes_run):
    best = json.loads((cmaes_run / "best.json").read_text())
    last = list(csv.DictReader(open(cmaes_run / "progress.csv")))[-1]
    assert float(last["fitness_best_so_far"]) == pytest.approx(best["fitness"], rel=1e-12)
    assert float(last["J_best_so_far"]) == pytest.approx(best["J_mean"], rel=1e-12)
    assert best["fitness"] > best["J_mean"] * 1.01  # the penalty makes them differ


# ---------------------------------------------------------------------------------------------------
# item 8: ship


def _sb3_run(root: Path) -> Path:
    root.mkdir()
    for name in ("best_model.zip", "model.zip", "config.yml", "command.txt", "best.json"):
        (root / name).write_text(name)
    return root


def test_ship_swaps_the_folder_in_whole_and_refuses_a_taken_name(cmaes_run, tmp_path):
    dest_root = tmp_path / "pretrained"
    sac = _sb3_run(tmp_path / "sac_run")
    d = ship(sac, "agent", root=dest_root)
    assert sorted(p.name for p in d.iterdir()) == ["best.json", "command.txt", "config.yml", "model.zip"]
    umask = os.umask(0o022)
    os.umask(umask)
    assert d.stat().st_mode & 0o777 == 0o777 & ~umask  # the usual folder mode, not mkdtemp's 0700
    with pytest.raises(CLIError, match="already exists; pass --force"):
        ship(cmaes_run, "agent", root=dest_root)
    d = ship(cmaes_run, "agent", root=dest_root, force=True)
    names = sorted(p.name for p in d.iterdir())
    assert "policy.json" in names and "model.zip" not in names  # no SAC model left beside the CMA-ES policy
    ship(sac, "agent", root=dest_root, force=True, final=True)
    assert not (d / "best.json").exists() and (d / "model.zip").read_text() == "model.zip"  # --final: no stale one
    assert sorted(p.name for p in dest_root.iterdir()) == ["agent"]  # no temporary folder left


@pytest.mark.parametrize("name", ["", ".", "..", "../..", "a/b", ".hidden", "x\\y"])
def test_ship_refuses_a_name_that_is_not_one_plain_component(tmp_path, name):
    sac = _sb3_run(tmp_path / "sac_run")
    before = sorted(PRETRAINED.iterdir())
    p = run_main(ship_main, sac, name)
    assert p.returncode == 2 and "is not allowed" in one_line(p.stderr)
    assert sorted(PRETRAINED.iterdir()) == before


# ---------------------------------------------------------------------------------------------------
# item 16d: one lag-to-ticks rule


def test_lags_round_to_the_nearest_tick_halves_up_with_a_warning(capsys):
    assert [lag_in_ticks(x, 0.1, warn=False) for x in (0.5, 1.0, 1.5, 2.0)] == [5, 10, 15, 20]
    assert [lag_in_ticks(x, 0.01, warn=False) for x in (0.5, 1.0, 1.5, 2.0)] == [50, 100, 150, 200]
    assert capsys.readouterr().err == ""
    assert lag_in_ticks(0.25, 0.1) == 3 and lag_in_ticks(0.35, 0.1) == 4 and lag_in_ticks(0.44, 0.1) == 4
    err = capsys.readouterr().err
    assert "0.25 s is not a whole number of control ticks" in err and "rounded to 3" in err
    assert "0.35 s" in err and "0.44 s" in err
    assert lag_in_ticks(0.3, 0.1) == 3 and capsys.readouterr().err == ""  # 2.9999999999999996: a whole tick


def test_sac_budget_rounded_up_is_said():
    from agents.sb3.trainer import budget_notes

    real, notes = budget_notes({"n_timesteps": 100, "n_envs": 8, "algo": "sac", "eval_freq": -1,
                                "hyperparameters": {"train_freq": 1, "learning_starts": 0}}, 0)
    assert real == 104 and any("n_timesteps 100 runs to 104 steps" in n for n in notes)


# ---------------------------------------------------------------------------------------------------
# loaders: policy.json


def _policy_json(tmp_path: Path, change) -> Path:
    d = json.loads((PRETRAINED / "cmaes_v0" / "policy.json").read_text())
    text = change(d)
    path = tmp_path / "p.json"
    path.write_text(text if isinstance(text, str) else json.dumps(d))
    return path


@pytest.mark.parametrize("change, says", [
    (lambda d: json.dumps(d)[:300], "not a readable JSON policy file"),
    (lambda d: '["format", "drill_env.direct_policy/1"]', "not a direct policy file"),
    (lambda d: d["params"].__setitem__(3, float("nan")), "params[3] (torque:bias*hat_160kN) = nan"),
    (lambda d: d["params"].__setitem__(3, "abc"), "params[3] (torque:bias*hat_160kN) = 'abc' is not a number"),
    (lambda d: d["params"].pop(), "params must be 100 numbers for this policy config, got 99"),
    (lambda d: d.__setitem__("params", 5), "params must be a list of 100 numbers, got int"),
    (lambda d: d["policy"].__setitem__("hidden", "x"), "policy.hidden"),
])
def test_policy_file_loader(tmp_path, change, says):
    path = _policy_json(tmp_path, change)
    with pytest.raises(CLIError) as exc:
        load_agent(path)
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg and says in msg, msg


def test_evaluate_names_the_nan_in_a_policy_file(tmp_path):
    import evaluation.cli as evaluate

    path = _policy_json(tmp_path, lambda d: d["params"].__setitem__(0, float("nan")))
    p = run_main(evaluate.main, "--policy", path, "--wob-kn", 120, "--t-end", 1, "--out", tmp_path / "o")
    assert p.returncode == 2
    assert str(path) in one_line(p.stderr) and "nan" in one_line(p.stderr)


# ---------------------------------------------------------------------------------------------------
# loaders: model zip (the stored normalization), config.yml, an empty run folder


def _model_zip(tmp_path: Path, change) -> Path:
    src = PRETRAINED / "sac" / "model.zip"
    path = tmp_path / "m.zip"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(path, "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            if item == "data":
                d = json.loads(data)
                change(d["drill_env_meta"]["obs_rms"])
                data = json.dumps(d).encode()
            zout.writestr(item, data)
    return path


@pytest.fixture(scope="module")
def sac_model_ok():
    if not (PRETRAINED / "sac" / "model.zip").is_file():
        pytest.skip("no shipped SAC model")


@pytest.mark.parametrize("change, says", [
    (lambda r: r.__setitem__("mean", r["mean"][:-1]), "mean has shape (44,), the model's observation space (45,)"),
    (lambda r: r["var"].__setitem__(0, float("nan")), "var holds NaN or infinite values"),
    (lambda r: r["var"].__setitem__(0, -1.0), "negative variance"),
    (lambda r: r.__setitem__("mean", "abc"), "could not convert string to float"),
    (lambda r: r.__setitem__("var", [["a"]]), "corrupt stored observation normalization"),
    (lambda r: r.pop("clip_obs"), "corrupt stored observation normalization"),
    (lambda r: r.__setitem__("epsilon", float("nan")), "epsilon = nan"),
])
def test_model_zip_loader_checks_the_stored_normalization(sac_model_ok, tmp_path, change, says):
    path = _model_zip(tmp_path, change)
    with pytest.raises(CLIError) as exc:
        load_agent(path)
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg and says in msg, msg


def test_truncated_model_zip_is_one_line(sac_model_ok, tmp_path):
    path = tmp_path / "m.zip"
    path.write_bytes((PRETRAINED / "sac" / "model.zip").read_bytes()[:5000])
    with pytest.raises(CLIError) as exc:
        load_agent(path)
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)


@pytest.mark.parametrize("text, says", [
    ("algo: sac\nenv_kwargs: {a: [1, 2", "is not valid YAML"),
    ("- 1\n- 2\n", "is not a run config (not a mapping)"),
    ("algo: sac\nenv_kwargs: 5\n", "env_kwargs is not a mapping"),
])
def test_config_yml_loader(sac_model_ok, tmp_path, text, says):
    run = tmp_path / "run"
    run.mkdir()
    # a model without its own settings: config.yml is what gives them
    with zipfile.ZipFile(PRETRAINED / "sac" / "model.zip") as zin, zipfile.ZipFile(run / "model.zip", "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            if item == "data":
                d = json.loads(data)
                d.pop("drill_env_meta")
                data = json.dumps(d).encode()
            zout.writestr(item, data)
    (run / "config.yml").write_text(text)
    with pytest.raises(CLIError) as exc:
        load_agent(run)
    msg = str(exc.value)
    assert "\n" not in msg and str(run / "config.yml") in msg and says in msg, msg


@pytest.mark.parametrize("entry, value, says", [
    ("seed", "abc", "seed = 'abc' is out of range"),
    ("env_id", 5, "env_id = 5"),
    ("policy", 5, "policy = 5: expected a mapping"),
    ("generations", "abc", "generations = 'abc' is out of range"),
    ("train_scenarios", [1], "train_scenarios"),
    ("sigma0", float("nan"), "sigma0 = nan"),
    ("plateau_tol", None, "plateau_tol"),
])
def test_cmaes_resume_refuses_a_corrupt_config_yml_naming_it(cmaes_run, tmp_path, entry, value, says):
    run = copy_run(cmaes_run, tmp_path / "run")
    cfg = yaml.safe_load((run / "config.yml").read_text())
    if value is None:
        cfg.pop(entry)
    else:
        cfg[entry] = value
    (run / "config.yml").write_text(yaml.safe_dump(cfg))
    p = run_main(train.main, "--resume", run, "--generations", 4)
    assert p.returncode == 2
    line = one_line(p.stderr)
    assert str(run / "config.yml") in line and says in line, line


def test_cmaes_run_folder_without_a_policy_says_what_is_missing(tmp_path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yml").write_text("algo: cmaes\nenv_id: DrillString-v0\n")
    with pytest.raises(CLIError, match="a cmaes run with no best_policy.json yet: no generation has completed"):
        load_agent(run)
    (run / "config.yml").write_text("algo: sac\n")
    with pytest.raises(CLIError, match=r"checkpoints/ holds no ckpt_<N>_steps\.zip yet"):
        load_agent(run)


# ---------------------------------------------------------------------------------------------------
# loaders: progress.csv


@pytest.mark.parametrize("damage", ["truncated row", "generation not a number", "garbage", "empty"])
def test_cmaes_resume_recovers_from_a_damaged_progress_csv(cmaes_run, tmp_path, damage):
    run = copy_run(cmaes_run, tmp_path / "run")
    path = run / "progress.csv"
    lines = path.read_text().splitlines()
    if damage == "truncated row":
        lines[-1] = lines[-1][:20]
    elif damage == "generation not a number":
        lines[2] = "abc" + lines[2][1:]
    elif damage == "garbage":
        lines = ["\x00\x01 garbage"]
    else:
        lines = []
    path.write_text("".join(ln + "\n" for ln in lines))
    p = run_main(train.main, "--resume", run, "--generations", 4)
    assert p.returncode == 0, p.stderr
    if damage != "empty":
        assert "progress.csv" in p.stdout and "dropped" in p.stdout
    rows = list(csv.DictReader(open(path)))
    assert rows and all(r["generation"].isdigit() for r in rows) and rows[-1]["generation"] == "4"
    assert all(None not in r.values() for r in rows)


def test_progress_csv_with_an_older_header_keeps_every_value_under_its_name(tmp_path):
    from agents.rundir import append_csv_row

    path = tmp_path / "progress.csv"
    append_csv_row(path, {"generation": 1, "J_best_so_far": 0.5})
    append_csv_row(path, {"generation": 2, "fitness_best_so_far": 0.7, "J_best_so_far": 0.4})
    rows = list(csv.DictReader(open(path)))
    assert rows == [{"generation": "1", "J_best_so_far": "0.5", "fitness_best_so_far": ""},
                    {"generation": "2", "J_best_so_far": "0.4", "fitness_best_so_far": "0.7"}]
    assert np.isfinite(float(rows[1]["fitness_best_so_far"]))


def test_timing_adds_cpu_time_of_a_resumed_run(tmp_path):
    import json

    from agents.rundir import RunPaths, write_timing

    run = RunPaths(tmp_path)
    write_timing(run, "ppo", 0, 10.0, 100, add=True, cpu_s=8.0)
    write_timing(run, "ppo", 0, 5.0, 50, add=True, cpu_s=4.0)
    t = json.loads(run.timing.read_text())
    assert (t["wall_s"], t["env_steps"], t["cpu_s"]) == (15.0, 150, 12.0)
