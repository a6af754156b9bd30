"""train.py against issue 11: short horizons, bad output paths, SIGTERM, bad hyperparameters, corrupt
checkpoints, seeds, CLI over YAML randomization, short budgets, rl-zoo flags and outputs, the native
vector env under SB3, and rl-zoo itself."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import one_line, run_main

from agents import cli as train
from agents.rundir import checkpoints, latest_checkpoint, read_meta

ROOT = Path(__file__).resolve().parents[2]
TINY_ENV = ["control_dt=0.1", "t_end=2"]
TINY = {
    "sac": ["learning_starts=50", "batch_size=16", "buffer_size=1000", "policy_kwargs={net_arch: [8]}"],
    "ppo": ["n_steps=32", "batch_size=32", "n_epochs=1", "policy_kwargs={net_arch: [8]}"],
}


def tiny(algo: str, run_dir: Path, timesteps: int = 200, eval_freq: int = 60, ckpt_freq: int = 100, extra=()):
    return [
        "--algo", algo, "--run-dir", str(run_dir), "--timesteps", str(timesteps), "--n-envs", "2",
        "--env-kwargs", *TINY_ENV, "--params", *TINY[algo], "--eval-env-kwargs", "t_end=2",
        "--eval-freq", str(eval_freq), "--checkpoint-freq", str(ckpt_freq), "--no-progress", *extra,
    ]  # fmt: skip


def cli(*args, timeout=240, cwd=ROOT):
    """``python train.py ARGS`` run from ``cwd``: its main in this process (exit code, stdout, stderr)."""
    import contextlib

    from agents.cli import main

    with contextlib.chdir(cwd):
        return run_main(main, *args)




def eval_steps(run: Path) -> list[int]:
    with np.load(run / "evaluations.npz") as d:
        return d["timesteps"].tolist()


# ---------------------------------------------------------------------------------------------------
# A2: an evaluation horizon of one tick


def test_eval_env_of_one_tick_trains_and_resumes(tmp_path):
    """Issue 11 A2: ``--eval-env-kwargs t_end=0.1`` (one 0.1 s tick, two metric samples) evaluated at every
    eval_freq; the run then resumes (it crashed at the first evaluation and left a dead folder)."""
    run = tmp_path / "ppo"
    args = tiny("ppo", run, timesteps=128, eval_freq=32)
    args[args.index("--eval-env-kwargs") + 1] = "t_end=0.1"
    args.insert(args.index("--params") + 1, "selection=null")  # one paper-scenario episode, not ppo.yml's 16
    p = cli(*args)
    assert p.returncode == 0, p.stderr
    assert eval_steps(run) == [32, 64, 96, 128]
    with np.load(run / "evaluations.npz") as d:
        assert np.isfinite(d["J"]).all() and d["ep_lengths"].tolist() == [[1]] * 4
    p = cli("--resume", run, "--timesteps", 192, "--no-progress")
    assert p.returncode == 0, p.stderr
    assert eval_steps(run) == [32, 64, 96, 128, 160, 192]


# ---------------------------------------------------------------------------------------------------
# A3: output paths checked before the work


@pytest.mark.parametrize("case", ["parent_is_file", "is_a_file", "read_only"])
def test_bad_run_dir_is_one_line_before_work(case, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    run_dir = {"parent_is_file": f / "run", "is_a_file": f, "read_only": Path("/proc/drill_env_run")}[case]
    p = cli(*tiny("sac", run_dir, timesteps=50))
    assert p.returncode == 2
    line = one_line(p.stderr)
    assert line.startswith("train.py: error: --run-dir") and str(run_dir) in line
    assert "[train]" not in p.stdout  # found before any env or model was built
    assert f.read_text() == "x"


# ---------------------------------------------------------------------------------------------------
# A4 + A5c: SIGTERM saves a checkpoint; resume continues from it, evaluations on multiples of eval_freq


def test_sigterm_checkpoints_and_resume_continues(tmp_path):
    """Fault injection: SIGTERM a training process mid-run, then ``--resume`` it: exit 130 with a checkpoint
    (model, replay buffer, VecNormalize), a resumed run that starts at that step count and ends at the
    budget, and evaluations still on multiples of eval_freq (they used to land at ckpt + k eval_freq)."""
    from stable_baselines3 import SAC

    from agents.loading import quiet_load

    run = tmp_path / "sac"
    proc = subprocess.Popen(
        [sys.executable, "train.py", *tiny("sac", run, timesteps=1_000_000, eval_freq=100, ckpt_freq=10_000)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    try:
        deadline = time.time() + 120
        for line in proc.stdout:
            if line.startswith("[eval] 200 steps") or time.time() > deadline:
                break
        time.sleep(0.5)  # somewhere between two evaluations
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "SIGTERM" in out
    ck = latest_checkpoint(run / "checkpoints")
    assert ck is not None and ck.replay_buffer is not None and ck.vecnormalize is not None
    assert ck.steps >= 200
    before = eval_steps(run)
    assert before and all(s % 100 == 0 for s in before)

    target = (ck.steps // 100 + 3) * 100
    p = cli("--resume", run, "--timesteps", target, "--no-progress")
    assert p.returncode == 0, p.stderr
    assert f"({ck.steps} steps)" in p.stdout  # continued from the checkpoint
    final = quiet_load(SAC, run / "model.zip", device="cpu")
    assert final.num_timesteps == target
    after = eval_steps(run)
    assert after[: len(before)] == before
    assert after[len(before) :] == [s for s in range(100, target + 1, 100) if s > ck.steps]
    assert len((run / "command.txt").read_text().splitlines()) == 2


# ---------------------------------------------------------------------------------------------------
# A5: hyperparameters checked before the folder; a failed run leaves no dead folder; corrupt checkpoints


@pytest.mark.parametrize(
    "algo, params, needle",
    [
        ("sac", ["batch_size=-1", "learning_starts=100"], "batch_size = -1"),
        ("ppo", ["n_epochs=0"], "n_epochs = 0"),
        ("sac", ["gamma=1.5"], "gamma = 1.5"),
        ("sac", ["gradient_steps=0"], "gradient_steps = 0"),
        ("ppo", ["batch_size=1"], "batch_size = 1"),
        ("ppo", ["learning_rate=lin_x"], "lin_x"),
        ("sac", ["ent_coef=auto_-1"], "ent_coef"),
    ],
)
def test_bad_hyperparameter_is_one_line_before_the_run_folder(algo, params, needle, tmp_path, capsys):
    run = tmp_path / "r"
    assert train.main(["--algo", algo, "--run-dir", str(run), "--timesteps", "100", "--no-progress",
                       "--params", *params]) == 2  # fmt: skip
    assert needle in one_line(capsys.readouterr().err)
    assert not run.exists()


def test_bad_hyperparameter_cli(tmp_path):
    """The issue's reproduction through the command line: one line, exit 2, no run folder."""
    run = tmp_path / "r"
    p = cli("--algo", "sac", "--timesteps", 300, "--run-dir", run, "--params", "batch_size=-1", "learning_starts=100")
    assert p.returncode == 2
    assert "batch_size" in one_line(p.stderr)
    assert not run.exists()


def test_failure_inside_learn_removes_a_folder_without_checkpoint(tmp_path, capsys, monkeypatch):
    """Whatever still fails mid-training gives one line, exit 1, and no dead run folder."""
    from stable_baselines3 import PPO

    def boom(self):
        raise RuntimeError("injected failure")

    monkeypatch.setattr(PPO, "train", boom)
    run = tmp_path / "r"
    assert train.main(tiny("ppo", run, timesteps=200, ckpt_freq=10_000)) == 1
    line = one_line(capsys.readouterr().err)
    assert "injected failure" in line and "removed" in line
    assert not run.exists()


@pytest.fixture
def sac_run(tmp_path):
    """A tiny SAC run with checkpoints at 100 and 200 steps."""
    run = tmp_path / "sac"
    assert train.main(tiny("sac", run, timesteps=200, eval_freq=100, ckpt_freq=100)) == 0
    assert [c.steps for c in checkpoints(run / "checkpoints")] == [200, 100]
    return run


@pytest.mark.parametrize("what", ["replay_buffer", "vecnormalize", "model"])
def test_corrupt_checkpoint_falls_back_to_the_previous_one(sac_run, what, capsys):
    newest = latest_checkpoint(sac_run / "checkpoints")
    getattr(newest, what).write_bytes(b"\x80\x04truncated")
    assert train.main(["--resume", str(sac_run), "--timesteps", "300", "--no-progress"]) == 0
    cap = capsys.readouterr()
    assert "unusable" in cap.err and "Traceback" not in cap.err
    assert "(100 steps)" in cap.out  # resumed from the previous checkpoint
    assert (sac_run / "checkpoints" / "unusable" / newest.model.name).is_file()
    from stable_baselines3 import SAC

    from agents.loading import quiet_load

    assert quiet_load(SAC, sac_run / "model.zip", device="cpu").num_timesteps == 300


def test_no_usable_checkpoint_is_one_line(sac_run, capsys):
    for c in checkpoints(sac_run / "checkpoints"):
        c.model.write_bytes(b"not a zip")
    assert train.main(["--resume", str(sac_run), "--timesteps", "300", "--no-progress"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "no usable checkpoint" in line
    assert [c.steps for c in checkpoints(sac_run / "checkpoints")] == [200, 100]  # nothing moved


@pytest.mark.parametrize("text", ["algo: sac\nenv_id: [unclosed", "algo: sac\n", "- just\n- a list\n"])
def test_corrupt_config_recovered_from_the_checkpoint(sac_run, text, capsys):
    """A corrupt or truncated config.yml: the config the checkpoint's model carries continues the run."""
    good = yaml.safe_load((sac_run / "config.yml").read_text())
    (sac_run / "config.yml").write_text(text)
    assert train.main(["--resume", str(sac_run), "--timesteps", "300", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "config.yml" in err and "Traceback" not in err
    assert yaml.safe_load((sac_run / "config.yml").read_text()) == good
    assert (sac_run / "config.yml.corrupt").read_text() == text


# ---------------------------------------------------------------------------------------------------
# A6: seeds


@pytest.mark.parametrize("seed", ["-1", str(2**31)])
def test_bad_seed_is_one_line(seed, tmp_path):
    p = cli("--algo", "ppo", "--seed", seed, "--timesteps", 64, "--run-dir", tmp_path / "r")
    assert p.returncode == 2
    assert "--seed" in one_line(p.stderr)
    assert not (tmp_path / "r").exists()


# ---------------------------------------------------------------------------------------------------
# B9: an explicit --env-kwargs value wins over the YAML's randomization


def test_env_kwargs_wob_wins_over_yaml_randomize(tmp_path):
    run = tmp_path / "ppo"
    p = cli("--algo", "ppo", "--run-dir", run, "--timesteps", 64, "--n-envs", 2, "--env-kwargs", "wob_kn=140",
            "t_end=2", "--params", *TINY["ppo"], "--eval-freq", -1, "--no-progress")  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "replaces the YAML's randomize wob_kn" in p.stdout
    env_kwargs = yaml.safe_load((run / "config.yml").read_text())["env_kwargs"]
    # ppo.yml draws the protocol's training grid (randomize "train"): the explicit WOB drops only the WOB choice
    from drill_env.protocol import grid_randomize

    rest = {k: v for k, v in grid_randomize().items() if k != "wob_kn"}
    assert env_kwargs["wob_kn"] == 140 and env_kwargs["randomize"] == rest
    # the envs really ran at 140 kN: the training env of the config
    from agents.sb3.envs import make_training_env

    venv = make_training_env(yaml.safe_load((run / "config.yml").read_text()))
    venv.reset()
    assert np.allclose(venv.get_attr("wob_ref")[0], 140e3)
    venv.close()


def test_env_kwargs_value_and_its_randomization_conflict(tmp_path, capsys):
    args = ["--algo", "ppo", "--run-dir", str(tmp_path / "r"), "--env-kwargs", "wob_kn=140",
            "randomize={wob_kn: [100, 160]}"]  # fmt: skip
    assert train.main(args) == 2
    assert "one or the other" in one_line(capsys.readouterr().err)


# ---------------------------------------------------------------------------------------------------
# B11: short budgets say what they will (not) do; no path that was not written


def test_short_sac_budget_warns_and_names_no_best_model(tmp_path):
    run = tmp_path / "sac"
    p = cli("--algo", "sac", "--run-dir", run, "--timesteps", 160, "--env-kwargs", "t_end=2", "--no-progress")
    assert p.returncode == 0, p.stderr
    assert "learning_starts 20000" in p.stderr and "untrained" in p.stderr
    assert "no evaluation" in p.stderr
    assert not (run / "best_model.zip").exists()
    assert "best_model.zip" not in p.stdout
    assert (run / "model.zip").is_file() and str(run / "model.zip") in p.stdout


def test_ppo_budget_rounded_up_to_whole_rollouts_is_said(tmp_path):
    from stable_baselines3 import PPO

    run = tmp_path / "ppo"
    p = cli("--algo", "ppo", "--run-dir", run, "--timesteps", 100, "--n-envs", 2, "--params", *TINY["ppo"],
            "--env-kwargs", *TINY_ENV, "--eval-freq", -1, "--no-progress")  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "n_steps x n_envs = 64 steps: n_timesteps 100 runs to 128 steps" in p.stdout
    assert PPO.load(run / "model.zip", device="cpu").num_timesteps == 128


# ---------------------------------------------------------------------------------------------------
# C16: rl-baselines3-zoo flags and outputs


def test_rl_zoo_flags_and_outputs(tmp_path):
    """-n, -f, -tb, --eval-episodes, --n-eval-envs, --save-freq, -params key:value with a lin_ schedule,
    --log-interval: the zoo layout, a monitor.csv per env, evaluations.npz, eval/mean_reward in TensorBoard,
    checkpoints on multiples of --save-freq."""
    from stable_baselines3 import SAC
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    logs, tb = tmp_path / "logs", tmp_path / "tb"
    args = ["--algo", "sac", "-n", 200, "-f", logs, "-tb", tb, "--eval-freq", 100, "--eval-episodes", 3,
            "--n-eval-envs", 2, "--save-freq", 80, "--log-interval", 1, "--n-envs", 2, "--env-kwargs", *TINY_ENV,
            "--eval-env-kwargs", "t_end=2", "-params", "learning_starts:50", "batch_size:16", "buffer_size:1000",
            "learning_rate:lin_1e-3", "policy_kwargs:dict(net_arch=[8])", "--no-progress"]  # fmt: skip
    p = cli(*args)
    assert p.returncode == 0, p.stderr
    run = logs / "sac" / "DrillString-v0_1"
    assert (run / "model.zip").is_file() and (run / "config.yml").is_file()
    monitors = sorted((run / "monitor").glob("*.monitor.csv"))
    assert [m.name for m in monitors] == ["0.monitor.csv", "1.monitor.csv"]
    for m in monitors:
        lines = m.read_text().splitlines()
        assert lines[0].startswith("#{") and lines[1] == "r,l,t" and len(lines) >= 2 + 200 // 2 // 20
        assert all(int(row.split(",")[1]) == 20 for row in lines[2:])  # 2 s episodes of 20 ticks
    with np.load(run / "evaluations.npz") as d:
        assert d["timesteps"].tolist() == [100, 200]
        assert d["results"].shape == (2, 3) and d["ep_lengths"].tolist() == [[20] * 3] * 2
    assert [c.steps for c in checkpoints(run / "checkpoints")] == [200, 160, 80]
    assert not (run / "tb").exists()
    acc = EventAccumulator(str(next(tb.iterdir()))).Reload()
    tags = acc.Tags()["scalars"]
    assert {"eval/mean_reward", "eval/J", "rollout/ep_rew_mean"} <= set(tags)
    lr = [e.value for e in acc.Scalars("train/learning_rate")]
    assert lr[0] > lr[-1] >= 0 and lr[0] <= 1e-3  # linear decay
    model = SAC.load(run / "model.zip", device="cpu")
    assert type(model.lr_schedule).__name__ in ("FloatSchedule", "LinearSchedule")
    p = cli(*args)  # a second run in the same log folder gets the next number
    assert p.returncode == 0 and (logs / "sac" / "DrillString-v0_2" / "model.zip").is_file()


def test_zoo_flat_yaml_and_conf_file(tmp_path):
    """-conf a zoo-style YAML (hyperparameters flat in the section, normalize as a string)."""
    conf = tmp_path / "ppo.yml"
    conf.write_text(
        "DrillString-v0:\n  n_timesteps: !!float 64\n  policy: MlpPolicy\n  n_envs: 2\n"
        "  normalize: \"dict(norm_obs=True, norm_reward=False)\"\n  env_kwargs: {control_dt: 0.1, t_end: 2}\n"
        "  n_steps: 32\n  batch_size: 32\n  n_epochs: 1\n  learning_rate: lin_3e-4\n"
        "  policy_kwargs: \"dict(net_arch=[8])\"\n"
    )
    run = tmp_path / "r"
    p = cli("--algo", "ppo", "-conf", conf, "--run-dir", run, "--eval-freq", -1, "--no-progress")
    assert p.returncode == 0, p.stderr
    cfg = yaml.safe_load((run / "config.yml").read_text())
    assert cfg["hyperparameters"]["n_steps"] == 32 and cfg["n_timesteps"] == 64
    assert (run / "vecnormalize.pkl").is_file()


# ---------------------------------------------------------------------------------------------------
# C17: SB3 on the native vector env


def test_native_vec_env_adapter_equals_dummy_vec_env():
    """The adapter over DrillStringVectorEnv gives SB3 what DummyVecEnv of monitored single envs gives:
    the same observations, rewards, dones, terminal observations and episode infos, bit for bit."""
    from stable_baselines3.common.env_util import make_vec_env

    from agents.sb3.vec_adapter import native_vec_env

    kw = {"control_dt": 0.1, "t_end": 2.0, "randomize": {"wob_kn": [100, 160]}}
    a = make_vec_env("DrillString-v0", n_envs=3, seed=5, env_kwargs=kw)
    b = native_vec_env("DrillString-v0", 3, kw, seed=5)
    assert np.array_equal(a.reset(), b.reset())
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(45):
        act = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        (oa, ra, da, ia), (ob, rb, db, ib) = a.step(act), b.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb) and ra.dtype == rb.dtype
        assert np.array_equal(da, db)
        for x, y in zip(ia, ib, strict=True):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            assert ("episode" in x) == ("episode" in y)
            if "episode" in x:
                episodes += 1
                assert np.array_equal(x["terminal_observation"], y["terminal_observation"])
                assert (x["episode"]["r"], x["episode"]["l"]) == (y["episode"]["r"], y["episode"]["l"])
    assert episodes == 6
    a.close()
    b.close()


def test_training_on_native_and_dummy_vec_envs_is_the_same(tmp_path):
    """PPO behind VecNormalize learns the same weights on the native vector env as on a DummyVecEnv."""
    import torch

    params = []
    for kind in ("native", "dummy"):
        run = tmp_path / kind
        assert train.main(tiny("ppo", run, timesteps=128, eval_freq=64, extra=["--vec-env", kind])) == 0
        assert yaml.safe_load((run / "config.yml").read_text())["vec_env"] == kind
        assert len(list((run / "monitor").glob("*.monitor.csv"))) == 2
        from stable_baselines3 import PPO

        params.append(PPO.load(run / "model.zip", device="cpu").policy.state_dict())
    for k in params[0]:
        assert torch.equal(params[0][k], params[1][k]), k


def test_saved_models_carry_their_settings(tmp_path):
    run = tmp_path / "ppo"
    args = tiny("ppo", run, timesteps=64, eval_freq=32)
    # observation statistics to carry (ppo.yml normalizes the rewards only); one paper-scenario evaluation
    args[args.index("--params") + 1:args.index("--params") + 1] = ["normalize={norm_obs: true}", "selection=null"]
    assert train.main(args) == 0
    for name in ("model.zip", "best_model.zip"):
        meta = read_meta(run / name)
        assert meta["config"]["env_kwargs"]["control_dt"] == 0.1 and meta["config"]["algo"] == "ppo"
        assert len(meta["obs_rms"]["mean"]) == 9 * (1 + 4)  # 9 channels and their 4 lags (obs_history)


# ---------------------------------------------------------------------------------------------------
# rl-baselines3-zoo itself


@pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None, reason="rl-zoo3 not installed (extra 'zoo')")
@pytest.mark.parametrize("conf", [[], ["-conf", "agents.zoo.ppo"]])
def test_rl_zoo3_trains_drillstring(conf, tmp_path):
    """``python -m rl_zoo3.train --algo ppo --env DrillString-v0 --gym-packages drill_env -n 2000`` (zoo's
    default hyperparameters), and with this project's PPO section through ``-conf agents.zoo.ppo``."""
    p = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "DrillString-v0", "--gym-packages",
         "drill_env", "-n", "2000", *conf],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    zoo_run = tmp_path / "logs" / "ppo" / "DrillString-v0_1"
    assert (zoo_run / "DrillString-v0.zip").is_file()
    # evaluate.py plays zoo's enjoy on the zoo run folder: its env kwargs (-conf: the 0.1 s tick, 16 kN m)
    # and VecNormalize statistics from <env id>/config.yml, args.yml and vecnormalize.pkl
    import csv

    import evaluation.cli as evaluate
    from agents.loading import load_agent

    agent = load_agent(zoo_run)
    assert agent.algo == "ppo" and agent.settings_from == "rl-zoo config"
    assert (agent.obs_rms is not None) == bool(conf)  # zoo's default section does not normalize
    assert agent.env_kwargs == ({"control_dt": 0.1, "torque_max_knm": 16} if conf else {})
    out = tmp_path / "eval"
    assert evaluate.main(["--policy", str(zoo_run), "--wob-kn", "120", "--t-end", "1", "--no-plots", "--out",
                          str(out)]) == 0  # fmt: skip
    with open(out / "results.csv") as fh:
        (row,) = list(csv.DictReader(fh))
    assert float(row["control_dt"]) == pytest.approx(0.1 if conf else 0.01)


# ---------------------------------------------------------------------------------------------------
# the same kinds, found next: malformed YAML values are one line before any folder


@pytest.mark.parametrize(
    "line, needle",
    [
        ("eval_wob_kn: abc", "eval_wob_kn"),
        ("eval_wob_kn: [120, 900]", "eval_wob_kn[1]"),
        ("normalize: {bogus: 1}", "normalize"),
        ("env_kwargs: 5", "env_kwargs"),
        ("n_timesteps: 0", "n_timesteps"),
        ("vec_env: threads", "vec_env"),
    ],
)
def test_malformed_yaml_value_is_one_line(line, needle, tmp_path, capsys):
    conf = tmp_path / "ppo.yml"
    conf.write_text(f"DrillString-v0:\n  n_envs: 2\n  {line}\n  hyperparameters: {{n_steps: 32, batch_size: 32}}\n")
    run = tmp_path / "r"
    assert train.main(["--algo", "ppo", "-conf", str(conf), "--run-dir", str(run), "--no-progress"]) == 2
    assert needle in one_line(capsys.readouterr().err)
    assert not run.exists()


def test_resume_refuses_run_defining_flags(sac_run, capsys):
    assert train.main(["--resume", str(sac_run), "--n-envs", "4", "--eval-freq", "10"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "--n-envs" in line and "--eval-freq" in line


def test_zoo_params_may_set_config_keys(tmp_path):
    """rl-zoo's ``-params n_envs:2 policy:MlpPolicy env_kwargs:{...}`` set the config, not SB3 kwargs."""
    run = tmp_path / "r"
    assert train.main(["--algo", "ppo", "-n", "64", "--run-dir", str(run), "-params", "n_envs:2", "policy:MlpPolicy",
                       "n_steps:32", "batch_size:32", "env_kwargs:{t_end: 2}", "--eval-freq", "-1",
                       "--no-progress"]) == 0  # fmt: skip
    cfg = yaml.safe_load((run / "config.yml").read_text())
    assert cfg["n_envs"] == 2 and cfg["env_kwargs"]["t_end"] == 2 and cfg["env_kwargs"]["control_dt"] == 0.1
    assert "policy" not in cfg["hyperparameters"] and "n_envs" not in cfg["hyperparameters"]


def test_vector_episodes_equal_single_env_episodes():
    """The evaluation episodes of --n-eval-envs N (run_episodes_vec on the native vector env, padded last
    batch) are those of the single env with the same seeds and options."""
    import gymnasium as gym

    import drill_env  # noqa: F401
    from drill_env.rollout import episode_metrics, run_episode, run_episodes_vec

    class Policy:  # deterministic, row-wise: the same actions on one obs row or a batch of them
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            obs = np.asarray(obs, dtype=np.float64)
            return np.tanh(obs[..., [1, 3]] * np.array([-3.0, 5.0])).astype(np.float32), state

    kw = {"control_dt": 0.1, "t_end": 3.0, "randomize": {"friction_scale": 0.2}}
    seeds, options = [3, 4, 5], {"wob_kn": 140.0}
    vec = gym.make_vec("DrillString-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    many = run_episodes_vec(vec, Policy(), seeds, options=options)
    single = gym.make("DrillString-v0", **kw)
    for s, tv in zip(seeds, many, strict=True):
        ts = run_episode(single, Policy(), seed=s, options=options)
        for key in ("t", "omega_bit", "torque_table", "wob", "reward"):
            np.testing.assert_allclose(tv[key], ts[key], rtol=1e-6, atol=1e-9, err_msg=key)
        assert tv["wob_ref"] == ts["wob_ref"] == 140e3
        assert episode_metrics(tv)["J"] == pytest.approx(episode_metrics(ts)["J"], rel=1e-6)
