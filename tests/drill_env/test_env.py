"""DrillString-v0: Gymnasium conventions, determinism, validation, action/observation/reward definitions."""

import math
import os
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401  (registers DrillString-v0)
from drill_env import metrics
from drill_env import simulate as sim
from drill_env._envstep import COL_ACTION
from drill_env.env import (
    ANGLE_SCALE,
    INFO_NAMES,
    OBS_INDEX,
    OMEGA_SCALE,
    TWIST_SCALE,
    WOB_SCALE,
    DrillStringEnv,
)
from drill_env.env_config import RESET_INFO_NAMES
from drill_env.params import RAD_S_TO_RPM

REQUIRED_INFO = ("t", "omega_bit", "bit_rpm", "table_rpm", "torque_table", "torque_bit", "wob", "stuck",
                 "reward_deviation", "reward_torque", "reward_wob")
RANDOM = {"wob_kn": (100.0, 140.0), "rpm": (80.0, 120.0), "initial_rpm": (50.0, 90.0), "friction_scale": 0.1}


def _actions(n, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, 2)).astype(np.float32)


def _rollout(env, actions, seed=None, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = {"obs": [obs], "rew": [], "info": [info], "term": [], "trunc": []}
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        out["obs"].append(obs)
        out["rew"].append(r)
        out["info"].append(info)
        out["term"].append(te)
        out["trunc"].append(tr)
        if te or tr:
            break
    return out


def _state(env):
    """Everything the env holds for its system, but the raw action (an input buffer, not state)."""
    b = env.unwrapped._batch
    systems = np.delete(b.systems, [COL_ACTION, COL_ACTION + 1], axis=1)
    return [a.copy() for a in (systems, b.flags, b.sensor_log, b.obs)]


# --------------------------------------------------------------------------------------------------
# registration and checkers


@pytest.mark.parametrize("env_id", ["DrillString-v0", "DrillStringRig-v0"])
def test_registration_spec_and_wrappers(env_id):
    env = gym.make(env_id)
    assert env.spec.max_episode_steps is None  # no TimeLimit: the env's own horizon truncates
    assert "TimeLimit" not in str(env)
    assert env.spec.vector_entry_point == "drill_env.vector_env:DrillStringVectorEnv"
    assert isinstance(env.unwrapped, DrillStringEnv)
    assert env.unwrapped.config.control_dt == 0.01 and env.unwrapped.config.t_end == 100.0
    env2 = gym.make("DrillString-v0", wob_kn=140, rpm=100)
    assert env2.unwrapped.wob_ref == 140e3 and env2.unwrapped.omega_ref == pytest.approx(100 / RAD_S_TO_RPM)


def test_make_with_module_prefix_in_fresh_interpreter_and_lazy_imports():
    code = (
        "import sys, gymnasium as gym\n"
        "env = gym.make('drill_env:DrillString-v0')\n"
        "env.reset(seed=0); env.step(env.action_space.sample())\n"
        "print(type(env.unwrapped).__name__, 'matplotlib' in sys.modules)\n"
        "import subprocess\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["DrillStringEnv", "False"]
    code2 = ("import sys, drill_env\n"
             "print('scipy' in sys.modules, 'matplotlib' in sys.modules, 'numba' in sys.modules)")
    out2 = subprocess.run([sys.executable, "-c", code2], capture_output=True, text=True, timeout=60)
    assert out2.stdout.split() == ["False", "False", "False"], out2.stdout + out2.stderr


@pytest.mark.parametrize(("env_id", "kwargs"), [
    ("DrillString-v0", {}), ("DrillString-v0", {"obs_mode": "full"}), ("DrillString-v0", {"randomize": RANDOM}),
    ("DrillString-v0", {"wob_kn": 160.0, "friction_source": "table2"}),
    ("DrillString-v0", {"sensor_noise": 0.02, "sensor_delay_ticks": 3, "torque_lag_s": 0.05}),
    ("DrillStringRig-v0", {}), ("DrillStringRig-v0", {"obs_mode": "full"}), ("DrillStringRig-v1", {}),
])
def test_gymnasium_and_sb3_check_env_without_warnings(env_id, kwargs):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, **kwargs)  # Rig-v0: gymnasium's "out of date, consider v1" (kept for its agents)
    env2 = gym.make(env_id, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
        sb3_check_env(env2, warn=True)


def test_check_env_render_rgb_array_without_warnings():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("DrillString-v0", render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


# --------------------------------------------------------------------------------------------------
# determinism and pickling


def test_same_seed_gives_bitwise_equal_rollouts_and_other_seed_differs():
    acts = _actions(400, seed=1)
    r1 = _rollout(gym.make("DrillString-v0", randomize=RANDOM), acts, seed=7)
    r2 = _rollout(gym.make("DrillString-v0", randomize=RANDOM), acts, seed=7)
    r3 = _rollout(gym.make("DrillString-v0", randomize=RANDOM), acts, seed=8)
    assert len(r1["rew"]) == 400
    assert all(np.array_equal(a, b) for a, b in zip(r1["obs"], r2["obs"], strict=True))
    assert r1["rew"] == r2["rew"]
    assert r1["info"] == r2["info"]
    assert not np.array_equal(r1["obs"][0], r3["obs"][0])  # the seed changes the drawn scenario


def test_reset_without_seed_continues_the_generator():
    env = gym.make("DrillString-v0", randomize=RANDOM)
    env.reset(seed=3)
    s1 = env.unwrapped.scenario
    env.reset()
    s2 = env.unwrapped.scenario
    env.reset(seed=3)
    assert env.unwrapped.scenario == s1 and s2 != s1


def test_pickle_mid_episode_continues_identically():
    env = gym.make("DrillString-v0", randomize=RANDOM, obs_mode="full")
    acts = _actions(300, seed=2)
    env.reset(seed=5)
    for a in acts[:150]:
        env.step(a)
    twin = pickle.loads(pickle.dumps(env))
    for a in acts[150:]:
        o1, r1, *_ , i1 = env.step(a)
        o2, r2, *_ , i2 = twin.step(a)
        assert np.array_equal(o1, o2) and r1 == r2 and i1 == i2
    renv = gym.make("DrillString-v0", render_mode="rgb_array")
    renv.reset(seed=0)
    renv.render()
    pickle.loads(pickle.dumps(renv.unwrapped)).render()  # the figure is not pickled; it is rebuilt


# --------------------------------------------------------------------------------------------------
# validation


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"wob_kn": 50.0}, "wob_kn"),
        ({"wob_kn": float("nan")}, "wob_kn"),
        ({"wob_kn": "120"}, "wob_kn"),
        ({"rpm": 0.0}, "rpm"),
        ({"rpm": 400.0}, "rpm"),
        ({"initial_rpm": -1.0}, "initial_rpm"),
        ({"t_end": 0.0}, "t_end"),
        ({"t_end": 100.005}, "t_end"),
        ({"control_dt": 1e-4}, "control_dt"),
        ({"obs_mode": "downhole"}, "obs_mode"),
        ({"torque_max_knm": 0.0}, "torque_max_knm"),
        ({"wob_offset_frac": 0.6}, "wob_offset_frac"),
        ({"torque_penalty": -1.0}, "torque_penalty"),
        ({"wob_penalty": float("inf")}, "wob_penalty"),
        ({"friction_source": "table3"}, "friction_source"),
        ({"friction_source": "auto"}, "friction_source"),
        ({"torque_lag_s": -0.1}, "torque_lag_s"),
        ({"wob_lag_s": float("nan")}, "wob_lag_s"),
        ({"wob_lag_s": 11.0}, "wob_lag_s"),
        ({"torque_slew_knm_s": 0.0}, "torque_slew_knm_s"),
        ({"wob_slew_kn_s": -5.0}, "wob_slew_kn_s"),
        ({"wob_slew_kn_s": float("nan")}, "wob_slew_kn_s"),
        ({"sensor_noise": float("nan")}, "sensor_noise"),
        ({"sensor_noise": -0.01}, "sensor_noise"),
        ({"sensor_noise": 0.5}, "sensor_noise"),
        ({"sensor_delay_ticks": -1}, "sensor_delay_ticks"),
        ({"sensor_delay_ticks": 2.5}, "sensor_delay_ticks"),
        ({"sensor_delay_ticks": 50, "t_end": 0.5}, "sensor_delay_ticks"),  # not shorter than the episode
        ({"randomize": {"actuator_scale": 0.9}}, "actuator_scale"),
        ({"wob_lag_s": 8.0, "randomize": {"actuator_scale": 0.5}}, "wob_lag_s"),
        ({"friction_source": "table2", "wob_kn": 130.0}, "table2"),
        ({"friction_source": "table2", "randomize": {"wob_kn": (100, 140)}}, "table2"),
        ({"randomize": {"weight": (1, 2)}}, "randomize"),
        ({"randomize": {"wob_kn": (140, 100)}}, "randomize"),
        ({"randomize": {"wob_kn": (100, 250)}}, "randomize"),
        ({"randomize": {"rpm": 100}}, "randomize"),
        ({"randomize": {"friction_scale": 0.9}}, "friction_scale"),
        ({"randomize": [("wob_kn", (100, 140))]}, "randomize"),
        ({"render_mode": "ansi"}, "render_mode"),
    ],
)
def test_invalid_kwargs_raise_value_error_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        DrillStringEnv(**kwargs)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"sensor_noise": float("nan")}, r"sensor_noise must be a finite number, got nan; allowed: \[0, 0.2\]"),
    ({"wob_lag_s": float("nan")}, r"wob_lag_s must be a finite number, got nan; allowed: \[0, 10\] s"),
    ({"sensor_delay_ticks": 1.5}, r"sensor_delay_ticks = 1.5 is out of range; allowed: integers in \[0, 1000\]"),
    ({"sensor_noise": 0.3}, r"sensor_noise = 0.3 is out of range; allowed: \[0, 0.2\]"),
    ({"torque_lag_s": -1.0}, r"torque_lag_s = -1.0 s is out of range; allowed: \[0, 10\] s"),
    ({"sensor_delay_ticks": 100, "t_end": 1.0},
     r"sensor_delay_ticks = 100 is out of range; allowed: integers in \[0, 99\]"),
    ({"wob_slew_kn_s": -1.0}, r"wob_slew_kn_s = -1.0 is out of range; allowed: \(0, inf\]"),
])
def test_sensor_and_actuator_errors_are_one_line_naming_field_and_range(kwargs, message):
    with pytest.raises(ValueError, match=message) as exc:
        gym.make("DrillString-v0", **kwargs)
    assert "\n" not in str(exc.value)


def test_invalid_reset_options_raise_and_leave_env_untouched():
    env = gym.make("DrillString-v0", randomize={"rpm": (80.0, 120.0)})
    env.reset(seed=1)
    for a in _actions(20):
        env.step(a)
    before = _state(env)
    rng_before = env.unwrapped.np_random.bit_generator.state
    for bad in ({"wob_kn": 10.0}, {"gain": 1.0}, {"randomize": {"rpm": (1.0, 2.0)}}, {"rpm": float("nan")}):
        with pytest.raises(ValueError):
            env.reset(seed=99, options=bad)
    assert all(np.array_equal(a, b) for a, b in zip(before, _state(env), strict=True))
    assert env.unwrapped.np_random.bit_generator.state == rng_before


def test_reset_options_apply_to_that_reset_only_and_override_randomization():
    env = gym.make("DrillString-v0", randomize={"wob_kn": (100.0, 140.0)})
    _, info = env.reset(seed=0, options={"wob_kn": 160.0, "rpm": 120.0, "initial_rpm": 60.0})
    u = env.unwrapped
    assert (u.scenario.wob_kn, u.scenario.rpm, u.scenario.initial_rpm) == (160.0, 120.0, 60.0)
    assert u.wob_ref == 160e3 and u.omega_ref == pytest.approx(120 / RAD_S_TO_RPM)
    assert (info["wob_ref_kn"], info["rpm_ref"], info["initial_rpm"]) == (160.0, 120.0, 60.0)
    env.reset()  # the next reset is the constructor's again: WOB_ref randomized, 100 rpm, 70 rpm start
    assert 100.0 <= u.scenario.wob_kn <= 140.0 and (u.scenario.rpm, u.scenario.initial_rpm) == (100.0, 70.0)
    env.reset(options={"randomize": {"rpm": (80.0, 90.0)}})  # replaces the constructor's randomize
    assert 80.0 <= u.scenario.rpm <= 90.0 and u.scenario.wob_kn == 120.0
    env.reset()
    assert u.scenario.rpm == 100.0 and u.config.randomize == {"wob_kn": (100.0, 140.0)}


def test_randomization_draws_inside_ranges_from_np_random():
    env = gym.make("DrillString-v0", randomize=RANDOM)
    seen = set()
    for seed in range(25):
        env.reset(seed=seed)
        sc, law = env.unwrapped.scenario, env.unwrapped.friction
        assert 100.0 <= sc.wob_kn <= 140.0 and 80.0 <= sc.rpm <= 120.0 and 50.0 <= sc.initial_rpm <= 90.0
        for s in (law.scale_a1, law.scale_a2, law.scale_beta):
            assert 0.9 <= s <= 1.1
        assert env.unwrapped.uses_eq6  # friction randomized: eq. (6) with scale factors from the start
        seen.add(sc.wob_kn)
    assert len(seen) == 25
    # the draws are exactly the documented sequence from the env's generator
    rng = np.random.default_rng(11)
    env.reset(seed=11)
    expect = [rng.uniform(100, 140), rng.uniform(80, 120), rng.uniform(50, 90), *rng.uniform(0.9, 1.1, 3)]
    sc, law = env.unwrapped.scenario, env.unwrapped.friction
    assert [sc.wob_kn, sc.rpm, sc.initial_rpm, law.scale_a1, law.scale_a2, law.scale_beta] == expect


# --------------------------------------------------------------------------------------------------
# actions


def test_nan_and_inf_actions_raise_and_leave_state_untouched():
    env = gym.make("DrillString-v0")
    twin = gym.make("DrillString-v0")
    env.reset(seed=0)
    twin.reset(seed=0)
    acts = _actions(50)
    for a in acts[:25]:
        env.step(a)
        twin.step(a)
    before = _state(env)
    for bad in ([np.nan, 0.0], [0.0, np.inf], [-np.inf, np.nan]):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array(bad, dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.float32))
    assert all(np.array_equal(a, b) for a, b in zip(before, _state(env), strict=True))
    for a in acts[25:]:
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = twin.step(a)
        assert np.array_equal(o1, o2) and r1 == r2


def test_out_of_range_actions_are_clipped():
    e1, e2 = gym.make("DrillString-v0"), gym.make("DrillString-v0")
    e1.reset(seed=0)
    e2.reset(seed=0)
    for big, clipped in (([5.0, -7.0], [1.0, -1.0]), ([-1e30, 1e30], [-1.0, 1.0]), ([0.3, 2.0], [0.3, 1.0])):
        o1, r1, *_ = e1.step(np.array(big))
        o2, r2, *_ = e2.step(np.array(clipped))
        assert np.array_equal(o1, o2) and r1 == r2


@pytest.mark.parametrize("tmax_knm, frac", [(40.0, 0.2), (25.0, 0.1)])
def test_action_maps_linearly_to_torque_and_wob(tmax_knm, frac):
    env = gym.make("DrillString-v0", torque_max_knm=tmax_knm, wob_offset_frac=frac)
    env.reset(seed=0)
    for a0, a1 in ((-1.0, 0.0), (1.0, 1.0), (0.0, -1.0), (-0.5, 0.25)):
        _, _, _, _, info = env.step(np.array([a0, a1]))
        assert info["torque_table"] == pytest.approx((a0 + 1) / 2 * tmax_knm * 1e3, rel=1e-12, abs=1e-9)
        assert info["wob"] == pytest.approx(120e3 * (1 + frac * a1), rel=1e-12)
    _, _, _, _, info = env.step(np.array([0.0, 0.0]))
    assert info["wob"] == 120e3  # a[1] = 0 is exactly WOB_ref


# --------------------------------------------------------------------------------------------------
# friction law: one law for every policy


def _run_fixed(env, actions):
    env.reset(seed=0)
    return [env.step(a)[0] for a in actions]


def test_default_law_is_eq6_throughout_and_table2_keeps_its_constants():
    acts = _actions(300)
    const = acts.copy()
    const[:, 1] = 0.0
    default, eq6 = gym.make("DrillString-v0"), gym.make("DrillString-v0", friction_source="eq6")
    table2 = gym.make("DrillString-v0", friction_source="table2")
    assert default.unwrapped.config.friction_source == "eq6"
    for a in (const, acts):  # constant or moving WOB: the default is eq. (6), never a switch
        x = _run_fixed(default, a)
        assert default.unwrapped.uses_eq6
        assert all(np.array_equal(p, q) for p, q in zip(x, _run_fixed(eq6, a), strict=True))
    # Table 2 is a different law at constant WOB (so the comparison above could fail) ...
    y = _run_fixed(table2, const)
    assert not table2.unwrapped.uses_eq6
    assert not np.array_equal(y[-1], _run_fixed(default, const)[-1])
    # ... and keeps its constants when the WOB moves
    _run_fixed(table2, acts)
    assert not table2.unwrapped.uses_eq6 and table2.unwrapped.friction.source == "table2"


def test_auto_is_refused_with_the_replacement_named():
    with pytest.raises(ValueError, match="'eq6'.*'table2'"):
        gym.make("DrillString-v0", friction_source="auto")


def _pi_J(wob_kn, wob_action=0.0, kp=675.0, ki=175.0):
    """J of the paper's PI through the default env, optionally with a constant WOB action."""
    from baselines import PIPolicy

    env = gym.make("DrillString-v0", wob_kn=wob_kn).unwrapped
    pol = PIPolicy.for_env(env, kp=kp, ki=ki)
    obs, info = env.reset(seed=0)
    keys = ("t", "omega_bit", "omega_table", "torque_table", "wob", "stuck")
    rec = {k: [info[k]] for k in keys}
    done = False
    while not done:
        a = pol.predict(obs)[0]
        a[1] = wob_action
        obs, _, te, tr, info = env.step(a)
        for k in keys:
            rec[k].append(info[k])
        done = te or tr
    return float(metrics.compute({k: np.array(v) for k, v in rec.items()}, env.omega_ref, env.wob_ref)["J"])


def test_one_law_a_tiny_wob_action_does_not_change_J():
    """Issue 8: under the old "auto" rule a WOB action of 1e-6 (0.03 N) moved J at 160 kN by 2.3 points."""
    j0, j1 = _pi_J(160.0, 0.0), _pi_J(160.0, 1e-6)
    assert abs(j0 - j1) < 5e-4, (j0, j1)
    assert 0.05 < j0 < 2.0  # a real stick-slip run, not a degenerate one


def test_one_law_J_is_continuous_in_wob_ref():
    """Issue 8: under the old rule J was 20.62 / 23.88 / 20.67 % at 139.99 / 140 / 140.01 kN."""
    js = [_pi_J(w) for w in (139.99, 140.0, 140.01)]
    assert max(js) - min(js) < 5e-3, js


# --------------------------------------------------------------------------------------------------
# observation, reward, info


def test_info_has_required_keys_in_si_units():
    env = gym.make("DrillString-v0")
    _, info0 = env.reset(seed=0)
    assert set(REQUIRED_INFO) <= set(info0) and set(INFO_NAMES) <= set(info0)
    assert set(info0) == set(INFO_NAMES) | set(RESET_INFO_NAMES)
    assert all(isinstance(info0[k], float) for k in RESET_INFO_NAMES)
    assert (info0["wob_ref_kn"], info0["rpm_ref"], info0["torque_lag_s"], info0["wob_slew_kn_s"]) == (
        120.0, 100.0, 0.0, math.inf)
    assert info0["t"] == 0.0 and info0["bit_rpm"] == pytest.approx(70.0) and info0["wob"] == 120e3
    assert info0["reward_deviation"] == 0.0
    ts = []
    for a in _actions(200):
        _, r, _, _, info = env.step(a)
        ts.append(info["t"])
        assert isinstance(info["stuck"], bool) and "reason" not in info
        assert info["bit_rpm"] == pytest.approx(info["omega_bit"] * 60 / (2 * math.pi))
        assert info["table_rpm"] == pytest.approx(info["omega_table"] * RAD_S_TO_RPM)
        assert r == info["reward_deviation"] + info["reward_torque"] + info["reward_wob"]
    assert np.allclose(np.diff(ts), 0.01, atol=1e-12) and ts[0] == pytest.approx(0.01)
    assert set(info) == set(INFO_NAMES)  # step infos: the state only, no episode description


def test_surface_observation_is_the_documented_scaling_of_the_state():
    env = gym.make("DrillString-v0", wob_kn=140.0, rpm=90.0)
    u = env.unwrapped
    env.reset(seed=0)
    nd = u._batch.sp.n_dof
    wr = u.omega_ref
    w_prev = u._batch.state[0, nd]
    for a in _actions(120):
        obs, _, _, _, info = env.step(a)
        y = u._batch.state[0]
        t = u.t
        expect = {
            "table_speed": y[nd] / OMEGA_SCALE,
            "table_speed_error": (y[nd] - wr) / wr,
            "table_accel": (y[nd] - w_prev) / 0.01 / wr,
            "angle_error": (wr * t - y[0]) / ANGLE_SCALE,
            "table_torque": info["torque_table"] / 40e3,
            "wob_error": (info["wob"] - 140e3) / 140e3,
            "omega_ref": wr / OMEGA_SCALE,
            "wob_ref": 140e3 / WOB_SCALE,
            "time": t / 100.0,
        }
        for name, val in expect.items():
            assert obs[OBS_INDEX[name]] == pytest.approx(val, rel=1e-6, abs=1e-6), name
        w_prev = y[nd]
    assert obs.dtype == np.float32 and obs.shape == (9,)


def test_full_observation_extends_the_surface_one_with_the_downhole_state():
    full, surf = gym.make("DrillString-v0", obs_mode="full"), gym.make("DrillString-v0")
    of, _ = full.reset(seed=0)
    osf, _ = surf.reset(seed=0)
    assert of.shape == (30,) and np.array_equal(of[:9], osf)
    u = full.unwrapped
    for a in _actions(300):
        of, _, _, _, info = full.step(a)
        osf, *_ = surf.step(a)
        assert np.array_equal(of[:9], osf)
        wr = u.omega_ref
        assert of[9] == pytest.approx((info["omega_bit"] - wr) / wr, rel=1e-6, abs=1e-6)
        assert of[10] == float(info["stuck"])
        assert of[20] == pytest.approx(info["twist"] / TWIST_SCALE, rel=1e-6)  # node 10 = bit
        _, twist = u.twist_profile()
        assert np.allclose(of[11:21], twist[1:] / TWIST_SCALE, rtol=1e-6)
        assert full.observation_space.contains(of)


def test_mean_reward_is_minus_discrete_J_and_penalties_are_separate_terms():
    env = gym.make("DrillString-v0", t_end=20.0, torque_penalty=0.5, wob_penalty=2.0)
    from baselines import DynamicWOBPolicy

    pol = DynamicWOBPolicy(675, 175, 1.4)
    obs, info = env.reset(seed=0)
    infos = [info]
    rews = []
    done = False
    while not done:
        obs, r, te, tr, info = env.step(pol.predict(obs)[0])
        rews.append(r)
        infos.append(info)
        done = te or tr
    wr, wob_ref = env.unwrapped.omega_ref, env.unwrapped.wob_ref
    wb = np.array([i["omega_bit"] for i in infos])
    dev = np.abs(wb - wr) / wr
    n = len(rews)
    assert n == 2000
    rd = np.array([i["reward_deviation"] for i in infos[1:]])
    rt = np.array([i["reward_torque"] for i in infos[1:]])
    rw = np.array([i["reward_wob"] for i in infos[1:]])
    assert np.allclose(rd, -dev[1:], rtol=1e-14)
    assert np.allclose(rt, -0.5 * np.array([i["torque_table"] for i in infos[1:]]) / 40e3, rtol=1e-14)
    assert np.allclose(rw, -2.0 * np.maximum(0, wob_ref - np.array([i["wob"] for i in infos[1:]])) / wob_ref)
    assert (rw < 0).any() and (rt < 0).any()
    assert np.allclose(np.array(rews), rd + rt + rw, rtol=0, atol=1e-15)
    # mean deviation reward = -J in discrete time (right rectangle rule); the trapezoid J of metrics on the
    # samples t_0..t_N is larger by (e_0 - e_N) / 2N
    keys = ("t", "omega_bit", "omega_table", "torque_table", "wob", "stuck")
    traj = {k: np.array([i[k] for i in infos]) for k in keys}
    J = metrics.compute(traj, wr, wob_ref, dt_window=20.0)["J"]
    assert -rd.mean() == pytest.approx(J - (dev[0] - dev[-1]) / (2 * n), rel=1e-9)


def test_truncation_at_horizon_never_termination():
    env = gym.make("DrillString-v0", t_end=0.5, max_episode_steps=50)
    for unwrapped in (False, True):
        e = env.unwrapped if unwrapped else env
        e.reset(seed=0)
        flags = [e.step(a)[2:4] for a in _actions(50)]
        assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


@pytest.mark.parametrize(("kwargs", "n_steps"), [
    ({"control_dt": 0.001, "t_end": 12.0}, 12_000),  # more ticks than the old registered TimeLimit(10000)
    ({"t_end": 200.0, "control_dt": 0.1}, 2_000),  # a longer horizon than 100 s
])
def test_make_and_make_vec_run_the_full_horizon_for_any_t_end_and_control_dt(kwargs, n_steps):
    env = gym.make("DrillString-v0", **kwargs)
    assert env.spec.max_episode_steps is None
    env.reset(seed=0)
    a = np.zeros(2, dtype=np.float32)
    for k in range(1, n_steps + 1):
        _, _, term, trunc, info = env.step(a)
        assert not term and trunc == (k == n_steps), k
    assert info["t"] == pytest.approx(kwargs["t_end"])
    vec = gym.make_vec("DrillString-v0", num_envs=2, **kwargs)
    assert vec.max_episode_steps == n_steps
    vec.reset(seed=0)
    for k in range(1, n_steps + 1):
        _, _, term, trunc, info = vec.step(np.zeros((2, 2), dtype=np.float32))
        assert trunc.all() == (k == n_steps) and not term.any()
    assert np.allclose(info["t"], kwargs["t_end"])


def test_termination_on_numerical_failure_with_reason_and_valid_observation():
    env = gym.make("DrillString-v0", obs_mode="full")
    env.reset(seed=0)
    for a in _actions(10):
        env.step(a)
    env.unwrapped._batch.state[0, 3] = np.nan  # a numerical failure inside the kernel's state
    obs, r, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
    assert term and not trunc and info["reason"] == "non-finite state"
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)
    assert math.isfinite(r) and r <= -(10_000 - 11 + 1)


def test_control_dt_sets_the_tick_and_the_kernel_step():
    env = gym.make("DrillString-v0", control_dt=0.02, t_end=1.0, max_episode_steps=50)
    cfg = env.unwrapped.config
    assert cfg.dt <= sim.DEFAULT_DT + 1e-15 and cfg.n_sub * cfg.dt == pytest.approx(0.02)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2))
    assert info["t"] == pytest.approx(0.02)


def test_env_matches_simulate_with_held_torque():
    """With a constant action the env is the kernel with T_cmd held: same bit speed as simulate."""
    from drill_env.params import Controller, Scenario

    env = gym.make("DrillString-v0", friction_source="table2")
    env.reset(seed=0)
    a = np.array([-0.7, 0.0])  # 6 kN m
    wb = [env.step(a)[4]["omega_bit"] for _ in range(500)]
    traj = sim.simulate(Scenario(t_end=5.0), Controller(kp=0, ki=0, torque_cmd=6000.0, torque_min=0,
                                                        torque_max=40e3), sample_dt=0.01)
    assert np.allclose(wb, traj["omega_bit"][0, 1:], rtol=1e-9, atol=1e-9)
    assert np.ptp(wb) > 1.0  # the run actually moves


# --------------------------------------------------------------------------------------------------
# rendering


def test_render_rgb_array_frame_changes_with_the_state():
    env = gym.make("DrillString-v0", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    for a in _actions(200):
        env.step(a)
    f1 = env.render()
    assert f0.dtype == np.uint8 and f0.ndim == 3 and f0.shape[2] == 3 and f0.shape == f1.shape
    assert f0.shape[0] >= 200 and f0.shape[1] >= 400
    assert (f0 != f1).mean() > 0.001
    env.close()
    with pytest.warns(UserWarning, match="render_mode"):
        assert gym.make("DrillString-v0").unwrapped.render() is None  # no render mode: warning, None


def test_render_human_where_no_window_can_show_is_a_clear_error(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    with pytest.raises(ValueError, match=r'render_mode = "human" cannot show a window: .*\'agg\'.*rgb_array'):
        gym.make("DrillString-v0", render_mode="human")
    env = gym.make("DrillString-v0", render_mode="rgb_array")  # no window needed: fine
    assert env.unwrapped.metadata["render_modes"] == ["rgb_array"]  # so the env checker tests only that
    # without matplotlib loaded, the decision comes from the environment (matplotlib's own rule)
    code = ("import drill_env.env as e, sys; print(e.headless_reason()); print('matplotlib' in sys.modules)")
    for extra, expect in (({"MPLBACKEND": "svg"}, "'svg'"), ({"DISPLAY": ":0"}, "None")):
        env_vars = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "DISPLAY", "WAYLAND_DISPLAY")}
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                             env={**env_vars, **extra})
        first, loaded = out.stdout.strip().splitlines()
        assert expect in first and loaded == "False", out.stdout + out.stderr


def test_render_human_draws_without_returning_a_frame(monkeypatch):
    import matplotlib

    import drill_env.env

    matplotlib.use("Agg")
    monkeypatch.setattr(drill_env.env, "headless_reason", lambda: None)  # pretend a display
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Agg cannot show a window
        env = gym.make("DrillString-v0", render_mode="human", t_end=0.3, max_episode_steps=30)
        env.reset(seed=0)
        for a in _actions(30):
            env.step(a)
        assert env.render() is None
    assert env.unwrapped._renderer is not None and env.unwrapped._renderer.human
    env.close()


def test_plot_response_writes_a_png(tmp_path):
    from drill_env.params import Controller, Scenario
    from drill_env.render import plot_response

    traj = sim.simulate(Scenario(t_end=5.0), Controller(), t_end=5.0)
    path = plot_response(traj, tmp_path / "sub" / "fig6.png", title="test")
    assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

