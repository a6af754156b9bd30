"""The env's opt-in action modes (centred torque, speed set-point) and the mixture of initial states (issue 17)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401  (registers the ids)
from drill_env import metrics
from drill_env.env_config import hold_torque
from drill_env.params import RAD_S_TO_RPM, BitRockLaw, Controller, Scenario
from drill_env.simulate import simulate

FAST = {"control_dt": 0.1, "torque_max_knm": 16.0}
MIX = {"sliding": 0.3, "stuck": 0.2, "steady": 0.5}


def _run(env, actions, seed=0, options=None):
    obs, info = env.reset(seed=seed, options=options)
    infos, rews = [info], []
    for a in actions:
        obs, r, term, trunc, info = env.step(np.asarray(a, dtype=np.float32))
        infos.append(info)
        rews.append(r)
        if term or trunc:
            break
    return infos, np.array(rews)


def test_hold_torque_is_the_slipping_bit_torque_of_eq2_at_w_ref():
    for wob in (100.0, 120.0, 160.0):
        a1, a2, beta = BitRockLaw(source="eq6").coefficients(wob)
        w = 100.0 / RAD_S_TO_RPM
        assert hold_torque(wob, 100.0) == pytest.approx((a1 + (a2 - a1) * np.exp(-beta * w)) * wob * 1e3, rel=1e-12)
    assert hold_torque(120.0, 100.0, friction_factors=(2.0, 2.0, 1.0)) == pytest.approx(2 * hold_torque(120.0, 100.0))


@pytest.mark.parametrize("env_id", ["DrillString-v0", "DrillStringRig-v1"])
def test_centred_torque_maps_0_to_the_hold_torque_and_reaches_the_whole_range(env_id):
    kw = {**FAST, "torque_lag_s": 0.0, "torque_slew_knm_s": float("inf")} if "Rig" in env_id else FAST
    env = gym.make(env_id, action_mode="centred_torque", **kw)
    env.reset(seed=3)
    u = env.unwrapped
    # nominal friction: the rig's randomized friction factors do not enter T_0
    t0 = hold_torque(u.scenario.wob_kn, u.scenario.rpm)
    for a, want in ((0.0, t0), (-1.0, 0.0), (1.0, 16e3), (5.0, 16e3)):
        info = env.step(np.array([a, 0.0], dtype=np.float32))[4]
        assert info["torque_table"] == pytest.approx(want, rel=1e-12, abs=1e-9)


def test_default_action_mode_is_the_table_torque():
    a = gym.make("DrillString-v0", **FAST)
    b = gym.make("DrillString-v0", action_mode="torque", **FAST)
    acts = np.random.default_rng(0).uniform(-1, 1, (50, 2))
    ia, ra = _run(a, acts)
    ib, rb = _run(b, acts)
    assert np.array_equal(ra, rb)
    assert [i["torque_table"] for i in ia] == [i["torque_table"] for i in ib]
    assert ia[5]["torque_table"] == pytest.approx(0.5 * (acts[4, 0] + 1) * 16e3)


def test_speed_setpoint_at_zero_is_the_papers_continuous_pi():
    env = gym.make("DrillString-v0", action_mode="speed_setpoint", control_dt=0.1, torque_max_knm=40.0, t_end=20.0)
    infos, _ = _run(env, np.zeros((200, 2)))
    tr = simulate(Scenario(wob_kn=120.0, rpm=100.0, initial_rpm=70.0, t_end=20.0),
                  Controller(kp=675.0, ki=175.0, torque_min=0.0, torque_max=40e3), law=BitRockLaw(source="eq6"),
                  sample_dt=0.1)
    wb = np.array([i["omega_bit"] for i in infos])
    assert np.allclose(wb, tr["omega_bit"][0], rtol=0, atol=1e-9)


def test_speed_setpoint_offset_moves_the_mean_table_speed_to_the_set_point():
    env = gym.make("DrillString-v0", action_mode="speed_setpoint", setpoint_frac=0.5, **FAST)
    infos, _ = _run(env, np.tile([0.4, 0.0], (1000, 1)))  # w_sp = 1.2 w_ref
    wt = np.array([i["omega_table"] for i in infos[500:]])
    assert wt.mean() == pytest.approx(1.2 * env.unwrapped.omega_ref, rel=0.01)


@pytest.mark.parametrize("env_id", ["DrillString-v0", "DrillStringRig-v1"])
def test_initial_mix_draws_each_state_at_its_fraction(env_id):
    env = gym.make(env_id, initial_mix=MIX, **FAST)
    counts = dict.fromkeys(MIX, 0)
    for s in range(300):
        _, info = env.reset(seed=s)
        counts[info["initial_state"]] += 1
        if info["initial_state"] == "stuck":
            assert info["omega_bit"] == 0.0 and info["omega_table"] == 0.0 and info["stuck"]
        elif info["initial_state"] == "steady":
            assert info["omega_bit"] == pytest.approx(env.unwrapped.omega_ref)
            law = env.unwrapped.friction  # the episode's drawn friction (the rig randomizes it)
            t_bit = hold_torque(env.unwrapped.scenario.wob_kn, env.unwrapped.scenario.rpm,
                                friction_factors=(law.scale_a1, law.scale_a2, law.scale_beta))
            assert info["torque_bit"] == pytest.approx(t_bit, rel=1e-9)
    for k, p in MIX.items():
        assert abs(counts[k] / 300 - p) < 0.1, counts


def test_initial_mix_leaves_the_other_draws_unchanged():
    rnd = {"wob_kn": (100, 160), "rpm": (80, 120)}
    a = gym.make("DrillString-v0", randomize=rnd, **FAST)
    b = gym.make("DrillString-v0", randomize=rnd, initial_mix={"sliding": 1.0}, **FAST)
    for s in range(5):
        ia, ib = a.reset(seed=s)[1], b.reset(seed=s)[1]
        assert (ia["wob_ref_kn"], ia["rpm_ref"]) == (ib["wob_ref_kn"], ib["rpm_ref"])
        assert ib["initial_state"] == "sliding"


def test_steady_start_is_an_equilibrium_under_the_centred_torque():
    env = gym.make("DrillString-v0", action_mode="centred_torque", initial_mix={"steady": 1.0}, **FAST)
    infos, rews = _run(env, np.zeros((10, 2)))
    assert np.max(np.abs(rews)) < 1e-6  # the bit holds w_ref for 1 s (an unstable equilibrium, exactly met)


@pytest.mark.parametrize("start", ["stuck", "steady", "sliding"])
def test_mean_reward_is_minus_j_from_every_initial_state(start):
    env = gym.make("DrillString-v0", initial_mix={start: 1.0}, action_mode="centred_torque", **FAST)
    acts = np.random.default_rng(1).uniform(-0.5, 0.5, (1000, 2))
    infos, rews = _run(env, acts)
    u = env.unwrapped
    wb = np.array([i["omega_bit"] for i in infos])
    dev = np.abs(wb - u.omega_ref) / u.omega_ref
    keys = ("t", "omega_bit", "omega_table", "torque_table", "wob", "stuck")
    traj = {k: np.array([i[k] for i in infos]) for k in keys}
    n = len(rews)
    J = metrics.compute(traj, u.omega_ref, u.wob_ref, dt_window=None)["J"]
    assert -rews.mean() == pytest.approx(J - (dev[0] - dev[-1]) / (2 * n), rel=1e-9)


@pytest.mark.parametrize("kwargs", [
    {"action_mode": "centred_torque", "initial_mix": MIX},
    {"action_mode": "speed_setpoint", "initial_mix": MIX, "setpoint_frac": 0.3},
])
def test_vector_env_matches_single_envs_bit_for_bit(kwargs):
    n = 3
    venv = gym.make_vec("DrillString-v0", num_envs=n, vectorization_mode="vector_entry_point", **FAST, **kwargs)
    envs = [gym.make("DrillString-v0", **FAST, **kwargs) for _ in range(n)]
    acts = np.random.default_rng(2).uniform(-1, 1, (60, n, 2)).astype(np.float32)
    vo, _ = venv.reset(seed=10)
    so = np.stack([e.reset(seed=10 + i)[0] for i, e in enumerate(envs)])
    assert np.array_equal(vo, so)
    for a in acts:
        vo, vr = venv.step(a)[:2]
        outs = [e.step(a[i]) for i, e in enumerate(envs)]
        assert np.array_equal(vo, np.stack([o[0] for o in outs]))
        assert np.array_equal(vr, np.array([o[1] for o in outs]))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"action_mode": "speed"}, "action_mode"),
    ({"setpoint_frac": 0.0}, "setpoint_frac"),
    ({"initial_mix": {"sliding": 0.5}}, "sum to 1"),
    ({"initial_mix": {"spinning": 1.0}}, "unknown key"),
    ({"initial_mix": {"stuck": 1.0}, "startup": "off_bottom"}, "on_bottom"),
])
def test_bad_options_raise_one_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("DrillString-v0", **kwargs)
