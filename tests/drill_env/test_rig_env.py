"""DrillStringRig-v0: the rig preset, actuators through the env, randomization, checkers, determinism, pickle."""

import math
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401
from drill_env import presets
from drill_env.env_config import RESET_INFO_NAMES
from drill_env.params import DrillString
from drill_env.vector_env import DrillStringVectorEnv

RIG_ID = "DrillStringRig-v0"


def test_rig_registration_is_the_documented_preset_and_v0_stays_ideal():
    from drill_env.presets import rig_sensor_delay_ticks

    spec = gym.spec(RIG_ID)
    assert spec.kwargs == presets.env_kwargs(presets.RIG) and spec.max_episode_steps is None
    cfg = gym.make(RIG_ID).unwrapped.config
    for key, value in presets.RIG.items():
        if key == "sensor_delay_s":  # folded into ticks of the env's tick (tests/drill_env/test_sensor_delay.py)
            key, value = "sensor_delay_ticks", rig_sensor_delay_ticks(cfg.control_dt)
        got = getattr(cfg, key)
        assert (got == dict(value)) if key == "randomize" else got == value, key
    ideal = gym.make("DrillString-v0").unwrapped.config
    for key, value in presets.IDEAL.items():
        assert getattr(ideal, key) == value, key
    # the preset's table documents the values that are registered
    doc = presets.__doc__
    for key, value in presets.RIG.items():
        if key == "randomize":
            continue
        m = re.search(rf"\| `{key}`\s*\|\s*([\d.]+)\s*\|", doc)
        assert m and float(m.group(1)) == value, key
    # and its axial-wave figure is the string's: L / sqrt(E / rho), E = 2 (1 + nu) G with nu = 0.3
    s = DrillString()
    c = math.sqrt(2.0 * 1.3 * s.shear_modulus / s.density)
    assert f"{s.length / c:.2f} s one way" in doc and f"{round(c, -1):.0f} m/s" in doc


def test_rig_randomization_is_drawn_in_the_documented_order_and_reported_in_reset_info():
    env = gym.make(RIG_ID)
    u = env.unwrapped
    seen = []
    for seed in range(20):
        _, info = env.reset(seed=seed)
        sc, law, act = u.scenario, u.friction, u.actuators
        assert 100 <= sc.wob_kn <= 160 and 60 <= sc.rpm <= 120 and 50 <= sc.initial_rpm <= 90
        assert all(0.85 <= x <= 1.15 for x in (law.scale_a1, law.scale_a2, law.scale_beta))
        assert 0.7 * 0.08 <= act.torque_lag_s <= 1.3 * 0.08 and 0.7 <= act.wob_lag_s <= 1.3
        assert (act.torque_slew_knm_s, act.wob_slew_kn_s) == (100.0, 10.0)  # slews are not randomized
        assert info["wob_ref_kn"] == sc.wob_kn and info["rpm_ref"] == sc.rpm and info["initial_rpm"] == sc.initial_rpm
        assert (info["scale_a1"], info["scale_a2"], info["scale_beta"]) == (law.scale_a1, law.scale_a2, law.scale_beta)
        assert (info["torque_lag_s"], info["wob_lag_s"]) == (act.torque_lag_s, act.wob_lag_s)
        assert (info["torque_slew_knm_s"], info["wob_slew_kn_s"], info["torque_max_knm"]) == (100.0, 10.0, 40.0)
        assert (info["sensor_noise"], info["sensor_delay_s"]) == (0.01, pytest.approx(0.02))
        seen.append(info["wob_lag_s"])
    assert len(set(seen)) == 20
    rng = np.random.default_rng(11)
    env.reset(seed=11)
    expect = [rng.uniform(100, 160), rng.uniform(60, 120), rng.uniform(50, 90), *rng.uniform(0.85, 1.15, 3),
              *(f * lag for f, lag in zip(rng.uniform(0.7, 1.3, 2), (0.08, 1.0), strict=True)),
              int(rng.integers(0, 2**52))]
    sc, law, act = u.scenario, u.friction, u.actuators
    got = [sc.wob_kn, sc.rpm, sc.initial_rpm, law.scale_a1, law.scale_a2, law.scale_beta, act.torque_lag_s,
           act.wob_lag_s, u._batch.episodes[0].noise_key]
    assert got == expect


def test_actuator_settings_reach_the_kernel_and_the_lag_is_the_closed_form():
    """A held torque command through a pure lag: T_a(t) = T_cmd (1 - exp(-t / tau)) at every tick."""
    tau = 0.08
    env = gym.make("DrillString-v0", torque_lag_s=tau, wob_lag_s=0.9, wob_slew_kn_s=12.0, torque_slew_knm_s=80.0)
    ctrl = env.unwrapped._batch.ctrl[0]
    from drill_env import kernel

    assert (ctrl[kernel.C_TORQUE_TAU], ctrl[kernel.C_WOB_TAU]) == (tau, 0.9)
    assert (ctrl[kernel.C_TORQUE_SLEW], ctrl[kernel.C_WOB_SLEW]) == (80e3, 12e3)
    env = gym.make("DrillString-v0", torque_lag_s=tau)
    _, info = env.reset(seed=0)
    assert info["torque_table"] == 0.0 and info["wob"] == 120e3  # the paper's start: zero torque, WOB_ref
    a = np.array([-0.5, 0.0])  # 10 kN m held
    for k in range(1, 60):
        _, _, _, _, info = env.step(a)
        want = 10e3 * (1.0 - math.exp(-k * 0.01 / tau))
        assert info["torque_table"] == pytest.approx(want, rel=1e-9), k


@pytest.mark.parametrize("kwargs", [{"randomize": None}, {}])
def test_alternating_wob_and_torque_actions_never_exceed_the_slew_limits(kwargs):
    env = gym.make(RIG_ID, **kwargs)
    _, info = env.reset(seed=2)
    wob, tq = [info["wob"]], [info["torque_table"]]
    for k in range(1500):
        s = 1.0 if (k // 3) % 2 else -1.0  # +-1 every 3 ticks: far faster than either actuator follows
        _, _, _, _, info = env.step(np.array([s, -s]))
        wob.append(info["wob"])
        tq.append(info["torque_table"])
    dt = env.unwrapped.config.control_dt
    wob_rate = np.abs(np.diff(wob)) / dt
    tq_rate = np.abs(np.diff(tq)) / dt
    assert wob_rate.max() <= 10e3 * (1 + 1e-9) and tq_rate.max() <= 100e3 * (1 + 1e-9)
    assert wob_rate.max() > 0.5 * 10e3  # the limit is reached, so the check is not vacuous
    # without the preset, the same actions swing the WOB by 40 % of WOB_ref in one tick
    ideal = gym.make("DrillString-v0")
    ideal.reset(seed=2)
    w = [ideal.step(np.array([s, -s]))[4]["wob"] for s in (1.0, -1.0)]
    assert abs(w[1] - w[0]) == pytest.approx(0.4 * 120e3)


@pytest.mark.parametrize("policy", ["pi", "dynwob"])
def test_baselines_run_unchanged_on_both_ids(policy):
    from baselines import DynamicWOBPolicy, PIPolicy
    from drill_env import metrics

    for env_id in ("DrillString-v0", RIG_ID):
        env = gym.make(env_id, t_end=30.0, torque_max_knm=35.0)
        pol = (PIPolicy if policy == "pi" else DynamicWOBPolicy).for_env(env)
        assert pol.torque_max == 35e3 and pol.control_dt == 0.01
        obs, info = env.reset(seed=0)
        keys = ("t", "omega_bit", "omega_table", "torque_table", "wob", "stuck")
        rec = {k: [info[k]] for k in keys}
        done = False
        while not done:
            obs, _, te, tr, info = env.step(pol.predict(obs)[0])
            for k in keys:
                rec[k].append(info[k])
            done = te or tr
        u = env.unwrapped
        J = metrics.compute({k: np.array(v) for k, v in rec.items()}, u.omega_ref, u.wob_ref)["J"]
        assert len(rec["t"]) == 3001 and 0.0 < float(J) < 2.0, (env_id, J)


# --------------------------------------------------------------------------------------------------
# checkers, determinism, pickling


def test_rig_single_env_is_deterministic_for_a_seed_and_pickles_mid_episode():
    acts = np.random.default_rng(0).uniform(-1, 1, (300, 2))

    def roll(env, seed):
        out = [env.reset(seed=seed)]
        out += [env.step(a) for a in acts]
        return out

    r1, r2 = roll(gym.make(RIG_ID), 9), roll(gym.make(RIG_ID), 9)
    assert all(np.array_equal(x[0], y[0]) and x[1:] == y[1:] for x, y in zip(r1, r2, strict=True))
    assert not np.array_equal(roll(gym.make(RIG_ID), 10)[0][0], r1[0][0])
    env = gym.make(RIG_ID)
    env.reset(seed=1)
    for a in acts[:150]:
        env.step(a)
    twin = pickle.loads(pickle.dumps(env))
    for a in acts[150:]:
        o1, r1_, t1, u1, i1 = env.step(a)
        o2, r2_, t2, u2, i2 = twin.step(a)
        assert np.array_equal(o1, o2) and (r1_, t1, u1, i1) == (r2_, t2, u2, i2)


@pytest.mark.parametrize("env_id", ["DrillString-v0", RIG_ID])
def test_make_vec_conforms_is_deterministic_and_pickles(env_id):
    """The vector env against the VectorEnv contract (spaces, dtypes, infos), with warnings as errors."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # gymnasium's "DrillStringRig-v0 is out of date, consider v1": v0 is kept on purpose for its agents
        warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
        vec = gym.make_vec(env_id, num_envs=3, t_end=0.5)
        twin = gym.make_vec(env_id, num_envs=3, t_end=0.5)
        assert isinstance(vec, DrillStringVectorEnv)
        obs, info = vec.reset(seed=4)
        o2, _ = twin.reset(seed=4)
        assert vec.observation_space.contains(obs) and obs.dtype == np.float32 and np.array_equal(obs, o2)
        assert set(RESET_INFO_NAMES) <= set(info) and all(info["_" + k].all() for k in RESET_INFO_NAMES)
        vec.action_space.seed(0)
        clone = None
        for k in range(120):  # through autoresets (50-tick episodes)
            a = vec.action_space.sample()
            s1, s2 = vec.step(a), twin.step(a)
            obs, rew, term, trunc, info = s1
            assert vec.observation_space.contains(obs) and rew.dtype == np.float64
            assert term.dtype == np.bool_ and trunc.dtype == np.bool_ and rew.shape == (3,)
            assert all(np.array_equal(x, y) for x, y in zip(s1[:4], s2[:4], strict=True))
            assert all(np.array_equal(info[key], s2[4][key]) for key in info)
            if clone is not None:  # the pickled copy continues exactly like the original
                s3 = clone.step(a)
                assert all(np.array_equal(x, y) for x, y in zip(s1[:4], s3[:4], strict=True))
            if k == 30:
                clone = pickle.loads(pickle.dumps(vec))
        vec.close()
        twin.close()


def test_rig_sensor_delay_is_20_ms_in_every_policy_tick():
    """The rig's delay is a time (20 ms): its registered 2 ticks at the default tick, and what the evaluation
    gives a policy of another tick (rounded up, never shorter) unless the policy sets its own."""
    from drill_env import RIG_ENV_ID
    from drill_env.env_config import EnvConfig
    from drill_env.presets import RIG, rig_sensor_delay_ticks
    from evaluation.plan import EvalPlan, PolicySpec

    assert RIG["sensor_delay_s"] == 0.02 and rig_sensor_delay_ticks(EnvConfig.control_dt) == 2
    plan = EvalPlan(wobs=[120.0], rpms=[100.0], env_id=RIG_ENV_ID)
    for dt, ticks in ((0.01, 2), (0.1, 1), (0.015, 2), (0.005, 4)):
        kw = plan.env_kwargs(PolicySpec("a", "agent", None, {"control_dt": dt}), 120.0, 100.0)
        assert kw["sensor_delay_ticks"] == ticks and ticks * dt >= 0.02 - 1e-12
    kw = plan.env_kwargs(PolicySpec("a", "agent", None, {"control_dt": 0.1, "sensor_delay_ticks": 3}), 120.0, 100.0)
    assert kw["sensor_delay_ticks"] == 3
    assert plan.env_kwargs(PolicySpec("pi", "pi"), 120.0, 100.0)["sensor_delay_ticks"] == 2
