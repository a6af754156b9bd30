"""The compiled tick against the plain-numpy statement of the observation and the reward, and the sensors.

:mod:`drill_env.env_reference` writes every observation channel and the reward from the documented
formulas, from an episode's infos; these tests run the env on random trajectories and check that what it
returns is exactly that. Then the sensors (noise, delay): they change what is observed, never the physics,
the reward or the info.
"""

import math
import re

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import drill_env  # noqa: F401
from drill_env.env import OBS_INDEX, DrillStringEnv
from drill_env.env_reference import observe_reference, reward_reference, sensor_normals

CASES = {
    "v0": {},
    "full": {"obs_mode": "full", "wob_kn": 140.0, "rpm": 80.0},
    "noise": {"sensor_noise": 0.05},
    "delay": {"sensor_delay_ticks": 4},
    "everything": {"sensor_noise": 0.02, "sensor_delay_ticks": 2, "obs_mode": "full", "torque_penalty": 0.4,
                   "wob_penalty": 1.5, "torque_lag_s": 0.05, "wob_lag_s": 0.7, "wob_slew_kn_s": 15.0,
                   "torque_slew_knm_s": 60.0, "control_dt": 0.02, "t_end": 6.0,
                   "randomize": {"wob_kn": (90.0, 170.0), "rpm": (50.0, 140.0), "friction_scale": 0.2,
                                 "actuator_scale": 0.3}},
    "table2": {"friction_source": "table2", "wob_kn": 100.0, "torque_max_knm": 25.0, "wob_offset_frac": 0.4},
}


def _episode(env_id, kwargs, seed, n_steps, fail_at=None):
    env = gym.make(env_id, **kwargs)
    u = env.unwrapped
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    rec = {"obs": [obs], "info": [info], "rew": [], "state": [u._batch.state[0].copy()]}
    for k in range(n_steps):
        a = rng.uniform(-1.3, 1.3, 2)
        if k % 37 < 5:
            a[:] = rng.choice([-1.0, 1.0], 2)  # bang-bang stretches
        if fail_at is not None and k == fail_at:
            u._batch.state[0, 4] = np.nan  # a numerical failure inside the kernel's state
        obs, r, term, trunc, info = env.step(a)
        rec["obs"].append(obs)
        rec["info"].append(info)
        rec["rew"].append(r)
        rec["state"].append(u._batch.state[0].copy())
        if term or trunc:
            break
    return u, rec


@pytest.mark.parametrize("name", list(CASES))
def test_compiled_tick_is_the_plain_numpy_observation_and_reward(name):
    for seed in (0, 1):
        u, rec = _episode("DrillString-v0", CASES[name], seed, 400)
        ep = u._batch.episodes[0]
        want = observe_reference(rec["info"], u.omega_ref, u.wob_ref, u.config, ep.noise_key,
                                 np.array(rec["state"]))
        got = np.array(rec["obs"])
        np.testing.assert_allclose(got, want, rtol=2e-7, atol=1e-7)
        assert np.mean(got == want) > 0.99  # float32 of the same float64 formulas: nearly always exact
        rew = reward_reference(rec["info"], u.omega_ref, u.wob_ref, u.config)
        np.testing.assert_allclose(np.array(rec["rew"]), rew[:, 0], rtol=1e-14, atol=1e-15)
        for j, key in enumerate(("reward_deviation", "reward_torque", "reward_wob"), start=1):
            np.testing.assert_allclose([i[key] for i in rec["info"][1:]], rew[:, j], rtol=1e-14, atol=1e-15)


def test_rig_env_and_a_failed_run_match_the_reference_too():
    u, rec = _episode("DrillStringRig-v0", {"obs_mode": "full"}, 3, 300)
    want = observe_reference(rec["info"], u.omega_ref, u.wob_ref, u.config, u._batch.episodes[0].noise_key,
                             np.array(rec["state"]))
    np.testing.assert_allclose(np.array(rec["obs"]), want, rtol=2e-7, atol=1e-7)
    u, rec = _episode("DrillString-v0", {"sensor_noise": 0.01}, 4, 100, fail_at=60)
    assert "reason" in rec["info"][-1] and len(rec["rew"]) == 61
    rew = reward_reference(rec["info"], u.omega_ref, u.wob_ref, u.config)
    np.testing.assert_array_equal(np.array(rec["rew"]), rew[:, 0])
    assert rew[-1, 0] == -(10_000 - 61 + 1)
    want = observe_reference(rec["info"], u.omega_ref, u.wob_ref, u.config, u._batch.episodes[0].noise_key)
    np.testing.assert_allclose(np.array(rec["obs"]), want, rtol=2e-7, atol=1e-7)


def test_observation_table_in_the_docstring_is_the_space():
    """Issue 11 item 15: the documented bounds of every surface channel are the space's bounds."""
    rows = re.findall(r"^\s*\|\s*(\d+)\s*\|[^|]*\|\s*(-?[\d.]+)\s*\|\s*(-?[\d.]+)\s*\|\s*$", DrillStringEnv.__doc__,
                      re.M)
    assert [int(r[0]) for r in rows] == list(range(9))
    space = DrillStringEnv().observation_space
    assert [float(r[1]) for r in rows] == space.low.tolist()
    assert [float(r[2]) for r in rows] == space.high.tolist()


# --------------------------------------------------------------------------------------------------
# sensors


def _run(kwargs, seed=5, n=600, actions_seed=0):
    env = gym.make("DrillString-v0", **kwargs)
    acts = np.random.default_rng(actions_seed).uniform(-1, 1, (n, 2))
    obs, info = env.reset(seed=seed)
    out = {"obs": [obs], "info": [info], "rew": []}
    for a in acts:
        obs, r, _, _, info = env.step(a)
        out["obs"].append(obs)
        out["info"].append(info)
        out["rew"].append(r)
    out["obs"] = np.array(out["obs"])
    return env, out


def test_noise_and_delay_change_the_observation_only():
    _, exact = _run({})
    _, rig = _run({"sensor_noise": 0.02, "sensor_delay_ticks": 3})
    assert exact["rew"] == rig["rew"]  # bitwise: the physics and the reward never see the sensors
    step_keys = set(exact["info"][1])
    assert [{k: i[k] for k in step_keys} for i in exact["info"]] == [{k: i[k] for k in step_keys}
                                                                      for i in rig["info"]]
    assert not np.array_equal(exact["obs"][:, :6], rig["obs"][:, :6])
    assert np.array_equal(exact["obs"][:, 6:], rig["obs"][:, 6:])  # set points and clock: exact, current


@pytest.mark.parametrize("noise", [0.0, 0.03])
def test_delay_shows_the_reading_of_d_ticks_earlier(noise):
    d = 5
    _, now = _run({"sensor_noise": noise})
    _, late = _run({"sensor_noise": noise, "sensor_delay_ticks": d})
    n = len(now["obs"])
    idx = np.maximum(0, np.arange(n) - d)  # before t = 0 the sensors read the initial state
    assert np.array_equal(late["obs"][:, :6], now["obs"][idx, :6])
    assert np.array_equal(late["obs"][:, 6:], now["obs"][:, 6:])


def test_noise_is_gaussian_white_with_the_documented_standard_deviations():
    from baselines import PIPolicy

    s = 0.01
    env = gym.make("DrillString-v0", sensor_noise=s, rpm=90.0, wob_kn=130.0)  # PI keeps every channel in range
    pol = PIPolicy.for_env(env)
    obs, info = env.reset(seed=5)
    out = {"obs": [obs], "info": [info]}
    for _ in range(6000):
        obs, _, _, _, info = env.step(pol.predict(obs)[0])
        out["obs"].append(obs)
        out["info"].append(info)
    out["obs"] = np.array(out["obs"])
    u = env.unwrapped
    wr, wob_ref = u.omega_ref, u.wob_ref
    info = {k: np.array([i[k] for i in out["info"]]) for k in ("omega_table", "angle_error", "wob")}
    o = out["obs"].astype(np.float64)
    from drill_env.env import ANGLE_SCALE, OMEGA_SCALE

    z = {  # the residual of each measured channel, in units of its documented standard deviation
        "speed": (o[:, OBS_INDEX["table_speed"]] * OMEGA_SCALE - info["omega_table"]) / (s * wr),
        "angle": (o[:, OBS_INDEX["angle_error"]] * ANGLE_SCALE - info["angle_error"]) / (s * wr * 1.0),
        "wob": (o[:, OBS_INDEX["wob_error"]] * wob_ref + wob_ref - info["wob"]) / (s * wob_ref),
    }
    for name, x in z.items():
        assert abs(x.mean()) < 0.05 and abs(x.std() - 1.0) < 0.05, (name, x.mean(), x.std())
        assert abs(np.corrcoef(x[1:], x[:-1])[0, 1]) < 0.05, name  # white
    assert abs(np.corrcoef(z["speed"], z["wob"])[0, 1]) < 0.05  # independent channels
    # the stream itself: standard normals, independent across ticks and positions
    zs = np.array([sensor_normals(12345, k) for k in range(20000)])
    assert np.all(np.abs(zs.mean(0)) < 0.03) and np.all(np.abs(zs.std(0) - 1.0) < 0.02)
    assert np.all(np.abs(np.corrcoef(zs.T) - np.eye(4)) < 0.03)


def test_noise_comes_from_the_seed_and_differs_between_episodes():
    a, b, c = (gym.make("DrillString-v0", sensor_noise=0.02) for _ in range(3))
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    oc, _ = c.reset(seed=8)
    assert np.array_equal(oa, ob) and not np.array_equal(oa, oc)
    key1 = a.unwrapped._batch.episodes[0].noise_key
    a.reset()
    assert a.unwrapped._batch.episodes[0].noise_key != key1  # a new noise realization every episode
    # without noise, no draw is spent on it: the scenario draws are the documented ones
    r = {"wob_kn": (100.0, 140.0)}
    e1, e2 = gym.make("DrillString-v0", randomize=r), gym.make("DrillString-v0", randomize=r, sensor_noise=0.01)
    e1.reset(seed=3)
    e2.reset(seed=3)
    assert e1.unwrapped.scenario == e2.unwrapped.scenario
    e1.reset()
    e2.reset()
    assert e1.unwrapped.scenario != e2.unwrapped.scenario  # the noise key was drawn after the WOB


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(noise=st.sampled_from([0.0, 0.005, 0.2]), delay=st.integers(0, 6), full=st.booleans(),
       tau_t=st.sampled_from([0.0, 0.01, 0.3]), slew_t=st.sampled_from([math.inf, 5.0, 500.0]),
       tau_w=st.sampled_from([0.0, 0.2, 2.0]), slew_w=st.sampled_from([math.inf, 1.0, 50.0]),
       seed=st.integers(0, 2**31 - 1),
       actions=st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=8, max_size=80))
def test_fuzz_sensors_and_actuators_against_the_reference_and_the_slew_limits(noise, delay, full, tau_t, slew_t,
                                                                               tau_w, slew_w, seed, actions):
    env = gym.make("DrillString-v0", sensor_noise=noise, sensor_delay_ticks=delay, t_end=1.0,
                   obs_mode="full" if full else "surface", torque_lag_s=tau_t, torque_slew_knm_s=slew_t,
                   wob_lag_s=tau_w, wob_slew_kn_s=slew_w, randomize={"wob_kn": (80.0, 180.0)})
    u = env.unwrapped
    obs, info = env.reset(seed=seed)
    rec = {"obs": [obs], "info": [info], "state": [u._batch.state[0].copy()]}
    for a in actions:
        obs, _, _, _, info = env.step(np.array(a))
        rec["obs"].append(obs)
        rec["info"].append(info)
        rec["state"].append(u._batch.state[0].copy())
    want = observe_reference(rec["info"], u.omega_ref, u.wob_ref, u.config, u._batch.episodes[0].noise_key,
                             np.array(rec["state"]))
    np.testing.assert_allclose(np.array(rec["obs"]), want, rtol=2e-7, atol=1e-7)
    dt = u.config.control_dt
    tq = np.array([i["torque_table"] for i in rec["info"]])
    wob = np.array([i["wob"] for i in rec["info"]])
    assert np.all(np.abs(np.diff(tq)) <= slew_t * 1e3 * dt * (1 + 1e-9) + 1e-9)
    assert np.all(np.abs(np.diff(wob)) <= slew_w * 1e3 * dt * (1 + 1e-9) + 1e-9)
    assert np.all((tq >= 0.0) & (tq <= 40e3))  # a lag never overshoots the command range
