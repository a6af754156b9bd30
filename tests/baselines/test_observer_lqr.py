"""observer-lqr: the Kalman filter on the FE model, the LQR design, the policy through both env ids, tuning."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401  (registers the ids)
from baselines import PIPolicy
from baselines.observer_lqr import (
    DEFAULT_MIN_TABLE_RPM,
    ObserverLQRPolicy,
    _zoh,
    bit_slope,
    linearised,
    lqr_gain,
    string_model,
)
from baselines.observer_lqr_tuning import episode_j, tune_observer_lqr
from baselines.registry import make_baseline
from drill_env.params import RPM_TO_RAD_S, DrillString

W_REF = 100.0 * RPM_TO_RAD_S


def test_bit_slope_is_the_physics_notes_velocity_weakening():
    # physics notes: dT_b/dw_b of eq. (6) at 100 rpm, N m s/rad
    for wob_kn, expected in ((100, -131), (120, -209), (140, -286), (160, -364)):
        assert bit_slope(W_REF, wob_kn * 1e3) == pytest.approx(expected, abs=1.0)


@pytest.mark.parametrize("lag", [0.0, 0.08])
def test_lqr_stabilises_the_linearised_string_that_the_bit_destabilises(lag):
    model = string_model(DrillString(), 0.01)
    for wob_kn in (100.0, 120.0, 140.0, 160.0):
        c = bit_slope(W_REF, wob_kn * 1e3)
        phi, _ = _zoh(linearised(model, c), model.b_table[:, None], model.h)
        assert np.abs(np.linalg.eigvals(phi)).max() > 1.0  # velocity weakening: the open loop is unstable
        *_, closed = lqr_gain(model, W_REF, c, torque_weight=1.0, integral_weight=0.01, torque_lag_s=lag)
        assert np.abs(closed).max() < 1.0


class _Driven(ObserverLQRPolicy):
    """The observer under a known driver: the PI's torque is what it sends (and feeds its model)."""

    def __init__(self, pi, **kw):
        super().__init__(**kw)
        self.pi = pi

    def feedback(self, s, z):
        return self.pi.kp * s.speed_error + self.pi.ki * s.angle_error


def test_observer_converges_on_a_slip_trajectory_from_the_surface_channels():
    # a PI at 100 kN that slips steadily after its start-up; the observer starts at t = 20 s from the wrong
    # guess "untwisted free rotation at the table's speed" and must find the twisted string and the bit
    env = gym.make("DrillString-v0", wob_kn=100.0, obs_mode="full", t_end=40.0)
    pi = PIPolicy.for_env(env, kp=675.0, ki=125.0)
    pol = _Driven(pi)
    obs, info = env.reset(seed=0)
    err_bit, err_twist, stuck = [], [], []
    for k in range(4000):
        surface = obs[:9]  # the policy is given only what the rig measures
        act, _ = pol.predict(surface, episode_start=(k == 0 or k == 2000))
        z, _ = pol.estimate()
        obs, _, _, _, info = env.step(act)
        if k >= 2000:
            m = pol.model.n
            err_bit.append(abs(z[0, pol.model.i_bit_speed] + W_REF - info["omega_bit"]))
            err_twist.append(abs((z[0, 0] - z[0, m - 1]) - info["twist"]))
            stuck.append(info["stuck"])
    assert not any(stuck)  # a slip-phase trajectory
    err_bit, err_twist = np.array(err_bit), np.array(err_twist)
    assert err_twist[0] > 5.0  # the guess is far off (rad)
    assert err_twist[-100:].mean() < 1e-3 * err_twist[0]  # after 19-20 s
    assert err_bit[-100:].mean() < 0.01  # rad/s
    assert err_bit[-100:].mean() < 1e-3 * err_bit[:50].mean()


def _episode(env, pol, n=None):
    obs, info = env.reset(seed=0)
    rewards, start = [], True
    while True:
        act, _ = pol.predict(obs, episode_start=start)
        start = False
        assert env.action_space.contains(act)
        obs, r, term, trunc, info = env.step(act)
        rewards.append(r)
        if term or trunc or (n is not None and len(rewards) >= n):
            return np.array(rewards), term


@pytest.mark.parametrize("env_id", ["DrillString-v0", "DrillStringRig-v0"])
def test_policy_runs_through_both_env_ids(env_id):
    env = gym.make(env_id, t_end=3.0)
    for name in ("observer-lqr",):
        pol = make_baseline(name, env)
        r, term = _episode(env, pol)
        assert not term and r.shape == (300,) and np.all(np.isfinite(r))
    if env_id == "DrillStringRig-v0":  # the rig's delay and lag reach the design
        assert pol.sensor_delay_ticks == 2 and pol.torque_lag_s == pytest.approx(0.08)


def test_vector_env_rows_hold_their_own_knobs_and_episode_start_resets():
    venv = gym.make_vec("DrillString-v0", num_envs=2, t_end=2.0)
    pol = ObserverLQRPolicy.for_env(venv, torque_weight=np.array([1.0, 0.1]))
    obs0, _ = venv.reset(seed=0)
    a0, _ = pol.predict(obs0, episode_start=np.array([True, True]))
    obs = obs0
    for _ in range(50):
        a, _ = pol.predict(obs)
        obs, *_ = venv.step(a)
    assert not np.allclose(a[0], a[1])  # the knobs differ per row
    twin = copy.deepcopy(pol)
    a1, _ = pol.predict(obs0, episode_start=np.array([False, True]))  # row 1 restarts, row 0 goes on
    assert np.array_equal(a1[1], a0[1])
    assert np.array_equal(a1[0], twin.predict(obs0)[0][0])  # row 0 kept its estimate
    assert not np.array_equal(a1[0], a0[0])
    fresh = ObserverLQRPolicy.for_env(venv, torque_weight=np.array([1.0, 0.1]))
    assert np.array_equal(fresh.predict(obs0, episode_start=True)[0], a0)


def test_observer_lqr_beats_the_paper_pi_at_120_kn():
    env = gym.make("DrillString-v0", wob_kn=120.0, t_end=30.0)
    j_lqr = -_episode(env, make_baseline("observer-lqr", env))[0].mean()
    j_pi = -_episode(env, make_baseline("pi", env))[0].mean()
    assert j_lqr < 0.6 * j_pi


def test_bad_knobs_and_settings_are_one_line_errors():
    for kw, field in (({"torque_weight": 0.0}, "torque_weight"), ({"kw": -1.0}, "kw"),
                      ({"observer_ratio": np.array([1.0, np.nan])}, "observer_ratio"),
                      ({"friction_source": "auto"}, "friction_source"),
                      ({"sensor_delay_ticks": -1}, "sensor_delay_ticks")):
        with pytest.raises(ValueError) as e:
            ObserverLQRPolicy(**kw)
        assert "\n" not in str(e.value) and str(e.value).startswith(field), str(e.value)
    with pytest.raises(ValueError, match="observer-lqr: unknown parameter 'kp'"):
        make_baseline("observer-lqr", gym.make("DrillString-v0"), kp=1.0)


def test_tuning_picks_the_least_j_and_is_cached(tmp_path):
    env_kwargs = gym.make("DrillString-v0", wob_kn=140.0, t_end=4.0).unwrapped.config.as_kwargs()
    grid = {"torque_weight": (0.1, 1.0), "integral_weight": (0.01,), "observer_ratio": (1.0,), "kw": (0.0, 2.0)}
    r = tune_observer_lqr(env_kwargs, grid=grid, refine=False, cache_path=tmp_path)
    assert not r.from_cache and r.n_points == 4
    pts = [(a, b) for a in grid["torque_weight"] for b in grid["kw"]]
    J = episode_j({**env_kwargs, "randomize": None}, {
        "torque_weight": np.array([p[0] for p in pts]), "integral_weight": np.full(4, 0.01),
        "observer_ratio": np.ones(4), "kw": np.array([p[1] for p in pts])})
    i = int(np.argmin(J))
    assert (r.knobs["torque_weight"], r.knobs["kw"]) == pts[i] and r.J == pytest.approx(J[i], rel=1e-12)
    again = tune_observer_lqr(env_kwargs, grid=grid, refine=False, cache_path=tmp_path)
    assert again.from_cache and again.knobs == r.knobs
    with pytest.raises(ValueError, match="kw"):
        tune_observer_lqr(env_kwargs, grid={**grid, "kw": (-1.0,)}, cache_path=tmp_path)


def test_guard_stops_the_table_turning_backwards():
    # knobs that wind the string hard at 160 kN: without the guard the unwinding string drags the table
    # (at zero drive torque) backwards after the start-up stick
    env = gym.make("DrillString-v0", wob_kn=160.0, t_end=6.0)
    knobs = {"torque_weight": 0.3, "integral_weight": 0.03, "observer_ratio": 0.1, "kw": 1.5}
    lowest = {}
    for floor in (None, DEFAULT_MIN_TABLE_RPM):
        pol = ObserverLQRPolicy.for_env(env, min_table_rpm=floor, **knobs)
        obs, info = env.reset(seed=0)
        low, start = np.inf, True
        for _ in range(600):
            act, _ = pol.predict(obs, episode_start=start)
            start = False
            obs, _, _, _, info = env.step(act)
            low = min(low, info["table_rpm"])
        lowest[floor] = low
    assert lowest[None] < -10.0
    assert lowest[DEFAULT_MIN_TABLE_RPM] > 0.0


def test_table2_law_reaches_the_design():
    env = gym.make("DrillString-v0", wob_kn=120.0, friction_source="table2", t_end=2.0)
    pol = make_baseline("observer-lqr", env)
    r, term = _episode(env, pol)
    assert not term and np.all(np.isfinite(r))
    a1, a2, beta = 0.029, 0.079, 0.097  # Table 2 at 120 kN
    c = pol.design_for(W_REF, 120e3).slope
    assert c == pytest.approx(-(a2 - a1) * beta * np.exp(-beta * W_REF) * 120e3, rel=1e-12)
    assert c != pytest.approx(bit_slope(W_REF, 120e3), rel=1e-3)  # not eq. (6)'s


def test_a_wrong_estimate_cannot_make_the_guard_spin_the_table_up():
    # a randomized rig draw at 160 kN (friction and lags off the nominal design) where the unbounded guard
    # of (G) once pushed full torque on a wrong string-torque estimate: the bit ran away past 400 rpm by 24 s
    rand = {"initial_rpm": (50.0, 90.0), "friction_scale": 0.15, "actuator_scale": 0.3}
    env = gym.make("DrillStringRig-v0", wob_kn=160.0, randomize=rand, t_end=30.0)
    pol = ObserverLQRPolicy.for_env(env, torque_weight=0.3, integral_weight=3e-4, observer_ratio=0.3, kw=2.0)
    obs, info = env.reset(seed=6)
    top, start = 0.0, True
    for _ in range(3000):
        act, _ = pol.predict(obs, episode_start=start)
        start = False
        obs, _, _, _, info = env.step(act)
        top = max(top, info["bit_rpm"])
    assert top < 300.0


# --- the off-bottom start (drill_env.startup): prior from the first observation, runaway protection ---------


def test_off_bottom_prior_is_the_wound_string_of_the_measured_torque():
    # after the set-down at 140 / 160 kN the bit is held and the string wound up (~35 / 42 rad): the prior
    # from the first observation finds both; the on-bottom start keeps the paper's untwisted prior
    for wob_kn in (140.0, 160.0):
        env = gym.make("DrillString-v0", wob_kn=wob_kn, startup="off_bottom", t_end=2.0)
        pol = make_baseline("observer-lqr", env)
        assert pol.startup == "off_bottom"  # for_env reads the env's start
        obs, info = env.reset(seed=0)
        pol.predict(obs, episode_start=True)
        z, stuck = pol.estimate()
        m = pol.model.n
        assert info["stuck"] and stuck[0]
        assert abs(z[0, 0] - z[0, m - 1] - info["twist"]) < 0.05 * info["twist"]
    on = ObserverLQRPolicy.for_env(gym.make("DrillString-v0", wob_kn=140.0, t_end=2.0))
    assert on.startup == "on_bottom"
    s = on.surface(obs[None, :9].astype(np.float64), on.torque_max)
    on.reset_rows(np.ones(1, dtype=bool), s, 1)
    assert np.all(on._z[0, :m] == -s.angle_error[0]) and not on._stuck[0]  # untwisted, whatever the torque
    with pytest.raises(ValueError, match="^startup"):
        ObserverLQRPolicy(startup="mid_air")


def test_table_ceiling_stops_driving_the_table_above_three_times_the_reference():
    # a feedback that always asks for the full rating: the ceiling (C) stops the drive at 3 w_ref (the string
    # unwinding can still drag the table faster, at zero drive torque)
    class _FullTorque(ObserverLQRPolicy):
        def feedback(self, s, z):
            return np.full(z.shape[0], 1e9)

    env = gym.make("DrillString-v0", wob_kn=100.0, t_end=15.0)
    pol = _FullTorque.for_env(env)
    obs, info = env.reset(seed=0)
    top, pushed, start = 0.0, 0.0, True
    for _ in range(1500):
        act, _ = pol.predict(obs, episode_start=start)
        start = False
        obs, _, _, _, info = env.step(act)
        top = max(top, info["table_rpm"])
        if info["table_rpm"] > 3.0 * 100.0 * 1.05:
            pushed = max(pushed, info["torque_table"])
    # above the ceiling the drive at most holds the string's pull (bounded by a2 WOB = 6966 N m at 100 kN),
    # far below the 40 kN m the feedback asks for
    assert top > 300.0 and pushed <= 6966.0 + 1.0


def test_an_estimate_outside_the_physical_range_restarts_from_the_measurements():
    env = gym.make("DrillString-v0", wob_kn=120.0, startup="off_bottom", t_end=2.0)
    pol = make_baseline("observer-lqr", env)
    obs, _ = env.reset(seed=0)
    act, _ = pol.predict(obs, episode_start=True)
    obs, *_ = env.step(act)
    ib = pol.model.i_bit_speed
    pol._z[0, ib] = 50.0 * W_REF  # a bit estimate at 5000 rpm
    pol._stuck[0] = False
    pol.predict(obs)
    assert pol.resets[0] == 1 and pol._z[0, ib] + W_REF < 3.0 * W_REF
    pol._z[0, pol.model.i_offset] = 1e3  # an offset of 1000 T_ref is bounded by OFFSET_BOUND a2 WOB
    pol.predict(obs)
    assert abs(pol._z[0, pol.model.i_offset]) * pol.model.impedance * W_REF < 0.51 * 9410.0 * 1.2


def test_tuning_cache_key_holds_the_start(tmp_path):
    grid = {"torque_weight": (0.1,), "integral_weight": (0.01,), "observer_ratio": (0.1,), "kw": (2.0,)}
    keys = {}
    for st in ("on_bottom", "off_bottom"):
        kw = gym.make("DrillString-v0", wob_kn=120.0, t_end=2.0, startup=st).unwrapped.config.as_kwargs()
        r = tune_observer_lqr(kw, grid=grid, refine=False, cache_path=tmp_path)
        assert r.settings["env"]["startup"] == st
        keys[st] = (r.key, r.J)
    assert keys["on_bottom"][0] != keys["off_bottom"][0] and keys["on_bottom"][1] != keys["off_bottom"][1]


def _j_and_top(env, pol):
    obs, info = env.reset(seed=0)
    rewards, top, start = [], 0.0, True
    while True:
        act, _ = pol.predict(obs, episode_start=start)
        start = False
        obs, r, term, trunc, info = env.step(act)
        rewards.append(r)
        top = max(top, info["bit_rpm"])
        if term or trunc:
            return -np.mean(rewards), top


_RIG_NOISE = pytest.mark.xfail(strict=True, reason="the rig's sensor noise: J_steady 0.5-2.5 % against the PI's "
                               "0.1-0.2 % outweighs the better J_start at 100 / 120 kN")


@pytest.mark.slow
@pytest.mark.parametrize("env_id,wob_kn", [
    *[("DrillString-v0", w) for w in (100.0, 120.0, 140.0, 160.0)],
    pytest.param("DrillStringRig-v0", 100.0, marks=_RIG_NOISE),
    pytest.param("DrillStringRig-v0", 120.0, marks=_RIG_NOISE),
    ("DrillStringRig-v0", 140.0), ("DrillStringRig-v0", 160.0)])
def test_tuned_observer_lqr_beats_the_paper_pi_off_bottom_without_runaway(env_id, wob_kn):
    kw = {"randomize": None} if "Rig" in env_id else {}
    env = gym.make(env_id, wob_kn=wob_kn, startup="off_bottom", **kw)
    j_pi, _ = _j_and_top(env, make_baseline("pi", env))
    j_lqr, top = _j_and_top(env, make_baseline("observer-lqr-tuned", env))
    assert j_lqr < j_pi
    assert top < 3.0 * 100.0
