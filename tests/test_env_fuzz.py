"""Hypothesis fuzzing of DrillString-v0: random settings, options and action sequences (extremes included).

Every observation must be finite and inside the observation space, every reward finite, and nothing may
raise except the documented ValueErrors (invalid settings/options, non-finite or mis-shaped actions).
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drill_env.env import DrillStringEnv
from drill_env.params import TABLE2_FRICTION
from drill_env.vector_env import DrillStringVectorEnv

FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])

extreme = st.sampled_from([-1.0, 1.0, 0.0, -1e30, 1e30, 1.0000001, -0.9999999, 3.0, -3.0, 1e-300])
component = st.one_of(st.floats(-2.0, 2.0, allow_nan=False), extreme)
action = st.tuples(component, component)
bad_action = st.sampled_from([(math.nan, 0.0), (0.0, math.inf), (-math.inf, 1.0), (math.nan, math.nan)])


@st.composite
def settings_(draw):
    wob = draw(st.one_of(st.sampled_from(sorted(TABLE2_FRICTION)), st.floats(60.0, 200.0)))
    source = draw(st.sampled_from(["auto", "eq6", "table2"] if wob in TABLE2_FRICTION else ["auto", "eq6"]))
    control_dt = draw(st.sampled_from([0.002, 0.005, 0.01, 0.02, 0.05]))
    kw = {
        "wob_kn": wob,
        "rpm": draw(st.floats(10.0, 300.0)),
        "initial_rpm": draw(st.floats(0.0, 300.0)),
        "control_dt": control_dt,
        "t_end": control_dt * draw(st.integers(1, 40)),
        "obs_mode": draw(st.sampled_from(["surface", "full"])),
        "torque_max_knm": draw(st.floats(0.5, 200.0)),
        "wob_offset_frac": draw(st.floats(0.0, 0.5)),
        "torque_penalty": draw(st.floats(0.0, 10.0)),
        "wob_penalty": draw(st.floats(0.0, 10.0)),
        "friction_source": source,
    }
    if draw(st.booleans()):
        r = {}
        if source != "table2" and draw(st.booleans()):
            a, b = sorted(draw(st.tuples(st.floats(60.0, 200.0), st.floats(60.0, 200.0))))
            r["wob_kn"] = (a, b)
        if draw(st.booleans()):
            a, b = sorted(draw(st.tuples(st.floats(10.0, 300.0), st.floats(10.0, 300.0))))
            r["rpm"] = (a, b)
        if draw(st.booleans()):
            r["friction_scale"] = draw(st.floats(0.0, 0.5))
        kw["randomize"] = r
    return kw


valid_options = st.fixed_dictionaries({}, optional={
    "wob_kn": st.floats(60.0, 200.0),
    "rpm": st.floats(10.0, 300.0),
    "initial_rpm": st.floats(0.0, 300.0),
    "randomize": st.one_of(st.none(), st.just({"rpm": (90.0, 110.0), "friction_scale": 0.2})),
})
invalid_options = st.sampled_from([
    {"wob_kn": 59.9}, {"wob_kn": math.nan}, {"rpm": -5.0}, {"rpm": 1e9}, {"initial_rpm": math.inf},
    {"randomize": {"wob_kn": (1.0, 2.0)}}, {"randomize": {"x": 1}}, {"kp": 1.0}, {"randomize": 5},
])


def _check_obs(env, obs):
    assert obs.dtype == np.float32 and np.isfinite(obs).all()
    assert env.observation_space.contains(obs), obs


@FUZZ
@given(kw=settings_(), seed=st.integers(0, 2**31 - 1),
       script=st.lists(st.one_of(action.map(lambda a: ("step", a)), bad_action.map(lambda a: ("bad", a)),
                                 valid_options.map(lambda o: ("reset", o)),
                                 invalid_options.map(lambda o: ("bad_reset", o))), min_size=1, max_size=60))
def test_fuzz_single_env(kw, seed, script):
    table2_ok = kw["friction_source"] != "table2"
    env = DrillStringEnv(**kw)
    obs, info = env.reset(seed=seed)
    _check_obs(env, obs)
    for kind, arg in script:
        if kind == "step":
            obs, r, term, trunc, info = env.step(np.array(arg, dtype=np.float64))
            _check_obs(env, obs)
            assert math.isfinite(r) and not term
            assert isinstance(trunc, bool) and isinstance(info["stuck"], bool)
            assert 0.0 <= info["torque_table"] <= kw["torque_max_knm"] * 1e3
            if trunc:
                obs, info = env.reset()
                _check_obs(env, obs)
        elif kind == "bad":
            before = env.unwrapped._batch.state.copy()
            with pytest.raises(ValueError):
                env.step(np.array(arg))
            assert np.array_equal(before, env.unwrapped._batch.state, equal_nan=True)
        elif kind == "reset":
            needs_table = "wob_kn" in arg and arg["wob_kn"] not in TABLE2_FRICTION
            if not table2_ok and needs_table:
                with pytest.raises(ValueError, match="table2"):
                    env.reset(options=arg)
            else:
                obs, info = env.reset(options=arg)
                _check_obs(env, obs)
        else:
            with pytest.raises(ValueError):
                env.reset(options=arg)


number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                   st.sampled_from(["1", None, True, [1.0]]))


@FUZZ
@given(field=st.sampled_from(["wob_kn", "rpm", "initial_rpm", "t_end", "control_dt", "torque_max_knm",
                              "wob_offset_frac", "torque_penalty", "wob_penalty"]), value=number)
def test_fuzz_settings_raise_only_value_error(field, value):
    try:
        env = DrillStringEnv(**{field: value})
    except ValueError as exc:
        assert field in str(exc)
        return
    obs, _ = env.reset(seed=0)
    _check_obs(env, obs)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 6), seed=st.integers(0, 1000),
       actions=st.lists(st.lists(action, min_size=6, max_size=6), min_size=1, max_size=30))
def test_fuzz_vector_env(n, seed, actions):
    env = DrillStringVectorEnv(num_envs=n, t_end=0.1, obs_mode="full", randomize={"wob_kn": (60.0, 200.0)})
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for a in actions:
        obs, rew, term, trunc, info = env.step(np.array(a[:n]))
        assert np.isfinite(obs).all() and env.observation_space.contains(obs)
        assert np.isfinite(rew).all() and not term.any()


@pytest.mark.parametrize("kw", [{}, {"rpm": 10.0, "torque_max_knm": 200.0, "wob_offset_frac": 0.5},
                                {"wob_kn": 200.0, "rpm": 300.0, "obs_mode": "full"}])
@pytest.mark.parametrize("pattern", ["max-max", "max-min", "zero", "bang-bang"])
def test_sustained_extreme_actions_over_a_whole_episode(kw, pattern):
    env = DrillStringEnv(**kw)
    obs, _ = env.reset(seed=0)
    a = {"max-max": [1.0, 1.0], "max-min": [1.0, -1.0], "zero": [-1.0, -1.0]}.get(pattern)
    lo, hi = env.observation_space.low, env.observation_space.high
    n = 0
    trunc = False
    while not trunc:
        act = np.array(a if a is not None else ([1.0, 1.0] if (n // 50) % 2 else [-1.0, -1.0]))
        obs, r, term, trunc, info = env.step(act)
        n += 1
        assert not term and math.isfinite(r)
        assert np.all(obs >= lo) and np.all(obs <= hi) and np.isfinite(obs).all()
    assert n == 10_000
