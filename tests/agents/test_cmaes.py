"""train.py --algo cmaes: direct policy search on the native vector env (agents/direct/).

Batched evaluation vs each candidate alone in gymnasium.make (bitwise), the warm start vs the paper's
controllers, a smoke run that saves / reloads / evaluates, resume = uninterrupted run, SIGINT, Ray.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401
from agents import cli as train
from agents.direct.checkpoints import TrainState, latest_checkpoint
from agents.direct.evaluator import BatchEvaluator, EvalSpec, episode_j
from agents.direct.features import PolicyConfig, initial_params
from agents.direct.policy import DirectPolicy
from agents.loading import load_agent
from drill_env.rollout import episode_metrics, run_episode

ROOT = Path(__file__).resolve().parents[2]
#: two scenarios, 2 s episodes, 4 candidates: a generation in a fraction of a second
TINY = ["--env-kwargs", "t_end=2", "--params", "popsize=4", "train_scenarios={wob_kn: [120, 160], rpm: [100]}"]
SCENARIOS = ((120.0, 100.0), (160.0, 80.0))


def tiny_run(run_dir: Path, generations: int, *extra: str) -> int:
    return train.main(["--algo", "cmaes", "--run-dir", str(run_dir), "--generations", str(generations), *TINY,
                       *extra])


def candidates(cfg: PolicyConfig, init: str, n: int = 3, seed: int = 1) -> np.ndarray:
    x0 = initial_params(cfg, init)
    return x0 + 0.05 * np.random.default_rng(seed).standard_normal((n, cfg.n_params))


@pytest.mark.parametrize(
    "policy, init",
    [
        ({"class": "linear"}, "dynwob"),
        ({"class": "linear", "schedule_wob": "linear", "torque_lags_s": [0.3]}, "pi"),
        ({"class": "mlp", "hidden": 6, "squash": "tanh"}, "zero"),
        ({"class": "mlp", "hidden": 4, "skip": False, "schedule_rpm": "none"}, "zero"),
    ],
)
def test_batched_evaluation_equals_each_candidate_alone_bitwise(policy, init):
    cfg = PolicyConfig.from_dict(policy)
    params = candidates(cfg, init)
    spec = EvalSpec("DrillString-v0", {"t_end": 2.0}, SCENARIOS, cfg.to_dict(), {})
    res = BatchEvaluator(spec).evaluate(params, [0, 1])
    assert res.J.shape == (3, 2)
    assert len(np.unique(res.J)) == res.J.size  # the candidates really differ
    for c in range(3):
        for s, (wob, rpm) in enumerate(SCENARIOS):
            env = gym.make("DrillString-v0", wob_kn=wob, rpm=rpm, t_end=2.0)
            assert res.J[c, s] == episode_j(env, DirectPolicy(cfg, params[c]), seed=s)
            env.close()


def test_fitness_J_and_rop_are_what_evaluate_reports():
    """The trainer's J (from reward_deviation, trapezoidal end correction) = drill_env.metrics' J of the episode;
    its ROP ratio (rectangle rule) = metrics' (trapezoid) to the end-point term; the ROP penalty is weight x
    max(0, floor - ROP)."""
    cfg = PolicyConfig()
    params = candidates(cfg, "dynwob", n=2)
    pen = {"rop_shortfall": 3.0, "rop_floor": 0.99}
    res = BatchEvaluator(EvalSpec("DrillString-v0", {"t_end": 3.0}, SCENARIOS, cfg.to_dict(), pen)).evaluate(
        params, [0, 1])
    for c in range(2):
        for s, (wob, rpm) in enumerate(SCENARIOS):
            env = gym.make("DrillString-v0", wob_kn=wob, rpm=rpm, t_end=3.0)
            traj = run_episode(env, DirectPolicy(cfg, params[c]), seed=s)
            m = episode_metrics(traj, env.unwrapped.omega_ref, env.unwrapped.wob_ref)
            assert res.J[c, s] == pytest.approx(m["J"], rel=1e-12, abs=1e-14)
            assert res.rop[c, s] == pytest.approx(m["rop_ratio"], abs=2e-3)
            assert res.penalty[c, s] == pytest.approx(3.0 * max(0.0, 0.99 - res.rop[c, s]), abs=1e-15)
            env.close()
    assert (res.penalty > 0).any()


def test_warm_start_from_a_policy_file(tmp_path):
    """--init PATH starts the search at that policy's parameters; a policy of another config is refused."""
    from agents.direct.checkpoints import start_params
    from drill_env.cli import CLIError

    cfg = PolicyConfig()
    x = candidates(cfg, "dynwob", n=1)[0]
    DirectPolicy(cfg, x).save(tmp_path / "p.json")
    np.testing.assert_array_equal(start_params(cfg, str(tmp_path / "p.json"), seed=0), x)
    other = PolicyConfig.from_dict({**cfg.to_dict(), "speed_lags_s": [1.0]})
    with pytest.raises(CLIError, match="policy config differs"):
        start_params(other, str(tmp_path / "p.json"), seed=0)
    # each action's law from its own source: the file's torque row, the paper's dynamic-WOB row
    mixed = start_params(cfg, f"torque={tmp_path / 'p.json'},wob=dynwob", seed=0).reshape(cfg.n_actions, -1)
    np.testing.assert_array_equal(mixed[0], x.reshape(cfg.n_actions, -1)[0])
    np.testing.assert_array_equal(mixed[1], initial_params(cfg, "dynwob").reshape(cfg.n_actions, -1)[1])
    with pytest.raises(CLIError, match="torque= and wob="):
        from agents.direct.config import _check_init

        _check_init("speed=pi")


@pytest.mark.parametrize("init", ["pi", "dynwob"])
def test_warm_start_is_the_paper_controller(init):
    """Hat schedule on the paper WOBs: the initial policy acts as baselines.PIPolicy / DynamicWOBPolicy."""
    from baselines import DynamicWOBPolicy, PIPolicy

    cfg = PolicyConfig(schedule_wob="hat")
    policy = DirectPolicy(cfg, initial_params(cfg, init))
    for wob in (100.0, 120.0, 140.0, 160.0):
        ref = (PIPolicy if init == "pi" else DynamicWOBPolicy).from_paper(wob)
        assert _worst_gap_along(ref, policy, wob) < 1e-6, wob


def _worst_gap_along(ref, policy, wob_kn: float) -> float:
    """The largest |action difference| of ``policy`` from ``ref`` over 400 ticks (4 s) of ``ref``'s own
    trajectory on DrillString-v0 at ``wob_kn`` (reset seed 0)."""
    env = gym.make("DrillString-v0", wob_kn=wob_kn, t_end=4.0)
    obs, _ = env.reset(seed=0)
    worst, start = 0.0, True
    for _ in range(400):
        a, _ = policy.predict(obs, episode_start=[start])
        start = False
        b, _ = ref.predict(obs)
        worst = max(worst, float(np.abs(a - b).max()))
        obs, *_ = env.step(b)
    env.close()
    return worst


def test_zero_init_is_not_the_baseline():
    cfg = PolicyConfig()
    assert not initial_params(cfg, "zero").any()
    assert initial_params(cfg, "pi").any()


def test_predict_history_resets_with_episode_start():
    """A row restarted by episode_start acts like a fresh policy on that row alone (lags and clock reset)."""
    cfg = PolicyConfig(speed_lags_s=(0.05,), startup_tau_s=(0.5,))
    p = candidates(cfg, "dynwob", n=1)[0]
    rng = np.random.default_rng(0)
    obs = rng.uniform(-0.5, 0.5, size=(30, 2, 9)).astype(np.float32)
    obs[..., 6], obs[..., 7] = 1.0, 1.4
    pol, alone = DirectPolicy(cfg, p), DirectPolicy(cfg, p)
    state = None
    for k in range(30):
        start = np.array([k == 0, k in (0, 12)])
        a, state = pol.predict(obs[k], state=state, episode_start=start)
        if k >= 12:
            b, _ = alone.predict(obs[k, 1], episode_start=[k == 12])
            assert np.array_equal(a[1], b)


def test_policy_file_roundtrip_is_json(tmp_path):
    cfg = PolicyConfig.from_dict({"class": "mlp", "hidden": 3})
    pol = DirectPolicy(cfg, candidates(cfg, "pi", n=1)[0], {"note": "x"})
    path = pol.save(tmp_path / "policy.json")
    data = json.loads(path.read_text())  # plain JSON: parameters and config, no pickle
    assert data["format"] == "drill_env.direct_policy/1" and len(data["params"]) == cfg.n_params
    back = DirectPolicy.load(path)
    assert np.array_equal(back.params, pol.params) and back.config == cfg and back.meta["note"] == "x"


def test_bad_policy_config_is_one_clear_error():
    with pytest.raises(ValueError, match="policy.hidden"):
        PolicyConfig.from_dict({"class": "mlp", "hidden": 0})
    with pytest.raises(ValueError, match="unknown key 'lagz'"):
        PolicyConfig.from_dict({"lagz": [1]})


def test_smoke_train_save_reload_evaluate(tmp_path, capsys):
    run = tmp_path / "run"
    assert tiny_run(run, 2) == 0
    for name in ("config.yml", "command.txt", "best_policy.json", "mean_policy.json", "best.json", "progress.csv"):
        assert (run / name).is_file(), name
    assert any((run / "tb").iterdir())
    assert latest_checkpoint(run / "checkpoints").name == "cma_gen_00002.pkl"
    best = json.loads((run / "best.json").read_text())
    agent = load_agent(run)
    assert agent.algo == "cmaes" and agent.env_kwargs["control_dt"] == 0.01
    # evaluate.py runs the saved policy; its J is the J the trainer recorded for that candidate
    out = tmp_path / "eval"
    import evaluation.cli as evaluate

    assert evaluate.main(["--policy", str(run), "--wob-kn", "120", "160", "--t-end", "2", "--out", str(out),
                          "--no-plots"]) == 0
    rows = {float(r.split(",")[1]): r for r in (out / "results.csv").read_text().splitlines()[1:]}
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    for wob in (120.0, 160.0):
        j = float(rows[wob].split(",")[header.index("J")])
        assert j == pytest.approx(best["train_J"][f"{wob:g}kN_100rpm"], rel=1e-12)


def test_resume_gives_the_same_next_generation(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert tiny_run(a, 3) == 0
    assert tiny_run(b, 2) == 0
    assert train.main(["--resume", str(b), "--generations", "3"]) == 0
    sa = TrainState.loads(latest_checkpoint(a / "checkpoints").read_bytes())
    sb = TrainState.loads(latest_checkpoint(b / "checkpoints").read_bytes())
    assert sa.generation == sb.generation == 3
    assert np.array_equal(sa.es.mean, sb.es.mean) and sa.es.sigma == sb.es.sigma
    assert np.array_equal(sa.best_params, sb.best_params) and sa.history == sb.history
    assert sa.rng_state == sb.rng_state
    assert np.array_equal(sa.es.ask(), sb.es.ask())  # and the generation after
    assert (a / "progress.csv").read_text().splitlines()[-1].split(",")[:5] == \
        (b / "progress.csv").read_text().splitlines()[-1].split(",")[:5]
    assert len((b / "command.txt").read_text().splitlines()) == 2


def test_bad_input_is_one_error_line(tmp_path, capsys):
    assert tiny_run(tmp_path / "x", 1, "--params", "popsizee=3") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key 'popsizee'" in err[0]
    assert not (tmp_path / "x").exists()
    assert train.main(["--resume", str(tmp_path / "nowhere")]) == 2
    capsys.readouterr()
    # one parser: a flag of the other family is one error line
    assert train.main(["--algo", "cmaes", "--n-envs", "2", "--run-dir", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["train.py: error: --n-envs is a SAC / PPO option; not with --algo cmaes"]
    assert train.main(["--algo", "sac", "--generations", "2", "--run-dir", str(tmp_path / "y")]) == 2
    assert capsys.readouterr().err.strip() == "train.py: error: --generations is a CMA-ES option; not with --algo sac"
    assert not (tmp_path / "y").exists()


def test_sigint_mid_run_leaves_a_resumable_checkpoint(tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "train.py"), "--algo", "cmaes", "--run-dir", str(run), "--generations", "500",
           "--env-kwargs", "t_end=4", "--params", "popsize=4", "train_scenarios={wob_kn: [120], rpm: [100]}"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        deadline = time.time() + 240
        while latest_checkpoint(run / "checkpoints") is None and time.time() < deadline and proc.poll() is None:
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.3)  # mid-generation, most likely
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (out, err)
    assert "continue with: python train.py --resume" in out
    ck = latest_checkpoint(run / "checkpoints")
    st = TrainState.loads(ck.read_bytes())
    assert 1 <= st.generation < 500 and ck.name == f"cma_gen_{st.generation:05d}.pkl"
    assert train.main(["--resume", str(run), "--generations", str(st.generation + 1)]) == 0
    assert TrainState.loads(latest_checkpoint(run / "checkpoints").read_bytes()).generation == st.generation + 1


@pytest.mark.slow
def test_ray_backend_equals_local():
    pytest.importorskip("ray")
    from agents.direct.evaluator import RayEvaluator

    cfg = PolicyConfig()
    params = candidates(cfg, "dynwob", n=3)
    spec = EvalSpec("DrillString-v0", {"t_end": 1.0}, SCENARIOS, cfg.to_dict(), {})
    local = BatchEvaluator(spec).evaluate(params, [0, 1])
    ev = RayEvaluator(spec, num_cpus=2)
    try:
        assert ev.chunks == 2
        remote = ev.evaluate(params, [0, 1])
    finally:
        ev.close()
    assert np.array_equal(local.J, remote.J) and remote.env_steps == local.env_steps


@pytest.mark.parametrize("name, init", [("cmaes_v0", "dynwob"),
                                        ("cmaes_v0_rop", "torque=agents/pretrained/cmaes_v0,wob=dynwob")])
def test_shipped_policy_reproduces_its_training_J(name, init):
    """A shipped v0 direct policy loads like any agent and scores, in gymnasium.make, the J its search recorded
    at 120 and 160 kN, 100 rpm (bitwise: the batched evaluation is the single env's; v0 has no noise, so the
    reset seed does not matter)."""
    shipped = ROOT / "agents" / "pretrained" / name
    agent = load_agent(shipped)
    meta = agent.model.meta
    assert agent.algo == "cmaes" and meta["warm_started"] is True and meta["init"] == init
    for wob in (120.0, 160.0):
        env = gym.make("DrillString-v0", wob_kn=wob, rpm=100.0, **agent.env_kwargs)
        assert episode_j(env, agent, seed=0) == meta["train_J"][f"{wob:g}kN_100rpm"]
        env.close()


def test_train_grid_scenarios_pin_the_node_and_draw_friction_from_the_seed():
    """train_scenarios: train = the 48 nodes of the protocol's training grid; on v0 the friction factors are
    drawn from each reset seed (grid_env_kwargs); a batched (WOB, rpm, initial rpm) row equals the single env
    reset with those options."""
    from agents.direct.config import DEFAULTS, grid_env_kwargs, scenarios_of
    from drill_env.protocol import TRAINING_GRID as G

    cfg = {**DEFAULTS, "train_scenarios": "train"}
    scen = scenarios_of(cfg)
    assert len(scen) == 48 and set(scen) == {(w, r, i) for w in G.wob_kn for r in G.rpm for i in G.initial_rpm}
    kw = grid_env_kwargs(cfg, "DrillString-v0")
    assert kw == {"randomize": {"friction_scale": 0.15}} and grid_env_kwargs(cfg, "DrillStringRig-v0") == {}
    assert grid_env_kwargs({**cfg, "env_kwargs": {"randomize": None}}, "DrillString-v0") == {"randomize": None}
    pcfg = PolicyConfig()
    params = candidates(pcfg, "dynwob", n=1)
    two = ((100.0, 60.0, 90.0), (160.0, 120.0, 50.0))
    res = BatchEvaluator(EvalSpec("DrillString-v0", {"t_end": 1.0, **kw}, two, pcfg.to_dict(), {})).evaluate(
        params, [5, 6])
    for s, (w, r, i) in enumerate(two):
        env = gym.make("DrillString-v0", t_end=1.0, **kw)
        opts = {"wob_kn": w, "rpm": r, "initial_rpm": i}
        info = env.reset(seed=5 + s, options=opts)[1]
        assert info["initial_rpm"] == i and info["scale_a1"] != 1.0
        assert res.J[0, s] == episode_j(env, DirectPolicy(pcfg, params[0]), seed=5 + s, options=opts)
        env.close()


def test_selection_on_selection_seeds_picks_best_policy(tmp_path):
    """selection: train-grid scores candidates on grid contexts reset from SELECTION_SEEDS; best_policy.json is
    the lowest selection fitness, and its J there (single env, the same resets) is best.json's."""
    from drill_env.protocol import SELECTION_SEEDS, TEST_SEEDS

    run = tmp_path / "run"
    rc = train.main(["--algo", "cmaes", "--run-dir", str(run), "--generations", "2", "--env-kwargs", "t_end=1",
                     "--params", "popsize=3", "train_scenarios={wob_kn: [120], rpm: [100]}", "selection=train-grid",
                     "selection_episodes=3", "selection_every=1", "penalties={rop_shortfall: 0}"])
    assert rc == 0
    best = json.loads((run / "best.json").read_text())
    assert best["selection"] == "train-grid" and best["generation"] in (1, 2)
    pol = json.loads((run / "best_policy.json").read_text())
    lo, hi = pol["selection_seeds"]
    assert lo == SELECTION_SEEDS.start and hi == lo + 2 and hi not in TEST_SEEDS
    agent = load_agent(run)
    js = []
    for s in SELECTION_SEEDS.seeds(3):
        env = gym.make("DrillString-v0", t_end=1.0)
        js.append(episode_j(env, agent.policy, seed=s, options={"randomize": "train"}))
        env.close()
    assert best["selection_J_mean"] == pytest.approx(float(np.mean(js)), rel=1e-12)
    assert best["selection_fitness"] == pytest.approx(float(np.mean(js)), rel=1e-12)  # no penalty


def test_bad_selection_is_one_line(tmp_path, capsys):
    rc = train.main(["--algo", "cmaes", "--run-dir", str(tmp_path / "r"), *TINY, "selection=v0-test"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["train.py: error: selection = 'v0-test' is not allowed; allowed: train-grid, env-random (or null: "
                   "the best training fitness)"]


def test_tuned_warm_start_is_the_tuned_baseline(monkeypatch):
    """init dynwob-tuned: the hat schedule holds the tuned dynamic-WOB gains of each paper WOB (baselines.tuning.tune,
    replaced here by fixed gains), so the initial policy acts as DynamicWOBPolicy with them."""
    from types import SimpleNamespace

    import baselines.tuning
    from baselines import DynamicWOBPolicy

    gains = {100.0: (687.5, 343.75, 4.0), 120.0: (612.5, 290.625, 4.0), 140.0: (568.75, 237.5, 3.0),
             160.0: (556.25, 175.0, 2.0)}
    monkeypatch.setattr(baselines.tuning, "tune", lambda wob_kn, rpm, dynamic, **kw: SimpleNamespace(
        kp=gains[wob_kn][0], ki=gains[wob_kn][1], kw=gains[wob_kn][2] if dynamic else 0.0))
    cfg = PolicyConfig(schedule_wob="hat")
    policy = DirectPolicy(cfg, initial_params(cfg, "dynwob-tuned"))
    for wob, (kp, ki, kw) in gains.items():
        env = gym.make("DrillString-v0", wob_kn=wob, t_end=4.0)
        ref = DynamicWOBPolicy.for_env(env, kp=kp, ki=ki, kw=kw)
        env.close()
        assert _worst_gap_along(ref, policy, wob) < 1e-6, wob


def test_ipop_restart_doubles_the_population_and_resumes_identically(tmp_path):
    """restarts: the plateau rule (here after every generation) restarts cma with popsize x incpopsize from the
    best so far (restart_from: best); progress.csv records it, and a resume after a restart continues it."""
    import csv

    extra = (*TINY[2:], "restarts=2", "plateau_generations=1", "plateau_tol=10", "restart_from=best")
    a, b = tmp_path / "a", tmp_path / "b"
    assert tiny_run(a, 5, *extra) == 0
    with open(a / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["popsize"]) for r in rows] == [4, 4, 8, 8, 16]
    assert [int(r["restart"]) for r in rows] == [0, 0, 1, 1, 2]
    assert tiny_run(b, 3, *extra) == 0
    assert train.main(["--resume", str(b), "--generations", "5"]) == 0
    sa = TrainState.loads(latest_checkpoint(a / "checkpoints").read_bytes())
    sb = TrainState.loads(latest_checkpoint(b / "checkpoints").read_bytes())
    assert sa.restart == sb.restart == 2 and sa.es.popsize == sb.es.popsize == 16
    assert np.array_equal(sa.es.mean, sb.es.mean) and np.array_equal(sa.best_params, sb.best_params)


def test_sigma_scale_gives_per_parameter_steps():
    """sigma_scale: each parameter's initial step is sigma0 x the factor of the first key in its name (cma's
    CMA_stds); the strategy samples with those spreads."""
    from agents.direct.checkpoints import new_state, sigma_stds

    cfg = PolicyConfig()
    run_cfg = {"init": "zero", "seed": 0, "sigma0": 0.01, "popsize": 6, "cma_options": {"CMA_diagonal": True},
               "sigma_scale": {"startup": 5.0, "bias": 3.0}}
    stds = sigma_stds(run_cfg, cfg)
    names = cfg.param_names()
    assert all(stds[i] == (5.0 if "startup" in n else 3.0 if "bias" in n else 1.0) for i, n in enumerate(names))
    assert sigma_stds({**run_cfg, "sigma_scale": {}}, cfg) is None
    es = new_state(run_cfg, cfg).es
    x = np.asarray(es.ask(number=2000))
    spread = x.std(axis=0)
    i_start, i_plain = names.index("torque:startup_1s*hat_100kN"), names.index("torque:speed_error*hat_100kN")
    assert spread[i_start] / spread[i_plain] == pytest.approx(5.0, rel=0.15)


def test_relative_fitness_is_the_mean_ratio_to_the_start(tmp_path):
    """fitness: relative -- the start is scored once (TrainState.fitness_ref, per scenario) and each candidate's
    fitness is the mean over the scenarios of its J + penalty over the start's."""
    run = tmp_path / "run"
    assert tiny_run(run, 2, *TINY[2:], "fitness=relative") == 0
    st = TrainState.loads(latest_checkpoint(run / "checkpoints").read_bytes())
    cfg = PolicyConfig()
    x0 = initial_params(cfg, "dynwob")
    import yaml

    pen = yaml.safe_load((run / "config.yml").read_text())["penalties"]  # (cmaes.yml's ROP rule)
    spec = EvalSpec("DrillString-v0", {"t_end": 2.0}, ((120.0, 100.0), (160.0, 100.0)), cfg.to_dict(), pen)
    ref = BatchEvaluator(spec).evaluate(x0, [0, 1])
    assert st.fitness_ref == [float(v) for v in (ref.J + ref.penalty)[0]]
    best = BatchEvaluator(spec).evaluate(st.best_params, [0, 1])
    assert st.best_fitness == pytest.approx(float(np.mean((best.J + best.penalty)[0] / np.array(st.fitness_ref))),
                                            rel=1e-12)


def test_snapshots_follow_best_policy_with_the_runs_clock(tmp_path):
    """snapshots/gen_<G>.json: best_policy.json each time it changes, with the run's wall / CPU time and env steps
    then; the newest is the final best_policy.json; CPU time is in progress.csv and timing.json."""
    import csv

    from agents.direct.config import snapshot_files

    run = tmp_path / "run"
    assert tiny_run(run, 4) == 0
    snaps = snapshot_files(run)
    assert snaps and [g for g, _ in snaps] == sorted(g for g, _ in snaps)
    clocks = [json.loads(p.read_text())["snapshot"] for _, p in snaps]
    assert [c["generation"] for c in clocks] == [g for g, _ in snaps]
    assert all(c["cpu_s"] > 0 and c["wall_s"] > 0 and c["env_steps"] > 0 for c in clocks)
    assert all(a["wall_s"] < b["wall_s"] and a["cpu_s"] < b["cpu_s"] for a, b in zip(clocks, clocks[1:], strict=False))
    params = [DirectPolicy.load(p).params for _, p in snaps]
    assert all(not np.array_equal(a, b) for a, b in zip(params, params[1:], strict=False))  # only on a change
    np.testing.assert_array_equal(params[-1], DirectPolicy.load(run / "best_policy.json").params)
    assert load_agent(snaps[0][1]).algo == "cmaes"  # loadable by evaluate.py
    with open(run / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    cpu = [float(r["cpu_s"]) for r in rows]
    assert all(0 < a < b for a, b in zip(cpu, cpu[1:], strict=False))
    timing = json.loads((run / "timing.json").read_text())
    assert timing["cpu_s"] == pytest.approx(cpu[-1]) and timing["cpu_s"] <= timing["wall_s"] * 2 + 1


def test_resume_drops_snapshots_after_the_checkpoint(tmp_path):
    from agents.direct.config import SNAPSHOT_DIR, snapshot_files

    run = tmp_path / "run"
    assert tiny_run(run, 2) == 0
    stale = run / SNAPSHOT_DIR / "gen_00009.json"  # as if written by generations lost with their checkpoint
    stale.write_text(snapshot_files(run)[-1][1].read_text())
    assert train.main(["--resume", str(run), "--generations", "3"]) == 0
    assert not stale.exists() and max(g for g, _ in snapshot_files(run)) <= 3


def test_max_cpu_minutes_stops_the_run(tmp_path, capsys):
    """--max-cpu-minutes: a budget of the process's CPU time (checked after each generation, like --max-minutes)."""
    run = tmp_path / "run"
    assert tiny_run(run, 50, "--max-cpu-minutes", "1e-6") == 0
    out = capsys.readouterr().out
    assert "[cmaes] CPU budget: 1 generations" in out
    assert tiny_run(tmp_path / "bad", 2, "--max-cpu-minutes", "0") == 2
    assert capsys.readouterr().err.strip() == "train.py: error: --max-cpu-minutes = 0.0 is out of range; allowed: " \
        "number > 0"


def test_env_tuned_warm_start_takes_the_envs_tuned_gains(monkeypatch):
    """init dynwob-tuned-env: the gains of evaluate.py's dynwob-tuned on the run's env at each paper WOB (its
    nominal scenario, 100 rpm, 100 s, no randomization; baselines.env_tuning, replaced here by fixed gains)."""
    from types import SimpleNamespace

    import baselines.env_tuning

    seen = []
    gains = {100.0: (600.0, 250.0, 4.5), 120.0: (560.0, 200.0, 3.5), 140.0: (470.0, 170.0, 4.0),
             160.0: (560.0, 125.0, 1.5)}

    def fake(env, **kw):
        c = env.unwrapped.config
        seen.append((env.spec.id, c.wob_kn, c.rpm, c.initial_rpm, c.t_end, c.randomize))
        return SimpleNamespace(tuning=SimpleNamespace(kp=gains[c.wob_kn][0], ki=gains[c.wob_kn][1],
                                                      kw=gains[c.wob_kn][2]))

    monkeypatch.setattr(baselines.env_tuning, "tuned_dynwob", fake)
    cfg = PolicyConfig(schedule_wob="hat")
    x = initial_params(cfg, "dynwob-tuned-env", env_id="DrillStringRig-v1")
    assert [s[:5] for s in seen] == [("DrillStringRig-v1", w, 100.0, 70.0, 100.0) for w in gains]
    assert all(not s[5] for s in seen)
    import baselines.tuning

    monkeypatch.setattr(baselines.tuning, "tune", lambda wob_kn, rpm, dynamic, **kw: SimpleNamespace(
        kp=gains[wob_kn][0], ki=gains[wob_kn][1], kw=gains[wob_kn][2]))
    np.testing.assert_array_equal(x, initial_params(cfg, "dynwob-tuned"))  # the same gains, the same start
    other = {**gains, 120.0: (1.0, 1.0, 1.0)}
    monkeypatch.setattr(baselines.tuning, "tune", lambda wob_kn, rpm, dynamic, **kw: SimpleNamespace(
        kp=other[wob_kn][0], ki=other[wob_kn][1], kw=other[wob_kn][2]))
    assert not np.array_equal(x, initial_params(cfg, "dynwob-tuned"))
