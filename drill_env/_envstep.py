"""The compiled control tick of ``DrillString-v0``, shared by the single env and the vector env.

One call advances every active system of a batch by one control tick: map the action to the held table
torque and WOB commands, integrate with the physics kernel (:func:`drill_env.kernel._advance_one`, the one
integrator -- no equations of motion here), then write the info channels, the observation (through the
sensors: optional noise and delay) and the reward. The single env calls it with a batch of one, the vector
env with all N systems (serial, or ``prange`` over chunks), so the two give bitwise-identical numbers.
:mod:`drill_env.env_reference` states the same observation and reward in plain numpy; a test checks that
this tick agrees with it.

Everything the tick touches lives in six arrays, so that a call costs one numba dispatch of a few
arguments (about 0.8 us, against 3 us for 25 separate arrays; it matters for the single env):

* ``systems`` (B, COL_STATE + n_state) float64, one row per system, in column blocks ``COL_*``: time,
  tick count, reward, the raw action (clipped here to [-1, 1]), the kernel's ``ctrl`` and ``law`` rows,
  the episode's parameters (``EP_*``), the info channels (``INFO_NAMES``), then the kernel state (last, so
  that its length can vary);
* ``flags`` (B, N_FLAGS) int8, columns ``FLAG_*``: phase (+1/-1 slipping, 0 stuck), status (0 ok),
  terminated, truncated, active (0: leave the system alone this tick);
* ``string`` (4, n_dof) float64, rows ``STRING_*``: the FE string in kernel form (element stiffness, mass
  off-diagonal, the two factors of the tridiagonal mass solve; the first two hold n_dof - 1 entries);
* ``settings`` float64, entries ``SET_*``: what every system of the batch shares (control tick, horizon,
  kernel step, sensor noise and delay, ...), then the observation bounds (low, high) from
  ``SET_OBS_BOUNDS``;
* ``sensor_log`` (B, delay + 1, N_MEASURED) float64: the last delay + 1 readings of the measured channels,
  a ring indexed by tick count modulo delay + 1;
* ``obs`` (B, n_obs) float32.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from ._jit import jit
from .kernel import (
    C_KI,
    C_KP,
    C_TORQUE_CMD,
    C_WOB_CMD,
    N_CTRL,
    N_LAW,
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

# --------------------------------------------------------------------------------------------------
# systems: column blocks of each system's row
COL_TIME, COL_TICKS, COL_REWARD, COL_ACTION = 0, 1, 2, 3  # the action takes two columns
COL_CTRL = COL_ACTION + 2  # kernel ctrl row (kernel.C_*)
COL_LAW = COL_CTRL + N_CTRL  # kernel law row (kernel.L_*)
COL_EPISODE = COL_LAW + N_LAW  # the episode's parameters, EP_* below
(
    EP_OMEGA_REF,  # rad/s
    EP_WOB_REF,  # N
    EP_TORQUE_MAX,  # N m: the table torque at action +1
    EP_WOB_FRAC,  # WOB offset at action +-1, fraction of WOB_ref
    EP_TORQUE_PENALTY,
    EP_WOB_PENALTY,
    EP_NOISE_KEY,  # key of the episode's sensor-noise stream (an integer below 2**52)
    EP_LAST_TABLE_SPEED,  # table speed as measured at the previous tick, rad/s (for the acceleration)
    EP_TORQUE_HOLD,  # N m: the torque that holds w_ref at the nominal friction (action_mode "centred_torque")
    EP_SETPOINT_FRAC,  # speed set-point offset at action +-1, fraction of w_ref (action_mode "speed_setpoint")
    EP_SETPOINT_ANGLE,  # rad: the integral of the set-point offset so far (action_mode "speed_setpoint")
) = range(11)
N_EPISODE = 11
COL_INFO = COL_EPISODE + N_EPISODE  # info channels: the kernel outputs, then INFO_* below
(
    INFO_BIT_RPM,
    INFO_TABLE_RPM,
    INFO_REWARD_DEVIATION,
    INFO_REWARD_TORQUE,
    INFO_REWARD_WOB,
    INFO_COST,  # the safe-RL cost of the tick: INFO_COST_REVERSE + INFO_COST_OVERSPEED
    INFO_COST_REVERSE,  # fraction of the tick's kernel steps ending with the table turning backwards
    INFO_COST_OVERSPEED,  # fraction of the tick's kernel steps ending with the bit above OVERSPEED x w_ref
) = range(N_OUT, N_OUT + 8)
INFO_NAMES = OUTPUT_NAMES + ("bit_rpm", "table_rpm", "reward_deviation", "reward_torque", "reward_wob", "cost",
                             "cost_reverse", "cost_overspeed")
#: The bit speed above which the cost counts an overspeed, times w_ref.
OVERSPEED = 3.0
N_INFO = len(INFO_NAMES)
COL_STATE = COL_INFO + N_INFO  # the kernel state (u, v, energy accumulators, actuator states)

# flags: int8 columns
FLAG_PHASE, FLAG_STATUS, FLAG_TERMINATED, FLAG_TRUNCATED, FLAG_ACTIVE = range(5)
N_FLAGS = 5

# string: rows
STRING_K_EL, STRING_M_OFF, STRING_CP, STRING_INV = range(4)
N_STRING = 4

# settings: shared entries, then the observation bounds (low from SET_OBS_BOUNDS, high after it)
(
    SET_CONTROL_DT,  # s
    SET_T_END,  # s
    SET_FULL_OBS,  # 1: append the downhole channels
    SET_N_TICKS,  # ticks in the horizon (for the failure reward)
    SET_N_TRUNC,  # truncate at this tick count
    SET_ALPHA,  # damping D = alpha K, s
    SET_DT,  # kernel step, s
    SET_N_SUB,  # kernel steps per tick
    SET_NOISE,  # relative standard deviation of the sensor noise (0: exact readings)
    SET_DELAY,  # measurement delay, ticks
    SET_ACTION_MODE,  # what action[0] commands: ACTION_TORQUE, ACTION_CENTRED_TORQUE, ACTION_SPEED_SETPOINT
) = range(11)
SET_OBS_BOUNDS = 11
#: ``SET_ACTION_MODE`` values (the env's ``action_mode``: see :data:`drill_env.env_config.ACTION_MODES`)
ACTION_TORQUE, ACTION_CENTRED_TORQUE, ACTION_SPEED_SETPOINT = 0, 1, 2

# --------------------------------------------------------------------------------------------------
# observation (documented in DrillStringEnv's docstring; plain-numpy statement in env_reference): the layout
# and scales are plain data in drill_env.observation
from .observation import (  # noqa: E402, F401  (re-exported for env, vector_env, env_reference)
    ANGLE_SCALE,
    N_MEASURED,
    N_SURFACE,
    OBS_LIMIT,
    OMEGA_SCALE,
    SURFACE_HIGH,
    SURFACE_LOW,
    SURFACE_NAMES,
    TWIST_SCALE,
    WOB_SCALE,
    obs_bounds,
)

# sensor noise: standard deviation = SET_NOISE times these references of the four measured quantities
NOISE_ANGLE_S = 1.0  #: the angle's reference is the angle turned in this many seconds at w_ref
# the noise stream: SplitMix64 (Steele, Lea & Flood 2014) indexed by position, with Box-Muller pairs
_GOLDEN = 0x9E3779B97F4A7C15
_MIX1 = 0xBF58476D1CE4E5B9
_MIX2 = 0x94D049BB133111EB
NOISE_PER_TICK = 4  #: uniforms (two Box-Muller pairs) per tick: speed, angle, torque, WOB


@jit(inline="always")
def _splitmix(key, n):
    """The n-th output of SplitMix64 seeded with ``key`` (uint64 arithmetic, wrapping)."""
    x = key + (n + np.uint64(1)) * np.uint64(_GOLDEN)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(_MIX1)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(_MIX2)
    return x ^ (x >> np.uint64(31))


@jit(inline="always")
def _normal_pair(key, n):
    """Two independent standard normals from positions n, n + 1 of the stream (Box-Muller)."""
    u1 = (float(_splitmix(key, n) >> np.uint64(11)) + 1.0) * 2.0**-53  # (0, 1]
    u2 = float(_splitmix(key, n + np.uint64(1)) >> np.uint64(11)) * 2.0**-53  # [0, 1)
    r = math.sqrt(-2.0 * math.log(u1))
    return r * math.cos(2.0 * math.pi * u2), r * math.sin(2.0 * math.pi * u2)


@jit(inline="always")
def _put(obs, b, j, x, settings, n_obs):
    if x != x:  # NaN (a failed system): the space has to hold the observation anyway
        x = 0.0
    obs[b, j] = min(max(x, settings[SET_OBS_BOUNDS + j]), settings[SET_OBS_BOUNDS + n_obs + j])


@jit(_nrt=False)
def _observe(b, systems, flags, string, settings, sensor_log, obs, fresh):
    """Info channels and observation of system b at its current state (reward columns untouched).

    ``fresh``: the episode has just started (the previous reading and the delay ring take this reading).
    """
    nd = string.shape[1]
    ne = nd - 1
    n_obs = obs.shape[1]
    y = systems[b, COL_STATE:]
    ep = systems[b, COL_EPISODE:COL_EPISODE + N_EPISODE]
    out = systems[b, COL_INFO:COL_INFO + N_INFO]
    t = systems[b, COL_TIME]
    _outputs(y, t, flags[b, FLAG_PHASE], systems[b, COL_CTRL:COL_CTRL + N_CTRL],
             systems[b, COL_LAW:COL_LAW + N_LAW], string[STRING_K_EL, :ne], out)
    out[INFO_BIT_RPM] = out[O_OMEGA_BIT] * RAD_S_TO_RPM
    out[INFO_TABLE_RPM] = out[O_OMEGA_TABLE] * RAD_S_TO_RPM
    wr = ep[EP_OMEGA_REF]
    wob_ref = ep[EP_WOB_REF]
    tmax = ep[EP_TORQUE_MAX]
    # the sensors: table speed, angle error, table torque, WOB
    wt = out[O_OMEGA_TABLE]
    angle = out[O_ANGLE_ERROR]
    tq = out[O_TORQUE_TABLE]
    wob = out[O_WOB]
    sigma = settings[SET_NOISE]
    if sigma > 0.0:
        key = np.uint64(ep[EP_NOISE_KEY])
        n = np.uint64(systems[b, COL_TICKS]) * np.uint64(NOISE_PER_TICK)
        z0, z1 = _normal_pair(key, n)
        z2, z3 = _normal_pair(key, n + np.uint64(2))
        wt += sigma * wr * z0
        angle += sigma * wr * NOISE_ANGLE_S * z1
        tq += sigma * tmax * z2
        wob += sigma * wob_ref * z3
    last = wt if fresh else ep[EP_LAST_TABLE_SPEED]
    ep[EP_LAST_TABLE_SPEED] = wt
    m0 = wt / OMEGA_SCALE
    m1 = (wt - wr) / wr
    m2 = (wt - last) / (settings[SET_CONTROL_DT] * wr)
    m3 = angle / ANGLE_SCALE
    m4 = tq / tmax
    m5 = (wob - wob_ref) / wob_ref
    delay = int(settings[SET_DELAY])
    if delay > 0:  # write this reading into the ring, read the one of delay ticks ago
        ring = delay + 1
        k = int(systems[b, COL_TICKS])
        first = 0 if fresh else k % ring
        last_slot = ring if fresh else first + 1
        for s in range(first, last_slot):
            log = sensor_log[b, s]
            log[0], log[1], log[2], log[3], log[4], log[5] = m0, m1, m2, m3, m4, m5
        old = sensor_log[b, (k + 1) % ring]
        m0, m1, m2, m3, m4, m5 = old[0], old[1], old[2], old[3], old[4], old[5]
    _put(obs, b, 0, m0, settings, n_obs)
    _put(obs, b, 1, m1, settings, n_obs)
    _put(obs, b, 2, m2, settings, n_obs)
    _put(obs, b, 3, m3, settings, n_obs)
    _put(obs, b, 4, m4, settings, n_obs)
    _put(obs, b, 5, m5, settings, n_obs)
    _put(obs, b, 6, wr / OMEGA_SCALE, settings, n_obs)
    _put(obs, b, 7, wob_ref / WOB_SCALE, settings, n_obs)
    _put(obs, b, 8, t / settings[SET_T_END], settings, n_obs)
    if settings[SET_FULL_OBS] != 0.0:  # the downhole state, exact and current
        j = N_SURFACE
        _put(obs, b, j, (out[O_OMEGA_BIT] - wr) / wr, settings, n_obs)
        _put(obs, b, j + 1, out[O_STUCK], settings, n_obs)
        j += 2
        for i in range(1, nd):
            _put(obs, b, j, (y[0] - y[i]) / TWIST_SCALE, settings, n_obs)
            j += 1
        for i in range(1, nd - 1):
            _put(obs, b, j, (y[nd + i] - wr) / wr, settings, n_obs)
            j += 1


@jit(inline="always")
def _mode_torque(mode, a0, ep, c, dt_ctrl):
    """The held torque command (feed-forward) of the opt-in action modes, for the clipped action a0.

    centred torque: T = clip(T_0 + a0 max(T_0, T_max - T_0), 0, T_max) (a0 = 0: T_0, the whole range
    reachable). Speed set-point: the set point w_sp = w_ref (1 + f a0) enters the drive's PI of eq. (3)
    (the kernel's K_p, K_i columns, reference angle w_ref t) as the feed-forward K_p (w_sp - w_ref) +
    K_i (D + (w_sp - w_ref) dt / 2), D the integral of w_sp - w_ref up to this tick (the tick's midpoint
    value of the set-point's angle); D advances by (w_sp - w_ref) dt.
    """
    if mode == ACTION_CENTRED_TORQUE:
        t0 = ep[EP_TORQUE_HOLD]
        tmax = ep[EP_TORQUE_MAX]
        return min(max(t0 + a0 * max(t0, tmax - t0), 0.0), tmax)
    dw = ep[EP_SETPOINT_FRAC] * a0 * ep[EP_OMEGA_REF]
    d = ep[EP_SETPOINT_ANGLE]
    ep[EP_SETPOINT_ANGLE] = d + dw * dt_ctrl
    return c[C_KP] * dw + c[C_KI] * (d + 0.5 * dw * dt_ctrl)


@jit(_nrt=False)
def _tick_range(lo, hi, systems, flags, string, settings, sensor_log, obs, work, rec):
    nd = string.shape[1]
    ne = nd - 1
    n_trunc = settings[SET_N_TRUNC]
    n_ticks = settings[SET_N_TICKS]
    n_sub = int(settings[SET_N_SUB])
    dt = settings[SET_DT]
    alpha = settings[SET_ALPHA]
    # views made once, not per system
    k_el, m_off = string[STRING_K_EL, :ne], string[STRING_M_OFF, :ne]
    cp, inv = string[STRING_CP], string[STRING_INV]
    for b in range(lo, hi):
        if flags[b, FLAG_ACTIVE] == 0:
            continue
        ep = systems[b, COL_EPISODE:COL_EPISODE + N_EPISODE]
        c = systems[b, COL_CTRL:COL_CTRL + N_CTRL]
        out = systems[b, COL_INFO:COL_INFO + N_INFO]
        a0 = min(max(systems[b, COL_ACTION], -1.0), 1.0)
        a1 = min(max(systems[b, COL_ACTION + 1], -1.0), 1.0)
        mode = settings[SET_ACTION_MODE]
        if mode == ACTION_TORQUE:
            c[C_TORQUE_CMD] = 0.5 * (a0 + 1.0) * ep[EP_TORQUE_MAX]
        else:
            c[C_TORQUE_CMD] = _mode_torque(mode, a0, ep, c, settings[SET_CONTROL_DT])
        c[C_WOB_CMD] = ep[EP_WOB_REF] * (1.0 + ep[EP_WOB_FRAC] * a1)
        y = systems[b, COL_STATE:]
        n_reverse, n_overspeed = 0, 0
        if flags[b, FLAG_STATUS] == STATUS_OK:
            lw = systems[b, COL_LAW:COL_LAW + N_LAW]
            w_over = OVERSPEED * ep[EP_OMEGA_REF]
            ph, tb, ok = flags[b, FLAG_PHASE], systems[b, COL_TIME], True
            for _s in range(n_sub):  # step by step, to count the steps in violation (the same numbers)
                ph, tb, ok = _advance_one(y, ph, tb, 1, dt, c, lw, k_el, m_off, cp, inv, alpha, rec, 0, work)
                if not ok:
                    break
                n_reverse += 1 if y[nd] < 0.0 else 0
                n_overspeed += 1 if y[2 * nd - 1] > w_over else 0
            flags[b, FLAG_PHASE] = ph
            systems[b, COL_TIME] = tb
            if not ok:
                flags[b, FLAG_STATUS] = STATUS_NONFINITE
        systems[b, COL_TICKS] += 1.0
        ticks = systems[b, COL_TICKS]
        _observe(b, systems, flags, string, settings, sensor_log, obs, False)
        if flags[b, FLAG_STATUS] == STATUS_OK:  # the reward sees the true state, not the sensors
            wr = ep[EP_OMEGA_REF]
            r_dev = -abs(out[O_OMEGA_BIT] - wr) / wr
            r_tq = -ep[EP_TORQUE_PENALTY] * out[O_TORQUE_TABLE] / ep[EP_TORQUE_MAX]
            r_wob = -ep[EP_WOB_PENALTY] * max(0.0, ep[EP_WOB_REF] - out[O_WOB]) / ep[EP_WOB_REF]
            flags[b, FLAG_TERMINATED] = 0
        else:  # numerical failure: scored as a bit standing still for the rest of the horizon
            r_dev = -max(1.0, n_ticks - ticks + 1.0)
            r_tq = 0.0
            r_wob = 0.0
            flags[b, FLAG_TERMINATED] = 1
        out[INFO_REWARD_DEVIATION] = r_dev
        out[INFO_REWARD_TORQUE] = r_tq
        out[INFO_REWARD_WOB] = r_wob
        out[INFO_COST_REVERSE] = n_reverse / n_sub
        out[INFO_COST_OVERSPEED] = n_overspeed / n_sub
        out[INFO_COST] = out[INFO_COST_REVERSE] + out[INFO_COST_OVERSPEED]
        systems[b, COL_REWARD] = r_dev + r_tq + r_wob
        flags[b, FLAG_TRUNCATED] = 1 if ticks >= n_trunc else 0


@jit(inline="always")
def _scratch(systems):
    """The kernel's work rows and an empty record for one run of :func:`_tick_range`."""
    return np.empty((9, systems.shape[1] - COL_STATE)), np.empty((0, N_OUT))


#: The hook for a compiled loop outside drill_env that steps the packed arrays itself (e.g. a policy compiled
#: into the same call, :mod:`agents.direct.compiled`): ``tick_range(lo, hi, *arrays, work, rec)`` is one
#: control tick of systems lo .. hi - 1 with the scratch ``work, rec = tick_scratch(systems)`` -- the very
#: tick :func:`tick_serial` runs, so such a loop gives the env's numbers bit for bit.
tick_range = _tick_range
tick_scratch = _scratch


@jit
def _first_bad_action(systems, flags):
    for b in range(systems.shape[0]):
        if flags[b, FLAG_ACTIVE] != 0 and not (math.isfinite(systems[b, COL_ACTION])
                                               and math.isfinite(systems[b, COL_ACTION + 1])):
            return b
    return -1


@jit
def tick_serial(systems, flags, string, settings, sensor_log, obs):
    """One control tick of every active system. Returns -1, or the index of a non-finite action (then
    nothing has been modified)."""
    bad = _first_bad_action(systems, flags)
    if bad >= 0:
        return bad
    work, rec = _scratch(systems)
    _tick_range(0, systems.shape[0], systems, flags, string, settings, sensor_log, obs, work, rec)
    return -1


@jit(parallel=True)
def tick_parallel(systems, flags, string, settings, sensor_log, obs, n_chunks):
    """:func:`tick_serial` with the systems split in ``n_chunks`` chunks run by numba's threads."""
    bad = _first_bad_action(systems, flags)
    if bad >= 0:
        return bad
    nb = systems.shape[0]
    for ch in prange(n_chunks):
        lo = ch * nb // n_chunks
        hi = (ch + 1) * nb // n_chunks
        work, rec = _scratch(systems)
        _tick_range(lo, hi, systems, flags, string, settings, sensor_log, obs, work, rec)
    return -1


@jit
def observe_started(rows, systems, flags, string, settings, sensor_log, obs):
    """Info and observation of the given systems at the start of their episode (reward terms 0)."""
    for k in range(rows.shape[0]):
        b = rows[k]
        _observe(b, systems, flags, string, settings, sensor_log, obs, True)
        systems[b, COL_INFO + INFO_REWARD_DEVIATION] = 0.0
        systems[b, COL_INFO + INFO_REWARD_TORQUE] = 0.0
        systems[b, COL_INFO + INFO_REWARD_WOB] = 0.0
        systems[b, COL_INFO + INFO_COST] = 0.0
        systems[b, COL_INFO + INFO_COST_REVERSE] = 0.0
        systems[b, COL_INFO + INFO_COST_OVERSPEED] = 0.0
