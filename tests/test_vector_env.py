"""The native vector env against N single envs (SyncVectorEnv), step for step, including autoresets."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import drill_env  # noqa: F401
from drill_env.env import INFO_NAMES
from drill_env.vector_env import DrillStringVectorEnv

RANDOM = {"wob_kn": (100.0, 140.0), "rpm": (80.0, 120.0), "initial_rpm": (40.0, 100.0), "friction_scale": 0.1}


def _assert_same_step(a, b):
    for x, y, what in zip(a[:4], b[:4], ("obs", "reward", "terminated", "truncated"), strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y), what
    ia, ib = a[4], b[4]
    assert set(ia) == set(ib)
    for k in ia:
        assert np.asarray(ia[k]).dtype == np.asarray(ib[k]).dtype, k
        assert np.array_equal(ia[k], ib[k]), k


def test_make_vec_uses_the_native_vector_env():
    env = gym.make_vec("DrillString-v0", num_envs=3, wob_kn=140.0)
    assert isinstance(env, DrillStringVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.num_envs == 3 and env.observation_space.shape == (3, 9) and env.action_space.shape == (3, 2)
    assert env.single_observation_space == gym.make("DrillString-v0").observation_space
    assert env.max_episode_steps == 10_000
    assert np.all(env.wob_ref == 140e3)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert set(INFO_NAMES) <= set(info) and all(info["_" + k].all() for k in INFO_NAMES)


@pytest.mark.parametrize("kwargs", [
    {"t_end": 0.3, "randomize": RANDOM},  # the env's own horizon truncates (30 ticks)
    {"t_end": 1.0, "max_episode_steps": 23, "obs_mode": "full", "randomize": {"wob_kn": (90.0, 150.0)}},
    {"t_end": 0.25, "wob_kn": 120.0},  # Table 2 start, eq. (6) switch on the first WOB offset
])
def test_matches_sync_vector_env_step_for_step_with_autoresets(kwargs):
    n = 4
    vec = gym.make_vec("DrillString-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    ref = gym.make_vec("DrillString-v0", num_envs=n, vectorization_mode="sync", **kwargs)
    assert isinstance(ref, SyncVectorEnv)
    rng = np.random.default_rng(0)
    o1, i1 = vec.reset(seed=42)
    o2, i2 = ref.reset(seed=42)
    assert np.array_equal(o1, o2) and set(i1) == set(i2)
    n_done = 0
    for k in range(150):
        a = rng.uniform(-1.2, 1.2, (n, 2)).astype(np.float32)
        if k % 7 == 0:
            a[:, 1] = 0.0
        s1, s2 = vec.step(a), ref.step(a)
        _assert_same_step(s1, s2)
        n_done += int(np.sum(s1[2] | s1[3]))
        if k == 50:  # stagger the episodes: reset two sub-envs by mask, with new options
            mask = np.array([True, False, True, False])
            opts = {"reset_mask": mask, "initial_rpm": 90.0}
            r1, r2 = vec.reset(options=dict(opts)), ref.reset(options=dict(opts))
            assert np.array_equal(r1[0], r2[0])
            for key in r2[1]:
                assert np.array_equal(r1[1][key], r2[1][key]), key
    assert n_done >= 3 * n  # several autoresets happened on both sides


def test_parallel_and_serial_ticks_are_bitwise_equal():
    n = 64
    par = DrillStringVectorEnv(num_envs=n, parallel=True, randomize=RANDOM, t_end=0.5)
    ser = DrillStringVectorEnv(num_envs=n, parallel=False, randomize=RANDOM, t_end=0.5)
    assert par.parallel and not ser.parallel
    o1, _ = par.reset(seed=1)
    o2, _ = ser.reset(seed=1)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(3)
    for _ in range(120):
        a = rng.uniform(-1, 1, (n, 2))
        _assert_same_step(par.step(a), ser.step(a))


def test_seed_list_and_none():
    env = DrillStringVectorEnv(num_envs=3, randomize=RANDOM)
    o1, _ = env.reset(seed=[5, 6, 7])
    o2, _ = env.reset(seed=5)
    assert np.array_equal(o1, o2)
    single = gym.make("DrillString-v0", randomize=RANDOM)
    assert np.array_equal(single.reset(seed=6)[0], o1[1])
    env.reset(seed=None)  # continues each sub-env's generator
    with pytest.raises(ValueError, match="num_envs"):
        env.reset(seed=[1, 2])


def test_nan_action_raises_and_leaves_all_systems_untouched_but_ignored_on_autoreset():
    env = DrillStringVectorEnv(num_envs=3, t_end=0.05)
    env.reset(seed=0)
    b = env._batch
    a = np.zeros((3, 2))
    for _ in range(2):
        env.step(a)
    arrays = (b.state, b.t, b.ctrl, b.law, b.par, b.steps, b.obs)
    before = [x.copy() for x in arrays]
    bad = a.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"actions\[1\]"):
        env.step(bad)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 2)))
    assert all(np.array_equal(x, y) for x, y in zip(before, arrays, strict=True))
    for _ in range(3):
        _, _, _, trunc, _ = env.step(a)
    assert trunc.all()  # 5 ticks = t_end
    obs, rew, term, trunc, info = env.step(bad)  # every sub-env autoresets: the actions are ignored
    assert np.all(rew == 0) and not term.any() and not trunc.any() and np.all(info["t"] == 0.0)


def test_numerical_failure_terminates_one_sub_env_with_reason_then_resets_it():
    env = DrillStringVectorEnv(num_envs=3)
    env.reset(seed=0)
    a = np.zeros((3, 2), dtype=np.float32)
    env.step(a)
    env._batch.state[2, 4] = np.inf
    obs, rew, term, trunc, info = env.step(a)
    assert term.tolist() == [False, False, True] and not trunc.any()
    assert info["_reason"].tolist() == [False, False, True] and info["reason"][2] == "non-finite state"
    assert np.isfinite(obs).all() and env.observation_space.contains(obs) and np.isfinite(rew).all()
    obs, rew, term, trunc, info = env.step(a)
    assert not term.any() and rew[2] == 0.0 and info["t"][2] == 0.0 and "reason" not in info


def test_vector_env_pickles_and_renders():
    env = DrillStringVectorEnv(num_envs=2, render_mode="rgb_array", t_end=0.2)
    env.reset(seed=0)
    for _ in range(25):  # through an autoreset
        env.step(np.full((2, 2), 0.5))
    frames = env.render()
    assert len(frames) == 2 and frames[0].dtype == np.uint8 and frames[0].ndim == 3
    twin = pickle.loads(pickle.dumps(env))
    a = np.full((2, 2), -0.3)
    _assert_same_step(env.step(a), twin.step(a))
    env.close()


@pytest.mark.parametrize("kwargs", [{"num_envs": 0}, {"num_envs": 2, "wob_kn": 300.0},
                                    {"num_envs": 2, "max_episode_steps": 0},
                                    {"num_envs": 2, "render_mode": "human"}])
def test_invalid_vector_kwargs(kwargs):
    with pytest.raises(ValueError):
        DrillStringVectorEnv(**kwargs)
