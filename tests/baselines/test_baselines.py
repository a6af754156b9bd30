"""Baselines: the paper's gains, SB3-style predict, PI / dynamic WOB through the env vs continuous control."""

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401
from baselines import DynamicWOBPolicy, PIPolicy, paper_gains
from drill_env import metrics
from drill_env.paper import PAPER_CASES, PAPER_KW_KNS
from drill_env.params import BitRockLaw, Controller, Scenario
from drill_env.simulate import simulate

PI_CASES = [c for c in PAPER_CASES if c.policy == "pi"]
DYN_CASES = [c for c in PAPER_CASES if c.policy == "dynwob"]
EQ6 = BitRockLaw(source="eq6")


def test_paper_cases_table():
    pi = [(100, 675, 125), (120, 675, 175), (140, 650, 150), (160, 512, 63)]
    dyn = [(120, 675, 175, 1.4), (140, 600, 200, 1.7), (160, 550, 175, 2.0)]
    assert [(c.wob_kn, c.kp, c.ki) for c in PI_CASES] == pi
    assert [(c.wob_kn, c.kp, c.ki, c.kw_kns) for c in DYN_CASES] == dyn
    assert [c.J_paper for c in PAPER_CASES] == [0.058, 0.099, 0.150, 0.354, 0.082, 0.133, 0.256]
    assert all(c.label for c in PAPER_CASES)
    assert PAPER_KW_KNS == {80.0: 1.0, 100.0: 1.2, 120.0: 1.4, 140.0: 1.7, 160.0: 2.0}


def test_paper_gains():
    assert paper_gains(120) == {"kp": 675.0, "ki": 175.0, "kw": 0.0}
    assert paper_gains(160.0, "pi") == {"kp": 512.0, "ki": 63.0, "kw": 0.0}
    assert paper_gains(140, "dynwob") == {"kp": 600.0, "ki": 200.0, "kw": 1.7}
    assert paper_gains(100, "dynwob") == {"kp": 675.0, "ki": 125.0, "kw": 1.2}
    with pytest.raises(ValueError, match=r"no PI gains.*100, 120, 140, 160"):
        paper_gains(80)
    with pytest.raises(ValueError, match=r"K_w = 1 kN s/rad for 80 kN.*100, 120, 140, 160"):
        paper_gains(80, "dynwob")
    with pytest.raises(ValueError, match="policy"):
        paper_gains(120, "lqr")
    assert PIPolicy.from_paper(140).ki == 150.0
    assert DynamicWOBPolicy.from_paper(160).kw_kns == 2.0


def test_predict_single_and_batched_and_state_passthrough():
    env = gym.make("DrillString-v0", obs_mode="full")
    obs, _ = env.reset(seed=0)
    pol = DynamicWOBPolicy(675, 175, 1.4)
    batch = []
    for a in np.random.default_rng(0).uniform(-1, 1, (40, 2)):
        obs, *_ = env.step(a)
        batch.append(obs)
    batch = np.array(batch)
    act, state = pol.predict(batch[0], state="s", episode_start=np.array([True]))
    assert act.shape == (2,) and act.dtype == np.float32 and state == "s"
    acts, _ = pol.predict(batch)
    assert acts.shape == (40, 2) and acts.dtype == np.float32
    assert np.array_equal(acts, np.array([pol.predict(o)[0] for o in batch]))
    assert np.array_equal(acts, pol.predict(batch[:, :9])[0])  # only the surface channels are read
    assert env.action_space.contains(act) and np.all(np.abs(acts) <= 1)
    with pytest.raises(ValueError, match="shape"):
        pol.predict(np.zeros(4))


def test_pi_policy_is_eq3_on_the_env_state():
    """Without delay compensation the torque is exactly eq. (3) evaluated on the table state."""
    env = gym.make("DrillString-v0", torque_max_knm=30.0, wob_offset_frac=0.15)
    u = env.unwrapped
    kp, ki, kw = 600.0, 150.0, 1.5
    pol = DynamicWOBPolicy.for_env(env, kp=kp, ki=ki, kw=kw)
    raw = DynamicWOBPolicy.for_env(env, kp=kp, ki=ki, kw=kw)
    raw.delay_compensation = False
    assert (pol.torque_max, pol.wob_offset_frac, pol.control_dt) == (30e3, 0.15, 0.01)
    obs, _ = env.reset(seed=0)
    nd = u._batch.sp.n_dof
    checked = 0
    for _ in range(600):
        y, t, wr = u._batch.state[0], u.t, u.omega_ref
        T = kp * (wr - y[nd]) + ki * (wr * t - y[0])
        dW = kw * 1e3 * (y[nd] - wr)
        a, _ = raw.predict(obs)
        if 0 < T < 30e3:
            assert (a[0] + 1) / 2 * 30e3 == pytest.approx(T, rel=1e-5, abs=0.05)
            checked += 1
        assert a[1] * 0.15 * 120e3 == pytest.approx(np.clip(dW, -18e3, 18e3), rel=1e-5, abs=0.05)
        obs, *_ = env.step(pol.predict(obs)[0])
    assert checked > 500


def _env_J(case, compensate=True, control_dt=0.01):
    env = gym.make("DrillString-v0", wob_kn=case.wob_kn, rpm=100.0, friction_source="eq6", control_dt=control_dt)
    cls = DynamicWOBPolicy if case.kw_kns > 0 else PIPolicy
    gains = {"kw": case.kw_kns} if case.kw_kns > 0 else {}
    pol = cls.for_env(env, kp=case.kp, ki=case.ki, **gains)
    pol.delay_compensation = compensate
    obs, info = env.reset(seed=0)
    keys = ("t", "omega_bit", "omega_table", "torque_table", "wob", "stuck")
    rec = {k: [info[k]] for k in keys}
    peak = np.abs(obs)
    rewards = []
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(pol.predict(obs)[0])
        rewards.append(r)
        peak = np.maximum(peak, np.abs(obs))
        for k in keys:
            rec[k].append(info[k])
        done = term or trunc
    u = env.unwrapped
    J = float(metrics.compute({k: np.array(v) for k, v in rec.items()}, u.omega_ref, u.wob_ref)["J"])
    return J, -float(np.mean(rewards)), peak, u


@pytest.mark.parametrize("case", PAPER_CASES, ids=lambda c: c.label)
def test_policy_through_env_matches_continuous_control_within_0p3_points(case):
    J_env, J_reward, peak, u = _env_J(case)
    J_cont = float(simulate(Scenario(wob_kn=case.wob_kn, rpm=100.0),
                            Controller(kp=case.kp, ki=case.ki, kw_kns=case.kw_kns), law=EQ6).metrics()["J"][0])
    assert abs(J_env - J_cont) < 0.003, (J_env, J_cont)
    assert abs(J_reward - J_env) < 1e-4  # mean reward = -J (discrete time)
    assert u.uses_eq6  # one law for every policy: eq. (6) of the instantaneous WOB
    # the observation never reached its clipping bounds, so the policy saw the true state
    high = np.maximum(np.abs(u.observation_space.low), u.observation_space.high)
    unbounded = high >= 50
    assert np.all(peak[unbounded] < 0.5 * high[unbounded])


def test_delay_compensation_is_what_makes_the_10ms_tick_accurate():
    case = PI_CASES[-1]  # 160 kN: the most sensitive case
    traj = simulate(Scenario(wob_kn=case.wob_kn), Controller(kp=case.kp, ki=case.ki), law=EQ6)
    J_cont = float(traj.metrics()["J"][0])
    J_comp = _env_J(case, True)[0]
    J_naive = _env_J(case, False)[0]
    assert abs(J_naive - J_cont) > 3 * abs(J_comp - J_cont)


@pytest.mark.parametrize("control_dt", [0.01, 0.1, 0.5, 1.0])
def test_delay_compensation_never_hurts_at_any_tick(control_dt):
    """Issue 11 item 13: at 120 kN, 675/175 the half-tick prediction used to give J 55.6 % at a 1 s tick
    (18.8 % without it). It now applies only where K_p h / J_t <= 1 and is never worse than without."""
    case = PI_CASES[1]
    J_comp = _env_J(case, True, control_dt)[0]
    J_naive = _env_J(case, False, control_dt)[0]
    assert J_comp <= J_naive + 1e-4, (J_comp, J_naive)
    pol = PIPolicy(case.kp, case.ki, control_dt=control_dt)
    assert bool(pol.compensated(pol.kp)) == (case.kp * control_dt / 500.0 <= 1.0)
    if control_dt in (0.1, 0.5):  # where it is on, it helps measurably
        assert J_comp < J_naive - 1e-3, (J_comp, J_naive)


def test_delay_compensation_modes_and_per_row_gains():
    obs = np.zeros((2, 9), dtype=np.float32)
    obs[:, 1], obs[:, 2], obs[:, 6] = -0.1, 0.5, 1.0  # speed 10 % below target, accelerating
    pol = PIPolicy(kp=np.array([400.0, 900.0]), ki=np.array([100.0, 100.0]), control_dt=0.6)
    on = pol.compensated(pol.kp)
    assert on.tolist() == [True, False]  # 400 * 0.6 / 500 = 0.48 <= 1 < 900 * 0.6 / 500
    forced = PIPolicy(kp=np.array([400.0, 900.0]), ki=np.array([100.0, 100.0]), control_dt=0.6,
                      delay_compensation="always")
    off = PIPolicy(kp=np.array([400.0, 900.0]), ki=np.array([100.0, 100.0]), control_dt=0.6,
                   delay_compensation=False)
    t_auto, t_on, t_off = pol.torque(obs), forced.torque(obs), off.torque(obs)
    assert t_auto[0] == pytest.approx(t_on[0]) and t_auto[1] == pytest.approx(t_off[1])
    assert t_on[0] != pytest.approx(t_off[0])
    with pytest.raises(ValueError, match="delay_compensation"):
        PIPolicy(delay_compensation="sometimes")
    with pytest.raises(ValueError, match="kp holds 2 values"):
        pol.predict(np.zeros((3, 9)))


@pytest.mark.parametrize("kwargs", [{"kp": -1.0}, {"ki": float("nan")}, {"torque_max_knm": 0.0},
                                    {"wob_offset_frac": 0.7}, {"control_dt": 0.0}])
def test_policy_validation(kwargs):
    with pytest.raises(ValueError):
        PIPolicy(**kwargs)
    with pytest.raises(ValueError, match="kw"):
        DynamicWOBPolicy(kw=-1.0)
