"""The direct policy compiled into the env tick (agents/direct/compiled.py) against numpy ``act``, bit for bit.

Two levels: the policy's float64 outputs before the float32 action (a 1-ulp difference in any feature, sum or
tanh fails the first test), and whole population episodes with stick-slip on v0 and the rig ids (J, ROP,
penalties, step counts and every byte of the packed env arrays at the end).
"""

from __future__ import annotations

import numpy as np
import pytest

import drill_env  # noqa: F401
from agents.direct import compiled as cp
from agents.direct.evaluator import BatchEvaluator, EvalSpec
from agents.direct.features import PolicyConfig, forward, initial_params, new_history

POLICIES = [
    {"class": "linear"},  # the shipped layout: hat x rpm schedule, four speed lags, two start-up terms
    {"class": "linear", "schedule_wob": "linear", "torque_lags_s": [0.3], "startup_tau_s": []},
    {"class": "linear", "schedule_wob": "none", "schedule_rpm": "none", "speed_lags_s": [], "string_torque": False,
     "delay_compensation": False, "actions": ["torque"]},
    {"class": "linear", "squash": "tanh", "wob_knots_kn": [90, 130, 170]},
    {"class": "mlp", "hidden": 6, "squash": "tanh"},
    {"class": "mlp", "hidden": 4, "skip": False, "schedule_rpm": "none"},
    {"class": "mlp", "hidden": 20, "schedule_wob": "none", "actions": ["torque"]},
    # > 128 linear terms (numpy's pairwise sum halves), 27 MLP inputs, 13 hidden units
    {"class": "mlp", "hidden": 13, "speed_lags_s": [0.05 * i for i in range(1, 12)],
     "torque_lags_s": [0.1 * i for i in range(1, 12)], "startup_tau_s": [0.5, 2.0, 7.0]},
]


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _observations(rng: np.random.Generator, n: int) -> np.ndarray:
    """Surface observations (float32) around an episode's: set points at, between and beyond the hat knots."""
    x = np.zeros((n, 9), dtype=np.float32)
    x[:, :6] = rng.standard_normal((n, 6)) * rng.choice([0.01, 0.3, 3.0], (n, 1))
    x[:, 4] = rng.uniform(0.0, 1.0, n)
    x[:, 6] = rng.choice([0.6, 0.8, 1.0, 1.13, 1.2], n)
    x[:, 7] = rng.choice([0.8, 1.0, 1.2, 1.37, 1.4, 1.6, 1.75], n)
    x[:, 8] = rng.uniform(0.0, 1.0, n)
    return x


@pytest.mark.parametrize("policy", POLICIES, ids=lambda p: "-".join(f"{k}={v}" for k, v in p.items())[:60])
def test_compiled_forward_is_bitwise_numpy_forward(policy):
    """300 ticks of 40 rows (own and shared parameters), rows restarting their history mid-way: the outputs
    before the float32 rounding agree in every bit, and so do the history rings and clocks."""
    cfg = PolicyConfig.from_dict(policy)
    rng = np.random.default_rng(7)
    n = 40
    params = rng.standard_normal((n, cfg.n_params)) * rng.choice([0.05, 0.5, 3.0], (n, 1))
    shared = params[3]
    h_np, h_cp = new_history(cfg, n), new_history(cfg, n)
    for k in range(300):
        obs = _observations(rng, n)
        if k % 37 == 20:
            restart = rng.random(n) < 0.3
            h_np.fresh |= restart
            h_cp.fresh |= restart
        p = shared if k % 5 == 0 else params
        ref = forward(cfg, p, obs, h_np)
        got = cp.forward(cfg, p, obs, h_cp)
        assert ref.shape == got.shape == (n, cfg.n_actions)
        assert np.array_equal(_bits(ref), _bits(got)), (k, np.flatnonzero(_bits(ref) != _bits(got))[:5])
    assert h_np.pos == h_cp.pos and np.array_equal(h_np.ticks, h_cp.ticks)
    assert np.array_equal(_bits(h_np.speed), _bits(h_cp.speed)) and np.array_equal(_bits(h_np.torque),
                                                                                   _bits(h_cp.torque))


def test_the_pairwise_sum_is_numpys():
    """_pairwise is numpy's sum(axis=-1) for every length (the blocks of 8, the halves above 128, -0.0)."""
    rng = np.random.default_rng(3)
    for n in list(range(1, 140)) + [255, 256, 257, 300, 1000]:
        a = rng.standard_normal((6, n)) * np.exp(rng.uniform(-30, 30, (6, n)))
        a[1] = -0.0
        a[2, ::2] = 0.0
        ref = a.sum(axis=-1)
        got = np.array([0.0 + cp._pairwise(row, 0, n) for row in a])
        assert np.array_equal(_bits(ref), _bits(got)), n


def _episode_pair(env_id: str, policy: dict, init: str, penalties: dict, t_end: float, parallel: bool):
    cfg = PolicyConfig.from_dict(policy)
    x0 = initial_params(cfg, init)
    params = x0 + 0.05 * np.random.default_rng(2).standard_normal((3, cfg.n_params))
    scen = ((100.0, 60.0), (160.0, 80.0), (120.0, 100.0))
    spec = EvalSpec(env_id, {"t_end": t_end}, scen, cfg.to_dict(), penalties, parallel=parallel)
    out = []
    for compiled in (False, True):
        ev = BatchEvaluator(spec, compiled=compiled)
        res = ev.evaluate(params, [5, 6, 7])
        out.append((res, [a.copy() for a in ev.env(9).unwrapped.batch.arrays]))
        ev.close()
    return out


CASES = [
    ("DrillString-v0", {"class": "linear"}, "dynwob", {"torque_rate": 0.1, "wob_rate": 0.2}, False),
    ("DrillStringRig-v0", {"class": "linear", "torque_lags_s": [0.2]}, "pi",
     {"rop_shortfall": 2.0, "rop_floor": 0.99}, True),
    ("DrillString-v0", {"class": "mlp", "hidden": 6, "squash": "tanh", "speed_lags_s": []}, "zero", {}, True),
    ("DrillStringRig-v0", {"class": "mlp", "hidden": 8}, "dynwob", {"wob_rate": 0.5}, False),
    ("DrillStringRig-v1", {"class": "linear", "speed_lags_s": []}, "pi", {}, True),
]


@pytest.mark.slow
@pytest.mark.parametrize("env_id, policy, init, penalties, parallel", CASES)
def test_full_episodes_are_bitwise_the_numpy_loop(env_id, policy, init, penalties, parallel):
    """100-s episodes (the training horizon) of 3 candidates x 3 scenarios, stick-slip at 60 rpm: J, ROP,
    penalties, env steps and the packed arrays (state, info, observation, sensor ring) at the end."""
    (ref, ref_arrays), (got, got_arrays) = _episode_pair(env_id, policy, init, penalties, 100.0, parallel)
    _assert_same(ref, ref_arrays, got, got_arrays)


@pytest.mark.parametrize("env_id, policy, init, penalties, parallel", CASES[:2] + CASES[3:4])
def test_short_episodes_are_bitwise_the_numpy_loop(env_id, policy, init, penalties, parallel):
    (ref, ref_arrays), (got, got_arrays) = _episode_pair(env_id, policy, init, penalties, 12.0, parallel)
    _assert_same(ref, ref_arrays, got, got_arrays)


def _assert_same(ref, ref_arrays, got, got_arrays):
    assert np.array_equal(_bits(ref.J), _bits(got.J)), (ref.J, got.J)
    assert np.array_equal(_bits(ref.rop), _bits(got.rop))
    assert np.array_equal(_bits(ref.penalty), _bits(got.penalty))
    assert ref.env_steps == got.env_steps
    assert len(np.unique(ref.J)) == ref.J.size
    for a, b in zip(ref_arrays, got_arrays, strict=True):
        assert a.tobytes() == b.tobytes()


def test_a_non_finite_action_is_one_error():
    cfg = PolicyConfig()
    params = np.full((1, cfg.n_params), np.nan)
    ev = BatchEvaluator(EvalSpec("DrillString-v0", {"t_end": 0.5}, ((120.0, 100.0),), cfg.to_dict(), {}))
    with pytest.raises(ValueError, match="not finite"):
        ev.evaluate(params, [0])
