"""The off-bottom start-up (drill_env.startup, env kwarg ``startup``; issue 18 item 4)."""

from __future__ import annotations

import hashlib
import math

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401  (registers the ids)
from drill_env import kernel
from drill_env.fe import assemble
from drill_env.metrics import compute
from drill_env.params import Actuators, BitRockLaw, Controller, DrillString, Scenario
from drill_env.reference import FrictionSpec, HeldInputs, ReferenceModel, integrate
from drill_env.simulate import law_row, simulate, simulate_metrics
from drill_env.startup import (
    SETDOWN_RATE_KN_S,
    SPEED_LOOP_KI,
    SPEED_LOOP_KP,
    STARTUP_INFO_NAMES,
    STEADY_HOLD_S,
    STEADY_TOL_FRAC,
    off_bottom,
    off_bottom_cached,
    procedure_ctrl,
)

RIG = Actuators(torque_lag_s=0.08, torque_slew_knm_s=100.0, wob_lag_s=1.0, wob_slew_kn_s=10.0)
IDS = ("DrillString-v0", "DrillStringRig-v0")
NOMINAL = {"DrillString-v0": {}, "DrillStringRig-v0": {"randomize": None}}
STATE_INFO = ("t", "omega_bit", "omega_table", "torque_table", "torque_bit", "wob", "stuck", "angle_error", "twist")


def _procedure(wob_kn=120.0, act=Actuators(), source="eq6", record=True, **kw):
    sc = Scenario(wob_kn=wob_kn, rpm=100.0)
    return sc, off_bottom(DrillString(), sc, tuple(law_row(BitRockLaw(source=source), wob_kn, False)), act,
                          40e3, 0.01, record=record, **kw)


# ------------------------------------------------------------------------------------------------
# physics of the procedure


@pytest.mark.parametrize("source", ["eq6", "table2"])
def test_string_at_rest_stays_at_rest_under_zero_torque_off_bottom(source):
    """At rest, untwisted, zero table torque, WOB = 0: nothing moves, bitwise, and the bit stays held."""
    sp = kernel.StringPack(assemble(DrillString()))
    nd = sp.n_dof
    state = np.zeros((1, kernel.n_state(nd)))
    phase, t, status = np.zeros(1, np.int8), np.zeros(1), np.zeros(1, np.int8)
    sc = Scenario(wob_kn=120.0)
    ctrl = procedure_ctrl(sc, Actuators(), 40e3)[None].copy()
    ctrl[0, kernel.C_KP] = ctrl[0, kernel.C_KI] = 0.0
    ctrl[0, kernel.C_WOB_CMD] = 0.0
    law = law_row(BitRockLaw(source=source), 120.0, False)[None]
    rec = np.empty((1, 1000, kernel.N_OUT))
    kernel.advance(sp, state, phase, t, status, ctrl, law, 0.01, 1000, rec, 1)
    assert not state.any() and phase[0] == 0 and status[0] == 0
    assert not rec[0, :, kernel.O_TORQUE_BIT].any() and not rec[0, :, kernel.O_WOB].any()
    assert t[0] == pytest.approx(10.0)


def test_off_bottom_bit_is_free_during_spin_up():
    """WOB = 0 while spinning up: no bit torque at all (eq. 2 times WOB = 0), the bit never held after it
    starts to turn, and the steady criterion is met (both speeds within 1 % for 2 s at the end)."""
    sc, res = _procedure()
    tr = res.trace
    n1 = round(res.info["startup_spinup_s"] / 0.01)
    assert not tr["wob"][:n1].any() and not tr["torque_bit"][:n1].any()
    assert res.info["startup_spinup_steady"] == 1.0
    hold = round(STEADY_HOLD_S / 0.01)
    within = np.ones(n1, dtype=bool)
    for ch in ("omega_table", "omega_bit"):
        within &= np.abs(tr[ch][:n1] - sc.omega_ref) <= STEADY_TOL_FRAC * sc.omega_ref
    assert within[n1 - hold:].all() and not within[n1 - hold - 1]  # the first 2 s run of steady steps
    assert not any(within[k - hold:k].all() for k in range(hold, n1))


@pytest.mark.parametrize("act", [Actuators(), RIG, Actuators(wob_lag_s=1.0), Actuators(wob_slew_kn_s=4.0)],
                         ids=["ideal", "rig", "lag-no-slew", "slow-hook"])
@pytest.mark.parametrize("wob_kn", [100.0, 160.0])
def test_wob_never_rises_faster_than_the_drawworks_rate(act, wob_kn):
    sc, res = _procedure(wob_kn, act)
    w = np.concatenate(([0.0], res.trace["wob"]))
    rate = np.diff(w) / 0.01
    limit = min(SETDOWN_RATE_KN_S, act.wob_slew_kn_s) * 1e3
    assert rate.max() <= limit * (1 + 1e-9)
    assert rate.min() >= 0.0  # set down, never lifted
    assert res.info["startup_max_wob_rate_kn_s"] == pytest.approx(rate.max() * 1e-3)
    assert res.info["startup_setdown_complete"] == 1.0
    if act.wob_lag_s == 0.0:  # a pure rate limit: exactly WOB_ref after WOB_ref / r
        assert w[-1] == sc.wob_ref
        assert res.info["startup_setdown_s"] == pytest.approx(sc.wob_ref / limit)
    else:
        assert abs(w[-1] - sc.wob_ref) <= 0.01 * sc.wob_ref


def test_procedure_end_state_is_in_episode_coordinates():
    """t = 0 at the handover: the angle error equals the speed loop's integrator, the twist is unchanged
    by the rigid shift, the energy accumulators restart at 0."""
    sc, res = _procedure()
    nd = DrillString().n_nodes
    tr = res.trace
    y = res.state
    assert y[nd:2 * nd][0] == pytest.approx(tr["omega_table"][-1], abs=0.0)
    assert -y[0] == pytest.approx(tr["angle_error"][-1], rel=1e-12)
    assert y[0] - y[nd - 1] == pytest.approx(tr["twist"][-1], rel=1e-9)
    assert not y[2 * nd:2 * nd + kernel.N_ACC].any()
    assert res.info["startup_integrator_rad"] == -y[0]
    assert res.info["startup_duration_s"] == pytest.approx(tr["t"][-1])
    assert not y.flags.writeable


def _reference_procedure(sc, act, res, source="eq6"):
    """The same phases (the fast procedure's durations and inputs) through the literal reference."""
    row = procedure_ctrl(sc, act, 40e3)

    def inputs(wob_cmd):
        return HeldInputs(0.0, row[kernel.C_KP], row[kernel.C_KI], row[kernel.C_OMEGA_REF], wob_cmd, 0.0,
                          row[kernel.C_TORQUE_MIN], row[kernel.C_TORQUE_MAX], row[kernel.C_TORQUE_TAU],
                          row[kernel.C_TORQUE_SLEW], row[kernel.C_WOB_TAU], row[kernel.C_WOB_SLEW],
                          row[kernel.C_WOB_MAX])

    law = BitRockLaw(source=source)
    model = assemble(DrillString())
    ref = ReferenceModel(model, law.stick_threshold, FrictionSpec.from_law(law, sc.wob_kn, False))
    t1 = res.info["startup_spinup_s"]
    t2 = t1 + res.info["startup_setdown_s"]
    s1 = integrate(ref, np.zeros(kernel.n_state(model.n_dof)), 0.0, t1, inputs(0.0), rtol=1e-7, atol=1e-8)
    s2 = integrate(ref, s1.y[:, -1], t1, t2, inputs(sc.wob_ref), rtol=1e-7, atol=1e-8)
    y = s2.y[:, -1].copy()
    y[:model.n_dof] -= sc.omega_ref * t2
    return y


def _compare_with_reference(wob_kn, act, speed_tol, twist_tol):
    sc, res = _procedure(wob_kn, act, record=False)
    y = _reference_procedure(sc, act, res)
    f = res.state
    n = DrillString().n_nodes
    np.testing.assert_allclose(f[n:2 * n], y[n:2 * n], atol=speed_tol)  # every node's speed
    np.testing.assert_allclose(f[0] - f[:n], y[0] - y[:n], atol=twist_tol)  # every node's twist
    assert f[0] == pytest.approx(y[0], abs=0.05)  # the integrator (angle error), rad
    assert f[kernel.i_wob_applied(n)] == pytest.approx(y[kernel.i_wob_applied(n)], rel=1e-4)
    if not act.ideal:
        assert f[kernel.i_torque_applied(n)] == pytest.approx(y[kernel.i_torque_applied(n)], rel=1e-3)


@pytest.mark.parametrize("act,speed_tol,twist_tol", [(Actuators(), 1e-4, 1e-4), (RIG, 0.02, 0.01)],
                         ids=["ideal", "rig"])
def test_procedure_fast_kernel_matches_reference(act, speed_tol, twist_tol):
    """100 kN: spin-up and set-down through the kernel against scipy's literal integration of the same
    phases. The rig's drive samples its command once per 10 ms kernel step, the reference continuously:
    a few 1e-3 rad/s apart."""
    _compare_with_reference(100.0, act, speed_tol, twist_tol)


@pytest.mark.slow
def test_procedure_fast_kernel_matches_reference_rig_120kn_with_stick():
    """120 kN on the rig: the bit sticks during the set-down (the reference's stick band is stiff, ~30 s)."""
    _compare_with_reference(120.0, RIG, 0.02, 0.01)


# ------------------------------------------------------------------------------------------------
# the env


@pytest.mark.parametrize("env_id", IDS)
def test_first_step_starts_from_the_procedure_end_state(env_id):
    env = gym.make(env_id, startup="off_bottom", wob_kn=140.0, **NOMINAL[env_id])
    obs, info = env.reset(seed=3)
    u = env.unwrapped
    b = u._batch
    res = off_bottom_cached(DrillString(), u.scenario, tuple(b.law[0]), u.actuators, 40e3, u.config.dt)
    assert np.array_equal(b.state[0], res.state) and b.phase[0] == res.phase and b.t[0] == 0.0
    for k in STARTUP_INFO_NAMES:
        assert info[k] == res.info[k]
    assert info["t"] == 0.0 and info["initial_rpm"] == 0.0
    assert info["angle_error"] == res.info["startup_integrator_rad"]
    assert info["torque_table"] == pytest.approx(res.torque_table, abs=1e-9)
    assert info["wob"] == res.state[kernel.i_wob_applied(b.sp.n_dof)]
    assert info["startup_kp"] == SPEED_LOOP_KP and info["startup_ki"] == SPEED_LOOP_KI
    # the first step is the kernel advancing that state with the action held
    a = np.array([0.3, -0.2])
    ctrl = b.ctrl.copy()
    ctrl[0, kernel.C_TORQUE_CMD] = 0.5 * (a[0] + 1.0) * 40e3
    ctrl[0, kernel.C_WOB_CMD] = u.wob_ref * (1.0 + 0.2 * a[1])
    state, phase, t = res.state[None].copy(), np.array([res.phase], np.int8), np.zeros(1)
    kernel.advance(b.sp, state, phase, t, np.zeros(1, np.int8), ctrl, b.law.copy(), u.config.dt, u.config.n_sub)
    env.step(a)
    assert np.array_equal(b.state[0], state[0]) and b.t[0] == t[0]


def test_randomized_rig_reruns_the_procedure_per_episode():
    env = gym.make("DrillStringRig-v0", startup="off_bottom")
    seen = []
    for seed in (0, 1):
        _, info = env.reset(seed=seed)
        u = env.unwrapped
        res = off_bottom(DrillString(), u.scenario, tuple(u._batch.law[0]), u.actuators, 40e3, u.config.dt,
                         record=False)
        assert np.array_equal(u._batch.state[0], res.state)
        seen.append(info["startup_duration_s"])
    assert seen[0] != seen[1]


@pytest.mark.parametrize("env_id", IDS)
def test_off_bottom_mean_reward_is_minus_j(env_id):
    env = gym.make(env_id, startup="off_bottom", t_end=10.0, wob_kn=100.0, **NOMINAL[env_id])
    _, info = env.reset(seed=0)
    rows = {k: [info[k]] for k in ("t", "omega_bit", "omega_table", "torque_table", "wob", "stuck")}
    rewards = []
    for _ in range(1000):
        _, r, te, tr, info = env.step(np.array([-0.5, 0.0]))
        rewards.append(r)
        for k in rows:
            rows[k].append(info[k])
    assert tr and not te
    traj = {k: np.asarray(v, float) for k, v in rows.items()}
    m = compute(traj, env.unwrapped.omega_ref, env.unwrapped.wob_ref, dt_window=10.0)
    e0 = abs(traj["omega_bit"][0] - env.unwrapped.omega_ref) / env.unwrapped.omega_ref
    eN = abs(traj["omega_bit"][-1] - env.unwrapped.omega_ref) / env.unwrapped.omega_ref
    assert float(m["J"]) == pytest.approx(-np.mean(rewards) + (e0 - eN) / 2000, abs=1e-12)


@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_matches_single_env_off_bottom(env_id):
    kw = {"startup": "off_bottom", "t_end": 0.5}
    venv = gym.make_vec(env_id, num_envs=2, **kw)
    obs_v, info_v = venv.reset(seed=5)
    singles = [gym.make(env_id, **kw) for _ in range(2)]
    outs = [e.reset(seed=5 + i) for i, e in enumerate(singles)]
    for i, (obs, info) in enumerate(outs):
        assert np.array_equal(obs_v[i], obs)
        for k in STARTUP_INFO_NAMES + STATE_INFO:
            assert info_v[k][i] == info[k], k
    rng = np.random.default_rng(0)
    autoreset_info = []
    for _ in range(60):  # past the 50-tick horizon: autoreset re-runs the procedure
        a = rng.uniform(-1, 1, (2, 2))
        obs_v, r_v, te_v, tr_v, info_v = venv.step(a)
        if "startup_duration_s" in info_v:
            autoreset_info.append(info_v)
        for i, e in enumerate(singles):
            if e.unwrapped._batch.truncated[0]:
                obs, info = e.reset()
                r = 0.0
            else:
                obs, r, _, _, info = e.step(a[i])
            assert np.array_equal(obs_v[i], obs) and r_v[i] == r
    assert len(autoreset_info) == 1 and autoreset_info[0]["_startup_duration_s"].all()


def test_bad_startup_is_refused_with_the_allowed_values():
    with pytest.raises(ValueError, match="startup = 'offbottom' is not allowed; allowed: 'on_bottom', 'off_bottom'"):
        gym.make("DrillString-v0", startup="offbottom")
    with pytest.raises(ValueError, match="startup"):
        simulate(Scenario(t_end=0.1), Controller(), startup="bottom")


def test_on_bottom_reset_info_has_no_startup_keys():
    _, info = gym.make("DrillString-v0").reset(seed=0)
    assert not any(k.startswith("startup_") for k in info)


# ------------------------------------------------------------------------------------------------
# on_bottom is bitwise unchanged (digests computed on main 870f08d, before this option existed)

_ACTIONS = np.random.default_rng(1234).uniform(-1, 1, size=(300, 3, 2))
_MAIN_DIGESTS = {
    ("DrillString-v0", "single"): "bbdab98b1229f1a5",
    ("DrillString-v0", "vec"): "785b4d392588f258",
    ("DrillStringRig-v0", "single"): "d92da69f8328827f",
    ("DrillStringRig-v0", "vec"): "d982673378dc708c",
}


def _digest_single(env_id, **kw):
    h = hashlib.sha256()
    env = gym.make(env_id, t_end=3.0, **kw)
    obs, info = env.reset(seed=7)
    h.update(obs.tobytes())
    h.update(np.array([info[k] for k in STATE_INFO], dtype=float).tobytes())
    acts = np.random.default_rng(1234).uniform(-1, 1, size=(300, 1, 2))[:, 0]
    for a in acts:
        obs, r, te, tr, info = env.step(a)
        h.update(obs.tobytes())
        h.update(np.array([r, te, tr] + [info[k] for k in STATE_INFO], dtype=float).tobytes())
    return h.hexdigest()[:16]


def _digest_vec(env_id, **kw):
    h = hashlib.sha256()
    env = gym.make_vec(env_id, num_envs=3, t_end=1.0, **kw)
    obs, info = env.reset(seed=7)
    h.update(obs.tobytes())
    h.update(np.array([info[k] for k in STATE_INFO], dtype=float).tobytes())
    for a in _ACTIONS:
        obs, r, te, tr, info = env.step(a)
        h.update(obs.tobytes())
        h.update(r.tobytes())
        h.update(np.array([info[k] for k in STATE_INFO], dtype=float).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("kw", [{}, {"startup": "on_bottom"}], ids=["default", "explicit"])
def test_on_bottom_rollouts_bitwise_unchanged(env_id, kw):
    assert _digest_single(env_id, **kw) == _MAIN_DIGESTS[(env_id, "single")]
    assert _digest_vec(env_id, **kw) == _MAIN_DIGESTS[(env_id, "vec")]


def test_simulate_on_bottom_bitwise_unchanged():
    h = hashlib.sha256()
    for act in (None, RIG):
        tr = simulate([Scenario(wob_kn=w, t_end=5.0) for w in (100.0, 160.0)],
                      Controller(kp=675, ki=175, kw_kns=1.4), actuators=act)
        for k in sorted(tr.channels):
            h.update(tr.channels[k].tobytes())
    assert h.hexdigest()[:16] == "8fdd2a9ca21be3c8"


# ------------------------------------------------------------------------------------------------
# simulate() on the same procedure


def test_simulate_off_bottom_starts_where_the_env_starts():
    """simulate(startup="off_bottom") and the env share the procedure: same t = 0 state (ideal, eq. 6, the
    env's torque rating), and with the speed loop's own gains the PI run continues it without a jump."""
    sc = Scenario(wob_kn=120.0, t_end=2.0)
    co = Controller(kp=SPEED_LOOP_KP, ki=SPEED_LOOP_KI, torque_min=0.0, torque_max=40e3)
    tr = simulate(sc, co, law=BitRockLaw(source="eq6"), startup="off_bottom")
    _, info = gym.make("DrillString-v0", startup="off_bottom", t_end=2.0).reset(seed=0)
    for k in ("omega_bit", "omega_table", "wob", "angle_error", "twist", "torque_table"):
        assert tr[k][0, 0] == pytest.approx(info[k], rel=1e-12, abs=1e-9), k
    # no bump: the PI at t = 0 gives the torque the procedure ended with, and moves on smoothly
    assert abs(tr["torque_table"][0, 1] - tr["torque_table"][0, 0]) < 100.0


def test_simulate_off_bottom_reference_integrator_from_the_same_state():
    sc = Scenario(wob_kn=100.0, t_end=1.0)
    co = Controller(kp=675.0, ki=125.0)
    fast = simulate(sc, co, startup="off_bottom")
    ref = simulate(sc, co, startup="off_bottom", integrator="reference", rtol=1e-7)
    assert fast["omega_bit"][0, 0] == ref["omega_bit"][0, 0]
    assert np.max(np.abs(fast["omega_bit"] - ref["omega_bit"])) < 1e-3
    assert math.isfinite(float(fast.metrics()["J"][0]))


def test_deterministic_procedure_is_cached_across_resets():
    from drill_env.startup import _off_bottom_cached

    env = gym.make("DrillString-v0", startup="off_bottom", wob_kn=110.0)
    before = _off_bottom_cached.cache_info()
    env.reset(seed=0)
    env.reset(seed=1)
    after = _off_bottom_cached.cache_info()
    assert after.misses == before.misses and after.hits == before.hits + 2


def test_tuning_scores_gains_on_the_off_bottom_start():
    """baselines.tuning's branch and bound off bottom = simulate_metrics off bottom (same start states)."""
    from baselines.tuning import EQ6, branch_and_bound

    sc = Scenario(wob_kn=120.0, t_end=20.0)
    pts = np.array([[675.0, 175.0, 0.0], [500.0, 100.0, 0.0], [300.0, 300.0, 0.0]])
    J, _ = branch_and_bound(sc, pts, EQ6, startup="off_bottom")
    ctrls = [Controller(kp=a, ki=b, kw_kns=c, torque_min=0.0, torque_max=40e3) for a, b, c in pts]
    m = simulate_metrics(sc, ctrls, law=EQ6, startup="off_bottom")
    np.testing.assert_allclose(J, m["J"], rtol=1e-12)
    on, _ = branch_and_bound(sc, pts, EQ6)
    assert not np.allclose(on, J)
