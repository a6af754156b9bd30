"""The compiled control tick of ``DrillString-v0``, shared by the single env and the vector env.

One call advances every active system of a batch by one control tick: map the action to the held table
torque and WOB command, switch the friction law to eq. (6) if the WOB leaves WOB_ref (``friction_source =
"auto"``), integrate with the physics kernel (:func:`drill_env.kernel._advance_one`, the one integrator --
no equations of motion here), then write the observation, the reward and the info channels. The single env
calls it with a batch of one, the vector env with all N systems (serial or ``prange`` over chunks), so the
two give bitwise-identical numbers.

Array layouts (B systems, ns = 2 n_dof + 3 state entries):

* ``act`` (B, 2) float64 raw actions (clipped here to [-1, 1]); ``active`` (B,) bool (False: leave alone);
* ``state``, ``phase``, ``t``, ``status``, ``ctrl``, ``law``: as in :mod:`drill_env.kernel`;
* ``par`` (B, N_PAR) float64: per-system episode parameters, columns ``P_*``;
* ``steps`` (B,) int64 ticks since reset;
* ``geo`` (N_GEO,) float64: control tick, horizon, obs mode, ticks in the horizon, truncation tick -- ``G_*``;
* ``obs`` (B, n_obs) float32, ``rew`` (B,) float64, ``info`` (B, N_INFO) float64 (``INFO_NAMES``),
  ``term``, ``trunc`` (B,) bool: outputs;
* ``obs_lo``, ``obs_hi`` (n_obs,) float64: the observation-space bounds (the observation is clipped to them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernel import (
    C_TORQUE_CMD,
    C_WOB_CMD,
    L_USE_FIT,
    N_OUT,
    O_ANGLE_ERROR,
    O_OMEGA_BIT,
    O_OMEGA_TABLE,
    O_STUCK,
    O_TORQUE_TABLE,
    O_WOB,
    OUTPUT_NAMES,
    STATUS_NONFINITE,
    STATUS_OK,
    _advance_one,
    _outputs,
)
from .params import RAD_S_TO_RPM

# per-system episode parameters
(
    P_OMEGA_REF,  # rad/s
    P_WOB_REF,  # N
    P_TORQUE_MAX,  # N m
    P_WOB_FRAC,  # WOB offset range, fraction of WOB_ref
    P_TORQUE_PEN,
    P_WOB_PEN,
    P_AUTO_FIT,  # 1: Table 2 constants now, switch to eq. (6) when the WOB command leaves WOB_ref
    P_PREV_OMEGA_T,  # table speed at the start of the tick, rad/s (for the acceleration channel)
) = range(8)
N_PAR = 8

# global scalars
G_CONTROL_DT, G_T_END, G_FULL, G_N_TICKS, G_N_TRUNC = range(5)
N_GEO = 5

# info columns: the kernel outputs, then these
I_BIT_RPM, I_TABLE_RPM, I_R_DEV, I_R_TORQUE, I_R_WOB = range(N_OUT, N_OUT + 5)
INFO_NAMES = OUTPUT_NAMES + ("bit_rpm", "table_rpm", "reward_deviation", "reward_torque", "reward_wob")
N_INFO = len(INFO_NAMES)

# observation scales (documented in DrillStringEnv's docstring)
OMEGA_SCALE = 100.0 / RAD_S_TO_RPM  #: 100 rpm in rad/s
WOB_SCALE = 100e3  #: 100 kN in N
ANGLE_SCALE = 100.0  #: rad
TWIST_SCALE = 10.0  #: rad
OBS_LIMIT = 50.0  #: bound of the unbounded (scaled) channels

SURFACE_NAMES = (
    "table_speed",  # w_t / 100 rpm
    "table_speed_error",  # (w_t - w_ref) / w_ref
    "table_accel",  # (dw_t / dt over the last tick) / w_ref, 1/s
    "angle_error",  # (w_ref t - theta_t) / 100 rad
    "table_torque",  # T_t / T_max
    "wob_error",  # (WOB - WOB_ref) / WOB_ref
    "omega_ref",  # w_ref / 100 rpm
    "wob_ref",  # WOB_ref / 100 kN
    "time",  # t / t_end
)
N_SURFACE = len(SURFACE_NAMES)


def full_names(n_elements: int) -> tuple[str, ...]:
    """Names of the ``obs_mode="full"`` observation: the surface ones, then the downhole state."""
    return (
        SURFACE_NAMES
        + ("bit_speed_error", "stuck")  # (w_b - w_ref) / w_ref, 1 when the bit is held
        + tuple(f"twist_{i}" for i in range(1, n_elements + 1))  # (u_0 - u_i) / 10 rad
        + tuple(f"node_speed_error_{i}" for i in range(1, n_elements))  # (w_i - w_ref) / w_ref
    )


def obs_bounds(n_elements: int, full: bool) -> tuple[np.ndarray, np.ndarray]:
    lim = OBS_LIMIT
    lo = [-lim, -lim, -lim, -lim, 0.0, -1.0, 0.0, 0.0, 0.0]
    hi = [lim, lim, lim, lim, 1.0, 1.0, 10.0, 10.0, 1.0]
    if full:
        n = n_elements
        lo += [-lim, 0.0] + [-lim] * n + [-lim] * (n - 1)
        hi += [lim, 1.0] + [lim] * n + [lim] * (n - 1)
    return np.array(lo, dtype=np.float32), np.array(hi, dtype=np.float32)


@njit(cache=True, inline="always")
def _put(obs, b, j, x, obs_lo, obs_hi):
    if x != x:  # NaN (a failed system): the space has to hold the observation anyway
        x = 0.0
    obs[b, j] = min(max(x, obs_lo[j]), obs_hi[j])


@njit(cache=True)
def observe_one(b, state, phase, t, ctrl, law, par, k_el, m_off, cp, inv, alpha, geo, obs_lo, obs_hi, obs,
                info, scratch):
    """Observation and info channels of system b at its current state (reward columns untouched)."""
    nd = k_el.shape[0] + 1
    y = state[b]
    p = par[b]
    out = info[b]
    _outputs(y, t[b], phase[b], ctrl[b], law[b], k_el, m_off, cp, inv, alpha, out, scratch[0], scratch[1],
             scratch[2])
    out[I_BIT_RPM] = out[O_OMEGA_BIT] * RAD_S_TO_RPM
    out[I_TABLE_RPM] = out[O_OMEGA_TABLE] * RAD_S_TO_RPM
    wr = p[P_OMEGA_REF]
    wt = out[O_OMEGA_TABLE]
    _put(obs, b, 0, wt / OMEGA_SCALE, obs_lo, obs_hi)
    _put(obs, b, 1, (wt - wr) / wr, obs_lo, obs_hi)
    _put(obs, b, 2, (wt - p[P_PREV_OMEGA_T]) / (geo[G_CONTROL_DT] * wr), obs_lo, obs_hi)
    _put(obs, b, 3, out[O_ANGLE_ERROR] / ANGLE_SCALE, obs_lo, obs_hi)
    _put(obs, b, 4, out[O_TORQUE_TABLE] / p[P_TORQUE_MAX], obs_lo, obs_hi)
    _put(obs, b, 5, (out[O_WOB] - p[P_WOB_REF]) / p[P_WOB_REF], obs_lo, obs_hi)
    _put(obs, b, 6, wr / OMEGA_SCALE, obs_lo, obs_hi)
    _put(obs, b, 7, p[P_WOB_REF] / WOB_SCALE, obs_lo, obs_hi)
    _put(obs, b, 8, t[b] / geo[G_T_END], obs_lo, obs_hi)
    if geo[G_FULL] != 0.0:
        j = 9
        _put(obs, b, j, (out[O_OMEGA_BIT] - wr) / wr, obs_lo, obs_hi)
        _put(obs, b, j + 1, out[O_STUCK], obs_lo, obs_hi)
        j += 2
        for i in range(1, nd):
            _put(obs, b, j, (y[0] - y[i]) / TWIST_SCALE, obs_lo, obs_hi)
            j += 1
        for i in range(1, nd - 1):
            _put(obs, b, j, (y[nd + i] - wr) / wr, obs_lo, obs_hi)
            j += 1


@njit(cache=True)
def _tick_range(lo, hi, active, act, state, phase, t, status, ctrl, law, par, steps, k_el, m_off, cp, inv,
                alpha, dt, n_sub, geo, obs_lo, obs_hi, obs, rew, info, term, trunc):
    ns = state.shape[1]
    nd = k_el.shape[0] + 1
    work = np.empty((9, ns))
    scratch = np.empty((3, ns))
    rec = np.empty((0, N_OUT))
    n_trunc = geo[G_N_TRUNC]
    n_ticks = geo[G_N_TICKS]
    for b in range(lo, hi):
        if not active[b]:
            continue
        p = par[b]
        c = ctrl[b]
        a0 = min(max(act[b, 0], -1.0), 1.0)
        a1 = min(max(act[b, 1], -1.0), 1.0)
        c[C_TORQUE_CMD] = 0.5 * (a0 + 1.0) * p[P_TORQUE_MAX]
        c[C_WOB_CMD] = p[P_WOB_REF] * (1.0 + p[P_WOB_FRAC] * a1)
        if p[P_AUTO_FIT] != 0.0 and c[C_WOB_CMD] != p[P_WOB_REF]:
            law[b, L_USE_FIT] = 1.0  # the WOB varies from now on: eq. (6) for the rest of the episode
            p[P_AUTO_FIT] = 0.0
        p[P_PREV_OMEGA_T] = state[b, nd]
        if status[b] == STATUS_OK:
            ph, tb, ok = _advance_one(state[b], phase[b], t[b], n_sub, dt, c, law[b], k_el, m_off, cp, inv,
                                      alpha, rec, 0, work)
            phase[b] = ph
            t[b] = tb
            if not ok:
                status[b] = STATUS_NONFINITE
        steps[b] += 1
        observe_one(b, state, phase, t, ctrl, law, par, k_el, m_off, cp, inv, alpha, geo, obs_lo, obs_hi, obs,
                    info, scratch)
        out = info[b]
        if status[b] == STATUS_OK:
            wr = p[P_OMEGA_REF]
            r_dev = -abs(out[O_OMEGA_BIT] - wr) / wr
            r_tq = -p[P_TORQUE_PEN] * out[O_TORQUE_TABLE] / p[P_TORQUE_MAX]
            r_wob = -p[P_WOB_PEN] * max(0.0, p[P_WOB_REF] - out[O_WOB]) / p[P_WOB_REF]
            term[b] = False
        else:  # numerical failure: scored as a bit standing still for the rest of the horizon
            r_dev = -max(1.0, n_ticks - steps[b] + 1.0)
            r_tq = 0.0
            r_wob = 0.0
            term[b] = True
        out[I_R_DEV] = r_dev
        out[I_R_TORQUE] = r_tq
        out[I_R_WOB] = r_wob
        rew[b] = r_dev + r_tq + r_wob
        trunc[b] = steps[b] >= n_trunc


@njit(cache=True)
def _first_bad(active, act):
    for b in range(act.shape[0]):
        if active[b] and not (math.isfinite(act[b, 0]) and math.isfinite(act[b, 1])):
            return b
    return -1


@njit(cache=True)
def tick_serial(active, act, state, phase, t, status, ctrl, law, par, steps, k_el, m_off, cp, inv, alpha, dt,
                n_sub, geo, obs_lo, obs_hi, obs, rew, info, term, trunc):
    """One control tick of every active system. Returns -1, or the index of a non-finite action (then
    nothing has been modified)."""
    bad = _first_bad(active, act)
    if bad >= 0:
        return bad
    _tick_range(0, act.shape[0], active, act, state, phase, t, status, ctrl, law, par, steps, k_el, m_off, cp,
                inv, alpha, dt, n_sub, geo, obs_lo, obs_hi, obs, rew, info, term, trunc)
    return -1


@njit(cache=True, parallel=True)
def tick_parallel(active, act, state, phase, t, status, ctrl, law, par, steps, k_el, m_off, cp, inv, alpha,
                  dt, n_sub, geo, obs_lo, obs_hi, obs, rew, info, term, trunc, n_chunks):
    """:func:`tick_serial` with the systems split in ``n_chunks`` chunks run by numba's threads."""
    bad = _first_bad(active, act)
    if bad >= 0:
        return bad
    nb = act.shape[0]
    for ch in prange(n_chunks):
        lo = ch * nb // n_chunks
        hi = (ch + 1) * nb // n_chunks
        _tick_range(lo, hi, active, act, state, phase, t, status, ctrl, law, par, steps, k_el, m_off, cp, inv,
                    alpha, dt, n_sub, geo, obs_lo, obs_hi, obs, rew, info, term, trunc)
    return -1


@njit(cache=True)
def observe_rows(rows, state, phase, t, ctrl, law, par, k_el, m_off, cp, inv, alpha, geo, obs_lo, obs_hi, obs,
                 info):
    """Observation and info of the given systems (after a reset: reward columns set to 0)."""
    scratch = np.empty((3, state.shape[1]))
    for k in range(rows.shape[0]):
        b = rows[k]
        observe_one(b, state, phase, t, ctrl, law, par, k_el, m_off, cp, inv, alpha, geo, obs_lo, obs_hi, obs,
                    info, scratch)
        info[b, I_R_DEV] = 0.0
        info[b, I_R_TORQUE] = 0.0
        info[b, I_R_WOB] = 0.0
