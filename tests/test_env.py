"""DrillString-v0: Gymnasium conventions, determinism, validation, action/observation/reward definitions."""

import math
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401  (registers DrillString-v0)
from drill_env import kernel, metrics
from drill_env import simulate as sim
from drill_env.env import (
    ANGLE_SCALE,
    INFO_NAMES,
    OBS_INDEX,
    OMEGA_SCALE,
    TWIST_SCALE,
    WOB_SCALE,
    DrillStringEnv,
)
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
    b = env.unwrapped._batch
    return [a.copy() for a in (b.state, b.phase, b.t, b.status, b.ctrl, b.law, b.par, b.steps, b.obs)]


# --------------------------------------------------------------------------------------------------
# registration and checkers


def test_registration_spec_and_wrappers():
    env = gym.make("DrillString-v0")
    assert env.spec.max_episode_steps == 10_000 == round(100.0 / 0.01)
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


@pytest.mark.parametrize("kwargs", [{}, {"obs_mode": "full"}, {"randomize": RANDOM}, {"wob_kn": 160.0}])
def test_gymnasium_and_sb3_check_env_without_warnings(kwargs):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("DrillString-v0", **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
        sb3_check_env(gym.make("DrillString-v0", **kwargs), warn=True)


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


def test_reset_options_set_scenario_persist_and_override_randomization():
    env = gym.make("DrillString-v0", randomize={"wob_kn": (100.0, 140.0)})
    env.reset(seed=0, options={"wob_kn": 160.0, "rpm": 120.0, "initial_rpm": 60.0})
    u = env.unwrapped
    assert (u.scenario.wob_kn, u.scenario.rpm, u.scenario.initial_rpm) == (160.0, 120.0, 60.0)
    assert u.wob_ref == 160e3 and u.omega_ref == pytest.approx(120 / RAD_S_TO_RPM)
    env.reset()  # persists, and the explicit WOB stopped the WOB randomization
    assert (u.scenario.wob_kn, u.scenario.rpm) == (160.0, 120.0)
    env.reset(options={"randomize": {"rpm": (80.0, 90.0)}})
    assert 80.0 <= u.scenario.rpm <= 90.0 and u.scenario.wob_kn == 160.0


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
# friction law: the paper's rule


def _run_fixed(env, actions):
    env.reset(seed=0)
    return [env.step(a)[0] for a in actions]


def test_auto_friction_is_table2_while_wob_is_constant_then_eq6_for_good():
    acts = _actions(300)
    const = acts.copy()
    const[:, 1] = 0.0
    auto = gym.make("DrillString-v0")
    table2 = gym.make("DrillString-v0", friction_source="table2")
    eq6 = gym.make("DrillString-v0", friction_source="eq6")
    a = _run_fixed(auto, const)
    assert not auto.unwrapped.uses_eq6
    assert all(np.array_equal(x, y) for x, y in zip(a, _run_fixed(table2, const), strict=True))
    # WOB varies from the first tick: eq. (6) throughout, like friction_source="eq6"
    b = _run_fixed(auto, acts)
    assert auto.unwrapped.uses_eq6
    assert all(np.array_equal(x, y) for x, y in zip(b, _run_fixed(eq6, acts), strict=True))
    assert not np.array_equal(a[-1], b[-1])
    # the switch happens at the first tick with a WOB offset and stays, even when the offset returns to 0
    late = const.copy()
    late[100, 1] = 0.5
    auto.reset(seed=0)
    flags = []
    for x in late:
        auto.step(x)
        flags.append(auto.unwrapped.uses_eq6)
    assert not any(flags[:100]) and all(flags[100:])
    # table2 keeps the constants even when the WOB varies; a WOB_ref outside Table 2 uses eq. (6)
    _run_fixed(table2, acts)
    assert not table2.unwrapped.uses_eq6
    off = gym.make("DrillString-v0", wob_kn=130.0)
    off.reset(seed=0)
    assert off.unwrapped.uses_eq6


# --------------------------------------------------------------------------------------------------
# observation, reward, info


def test_info_has_required_keys_in_si_units():
    env = gym.make("DrillString-v0")
    _, info0 = env.reset(seed=0)
    assert set(REQUIRED_INFO) <= set(info0) and set(INFO_NAMES) <= set(info0)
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
    traj = {k: np.array([i[k] for i in infos]) for k in ("t", "omega_bit", "torque_table", "wob", "stuck")}
    J = metrics.compute(traj, wr, wob_ref, dt_window=20.0)["J"]
    assert -rd.mean() == pytest.approx(J - (dev[0] - dev[-1]) / (2 * n), rel=1e-9)


def test_truncation_at_horizon_never_termination():
    env = gym.make("DrillString-v0", t_end=0.5, max_episode_steps=50)
    for unwrapped in (False, True):
        e = env.unwrapped if unwrapped else env
        e.reset(seed=0)
        flags = [e.step(a)[2:4] for a in _actions(50)]
        assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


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


def test_render_human_draws_without_returning_a_frame(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    env = gym.make("DrillString-v0", render_mode="human", t_end=0.3, max_episode_steps=30)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Agg cannot show a window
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


def test_kernel_output_names_are_in_info():
    assert tuple(INFO_NAMES[: kernel.N_OUT]) == kernel.OUTPUT_NAMES
