"""Hypothesis fuzzing of DrillString-v0: random settings, options and action sequences (extremes included).

Every observation, reward and info must be what the env documents (DrillStringEnv docstring): the
observation channels are the info quantities through the documented scalings (then clipped to the space),
the info table torque and WOB are the documented map of the clipped action, the reward is the documented
sum of its terms, the time is the tick count times control_dt, a held bit has zero speed and the torque on a
slipping bit opposes nothing but its own motion. Nothing may raise except the documented ValueErrors
(invalid settings/options, non-finite or mis-shaped actions), and a rejected action leaves the env as if it
had never been given.
"""

import copy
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
    source = draw(st.sampled_from(["eq6", "table2"] if wob in TABLE2_FRICTION else ["eq6"]))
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


RPM = 2.0 * math.pi / 60.0  # rad/s per rpm (documented scales: 100 rpm, 100 rad, 10 rad, 100 kN)
INFO_KEYS = ("t", "omega_bit", "omega_table", "torque_table", "torque_bit", "wob", "stuck", "angle_error",
             "twist", "bit_rpm", "table_rpm", "reward_deviation", "reward_torque", "reward_wob")


def _check(env, obs, info, prev_wt, action=None, reward=None, steps=None):
    """Observation, info and reward against the documented relations, for T samples at once.

    ``obs`` (T, n_obs); ``info`` a mapping of arrays (T,); ``prev_wt`` (T,) the table speed at the start of
    each tick (the same speed for a reset); ``action`` (T, 2) the raw action of the tick or None for a
    reset; ``reward`` (T,); ``steps`` (T,) the tick index since the reset.
    """
    u = env.unwrapped
    cfg = u.config
    obs = np.atleast_2d(obs)
    i = {k: np.atleast_1d(np.asarray(info[k], dtype=float)) for k in INFO_KEYS}
    wr = np.atleast_1d(u.omega_ref)
    wobr = np.atleast_1d(u.wob_ref)
    tmax = cfg.torque_max_knm * 1e3
    wt, wb = i["omega_table"], i["omega_bit"]
    assert obs.dtype == np.float32 and np.isfinite(obs).all()
    expected = np.stack([
        wt / (100.0 * RPM),
        (wt - wr) / wr,
        (wt - prev_wt) / (cfg.control_dt * wr),
        i["angle_error"] / 100.0,
        i["torque_table"] / tmax,
        (i["wob"] - wobr) / wobr,
        np.broadcast_to(wr / (100.0 * RPM), wt.shape),
        np.broadcast_to(wobr / 100e3, wt.shape),
        i["t"] / cfg.t_end,
    ], axis=-1)
    cols = list(range(9))
    if cfg.obs_mode == "full":
        n_el = (obs.shape[1] - 9 - 1) // 2  # 9 + 2 + n + (n - 1) channels
        assert obs.shape[1] == 9 + 2 * n_el + 1
        expected = np.concatenate([expected, np.stack([(wb - wr) / wr, i["stuck"], i["twist"] / 10.0], -1)], -1)
        cols += [9, 10, 10 + n_el]  # bit speed error, stuck flag, twist of the last node (the bit)
    else:
        assert obs.shape[1] == 9
    lo, hi = env.observation_space.low[cols], env.observation_space.high[cols]
    want = np.clip(expected, lo, hi).astype(np.float32)
    np.testing.assert_allclose(obs[:, cols], want, rtol=3e-7, atol=1e-30)
    np.testing.assert_allclose(i["bit_rpm"], wb / RPM, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(i["table_rpm"], wt / RPM, rtol=1e-12, atol=1e-300)
    # eq. (2): a held bit does not turn; a slipping one feels a torque along its own motion
    assert np.all(wb[i["stuck"] != 0] == 0.0)
    slipping = i["stuck"] == 0
    assert np.all(i["torque_bit"][slipping] * wb[slipping] >= 0.0)
    assert np.all(np.abs(i["torque_bit"]) <= 0.2 * i["wob"] + 1e-9)  # a1, a2 <= 0.2 m for every law here
    if steps is not None:
        np.testing.assert_allclose(i["t"], np.asarray(steps) * cfg.control_dt, rtol=1e-9, atol=1e-12)
    if action is None:  # reset: the paper's start, zero table torque and WOB = WOB_ref
        assert np.all(i["torque_table"] == 0.0) and np.all(i["wob"] == wobr)
        for k in ("reward_deviation", "reward_torque", "reward_wob"):
            assert np.all(i[k] == 0.0)
        return
    a = np.clip(np.atleast_2d(action), -1.0, 1.0)
    np.testing.assert_allclose(i["torque_table"], 0.5 * (a[:, 0] + 1.0) * tmax, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(i["wob"], wobr * (1.0 + cfg.wob_offset_frac * a[:, 1]), rtol=1e-12)
    dev = -np.abs(wb - wr) / wr
    r_tq = -cfg.torque_penalty * i["torque_table"] / tmax
    r_wob = -cfg.wob_penalty * np.maximum(0.0, wobr - i["wob"]) / wobr
    np.testing.assert_allclose(i["reward_deviation"], dev, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(i["reward_torque"], r_tq, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(i["reward_wob"], r_wob, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.atleast_1d(reward), dev + r_tq + r_wob, rtol=1e-12, atol=1e-15)


@FUZZ
@given(kw=settings_(), seed=st.integers(0, 2**31 - 1),
       script=st.lists(st.one_of(action.map(lambda a: ("step", a)), bad_action.map(lambda a: ("bad", a)),
                                 valid_options.map(lambda o: ("reset", o)),
                                 invalid_options.map(lambda o: ("bad_reset", o))), min_size=1, max_size=60))
def test_fuzz_single_env(kw, seed, script):
    table2_ok = kw["friction_source"] != "table2"
    env = DrillStringEnv(**kw)
    obs, info = env.reset(seed=seed)
    _check(env, obs, info, info["omega_table"], steps=0)
    k = 0
    for kind, arg in script:
        if kind == "step":
            act = np.array(arg, dtype=np.float64)
            prev = info["omega_table"]
            obs, r, term, trunc, info = env.step(act)
            k += 1
            assert math.isfinite(r) and not term
            assert isinstance(trunc, bool) and isinstance(info["stuck"], bool)
            assert trunc == (k == env.unwrapped.config.n_ticks)
            _check(env, obs, info, prev, action=act, reward=r, steps=k)
            if trunc:
                obs, info = env.reset()
                k = 0
                _check(env, obs, info, info["omega_table"], steps=0)
        elif kind == "bad":
            twin = copy.deepcopy(env)
            with pytest.raises(ValueError):
                env.step(np.array(arg))
            # the rejected action changed nothing: both envs take the next tick alike
            if k < env.unwrapped.config.n_ticks:
                a = env.step(np.array([0.3, -0.2]))
                b = twin.step(np.array([0.3, -0.2]))
                assert np.array_equal(a[0], b[0]) and a[1] == b[1] and a[3] == b[3]
                assert a[4] == b[4]
                obs, info = a[0], a[4]
                k += 1
                if a[3]:
                    obs, info = env.reset()
                    k = 0
        elif kind == "reset":
            needs_table = "wob_kn" in arg and arg["wob_kn"] not in TABLE2_FRICTION
            if not table2_ok and needs_table:
                with pytest.raises(ValueError, match="table2"):
                    env.reset(options=arg)
            else:
                obs, info = env.reset(options=arg)
                k = 0
                _check(env, obs, info, info["omega_table"], steps=0)
                if "wob_kn" in arg:
                    assert env.unwrapped.wob_ref == pytest.approx(arg["wob_kn"] * 1e3, rel=1e-12)
                if "rpm" in arg:
                    assert env.unwrapped.omega_ref == pytest.approx(arg["rpm"] * RPM, rel=1e-12)
                if "initial_rpm" in arg:  # the start is free rotation at the initial rpm
                    assert info["table_rpm"] == pytest.approx(arg["initial_rpm"], rel=1e-12, abs=1e-12)
                    assert info["bit_rpm"] == pytest.approx(arg["initial_rpm"], rel=1e-12, abs=1e-12)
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
    obs, info = env.reset(seed=0)
    _check(env, obs, info, info["omega_table"], steps=0)
    assert getattr(env.config, field) == pytest.approx(float(value), rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 6), seed=st.integers(0, 1000),
       actions=st.lists(st.lists(action, min_size=6, max_size=6), min_size=1, max_size=30))
def test_fuzz_vector_env(n, seed, actions):
    env = DrillStringVectorEnv(num_envs=n, t_end=0.1, obs_mode="full", randomize={"wob_kn": (60.0, 200.0)})
    obs, infos = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    wr = np.asarray(env.omega_ref)
    wobr = np.asarray(env.wob_ref)
    assert np.all((wobr >= 60e3) & (wobr <= 200e3))
    done = np.zeros(n, dtype=bool)
    steps = np.zeros(n)
    for a in actions:
        act = np.array(a[:n])
        prev = infos["omega_table"].copy()
        obs, rew, term, trunc, infos = env.step(act)
        assert not term.any()
        wr, wobr = np.asarray(env.omega_ref), np.asarray(env.wob_ref)
        steps = np.where(done, 0, steps + 1)
        for j in range(n):  # each sub-env obeys the single env's documented relations
            _check(_View(env, wr[j], wobr[j]), obs[j], {k: infos[k][j] for k in INFO_KEYS},
                   infos["omega_table"][j] if done[j] else prev[j],
                   action=None if done[j] else act[j], reward=None if done[j] else rew[j], steps=steps[j])
            if done[j]:
                assert rew[j] == 0.0  # autoreset step: the action is ignored
        assert np.array_equal(trunc, steps == 10)
        done = trunc | term


class _View:
    """The parts of a single env that _check reads, with a sub-env's targets (vector env rows)."""

    def __init__(self, vec_env, omega_ref, wob_ref):
        self.unwrapped = self
        self.config = vec_env.config
        self.observation_space = vec_env.single_observation_space
        self.omega_ref = float(omega_ref)
        self.wob_ref = float(wob_ref)


@pytest.mark.parametrize("kw", [{}, {"rpm": 10.0, "torque_max_knm": 200.0, "wob_offset_frac": 0.5},
                                {"wob_kn": 200.0, "rpm": 300.0, "obs_mode": "full"}])
@pytest.mark.parametrize("pattern", ["max-max", "max-min", "zero", "bang-bang"])
def test_sustained_extreme_actions_over_a_whole_episode(kw, pattern):
    env = DrillStringEnv(**kw)
    obs0, info0 = env.reset(seed=0)
    _check(env, obs0, info0, info0["omega_table"], steps=0)
    a = {"max-max": [1.0, 1.0], "max-min": [1.0, -1.0], "zero": [-1.0, -1.0]}.get(pattern)
    n_ticks = 10_000
    obs = np.empty((n_ticks, obs0.size), dtype=np.float32)
    acts = np.empty((n_ticks, 2))
    rews = np.empty(n_ticks)
    infos = {k: np.empty(n_ticks) for k in INFO_KEYS}
    trunc = False
    n = 0
    while not trunc:
        act = np.array(a if a is not None else ([1.0, 1.0] if (n // 50) % 2 else [-1.0, -1.0]))
        o, r, term, trunc, info = env.step(act)
        assert not term
        obs[n], acts[n], rews[n] = o, act, r
        for k in INFO_KEYS:
            infos[k][n] = info[k]
        n += 1
    assert n == n_ticks
    prev = np.concatenate([[info0["omega_table"]], infos["omega_table"][:-1]])
    _check(env, obs, infos, prev, action=acts, reward=rews, steps=np.arange(1, n_ticks + 1))


@pytest.mark.parametrize("control_dt", [0.002, 0.05])
@pytest.mark.parametrize("obs_mode", ["surface", "full"])
def test_documented_relations_with_out_of_range_actions(control_dt, obs_mode):
    """Deterministic companion of the fuzzers: a tick of several kernel steps (0.05 s) or a fraction of one,
    actions beyond [-1, 1] (clipped, as documented) and penalties on."""
    env = DrillStringEnv(control_dt=control_dt, t_end=40 * control_dt, obs_mode=obs_mode, wob_kn=137.0,
                         torque_penalty=0.7, wob_penalty=2.0, wob_offset_frac=0.3)
    obs, info = env.reset(seed=3)
    _check(env, obs, info, info["omega_table"], steps=0)
    acts = [(3.0, -3.0), (-2.0, 5.0), (0.4, -0.9), (1e30, -1e30), (-1.0000001, 0.25)] * 8
    for k, a in enumerate(acts, start=1):
        prev = info["omega_table"]
        obs, r, term, trunc, info = env.step(np.array(a))
        assert not term and trunc == (k == 40)
        _check(env, obs, info, prev, action=np.array(a), reward=r, steps=k)
