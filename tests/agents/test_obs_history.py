"""The observation history of the SB3 agents (agents/sb3/obs_history.py): the lag rule, the training VecEnv and
the loaded agent's predict see the same augmented observations."""

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401
from agents.sb3.obs_history import ObsHistory, PredictHistory, lag_ticks, make_vec_obs_history


def test_lags_in_ticks_and_bad_entries():
    assert lag_ticks({"lags_s": [0.5, 1.0, 2.0]}, 0.1) == (5, 10, 20)
    assert lag_ticks(None, 0.1) == ()
    for bad in ({"lags_s": [0.0]}, {"lags_s": [-1]}, {"lags_s": [0.01]}, {"lags": [1]}, {"lags_s": 1.0}):
        with pytest.raises(ValueError, match="obs_history"):
            lag_ticks(bad, 0.1)


def test_ring_buffer_gives_the_observation_L_ticks_ago_and_the_first_before_that():
    h = ObsHistory(2, 1, (1, 3))
    seq = [np.array([[10.0], [20.0]]) + k for k in range(6)]
    x = h.reset(seq[0])
    assert x.tolist() == [[10, 10, 10], [20, 20, 20]]
    for k in range(1, 6):
        x = h.push(seq[k])
        want = [[seq[k][i, 0], seq[max(k - 1, 0)][i, 0], seq[max(k - 3, 0)][i, 0]] for i in range(2)]
        assert x.tolist() == want
    x = h.reset(np.array([[99.0], [0.0]]), mask=np.array([True, False]))
    assert x[0].tolist() == [99, 99, 99] and x[1].tolist() == [25, 24, 22]


def test_training_vecenv_and_loaded_agent_see_the_same_observations():
    """VecObsHistory over an SB3 VecEnv (with an episode end inside) against PredictHistory fed the same raw
    observations with episode_start, bitwise; the terminal observation is augmented too."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    lags = (2, 5)
    venv = DummyVecEnv([lambda: gym.make("DrillString-v0", control_dt=0.1, t_end=1.0) for _ in range(2)])
    venv.seed(3)
    wrapped = make_vec_obs_history(venv, lags)
    assert wrapped.observation_space.shape == (3 * venv.observation_space.shape[0],)
    inner_obs = []
    orig_step = venv.step_wait

    def spy():
        out = orig_step()
        inner_obs.append((out[0].copy(), out[2].copy(), [i.get("terminal_observation") for i in out[3]]))
        return out

    venv.step_wait = spy
    x = wrapped.reset()
    raw0 = x[:, : venv.observation_space.shape[0]]
    agent = PredictHistory(lags)
    np.testing.assert_array_equal(agent(raw0, np.ones(2, bool)), x)
    rng = np.random.default_rng(0)
    n_done = 0
    for _ in range(25):  # 10 ticks an episode: two episode ends per row
        x, _, done, infos = wrapped.step(rng.uniform(-1, 1, (2, 2)).astype(np.float32))
        obs, d, terms = inner_obs[-1]
        if d.any():
            n_done += 1
            ref = PredictHistory(lags)
            ref.hist = ObsHistory(2, obs.shape[1], lags)
            ref.hist.buf[:] = agent.hist.buf
            ref.hist.pos = agent.hist.pos
            last = obs.copy()
            for i in np.flatnonzero(d):
                last[i] = terms[i]
            x_term = ref(last, np.zeros(2, bool))
            for i in np.flatnonzero(d):
                np.testing.assert_array_equal(infos[i]["terminal_observation"], x_term[i])
        np.testing.assert_array_equal(agent(obs, d), x)
    assert n_done >= 2
