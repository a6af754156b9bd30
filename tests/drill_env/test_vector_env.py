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


RIG = {"t_end": 0.3, "sensor_noise": 0.02, "sensor_delay_ticks": 3, "torque_lag_s": 0.05, "wob_lag_s": 0.5,
       "torque_slew_knm_s": 200.0, "wob_slew_kn_s": 20.0,
       "randomize": {**RANDOM, "actuator_scale": 0.3}}


def _assert_same_infos(ia, ib, where="infos"):
    assert set(ia) == set(ib), (where, set(ia) ^ set(ib))
    for k in ia:
        if isinstance(ia[k], dict):
            _assert_same_infos(ia[k], ib[k], f"{where}[{k}]")
            continue
        x, y = np.asarray(ia[k]), np.asarray(ib[k])
        assert x.dtype == y.dtype and x.shape == y.shape, (where, k)
        if x.dtype == object:  # final_obs: None or an observation per sub-env
            for u, v in zip(x, y, strict=True):
                assert (u is None and v is None) or (u.dtype == v.dtype and np.array_equal(u, v)), (where, k)
        else:
            assert np.array_equal(x, y), (where, k)


def _assert_same_step(a, b):
    for x, y, what in zip(a[:4], b[:4], ("obs", "reward", "terminated", "truncated"), strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y), what
    _assert_same_infos(a[4], b[4])


@pytest.mark.parametrize("env_id", ["DrillString-v0", "DrillStringRig-v0"])
def test_make_vec_uses_the_native_vector_env(env_id):
    env = gym.make_vec(env_id, num_envs=3, wob_kn=140.0, randomize=None)
    assert isinstance(env, DrillStringVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.num_envs == 3 and env.observation_space.shape == (3, 9) and env.action_space.shape == (3, 2)
    assert env.single_observation_space == gym.make(env_id).observation_space
    assert env.max_episode_steps == 10_000 and env.spec.max_episode_steps is None
    assert np.all(env.wob_ref == 140e3)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert set(INFO_NAMES) <= set(info) and all(info["_" + k].all() for k in INFO_NAMES)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize(("env_id", "kwargs"), [
    ("DrillString-v0", {"t_end": 0.3, "randomize": RANDOM}),  # the env's own horizon truncates (30 ticks)
    ("DrillString-v0", {"t_end": 1.0, "max_episode_steps": 23, "obs_mode": "full",
                        "randomize": {"wob_kn": (90.0, 150.0)}}),
    ("DrillString-v0", {"t_end": 0.25, "wob_kn": 120.0, "friction_source": "table2"}),
    ("DrillString-v0", RIG),  # sensor noise from per-sub-env generators, delay, lags, randomized actuators
    ("DrillStringRig-v0", {"t_end": 0.4}),
])
def test_matches_sync_vector_env_step_for_step_with_autoresets(env_id, kwargs, mode):
    n = 4
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode,
                       **kwargs)
    ref = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode},
                       **kwargs)
    assert isinstance(ref, SyncVectorEnv) and vec.metadata["autoreset_mode"] == mode
    rng = np.random.default_rng(0)
    o1, i1 = vec.reset(seed=42, options={"wob_kn": 140.0})  # options for this reset only, on both sides
    o2, i2 = ref.reset(seed=42, options={"wob_kn": 140.0})
    assert np.array_equal(o1, o2)
    _assert_same_infos(i1, i2)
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
            _assert_same_infos(r1[1], r2[1])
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
    arrays = (b.state, b.t, b.ctrl, b.law, b.episode, b.ticks, b.obs, b.sensor_log)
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


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"num_envs": 0}, "num_envs"), ({"num_envs": 2, "wob_kn": 300.0}, "wob_kn"),
    ({"num_envs": 2, "max_episode_steps": 0}, "max_episode_steps"),
    ({"num_envs": 2, "render_mode": "human"}, "render_mode"),
    ({"num_envs": 2, "autoreset_mode": "Sometimes"}, "autoreset_mode"),
    ({"num_envs": 2, "observation_mode": "different"}, "observation_mode"),
    ({"num_envs": 2, "vector_kwargs": {"context": "spawn"}}, "vector_kwargs"),
    ({"num_envs": 2, "copy": "yes"}, "copy"),
    ({"num_envs": 2, "wrappers": [lambda e: e]}, "wrappers"),
    ({"num_envs": 2, "sensor_noise": float("nan")}, "sensor_noise"),
])
def test_invalid_vector_kwargs(kwargs, field):
    with pytest.raises(ValueError, match=field):
        DrillStringVectorEnv(**kwargs)


def test_vector_kwargs_and_copy():
    env = DrillStringVectorEnv(num_envs=2, vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP,
                                                          "copy": False})
    assert env.autoreset_mode == AutoresetMode.SAME_STEP and env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert DrillStringVectorEnv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP  # per instance
    o1, _ = env.reset(seed=0)
    o2, *_ = env.step(np.zeros((2, 2)))
    assert o1 is o2  # copy=False: the env's own buffer, like SyncVectorEnv(copy=False)
    fresh = DrillStringVectorEnv(num_envs=2, autoreset_mode="SameStep")
    o3, _ = fresh.reset(seed=0)
    assert o3 is not fresh.step(np.zeros((2, 2)))[0]
    # gymnasium's make_vec itself refuses vector_kwargs for a vector entry point: the kwargs route works
    with pytest.raises(gym.error.Error, match="vector_kwargs"):
        gym.make_vec("DrillString-v0", num_envs=2, vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    assert gym.make_vec("DrillString-v0", num_envs=2, autoreset_mode=AutoresetMode.SAME_STEP).autoreset_mode == (
        AutoresetMode.SAME_STEP)


def test_disabled_autoreset_matches_sync_and_refuses_to_step_an_ended_episode():
    kw = {"t_end": 0.1, "randomize": RANDOM}
    mode = AutoresetMode.DISABLED
    vec = gym.make_vec("DrillString-v0", num_envs=3, autoreset_mode=mode, **kw)
    ref = gym.make_vec("DrillString-v0", num_envs=3, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode},
                       **kw)
    _assert_same_infos(vec.reset(seed=1)[1], ref.reset(seed=1)[1])
    a = np.full((3, 2), 0.3, dtype=np.float32)
    for _ in range(10):
        s1, s2 = vec.step(a), ref.step(a)
        _assert_same_step(s1, s2)
    assert s1[3].all()  # every episode ended at 10 ticks
    with pytest.raises(ValueError, match="DISABLED"):
        vec.step(a)
    mask = np.array([True, False, True])
    r1, r2 = vec.reset(options={"reset_mask": mask}), ref.reset(options={"reset_mask": mask})
    assert np.array_equal(r1[0], r2[0])
    _assert_same_infos(r1[1], r2[1])
    with pytest.raises(ValueError, match="sub-env 1"):
        vec.step(a)
