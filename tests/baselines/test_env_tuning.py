"""pi-tuned / dynwob-tuned on an env with sensor noise and delay (the rig): the second tuning stage through the
env (baselines/env_tuning.py) scores gains exactly as single-env episodes do, averages over the fixed noise
seeds, keeps the kernel optimum unless something beats it, and is cached; on v0 (no noise, no delay) the
kernel search alone decides, unchanged."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401
from baselines import env_tuning as et
from baselines.policies import DynamicWOBPolicy, PIPolicy
from baselines.registry import describe, make_baseline
from baselines.tuning import Axis, Grid, TunedGains, tune
from drill_env.rollout import run_episode

RIG = {"randomize": None, "t_end": 2.0, "wob_kn": 140.0}
SMALL = Grid(kp=Axis(0.0, 1000.0, 5, "kp"), ki=Axis(0.0, 500.0, 5, "ki"))


def _rig_kwargs(**kw):
    env = gym.make("DrillStringRig-v0", **{**RIG, **kw})
    try:
        return env.unwrapped.config.as_kwargs()
    finally:
        env.close()


@pytest.mark.parametrize("dynamic", [False, True])
def test_env_j_is_the_mean_of_single_env_episodes(dynamic):
    kwargs = {**_rig_kwargs(), "randomize": None}
    pts = np.array([[600.0, 150.0, 1.0], [300.0, 50.0, 0.0]])
    J = et.env_j(kwargs, pts, dynamic, seeds=(11, 12))
    for row, j in zip(pts, J, strict=True):
        per_seed = []
        for s in (11, 12):
            env = gym.make("DrillString-v0", **kwargs)
            g = {"kp": row[0], "ki": row[1], **({"kw": row[2]} if dynamic else {})}
            pol = (DynamicWOBPolicy if dynamic else PIPolicy).for_env(env, **g)
            tr = run_episode(env, pol, seed=s, step_keys=("reward_deviation",))
            per_seed.append(float(np.cumsum(-tr["reward_deviation"])[-1]) / env.unwrapped.config.n_ticks)
            env.close()
        assert per_seed[0] != per_seed[1]  # the noise streams differ
        assert j == pytest.approx(np.mean(per_seed), rel=1e-12)


def test_tune_through_env_beats_or_keeps_the_kernel_optimum_and_caches(tmp_path):
    kwargs = _rig_kwargs()
    k = tune(140.0, 100.0, dynamic=False, grid=SMALL, t_end=2.0, cache=False)
    r = et.tune_through_env(kwargs, k, dynamic=False, cache_path=tmp_path)
    assert r.seeds == list(et.NOISE_SEEDS) == [1_000_003, 1_000_004, 1_000_005]
    assert r.J <= r.kernel_env_J and r.kernel["kp"] == k.kp
    pts = et.candidates(k, False)
    assert tuple(pts[0]) == (k.kp, k.ki, 0.0) and len(pts) > 100
    assert r.J <= float(et.env_j({**kwargs, "randomize": None}, pts, False).min())
    again = et.tune_through_env(kwargs, k, dynamic=False, cache_path=tmp_path)
    assert again.from_cache and (again.kp, again.ki, again.J) == (r.kp, r.ki, r.J)
    # without noise one seed; a different delay is another cache entry
    quiet = et.tune_through_env({**kwargs, "sensor_noise": 0.0}, k, dynamic=False, cache_path=tmp_path)
    assert quiet.seeds == [1_000_003] and not quiet.from_cache


def test_registry_uses_the_env_stage_only_where_the_env_has_noise_or_delay(tmp_path, monkeypatch):
    monkeypatch.setenv("DRILL_ENV_CACHE", str(tmp_path))
    rig = gym.make("DrillStringRig-v0", **RIG)
    pol = make_baseline("pi-tuned", rig, grid=SMALL)
    assert isinstance(pol.tuning, et.EnvTunedGains) and (pol.kp, pol.ki) == (pol.tuning.kp, pol.tuning.ki)
    assert "through the env, mean of 3 noise seeds" in describe("pi-tuned", pol)
    dyn = make_baseline("dynwob-tuned", rig, grid=Grid(SMALL.kp, SMALL.ki, Axis(0.0, 2.0, 2, "kw_kns"))).tuning
    env_seen = dyn.settings["env"]
    assert dyn.dynamic and env_seen["sensor_noise"] == 0.01 and env_seen["sensor_delay_ticks"] == 2
    assert dyn.kernel["settings"]["actuators"]["wob_lag_s"] == 1.0  # the kernel stage saw the rig's lags
    v0 = gym.make("DrillString-v0", t_end=2.0, wob_kn=140.0)
    assert not et.needs_env_stage(v0.unwrapped.config)
    assert isinstance(make_baseline("pi-tuned", v0, grid=SMALL).tuning, TunedGains)
    delayed = gym.make("DrillString-v0", t_end=2.0, wob_kn=140.0, sensor_delay_ticks=2)
    assert et.needs_env_stage(delayed.unwrapped.config)
