"""The drive's anti-reverse (kernel, literal reference, DrillStringRig-v1) and the safe-RL cost in info.

Closed forms: a string twisted linearly between a held table and a held bit is static, so the holding
torque is the string torque T_s = k_el Delta exactly, and the table lets go when the PI's integral term
reaches it, t = T_s / (K_i w_ref). After that (or when the string overpowers the drive at its rating) the
motion is linear -- M x'' + D x' + K x = e_0 f(t) on the free nodes, the bit held -- and is solved exactly
here by the matrix exponential, independently of both integrators.
"""

import gymnasium as gym
import numpy as np
import pytest
from scipy.linalg import expm

import drill_env  # noqa: F401
from drill_env import _envstep as envstep
from drill_env import kernel
from drill_env.batch import string_pack
from drill_env.fe import assemble
from drill_env.params import Actuators, BitRockLaw, Controller, DrillString, Scenario
from drill_env.reference import FrictionSpec, HeldInputs, ReferenceModel, integrate
from drill_env.simulate import ctrl_row, law_row, simulate

MODEL = assemble(DrillString())
SP = string_pack()
N = SP.n_dof
W_REF = 10.0  # rad/s
T_S = 5123.0  # N m: the static string torque of the twisted start
WOB = 200e3  # N: a2 WOB = 19 kN m, the bit stays held


def _twisted_start():
    """Table and bit at rest, the string twisted linearly (table ahead by T_S / k_el per element), bit stuck."""
    y = np.zeros((1, kernel.n_state(N)))
    y[0, :N] = -np.arange(N) * T_S / SP.k_el[0]
    y[0, kernel.i_wob_applied(N)] = WOB
    return y, np.zeros(1, dtype=np.int8), np.zeros(1), np.zeros(1, dtype=np.int8)


def _rows(kp, ki, torque_max, torque_cmd=0.0, anti_reverse=True):
    sc = Scenario(wob_kn=WOB * 1e-3, rpm=W_REF * 30.0 / np.pi)
    co = Controller(kp=kp, ki=ki, torque_cmd=torque_cmd, torque_min=0.0, torque_max=torque_max)
    return (ctrl_row(sc, co, Actuators(anti_reverse=anti_reverse))[None, :],
            law_row(BitRockLaw(source="eq6"), WOB * 1e-3, False)[None, :])


def _exact_table_speed(tau, ki, force_const, force_slope):
    """w_t(tau) of M x'' + D x' + (K + ki e0 e0^T) x = e0 (force_const + force_slope tau) on nodes 0..n-1 (the
    bit held), from rest at x = 0: the augmented linear system's matrix exponential."""
    m = N - 1
    M, K = MODEL.mass.dense()[:m, :m], MODEL.stiffness.dense()[:m, :m].copy()
    D = MODEL.damping_alpha * K
    K[0, 0] += ki
    Mi = np.linalg.inv(M)
    A = np.zeros((2 * m + 2, 2 * m + 2))  # state (x, x', tau, 1)
    A[:m, m:2 * m] = np.eye(m)
    A[m:2 * m, :m] = -Mi @ K
    A[m:2 * m, m:2 * m] = -Mi @ D
    A[m:2 * m, 2 * m] = Mi[:, 0] * force_slope
    A[m:2 * m, 2 * m + 1] = Mi[:, 0] * force_const
    A[2 * m, 2 * m + 1] = 1.0
    z0 = np.zeros(2 * m + 2)
    z0[-1] = 1.0
    tau = np.atleast_1d(tau)
    step = np.diff(tau)
    if tau.size > 2 and np.allclose(step, step[0], rtol=1e-9):  # a uniform grid: one exponential, powers of it
        z, phi, out = expm(A * tau[0]) @ z0, expm(A * step[0]), np.empty(tau.size)
        for k in range(tau.size):
            out[k] = z[m]
            z = phi @ z
        return out
    return np.array([(expm(A * s) @ z0)[m] for s in tau])


def test_held_table_under_a_static_string_torque_releases_at_the_closed_form_time():
    ki, dt = 100.0, 1e-3
    t_rel = T_S / (ki * W_REF)  # the PI's integral term K_i w_ref t reaches the holding torque: 5.123 s
    y, phase, t, status = _twisted_start()
    ctrl, law = _rows(0.0, ki, 40e3)
    n_hold = int(t_rel / dt)  # 5123 steps: the last one ends at t_rel (up to rounding)
    rec = np.zeros((1, n_hold - 1, kernel.N_OUT))
    kernel.advance(SP, y, phase, t, status, ctrl, law, dt, n_hold - 1, rec, 1)
    o = rec[0]
    assert np.all(o[:, kernel.O_OMEGA_TABLE] == 0.0) and y[0, 0] == 0.0  # held at rest, exactly
    assert y[0, kernel.i_table_mode(N)] == kernel.TABLE_HELD and phase[0] == 0
    np.testing.assert_allclose(o[:, kernel.O_TORQUE_TABLE], T_S, rtol=1e-9)  # the drive holds T_s
    # past the release: the free table under the PI, exact linear response from rest at t_rel
    n_more = 80
    rec2 = np.zeros((1, n_more, kernel.N_OUT))
    kernel.advance(SP, y, phase, t, status, ctrl, law, dt, n_more, rec2, 1)
    assert y[0, kernel.i_table_mode(N)] == kernel.TABLE_FREE and phase[0] == 0
    tt = rec2[0, :, kernel.O_TIME]
    w = rec2[0, :, kernel.O_OMEGA_TABLE]
    exact = _exact_table_speed(np.clip(tt - t_rel, 0.0, None), ki, 0.0, ki * W_REF)
    moving = tt > t_rel + 1e-6
    assert moving.sum() >= n_more - 1 and np.all(w[moving] > 0.0)
    np.testing.assert_allclose(w[moving][10:], exact[moving][10:], rtol=2e-6)  # w ~ tau^2: timing to ~1e-7 s
    # the same from the literal reference (constraint + scipy events)
    ref = ReferenceModel(MODEL, 1e-4, FrictionSpec(0.0, 0.0, 0.0, True))
    inp = HeldInputs(torque_cmd=0.0, kp=0.0, ki=ki, omega_ref=W_REF, wob_cmd=WOB, kw=0.0, torque_min=0.0,
                     torque_max=40e3, anti_reverse=True)
    y0, *_ = _twisted_start()
    y0[0, kernel.i_table_mode(N)] = kernel.TABLE_HELD  # held since t = 0 (the static string does not move)
    sol = integrate(ref, y0[0], 5.0, tt[-1], inp, t_eval=tt, rtol=1e-10, atol=1e-12)
    assert np.all(np.abs(sol.y[N, ~moving]) < 1e-12)  # held (the last sample may be a few ns past t_rel)
    np.testing.assert_allclose(sol.y[N, moving][10:], exact[moving][10:], rtol=1e-5)


def test_string_overpowering_the_drive_turns_the_table_back_at_the_rating_then_it_is_held():
    t_max, dt = 3000.0, 1e-3  # below the string's 5123 N m: the drive cannot hold
    y, phase, t, status = _twisted_start()
    ctrl, law = _rows(0.0, 0.0, t_max)
    n_steps = 5000
    rec = np.zeros((1, n_steps, kernel.N_OUT))
    kernel.advance(SP, y, phase, t, status, ctrl, law, dt, n_steps, rec, 1)
    o = rec[0]
    tt, w = o[:, kernel.O_TIME], o[:, kernel.O_OMEGA_TABLE]
    back = w < 0.0
    exact = _exact_table_speed(tt[back], 0.0, t_max - T_S, 0.0)  # the drive at its rating against T_s
    np.testing.assert_allclose(w[back], exact, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(o[back, kernel.O_TORQUE_TABLE], t_max, rtol=0)
    # it swings back (lowest mode with the bit held, ~7.9 s period) and comes to rest where the string
    # torque, 2 t_max - T_s = 877 N m, is within the rating: the drive holds it from then on
    t_stop = tt[back].max()
    later = tt > t_stop + dt
    s = np.linspace(t_stop - 0.01, t_stop + 0.01, 2001)
    ws = _exact_table_speed(s, 0.0, t_max - T_S, 0.0)
    t_zero = s[np.argmax(ws >= 0.0)]  # the exact solution's first zero of w_t
    assert abs(t_zero - t_stop) <= dt + 1e-5
    assert later.any() and np.all(w[later] == 0.0)
    assert y[0, kernel.i_table_mode(N)] == kernel.TABLE_HELD
    assert 0.0 < o[later, kernel.O_TORQUE_TABLE][0] < t_max


def test_anti_reverse_off_is_the_default_and_changes_nothing():
    sc, co = Scenario(wob_kn=140.0, t_end=20.0), Controller(kp=200.0, ki=100.0, torque_min=0.0, torque_max=40e3)
    a = simulate(sc, co)
    b = simulate(sc, co, actuators=Actuators(anti_reverse=False))
    for k in a.channels:
        assert np.array_equal(a.channels[k], b.channels[k])
    assert gym.make("DrillString-v0").unwrapped.config.anti_reverse is False
    assert gym.make("DrillStringRig-v0").unwrapped.config.anti_reverse is False
    with pytest.raises(ValueError, match="anti_reverse"):
        gym.make("DrillString-v0", anti_reverse="yes")


def _reversing_inputs(rng, k):
    """Held inputs (0.1-s ticks) that let the string unwind the table: 3 s of almost no torque (the table
    would turn backwards), then 3 s of 10-14 kN m."""
    high = (k // 30) % 2 == 1
    return HeldInputs(torque_cmd=float(rng.uniform(10e3, 14e3) if high else rng.uniform(0.0, 500.0)), kp=0.0,
                      ki=0.0, omega_ref=W_REF, wob_cmd=float(rng.uniform(110e3, 130e3)), kw=0.0, torque_min=0.0,
                      torque_max=40e3, anti_reverse=True)


def _ctrl(inp):
    c = ctrl_row(Scenario(), Controller(), Actuators(anti_reverse=True))[None, :]
    c[0, kernel.C_TORQUE_CMD], c[0, kernel.C_KP], c[0, kernel.C_KI] = inp.torque_cmd, inp.kp, inp.ki
    c[0, kernel.C_OMEGA_REF], c[0, kernel.C_WOB_CMD], c[0, kernel.C_KW] = inp.omega_ref, inp.wob_cmd, inp.kw
    c[0, kernel.C_TORQUE_MIN], c[0, kernel.C_TORQUE_MAX] = inp.torque_min, inp.torque_max
    return c


def test_fast_matches_reference_tick_by_tick_with_the_table_held_and_released():
    """Each 0.1-s tick starts the reference from the kernel's state (mode included); end states agree."""
    rng = np.random.default_rng(11)
    y = np.zeros((1, kernel.n_state(N)))
    y[0, N:2 * N] = 70.0 * np.pi / 30.0
    y[0, kernel.i_wob_applied(N)] = 120e3
    phase, t, status = np.ones(1, dtype=np.int8), np.zeros(1), np.zeros(1, dtype=np.int8)
    law = law_row(BitRockLaw(source="eq6"), 120.0, True)[None, :]
    ref = ReferenceModel(MODEL, 1e-4, FrictionSpec(0.0, 0.0, 0.0, True))
    tick, modes = 0.1, []
    for k in range(80):
        inp = _reversing_inputs(rng, k)
        y_start = y[0].copy()
        kernel.advance(SP, y, phase, t, status, _ctrl(inp), law, 0.01, 10)
        modes.append(y[0, kernel.i_table_mode(N)])
        if k < 15:
            continue
        sol = integrate(ref, y_start, k * tick, (k + 1) * tick, inp, rtol=1e-5, atol=1e-6)
        yr = sol.y[:, -1]
        assert y[0, N] >= 0.0
        assert abs(y[0, N] - yr[N]) < 0.01, f"table speed, tick {k}"
        assert abs(y[0, 2 * N - 1] - yr[2 * N - 1]) < 0.02, f"bit speed, tick {k}"
        assert np.allclose(y[0, :N], yr[:N], atol=2e-3), f"angles, tick {k}"
        assert y[0, kernel.i_table_mode(N)] == yr[kernel.i_table_mode(N)] or abs(y[0, N]) < 1e-3, f"mode, tick {k}"
    modes = np.array(modes)
    assert (modes == kernel.TABLE_HELD).sum() >= 10 and np.count_nonzero(np.diff(modes)) >= 2, modes


def test_energy_balance_with_the_table_held():
    """W_in - W_damp - W_fric = change of kinetic + strain energy, with holds and releases (the holding
    torque does no work: it acts on a table at rest)."""
    rng = np.random.default_rng(11)
    y = np.zeros((1, kernel.n_state(N)))
    y[0, N:2 * N] = 70.0 * np.pi / 30.0
    y[0, kernel.i_wob_applied(N)] = 120e3
    e0 = MODEL.kinetic_energy(y[0, N:2 * N])
    phase, t, status = np.ones(1, dtype=np.int8), np.zeros(1), np.zeros(1, dtype=np.int8)
    law = law_row(BitRockLaw(source="eq6"), 120.0, True)[None, :]
    held = 0
    for k in range(200):
        kernel.advance(SP, y, phase, t, status, _ctrl(_reversing_inputs(rng, k)), law, 0.01, 10)
        held += y[0, kernel.i_table_mode(N)] == kernel.TABLE_HELD
    assert held >= 10 and status[0] == 0
    u, v = y[0, :N], y[0, N:2 * N]
    w_in, w_damp, w_fric = y[0, 2 * N:2 * N + 3]
    stored = MODEL.kinetic_energy(v) + 0.5 * u @ MODEL.stiffness.dense() @ u - e0
    assert abs((w_in - w_damp - w_fric) - stored) <= 1e-6 * w_in, (w_in - w_damp - w_fric, stored)


# --------------------------------------------------------------------------------------------------
# the env: DrillStringRig-v1 and the cost


def _run(env_id, seed, n_steps, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    infos = []
    for k in range(n_steps):  # bang-bang torque in 3-s blocks, with 3-s blocks of none: the string unwinds
        a = rng.choice([-1.0, 1.0], 2) if (k // 300) % 2 else np.array([-1.0, 0.0])
        infos.append(env.step(a)[4])
    return infos


def test_rig_v1_never_turns_the_table_backwards_where_rig_v0_does():
    v0 = _run("DrillStringRig-v0", 3, 2400)
    v1 = _run("DrillStringRig-v1", 3, 2400)
    assert min(i["omega_table"] for i in v0) < -0.5 and sum(i["cost_reverse"] for i in v0) > 10
    assert min(i["omega_table"] for i in v1) == 0.0 and sum(i["cost_reverse"] for i in v1) == 0.0
    spec = gym.spec("DrillStringRig-v1")
    assert spec.kwargs["anti_reverse"] is True
    assert {k: v for k, v in spec.kwargs.items() if k != "anti_reverse"} == gym.spec("DrillStringRig-v0").kwargs


def test_cost_is_the_fraction_of_kernel_steps_in_violation():
    """cost_reverse / cost_overspeed: the fraction of the tick's kernel steps that end with w_t < 0 / w_b >
    3 w_ref; cost their sum. With a 50-ms tick (5 kernel steps) counted from the states themselves."""
    infos = _run("DrillString-v0", 4, 3000)
    for i in infos:
        assert i["cost_reverse"] == float(i["omega_table"] < 0.0)
        assert i["cost_overspeed"] == float(i["omega_bit"] > 3.0 * 100.0 * np.pi / 30.0)
        assert i["cost"] == i["cost_reverse"] + i["cost_overspeed"]
    assert any(i["cost_reverse"] for i in infos)
    env = gym.make("DrillString-v0", control_dt=0.05, t_end=60.0).unwrapped
    env.reset(seed=1)
    b = env._batch
    fracs = []
    for k in range(600):
        a = np.array([-1.0, 0.0]) if (k // 60) % 2 == 0 else np.array([0.5, 1.0])
        before = [x.copy() for x in b._args]
        info = env.step(a)[4]
        after = [x.copy() for x in b._args]
        for x, x0 in zip(b._args, before, strict=True):  # replay the tick as 5 ticks of one kernel step
            x[...] = x0
        b.action[0] = a
        b.settings[envstep.SET_N_SUB] = 1
        n_back = 0
        for _ in range(5):
            envstep.tick_serial(*b._args)
            n_back += b.state[0, N] < 0.0
        for x, x1 in zip(b._args, after, strict=True):
            x[...] = x1
        fracs.append((info["cost_reverse"], n_back / 5))
    got, want = np.array(fracs).T
    np.testing.assert_array_equal(got, want)
    assert np.any((got > 0.0) & (got < 1.0))  # partial ticks occur


def test_reset_info_cost_is_zero_and_vector_env_reports_cost():
    env = gym.make("DrillStringRig-v1")
    _, info = env.reset(seed=0)
    assert info["cost"] == info["cost_reverse"] == info["cost_overspeed"] == 0.0
    vec = gym.make_vec("DrillString-v0", num_envs=3)
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    for k in range(400):
        _, _, _, _, infos = vec.step(np.tile([-1.0, 0.0], (3, 1)) if k > 200 else rng.uniform(-1, 1, (3, 2)))
    for key in ("cost", "cost_reverse", "cost_overspeed"):
        assert infos[key].shape == (3,) and infos["_" + key].all()
    np.testing.assert_array_equal(infos["cost_reverse"], (infos["omega_table"] < 0.0).astype(float))


def test_rig_v1_observation_and_reward_are_the_plain_numpy_ones_while_the_table_is_held():
    """Observation 4 is the drive's torque, holding torque included, as info reports it (env_reference)."""
    from drill_env.env_reference import observe_reference, reward_reference

    env = gym.make("DrillStringRig-v1", obs_mode="full", randomize=None)
    u = env.unwrapped
    obs, info = env.reset(seed=3)
    rec_obs, rec_info, rew, states = [obs], [info], [], [u._batch.state[0].copy()]
    for k in range(1500):
        a = np.array([-1.0, 0.0]) if (k // 300) % 2 == 0 else np.array([0.0, 0.5])
        obs, r, _, _, info = env.step(a)
        rec_obs.append(obs)
        rec_info.append(info)
        rew.append(r)
        states.append(u._batch.state[0].copy())
    states = np.array(states)
    held = states[:, kernel.i_table_mode(N)] == kernel.TABLE_HELD
    assert held.sum() > 50
    assert np.all(np.array([i["torque_table"] for i in rec_info])[held] > 0.0)  # the drive holds with torque
    want = observe_reference(rec_info, u.omega_ref, u.wob_ref, u.config, u._batch.episodes[0].noise_key, states)
    np.testing.assert_allclose(np.array(rec_obs), want, rtol=2e-7, atol=1e-7)
    np.testing.assert_allclose(rew, reward_reference(rec_info, u.omega_ref, u.wob_ref, u.config)[:, 0], rtol=1e-14,
                               atol=1e-15)


def test_held_table_gives_way_when_the_holding_torque_reaches_the_rating():
    """A held table, no WOB (a free bit turning backwards winds the string up): the holding torque grows
    and the table gives way when it reaches the rating. T_hold(t) = M_01 a_1 + D_01 v_1 + K_01 u_1 of the
    exact solution with node 0 fixed."""
    t_max, dt, w_bit = 5600.0, 1e-3, -3.0
    y, phase, t, status = _twisted_start()
    y[0, kernel.i_wob_applied(N)] = 0.0
    y[0, N:2 * N] = np.linspace(0.0, w_bit, N)
    y[0, kernel.i_table_mode(N)] = kernel.TABLE_HELD
    phase[0] = -1
    sc = Scenario(wob_kn=100.0, rpm=W_REF * 30.0 / np.pi)
    co = Controller(kp=0.0, ki=0.0, torque_min=0.0, torque_max=t_max)
    ctrl = ctrl_row(sc, co, Actuators(anti_reverse=True))[None, :]
    ctrl[0, kernel.C_WOB_CMD] = 0.0
    law = law_row(BitRockLaw(source="eq6"), 100.0, False)[None, :]
    n_steps = 3000
    rec = np.zeros((1, n_steps, kernel.N_OUT))
    kernel.advance(SP, y, phase, t, status, ctrl, law, dt, n_steps, rec, 1)
    tt, w = rec[0, :, kernel.O_TIME], rec[0, :, kernel.O_OMEGA_TABLE]
    # exact: nodes 1..n from the start, node 0 held
    M, K = MODEL.mass.dense(), MODEL.stiffness.dense()
    D = MODEL.damping_alpha * K
    Mr, Kr, Dr = M[1:, 1:], K[1:, 1:], D[1:, 1:]
    Mi = np.linalg.inv(Mr)
    m = N - 1
    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m)
    A[m:, :m] = -Mi @ Kr
    A[m:, m:] = -Mi @ Dr
    z = np.concatenate([-np.arange(1, N) * T_S / SP.k_el[0], np.linspace(0.0, w_bit, N)[1:]])
    phi = expm(A * 1e-4)
    t_hold, s = [], np.arange(0.0, 3.0, 1e-4)
    for _ in s:
        a = A[m:] @ z
        t_hold.append(M[0, 1] * a[0] + D[0, 1] * z[m] + K[0, 1] * z[0])
        z = phi @ z
    t_hold = np.array(t_hold)
    assert t_hold[0] < t_max < t_hold.max()  # starts near T_s (plus damping and inertia), rises past the rating
    k = np.argmax(t_hold > t_max)
    t_give = s[k - 1] + (t_max - t_hold[k - 1]) / (t_hold[k] - t_hold[k - 1]) * 1e-4
    held = tt < t_give - dt
    assert np.all(w[held] == 0.0)
    np.testing.assert_allclose(rec[0, held, kernel.O_TORQUE_TABLE], np.interp(tt[held], s, t_hold), rtol=1e-5)
    back = tt > t_give + dt
    assert w[back][0] < 0.0 and rec[0, back, kernel.O_TORQUE_TABLE][0] == t_max  # given way, at the rating


@pytest.mark.slow
def test_simulate_fast_and_reference_agree_with_the_anti_reverse_on():
    """A weak PI at 160 kN (the table turns back to -6 rpm without the anti-reverse): J, the held samples and
    the energy balance of both integrators (~20 s for the reference)."""
    sc, co = Scenario(wob_kn=160, t_end=30.0), Controller(kp=200, ki=100, torque_min=0.0, torque_max=40e3)
    off = simulate(sc, co)
    assert off["omega_table"].min() < -0.5
    act = Actuators(anti_reverse=True)
    fast, ref = simulate(sc, co, actuators=act), simulate(sc, co, actuators=act, integrator="reference")
    e_start = MODEL.kinetic_energy(np.full(N, sc.omega_ref * sc.initial_rpm / sc.rpm))
    for tr in (fast, ref):
        assert tr["omega_table"].min() >= -1e-9 and (tr["omega_table"][0] == 0.0).sum() >= 20
        e = {k: v[0] for k, v in tr.energy.items()}
        stored = e["E_kin"] + e["E_strain"] - e_start
        assert abs(e["W_in"] - e["W_damp"] - e["W_fric"] - stored) <= 2e-3 * e["W_in"]
    assert abs(fast.metrics()["J"][0] - ref.metrics()["J"][0]) <= 0.003
    held_f, held_r = fast["omega_table"][0] == 0.0, ref["omega_table"][0] == 0.0
    assert np.mean(held_f != held_r) < 0.02
