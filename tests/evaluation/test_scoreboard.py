"""The scoreboard (python -m evaluation.scoreboard, evaluate.py --scoreboard): end to end on a quick run, its
numbers against evaluation.plan's and rliable's, the labels of the agents and the one-line errors."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evaluation import scoreboard
from evaluation.scoreboard.discover import agent_info, seed_runs
from evaluation.scoreboard.runs import rig_randomize, rig_test_seed
from evaluation.scoreboard.stats import interval
from tests.conftest import one_line

ROOT = Path(__file__).resolve().parents[2]
CMAES = ROOT / "agents" / "pretrained" / "cmaes_v0"
QUICK_T_END = 10.0


@pytest.fixture(scope="module")
def quick_board(tmp_path_factory):
    """One quick scoreboard (pi + the shipped CMA-ES agent, 3 rig episodes per WOB, 10 s) with a seed-runs
    folder of three CMA-ES runs (the shipped policy as a run folder's best_policy.json with a timing.json and
    as a shipped folder's policy.json without one, and a real one-generation train.py run), one unusable run
    and a folder that is not a seed run."""
    tmp = tmp_path_factory.mktemp("scoreboard")
    runs = tmp / "runs"
    (runs / "cmaes_seed0").mkdir(parents=True)
    shutil.copy(CMAES / "policy.json", runs / "cmaes_seed0" / "best_policy.json")
    shutil.copy(CMAES / "config.yml", runs / "cmaes_seed0" / "config.yml")
    (runs / "cmaes_seed0" / "timing.json").write_text(
        json.dumps({"algo": "cmaes", "seed": 0, "wall_s": 321.5, "env_steps": 4800}))
    (runs / "cmaes_seed1").mkdir()
    shutil.copy(CMAES / "policy.json", runs / "cmaes_seed1" / "policy.json")
    (runs / "cmaes_seed1" / "config.yml").write_text((CMAES / "config.yml").read_text().replace("seed: 0", "seed: 1"))
    subprocess.run([sys.executable, str(ROOT / "train.py"), "--algo", "cmaes", "--generations", "1", "--params",
                    "popsize=4", "--env-kwargs", "t_end=2", "--seed", "2", "--run-dir", str(runs / "cmaes_seed2")],
                   check=True, capture_output=True, cwd=ROOT)  # a real (tiny) run folder with its timing.json
    (runs / "sac_seed0").mkdir()  # no model yet: listed as not evaluated, not an error
    (runs / "notes").mkdir()  # not <algo>_seed<k>: ignored
    out = tmp / "out"
    argv = ["--quick", "--baselines", "pi", "--agents", str(CMAES), "--seed-runs", str(runs), "--out", str(out),
            "--no-progress", "--bootstrap-reps", "200", "--jstar-cache", str(tmp / "jstar")]
    assert scoreboard.main(argv) == 0
    return out, json.loads((out / "scoreboard.json").read_text())


def test_jstar_columns_say_what_the_cache_lacks(quick_board):
    """An empty J* cache: the J / J* columns are "–", and the report and the headline name the missing problems
    (10-s episodes: no J* problem) and the command that fills them, once per section."""
    out, board = quick_board
    md = (out / "scoreboard.md").read_text()
    assert md.count("| J / J* |") == 2  # the v0 and the nominal rig tables
    for sec, tag, env in ((board["v0"], "v0", "DrillString-v0"), (board["rig"]["nominal"], "rig", "DrillStringRig-v0")):
        assert all(r["J_star_ratio"] is None for r in sec["rows"]) and sec["jstar"] == []
        assert f"lacks {tag}_100kN_100rpm" in sec["jstar_missing"]
        assert f"python -m evaluation.optimal --env {env} --wob-kn 100 120 140 160" in sec["jstar_missing"]
        assert sec["jstar_missing"] in md
        assert any(sec["jstar_missing"] in h for h in board["headline"])


def test_end_to_end_outputs(quick_board):
    out, board = quick_board
    for name in ("scoreboard.md", "scoreboard.json", "scoreboard.csv", "J_v0.png", "J_rig.png", "bit_rpm_v0.png",
                 "bit_rpm_rig.png"):
        assert (out / name).stat().st_size > 0, name
    md = (out / "scoreboard.md").read_text()
    assert "python -m evaluation.scoreboard --quick --baselines pi" in md
    seed0 = rig_test_seed()
    assert "eq. (6)" in md and f"seeds {seed0}..{seed0 + 2}" in md and "inside the training box" in md
    assert "`cmaes_v0` (warm-started)" in md and "`cmaes_v0` (warm-started, trained on v0)" in md
    assert "![J per WOB on DrillString-v0](J_v0.png)" in md
    assert scoreboard.agent_table(board) in md  # the README's table is the report's
    assert scoreboard.agent_table(scoreboard.load_board(out / "scoreboard.json")) == scoreboard.agent_table(board)
    short = scoreboard.agent_table(board, agents_only=True).splitlines()
    assert len(short) == 2 + 2 * 4 and sum("(best classical)" in ln for ln in short) == 4
    assert "`sac_seed0` not evaluated" in md and "n/a" in md
    s = board["settings"]
    assert s["t_end"] == QUICK_T_END and s["rig_episodes"] == 3 and s["law"] == "eq6"
    assert [p["name"] for p in board["policies"]] == ["pi", "cmaes_v0"]
    agent = board["policies"][1]
    assert agent["warm_started"] and agent["trained_on"] == "DrillString-v0"
    # every WOB has the one baseline as the best classical one, ratio 1 for it
    for r in board["v0"]["rows"]:
        assert r["best_baseline"] == "pi"
        assert r["J_ratio"] == pytest.approx(r["J"] / next(
            b["J"] for b in board["v0"]["best_baseline"] if b["wob_kn"] == r["wob_kn"]), rel=1e-12)
    with open(out / "scoreboard.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["section"] for r in rows} == {"v0", "rig_nominal", "rig_randomized", "seed_runs"}
    assert sum(r["section"] == "rig_randomized" for r in rows) == 2 * 4 * 3
    # issue 16: the randomized rig episodes use rig-test's reserved seeds, never a trainer's (0, 1, ...)
    from drill_env.protocol import TEST_SEEDS, TRAINING_SEEDS, suite

    rig_test = {c.seed for c in suite("rig-test").cases if c.context is None}
    seeds = {int(r["seed"]) for r in rows if r["section"] == "rig_randomized"}
    assert seeds <= rig_test and all(x in TEST_SEEDS and x not in TRAINING_SEEDS for x in seeds)
    # the cost and the J split are columns of every table; the rule for wins flags each agent
    for col in ("cost (ticks)", "cost: reverse", "cost: overspeed", "J_start (%)", "J_steady (%)", "J_start share",
                "wins vs best classical", "wins on the set's mean"):
        assert col in md, col
    from evaluation.wins import wins

    for r in board["v0"]["rows"]:
        if r["kind"] == "agent":
            b = next(x for x in board["v0"]["best_baseline"] if x["wob_kn"] == r["wob_kn"])
            assert r["wins"] == wins(r["J"], r["rop_ratio"], b["J"], b["rop_ratio"])
        else:
            assert r["wins"] is None
    assert all(np.isfinite(float(r["cost"])) and float(r["cost"]) >= 0 for r in rows)


def test_seed_spread(quick_board):
    import scipy.stats

    out, board = quick_board
    seeds = board["seeds"]
    assert [u["folder"] for u in seeds["unusable"]] == ["sac_seed0"]
    (algo,) = seeds["algos"]
    assert algo["algo"] == "cmaes" and algo["n_seeds"] == 3
    runs = algo["runs"]
    assert [r["seed"] for r in runs] == [0, 1, 2]
    assert [r["model"] for r in runs] == ["best_policy.json", "policy.json", "best_policy.json"]
    assert runs[0]["wall_s"] == 321.5 and runs[0]["env_steps"] == 4800
    assert runs[1]["wall_s"] is None and runs[1]["env_steps"] is None
    timing = json.loads((Path(seeds["dir"]) / "cmaes_seed2" / "timing.json").read_text())  # train.py's
    assert runs[2]["wall_s"] == timing["wall_s"] and runs[2]["env_steps"] == timing["env_steps"] > 0
    # seeds 0 and 1 hold the shipped policy: the same J as the agent in (a)
    v0 = {(r["policy"], r["wob_kn"]): r["J"] for r in board["v0"]["rows"]}
    for run in runs[:2]:
        assert run["J"] == [v0[("cmaes_v0", w)] for w in board["wobs"]]
    m = np.array([r["J"] for r in runs])  # (seeds, WOBs)
    assert not np.allclose(m[2], m[0])
    best = {b["wob_kn"]: b["J"] for b in board["v0"]["best_baseline"]}
    for j, (p, w) in enumerate(zip(algo["per_wob"], board["wobs"], strict=True)):
        assert p["iqm"]["value"] == pytest.approx(scipy.stats.trim_mean(m[:, j], 0.25), rel=1e-12)
        assert p["iqm"]["lo"] <= p["iqm"]["value"] <= p["iqm"]["hi"]
        assert p["mean"] == pytest.approx(m[:, j].mean(), rel=1e-12)
        assert p["std"] == pytest.approx(m[:, j].std(ddof=1), rel=1e-12)
        assert p["J_ratio"] == pytest.approx(p["iqm"]["value"] / best[w], rel=1e-12)
    o = algo["overall"]
    assert o["iqm"]["value"] == pytest.approx(scipy.stats.trim_mean(m, 0.25, axis=None), rel=1e-12)
    assert o["std"] == pytest.approx(m.mean(axis=1).std(ddof=1), rel=1e-12)
    md = (out / "scoreboard.md").read_text()
    assert "| `cmaes_seed1` | 1 |" in md and "| n/a | n/a |" in md


def test_j_equals_agents_evaluation(quick_board):
    """The J of the scoreboard is evaluation.plan's for the same policy and scenario (v0, rig nominal, rig
    randomized episodes with the same seeds), to 1e-12."""
    from evaluation.plan import EvalPlan, resolve_policies
    from evaluation.run import evaluate

    out, board = quick_board
    specs = resolve_policies(["pi", str(CMAES)], "cpu")
    quiet = dict(log=lambda *a: None)
    rows, _ = evaluate(specs, EvalPlan(wobs=[120.0], rpms=[100.0], t_end=QUICK_T_END), **quiet)
    v0 = {(r["policy"], r["wob_kn"]): r["J"] for r in board["v0"]["rows"]}
    for r in rows:
        assert abs(v0[(r["policy"], 120.0)] - r["J"]) <= 1e-12
    rows, _ = evaluate(specs, EvalPlan(wobs=[160.0], rpms=[100.0], t_end=QUICK_T_END, env_id="DrillStringRig-v0",
                                       randomize=None), **quiet)
    nominal = {(r["policy"], r["wob_kn"]): r["J"] for r in board["rig"]["nominal"]["rows"]}
    for r in rows:
        assert abs(nominal[(r["policy"], 160.0)] - r["J"]) <= 1e-12
    plan = EvalPlan(wobs=[140.0], rpms=[100.0], t_end=QUICK_T_END, env_id="DrillStringRig-v0",
                    randomize=rig_randomize(), episodes=3, seed=rig_test_seed())
    rows, _ = evaluate(specs, plan, **quiet)
    with open(out / "scoreboard.csv") as fh:
        csv_rows = [r for r in csv.DictReader(fh) if r["section"] == "rig_randomized" and float(r["wob_kn"]) == 140]
    got = {(r["policy"], int(r["seed"])): float(r["J"]) for r in csv_rows}
    for r in rows:
        assert abs(got[(r["policy"], r["seed"])] - r["J"]) <= 1e-12
    # the pooled mean over WOBs and episodes is the mean of the CSV's episodes
    rnd = {e["policy"]: e for e in board["rig"]["randomized"]["policies"]}
    with open(out / "scoreboard.csv") as fh:
        pi = [float(r["J"]) for r in csv.DictReader(fh) if r["section"] == "rig_randomized" and r["policy"] == "pi"]
    assert rnd["pi"]["mean"]["value"] == pytest.approx(np.mean(pi), rel=1e-12)


@pytest.mark.filterwarnings("ignore:random_state is deprecated:FutureWarning")
def test_intervals_are_rliables():
    """IQM and mean with their 95 % stratified bootstrap intervals are rliable's for a hand-made matrix."""
    import scipy.stats
    from rliable import library as rly
    from rliable import metrics

    scores = np.array([[0.05, 0.09, 0.14, 0.30], [0.04, 0.10, 0.12, 0.26], [0.06, 0.08, 0.17, 0.35]])
    before = np.random.get_state()  # noqa: NPY002
    for name, func in (("iqm", metrics.aggregate_iqm), ("mean", metrics.aggregate_mean)):
        est = interval(scores, name, reps=500, seed=7)
        assert (np.random.get_state()[1] == before[1]).all()  # noqa: NPY002 -- the global generator is left as it was
        assert interval(scores, name, reps=500, seed=7) == est  # reproducible
        np.random.seed(7)  # noqa: NPY002 -- rliable 1.2.0 resamples with the global generator, not random_state
        point, ci = rly.get_interval_estimates({"a": scores}, lambda x, f=func: np.array([f(x)]), reps=500,
                                               random_state=np.random.RandomState(7))
        np.random.set_state(before)  # noqa: NPY002
        assert est.value == point["a"][0]
        assert (est.lo, est.hi) == (ci["a"][0][0], ci["a"][1][0])
        assert est.lo <= est.value <= est.hi
    assert interval(scores, "iqm", reps=50).value == pytest.approx(scipy.stats.trim_mean(scores, 0.25, axis=None))
    assert interval(scores, "mean", reps=50).value == pytest.approx(scores.mean())


def test_labels_and_seed_folders(tmp_path):
    rig = tmp_path / "ppo_rig"
    rig.mkdir()
    assert agent_info(rig).trained_on == "DrillStringRig-v0" and not agent_info(rig).warm_started
    cfg = tmp_path / "a"
    cfg.mkdir()
    (cfg / "config.yml").write_text("env_id: DrillStringRig-v0\nwarm_started: false\n")
    (cfg / "README.md").write_text("# An agent, warm-started\n")
    assert agent_info(cfg).trained_on == "DrillStringRig-v0" and not agent_info(cfg).warm_started  # config wins
    # sac_rig_split: trained on the anti-reverse rig
    (cfg / "config.yml").write_text("env_id: DrillStringRig-v1\nwarm_started: false\n")
    v1 = agent_info(cfg)
    assert v1.trained_on == "DrillStringRig-v1" and v1.is_rig
    assert v1.label("DrillString-v0") == " (trained on rig)"
    assert v1.label("DrillStringRig-v0") == " (trained on DrillStringRig-v1)" and v1.label("DrillStringRig-v1") == ""
    readme = tmp_path / "b"
    readme.mkdir()
    (readme / "README.md").write_text("# SAC for DrillString-v0\n\nIt is **warm-started** from the PI.\n")
    assert agent_info(readme).warm_started and agent_info(readme).trained_on == "DrillString-v0"
    (readme / "README.md").write_text("# SAC, not warm-started\n\n**Warm-up** with random PIs.\n")
    assert not agent_info(readme).warm_started
    assert agent_info(CMAES).warm_started
    assert seed_runs(tmp_path / "none") == ([], f"no training-seed runs: {tmp_path / 'none'} does not exist")
    runs, msg = seed_runs(tmp_path)
    assert runs == [] and "holds no <algo>_seed<k> folder" in msg


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--baselines", "pi", "foo"], "--baselines foo: unknown baseline; allowed: pi, dynwob, fig6, pi-tuned"),
        (["--rig-episodes", "0"], "--rig-episodes = 0 is out of range; allowed: integer >= 1"),
        (["--bootstrap-reps", "0"], "--bootstrap-reps = 0 is out of range; allowed: integer >= 1"),
        (["--agents", "no/such/agent"], "--agents: no such model file or run folder 'no/such/agent'"),
        (["--baselines", "--agents"], "nothing to compare: --baselines and --agents are both empty"),
    ],
)
def test_bad_input_is_one_line(argv, expected, tmp_path, capsys):
    out = tmp_path / "out"
    assert scoreboard.main([*argv, "--out", str(out), "--no-progress"]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("python -m evaluation.scoreboard: error: ") and expected in line
    assert not out.exists()


@pytest.mark.parametrize("kind", ["file", "parent_is_file", "unwritable"])
def test_bad_out_is_one_line(kind, bad_out, capsys):
    assert scoreboard.main(["--baselines", "pi", "--agents", "--out", str(bad_out(kind)), "--no-progress"]) == 2
    line = one_line(capsys.readouterr().err)
    assert f"--out {bad_out(kind)}" in line


def test_evaluate_py_dispatch(tmp_path, capsys):
    import evaluation.cli as evaluate

    assert evaluate.main(["--scoreboard", "--rig-episodes", "0", "--out", str(tmp_path / "o")]) == 2
    assert one_line(capsys.readouterr().err).startswith("evaluate.py --scoreboard: error: --rig-episodes = 0")
    with pytest.raises(SystemExit) as exc:
        evaluate.main(["--scoreboard", "--help"])
    assert exc.value.code == 0
    assert "usage: evaluate.py --scoreboard" in capsys.readouterr().out
