"""Top-drive and hook-load dynamics in the kernel, against closed forms, the slew limit and the energy balance."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drill_env import kernel
from drill_env.fe import assemble
from drill_env.params import Actuators, Controller, DrillString, Scenario
from drill_env.simulate import ctrl_row, initial_state, simulate

MODEL = assemble(DrillString())
SP = kernel.StringPack(MODEL)
N = MODEL.n_dof
FREE = np.zeros((1, kernel.N_LAW))  # eq. (6) law; with WOB 0 the bit is free
FREE[0, kernel.L_USE_FIT:kernel.L_SCALE_BETA + 1] = 1.0


def _row(torque_cmd, wob_cmd, act: Actuators, kp=0.0, ki=0.0):
    sc = Scenario(wob_kn=120.0)
    row = ctrl_row(sc, Controller(kp=kp, ki=ki, torque_cmd=torque_cmd, torque_min=0.0, torque_max=60e3), act)
    row[kernel.C_WOB_CMD] = wob_cmd
    return row[None, :]


def _step_response(act: Actuators, torque_cmd: float, t_end: float, dt: float = 0.01):
    """Applied torque and total angular momentum 1^T M v every kernel step, WOB 0 (no friction)."""
    state, phase, t = initial_state(N, 70.0, wob_ref=0.0)
    status = np.zeros(1, dtype=np.int8)
    ctrl = _row(torque_cmd, 0.0, act)
    m_dense = MODEL.mass.dense()
    ones = np.ones(N)
    l0 = ones @ m_dense @ state[0, N:2 * N]
    times, torque, momentum = [], [], []
    for k in range(round(t_end / dt)):
        kernel.advance(SP, state, phase, t, status, ctrl, FREE, dt, 1)
        times.append((k + 1) * dt)
        torque.append(state[0, kernel.i_torque_applied(N)])
        momentum.append(ones @ m_dense @ state[0, N:2 * N] - l0)
    assert status[0] == 0
    return np.array(times), np.array(torque), np.array(momentum)


@pytest.mark.parametrize("tau", [0.05, 0.1, 1.0])
def test_a_held_torque_step_through_the_lag_is_the_exponential(tau):
    c = 10e3
    t, tq, mom = _step_response(Actuators(torque_lag_s=tau), c, 3.0)
    exact = c * (1.0 - np.exp(-t / tau))
    assert np.max(np.abs(tq - exact) / c) < 1e-6
    # the mechanics feel the lagged torque: with no friction, d(1^T M v)/dt = T_a (K and D annihilate 1)
    impulse = c * (t - tau * (1.0 - np.exp(-t / tau)))
    assert np.max(np.abs(mom - impulse)) < 1e-6 * impulse[-1]


def test_slew_then_lag_has_the_closed_form():
    """|c - T| > S tau: a ramp at the slew limit S until |c - T| = S tau, then the exponential."""
    c, tau, slew = 20e3, 0.1, 50e3  # ramp until c - T = 5 kN m, at t_s = 15e3 / 50e3 = 0.3 s
    t, tq, _ = _step_response(Actuators(torque_lag_s=tau, torque_slew_knm_s=slew * 1e-3), c, 2.0)
    ts = (c - slew * tau) / slew
    exact = np.where(t <= ts, slew * t, c - slew * tau * np.exp(-(t - ts) / tau))
    assert np.max(np.abs(tq - exact)) < 1e-6 * c
    assert np.max(np.diff(np.concatenate([[0.0], tq]))) <= slew * 0.01 * (1 + 1e-12)


def test_pure_rate_limit_ramps_then_holds():
    c, slew = 8e3, 4e3  # 4 kN m/s: reaches 8 kN m at 2 s
    t, tq, _ = _step_response(Actuators(torque_slew_knm_s=slew * 1e-3), c, 3.0)
    assert np.max(np.abs(tq - np.minimum(slew * t, c))) < 1e-6 * c


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(-1.0, 1.0)), min_size=5, max_size=40),
    st.sampled_from([0.0, 0.05, 0.5]),
    st.sampled_from([0.0, 0.8]),
)
def test_slew_limits_are_never_exceeded(actions, torque_tau, wob_tau):
    """Random held commands, one per 0.1 s tick, across stick and slip: per kernel step the applied torque
    and WOB never move by more than slew x dt."""
    s_tq, s_wob = 20e3, 10e3
    act = Actuators(torque_lag_s=torque_tau, torque_slew_knm_s=s_tq * 1e-3, wob_lag_s=wob_tau,
                    wob_slew_kn_s=s_wob * 1e-3)
    state, phase, t = initial_state(N, 70.0, wob_ref=120e3)
    status = np.zeros(1, dtype=np.int8)
    law = FREE.copy()
    prev = state[0, [kernel.i_torque_applied(N), kernel.i_wob_applied(N)]].copy()
    for a_tq, a_wob in actions:
        ctrl = _row(40e3 * a_tq, 120e3 * (1.0 + 0.2 * a_wob), act)
        for _ in range(10):
            kernel.advance(SP, state, phase, t, status, ctrl, law, 0.01, 1)
            now = state[0, [kernel.i_torque_applied(N), kernel.i_wob_applied(N)]]
            assert abs(now[0] - prev[0]) <= s_tq * 0.01 * (1 + 1e-9)
            assert abs(now[1] - prev[1]) <= s_wob * 0.01 * (1 + 1e-9)
            prev = now.copy()
    assert status[0] == 0


def test_energy_balance_closes_with_the_lags_on():
    act = Actuators(torque_lag_s=0.08, torque_slew_knm_s=40.0, wob_lag_s=1.0, wob_slew_kn_s=10.0)
    sc, co = Scenario(wob_kn=120, rpm=100, t_end=30.0), Controller(kp=200, ki=100, kw_kns=1.0)
    tr = simulate(sc, co, actuators=act)
    assert tr.metrics(dt_window=30.0)["stick_fraction"][0] > 0.05  # stick-slip with the lags on
    e_start = MODEL.kinetic_energy(np.full(N, sc.omega_ref * sc.initial_rpm / sc.rpm))
    e = {k: v[0] for k, v in tr.energy.items()}
    stored = e["E_kin"] + e["E_strain"] - e_start
    assert abs(e["W_in"] - e["W_damp"] - e["W_fric"] - stored) <= 1e-3 * e["W_in"]


def test_lags_change_the_physics_and_ideal_actuators_do_not():
    sc, co = Scenario(wob_kn=140, t_end=20.0), Controller(kp=650, ki=162.5)
    ideal = simulate(sc, co)
    explicit = simulate(sc, co, actuators=Actuators(torque_lag_s=0.0, wob_lag_s=0.0))
    lagged = simulate(sc, co, actuators=Actuators(torque_lag_s=0.3))
    assert np.array_equal(ideal["omega_bit"], explicit["omega_bit"])
    assert np.max(np.abs(lagged["omega_bit"] - ideal["omega_bit"])) > 0.5


def test_wob_ceiling_caps_dynamic_wob():
    sc, co = Scenario(wob_kn=120, t_end=20.0), Controller(kp=200, ki=100, kw_kns=50.0)
    free = simulate(sc, co)["wob"]
    capped = simulate(sc, co, actuators=Actuators(wob_max_kn=150.0))["wob"]
    assert free.max() > 200e3 and capped.max() == pytest.approx(150e3)


@pytest.mark.parametrize("bad", [dict(torque_lag_s=-0.1), dict(wob_lag_s=math.nan), dict(wob_slew_kn_s=0.0),
                                 dict(torque_slew_knm_s=-1.0), dict(wob_max_kn=math.nan)])
def test_bad_actuator_settings_name_the_field(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        Actuators(**bad)
