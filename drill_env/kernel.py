"""The fast integrator: one compiled kernel advancing a batch of independent drillstrings.

Every user runs this one integrator: single simulations and gain sweeps through :func:`advance`, the env
and the vector env through the compiled tick of :mod:`drill_env._envstep`, which calls
:func:`_advance_one` and :func:`_outputs` (compiled with :func:`drill_env._jit.jit`, so that an edit here
recompiles the tick too).

Equations (paper eq. 1-4), for each system b, nodal angles u (node 0 = table, node n = bit):

    M u'' + alpha K u' + K u = F_t + F_b,
    T_t = clip(T_cmd + K_p (w_ref - w_t) + K_i (w_ref t - theta_t), T_min, T_max)     (eq. 3 + feed-forward)
    WOB = clip(WOB_cmd + K_w (w_t - w_ref), 0, WOB_max)                                 (eq. 4)
    T_b = p [a1 + (a2 - a1) exp(-beta |w_b|)] WOB   while slipping in direction p = +-1   (eq. 2, slip)

Actuator dynamics (off by default: then T_t and WOB above act directly). With a top-drive lag tau_T > 0
or a torque slew limit S_T < inf, the torque applied to the table is a state T_a following
dT_a/dt = clip((T_t - T_a) / tau_T, -S_T, S_T); likewise the applied WOB with tau_W and S_W (hook load).
The commands are sampled at the start of each kernel step and held over it (as a digital drive does), so
T_a has its exact solution there (:func:`_lagged`); with Kp = Ki = Kw = 0 (an env action held over a
tick) the lag is exact.

The stick phase of eq. (2) (|w_b| <= delta with |T| <= a2 WOB, T = (GJ/L_e)(u_{n-1} - u_n)) is treated as
what it is physically, a held bit: w_b = 0 and the bit row is removed from the system. Instead of the
tiny-step chatter of the literal model (see :mod:`drill_env.reference`), the kernel locates events inside
a fixed RK4 step by re-integration (Illinois regula falsi):

* slip -> stick: p w_b crosses zero; the bit is held unless |T| > a2 WOB and the free bit would accelerate
  in the direction of T, in which case it slips on in that direction;
* stick -> slip: |T| - a2 WOB crosses zero (and the free bit would accelerate in the direction of T).

Friction parameters are per system: constants (Table 2, already scaled) or eq. (6) of the instantaneous
WOB (clamped to the fitted 60-200 kN) times scale factors.

Anti-reverse drive (off by default: ctrl column ``C_ANTI_REVERSE`` = 1 turns it on). A top drive does not
let the string unwind the table backwards: when w_t reaches 0 with the net torque pushing the table
backwards, the drive holds it at 0 rpm with whatever torque T_hold that takes, up to its rating T_max
(``C_TORQUE_MAX``), like the bit's stick phase: the table row is removed (a_0 = 0, the constraint's
multiplier is the drive's extra torque: M a = r + lam e_0), and T_t = T_hold. Events located like the
bit's:

* free -> held or reversing: w_t crosses zero downwards; held if T_hold > the drive's own torque T_a (eq. 3
  or the actuator state; else it just touches zero and turns on) and T_hold <= T_max, else reversing;
* held -> free: T_hold - T_a crosses zero (the drive's own torque takes over); held -> reversing: T_hold
  crosses T_max (the string overpowers the drive);
* reversing (w_t < 0, the drive at T_max against it) -> held / free: w_t crosses zero upwards.

The mode and the holding torque are state entries (``i_table_mode``, ``i_table_hold``); with the drive off
they stay 0 and nothing else changes.

Energy accumulators integrated with the state (for the energy-balance check): input work int T_t w_t dt,
damping dissipation int v^T D v dt, friction dissipation int T_b w_b dt.

Array layouts (all float64 unless noted), B systems, n_dof = n_elements + 1:

* ``state`` (B, 2 n_dof + 7): u, v, then W_in, W_damp, W_fric, then the applied table torque and the
  applied WOB (actuator states, read only for systems with actuator dynamics), then the anti-reverse
  drive's table mode (``TABLE_*``) and holding torque (N m; 0 unless held);
* ``phase`` (B,) int8: +1 / -1 slipping forward / backward, 0 stuck;
* ``t`` (B,): time since the bit touched the rock, s (the PI reference angle is w_ref t);
* ``ctrl`` (B, N_CTRL): columns ``C_*`` below, held over the call;
* ``law`` (B, N_LAW): columns ``L_*`` below;
* ``status`` (B,) int8: 0 ok, 1 non-finite state (the system is frozen from then on).
"""

from __future__ import annotations

import os

import numpy as np
from numba import prange

from ._jit import jit
from .fe import FEModel
from .params import EQ6_WOB_RANGE_KN, friction_eq6


def prefer_workqueue_threads() -> str | None:
    """Use numba's ``workqueue`` threading layer unless the user chose one (``NUMBA_THREADING_LAYER``).

    With the default OpenMP layer, numba's worker threads spin-wait between parallel regions; on a machine
    shared with other processes (or with fewer free cores than threads) every tick then waits for
    descheduled spinners -- measured 7-8 ms per call instead of 0.8 ms at 1024 systems on a loaded 2-core
    machine. The workqueue layer blocks instead. Only effective before numba's first parallel launch;
    returns the layer that will be (or is) used, or None if it cannot tell.
    """
    import numba

    if os.environ.get("NUMBA_THREADING_LAYER"):
        return numba.config.THREADING_LAYER
    try:
        from numba.np.ufunc import parallel as _par

        if getattr(_par, "_is_initialized", False):
            return numba.threading_layer()
    except Exception:  # pragma: no cover - numba internals moved
        return None
    numba.config.THREADING_LAYER = "workqueue"
    return "workqueue"


prefer_workqueue_threads()  # for every user of the kernel: env, vector env, simulate, sweeps

# ctrl columns: eq. (3) + feed-forward, eq. (4), the torque rating, then the actuators (lag time constants
# in s, slew limits in N m/s and N/s with inf = none, the WOB ceiling in N with inf = none), then two flags
# derived from them by set_actuator_flags (1.0: the actuator has dynamics; a 0/1 blend, not a branch, in
# the hot path: a branch there cost 50 % of the kernel's speed)
(
    C_TORQUE_CMD,
    C_KP,
    C_KI,
    C_OMEGA_REF,
    C_WOB_CMD,
    C_KW,
    C_TORQUE_MIN,
    C_TORQUE_MAX,
    C_TORQUE_TAU,
    C_TORQUE_SLEW,
    C_WOB_TAU,
    C_WOB_SLEW,
    C_WOB_MAX,
    C_TORQUE_LAGGED,
    C_WOB_LAGGED,
    C_ANTI_REVERSE,  # 1.0: the drive holds the table at 0 rpm instead of letting it turn backwards
) = range(16)
N_CTRL = 16
# law columns: constants a1, a2, beta (used when L_USE_FIT == 0), flag, scale factors for the eq. (6) fit,
# then the kernel's memo of eq. (6): the last clamped WOB in kN it was evaluated at and its (a1, a2, beta),
# unscaled (eq. (6) is a pure function of that WOB, so a hit returns the very same numbers; its power costs
# a fifth of the env tick, and the WOB of a tick's RK4 stages and outputs repeats). Any WOB key outside the
# fitted range (0, NaN: a fresh row) never hits.
L_A1, L_A2, L_BETA, L_USE_FIT, L_SCALE_A1, L_SCALE_A2, L_SCALE_BETA = range(7)
L_EQ6_WOB_KN, L_EQ6_A1, L_EQ6_A2, L_EQ6_BETA = range(7, 11)
N_LAW = 11
# recorded output channels
(
    O_TIME,
    O_OMEGA_BIT,
    O_OMEGA_TABLE,
    O_TORQUE_TABLE,
    O_TORQUE_BIT,
    O_WOB,
    O_STUCK,
    O_ANGLE_ERROR,
    O_TWIST,
) = range(9)
N_OUT = 9
OUTPUT_NAMES = (
    "t",
    "omega_bit",
    "omega_table",
    "torque_table",
    "torque_bit",
    "wob",
    "stuck",
    "angle_error",
    "twist",
)
N_ACC = 3  # W_in, W_damp, W_fric
N_ACT = 2  # applied table torque, applied WOB (the actuator states)
N_TABLE = 2  # the anti-reverse drive: table mode, holding torque
TABLE_FREE, TABLE_HELD, TABLE_REVERSING = 0.0, 1.0, -1.0  #: table modes (reversing: overpowered at T_max)
STATUS_OK, STATUS_NONFINITE = 0, 1

_WOB_FIT_LO_KN, _WOB_FIT_HI_KN = EQ6_WOB_RANGE_KN
_MAX_EVENTS_PER_STEP = 8
_ROOT_ITERS = 40
_ROOT_TOL_S = 1e-9  #: event-time bracket width at which the root search stops, s


class StringPack:
    """The FE string in the flat form the kernel takes (tridiagonal M factorized once)."""

    def __init__(self, model: FEModel):
        n = model.n_dof
        d = model.mass.diag.astype(np.float64)
        e = model.mass.off.astype(np.float64)
        cp = np.zeros(n)
        inv = np.zeros(n)
        inv[0] = 1.0 / d[0]
        cp[0] = e[0] * inv[0] if n > 1 else 0.0
        for i in range(1, n):
            inv[i] = 1.0 / (d[i] - e[i - 1] * cp[i - 1])
            cp[i] = e[i] * inv[i] if i < n - 1 else 0.0
        self.n_dof = n
        self.k_el = np.ascontiguousarray(model.element_stiffness, dtype=np.float64)
        self.m_off = np.ascontiguousarray(e)
        self.cp = cp
        self.inv = inv
        self.alpha = float(model.damping_alpha)


# --------------------------------------------------------------------------------------------------
# compiled pieces


_friction_eq6 = jit(inline="always")(friction_eq6)  # the one eq. (6)


@jit(inline="always")
def _commands(y, t, c, nd):
    """Commanded table torque (eq. 3 + feed-forward, within the rating) and WOB (eq. 4, within [0, max])."""
    wt = y[nd]
    wref = c[C_OMEGA_REF]
    tq = c[C_TORQUE_CMD] + c[C_KP] * (wref - wt) + c[C_KI] * (wref * t - y[0])
    tq = min(max(tq, c[C_TORQUE_MIN]), c[C_TORQUE_MAX])
    wob = min(max(0.0, c[C_WOB_CMD] + c[C_KW] * (wt - wref)), c[C_WOB_MAX])
    return tq, wob


@jit(inline="always")
def _lagged(x0, command, s, tau, slew):
    """Actuator output s seconds after x0 under a held ``command``: exact solution of
    dx/dt = clip((command - x) / tau, -slew, slew) (first-order lag with a slew limit; tau = 0: pure rate
    limit, slew = inf: pure exponential lag)."""
    d = command - x0
    if tau <= 0.0:
        step = slew * s
        if abs(d) <= step:
            return command
        return x0 + step if d > 0.0 else x0 - step
    if abs(d) > slew * tau:  # slewing at the limit until |command - x| = slew tau, then exponential
        t_switch = (abs(d) - slew * tau) / slew
        if s <= t_switch:
            return x0 + slew * s if d > 0.0 else x0 - slew * s
        tail = slew * tau * np.exp(-(s - t_switch) / tau)
        return command - tail if d > 0.0 else command + tail
    return command - d * np.exp(-s / tau)


@jit(inline="always")
def _torque_lagged(c):
    return c[C_TORQUE_LAGGED] != 0.0


@jit(inline="always")
def _wob_lagged(c):
    return c[C_WOB_LAGGED] != 0.0


@jit(_nrt=False)
def _controls(y, t, c, lw, nd):
    """Applied table torque, applied WOB and the friction parameters at state y.

    Without actuator dynamics the applied values are the commands (eq. 3, eq. 4) at (y, t); with them, the
    actuator states of y (advanced by :func:`_lagged` in :func:`_rk4`).
    """
    tq, wob = _commands(y, t, c, nd)
    tq += c[C_TORQUE_LAGGED] * (y[2 * nd + N_ACC] - tq)  # flag 0: the command exactly (the state is finite)
    wob += c[C_WOB_LAGGED] * (y[2 * nd + N_ACC + 1] - wob)
    if lw[L_USE_FIT] != 0.0:
        x = min(max(wob * 1e-3, _WOB_FIT_LO_KN), _WOB_FIT_HI_KN)
        if x != lw[L_EQ6_WOB_KN]:  # not the memo's WOB (eq. 6 at the WOB clamped to its fitted range)
            lw[L_EQ6_A1], lw[L_EQ6_A2], lw[L_EQ6_BETA] = _friction_eq6(x)
            lw[L_EQ6_WOB_KN] = x
        a1 = lw[L_EQ6_A1] * lw[L_SCALE_A1]
        a2 = lw[L_EQ6_A2] * lw[L_SCALE_A2]
        beta = lw[L_EQ6_BETA] * lw[L_SCALE_BETA]
    else:
        a1, a2, beta = lw[L_A1], lw[L_A2], lw[L_BETA]
    return tq, wob, a1, a2, beta


@jit(inline="always")
def _slip_torque(direction, omega_bit, wob, a1, a2, beta):
    """Torque on bit while slipping in ``direction`` = +-1, eq. (2): p [a1 + (a2 - a1) e^(-beta |w_b|)] WOB."""
    return direction * (a1 + (a2 - a1) * np.exp(-beta * abs(omega_bit))) * wob


@jit(inline="always")
def _string_torque(y, k_el):
    """T = (GJ/L_e)(u_{n-1} - u_n): torque the string applies to the bit (eq. 2)."""
    ne = k_el.shape[0]
    return k_el[ne - 1] * (y[ne - 1] - y[ne])


@jit(inline="always")
def _stick_margin(string_torque, wob, a2):
    """|T| - a2 WOB, eq. (2): a held bit stays held while this is <= 0."""
    return abs(string_torque) - a2 * wob


@jit(_nrt=False)
def _rhs(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, dy, r, g):
    """dy = f(t, y) for the given phase; returns (T_t, T_b). r, g: scratch of length n_dof."""
    nd = k_el.shape[0] + 1
    ne = nd - 1
    tq, wob, a1, a2, beta = _controls(y, t, c, lw, nd)
    mode = y[2 * nd + N_ACC + N_ACT]
    if mode < 0.0:  # anti-reverse overpowered: the drive pushes at its rating against the reversing table
        tq = c[C_TORQUE_MAX]
    vb = y[2 * nd - 1]
    tb = _slip_torque(phase, vb, wob, a1, a2, beta) if phase != 0 else 0.0
    # nodal forces r = F - D v - K u, element by element (s = element torque incl. damping)
    for i in range(nd):
        r[i] = 0.0
    r[0] = tq
    wdamp = 0.0
    for e in range(ne):
        dv = y[nd + e + 1] - y[nd + e]
        s = k_el[e] * ((y[e + 1] - y[e]) + alpha * dv)
        wdamp += alpha * k_el[e] * dv * dv
        r[e] += s
        r[e + 1] -= s
    m = nd if phase != 0 else nd - 1  # stuck: the bit row is removed (u_n held, v_n = 0)
    if phase != 0:
        r[nd - 1] -= tb
    # Thomas solve of M a = r on the first m rows (the forward sweep is shared by both sizes)
    g[0] = r[0] * inv[0]
    for i in range(1, m):
        g[i] = (r[i] - m_off[i - 1] * g[i - 1]) * inv[i]
    a_last = g[m - 1]
    dy[nd + m - 1] = a_last
    for i in range(m - 2, -1, -1):
        a_last = g[i] - cp[i] * a_last
        dy[nd + i] = a_last
    if mode > 0.0:  # anti-reverse holding: add lam e_0 to the load so that a_0 = 0 (z = M^-1 e_0 into r)
        g[0] = inv[0]
        for i in range(1, m):
            g[i] = -m_off[i - 1] * g[i - 1] * inv[i]
        z = g[m - 1]
        r[m - 1] = z
        for i in range(m - 2, -1, -1):
            z = g[i] - cp[i] * z
            r[i] = z
        lam = -dy[nd] / r[0]
        for i in range(1, m):
            dy[nd + i] += lam * r[i]
        dy[nd] = 0.0
        tq += lam
    if phase == 0:
        dy[2 * nd - 1] = 0.0
    for i in range(nd):
        dy[i] = y[nd + i]
    if phase == 0:
        dy[nd - 1] = 0.0
    dy[2 * nd] = tq * y[nd]
    dy[2 * nd + 1] = wdamp
    dy[2 * nd + 2] = tb * vb
    dy[2 * nd + N_ACC] = 0.0  # the actuator states follow their exact solution (_rk4), not the RK4 sum
    dy[2 * nd + N_ACC + 1] = 0.0
    dy[2 * nd + N_ACC + N_ACT] = 0.0  # the table mode and holding torque change only at events
    dy[2 * nd + N_ACC + N_ACT + 1] = 0.0
    return tq, tb


@jit(inline="always")
def _set_actuators(y, y0, s, cmd_tq, cmd_wob, c, nd):
    """Actuator states of y at s seconds after y0, for the commands held since y0."""
    if _torque_lagged(c):
        i = 2 * nd + N_ACC
        y[i] = _lagged(y0[i], cmd_tq, s, c[C_TORQUE_TAU], c[C_TORQUE_SLEW])
    if _wob_lagged(c):
        i = 2 * nd + N_ACC + 1
        y[i] = _lagged(y0[i], cmd_wob, s, c[C_WOB_TAU], c[C_WOB_SLEW])


@jit(_nrt=False)
def _rk4(y0, t0, h, phase, c, lw, k_el, m_off, cp, inv, alpha, out, k1, k2, k3, k4, tmp, r, g):
    """One classical RK4 step of the mechanics; actuator states by their exact solution for the commands
    at (y0, t0), held over the step (a digital drive samples its command once per kernel step)."""
    ns = y0.shape[0]
    nd = k_el.shape[0] + 1
    cmd_tq, cmd_wob = 0.0, 0.0
    if _torque_lagged(c) or _wob_lagged(c):
        cmd_tq, cmd_wob = _commands(y0, t0, c, nd)
    ia = 2 * nd + N_ACC  # the actuator states: the mid-step ones serve stages 2 and 3, the end ones 4 and out
    _rhs(y0, t0, phase, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)
    for i in range(ns):
        tmp[i] = y0[i] + 0.5 * h * k1[i]
    _set_actuators(tmp, y0, 0.5 * h, cmd_tq, cmd_wob, c, nd)
    act_tq, act_wob = tmp[ia], tmp[ia + 1]
    _rhs(tmp, t0 + 0.5 * h, phase, c, lw, k_el, m_off, cp, inv, alpha, k2, r, g)
    for i in range(ns):
        tmp[i] = y0[i] + 0.5 * h * k2[i]
    tmp[ia], tmp[ia + 1] = act_tq, act_wob
    _rhs(tmp, t0 + 0.5 * h, phase, c, lw, k_el, m_off, cp, inv, alpha, k3, r, g)
    for i in range(ns):
        tmp[i] = y0[i] + h * k3[i]
    _set_actuators(tmp, y0, h, cmd_tq, cmd_wob, c, nd)
    act_tq, act_wob = tmp[ia], tmp[ia + 1]
    _rhs(tmp, t0 + h, phase, c, lw, k_el, m_off, cp, inv, alpha, k4, r, g)
    for i in range(ns):
        out[i] = y0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    out[ia], out[ia + 1] = act_tq, act_wob


@jit(_nrt=False)
def _event_g(y, t, phase, pslip, c, lw, k_el):
    """Event function: slipping -> p w_b (zero when the bit stops); stuck -> |T| - a2 WOB (> 0 releases)."""
    nd = k_el.shape[0] + 1
    if phase != 0:
        return pslip * y[2 * nd - 1]
    tq, wob, a1, a2, beta = _controls(y, t, c, lw, nd)
    return _stick_margin(_string_torque(y, k_el), wob, a2)


@jit(_nrt=False)
def _release_direction(y, t, c, lw, k_el, m_off, cp, inv, alpha, dy, r, g):
    """Direction +-1 in which a bit at rest would break free, or 0 if it stays stuck."""
    nd = k_el.shape[0] + 1
    tq, wob, a1, a2, beta = _controls(y, t, c, lw, nd)
    ts = _string_torque(y, k_el)
    if _stick_margin(ts, wob, a2) <= 0.0:
        return 0
    p = 1 if ts > 0.0 else -1
    _rhs(y, t, p, c, lw, k_el, m_off, cp, inv, alpha, dy, r, g)
    if p * dy[2 * nd - 1] > 0.0:
        return p
    return 0


@jit(_nrt=False)
def _outputs(y, t, phase, c, lw, k_el, out):
    """The recorded channels (``OUTPUT_NAMES``) of one system at state y into ``out``."""
    nd = k_el.shape[0] + 1
    tq, wob, a1, a2, beta = _controls(y, t, c, lw, nd)
    mode = y[2 * nd + N_ACC + N_ACT]
    if mode < 0.0:  # anti-reverse overpowered: the drive at its rating
        tq = c[C_TORQUE_MAX]
    elif mode > 0.0:  # anti-reverse holding the table
        tq = y[2 * nd + N_ACC + N_ACT + 1]
    if phase == 0:  # held bit: the reaction balances the string torque T, up to a2 WOB (eq. 2)
        lim = a2 * wob
        tb = min(max(_string_torque(y, k_el), -lim), lim)
    else:
        tb = _slip_torque(phase, y[2 * nd - 1], wob, a1, a2, beta)
    out[O_TIME] = t
    out[O_OMEGA_BIT] = y[2 * nd - 1]
    out[O_OMEGA_TABLE] = y[nd]
    out[O_TORQUE_TABLE] = tq
    out[O_TORQUE_BIT] = tb
    out[O_WOB] = wob
    out[O_STUCK] = 1.0 if phase == 0 else 0.0
    out[O_ANGLE_ERROR] = c[C_OMEGA_REF] * t - y[0]
    out[O_TWIST] = y[0] - y[nd - 1]


@jit(_nrt=False)
def _table_g(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, dy, r, g):
    """Anti-reverse event function, > 0 while the table's mode lasts: free -> w_t; reversing -> -w_t; held ->
    min(T_hold - T_a, T_max - T_hold) (the drive's holding torque above its own, and the rating's margin)."""
    nd = k_el.shape[0] + 1
    mode = y[2 * nd + N_ACC + N_ACT]
    if mode == TABLE_FREE:
        return y[nd]
    if mode < 0.0:
        return -y[nd]
    t_hold, _tb = _rhs(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, dy, r, g)
    t_own = _controls(y, t, c, lw, nd)[0]
    return min(t_hold - t_own, c[C_TORQUE_MAX] - t_hold)


@jit(_nrt=False)
def _table_at_rest(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, dy, r, g):
    """The anti-reverse drive's mode for a table at rest (w_t = 0 in y): held while it takes a holding
    torque above the drive's own and within the rating; free if the drive's own torque keeps it from
    reversing; reversing (the drive at its rating) otherwise. Sets the mode and holding torque of y."""
    nd = k_el.shape[0] + 1
    im = 2 * nd + N_ACC + N_ACT
    y[im] = TABLE_HELD
    t_hold, _tb = _rhs(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, dy, r, g)
    t_own = _controls(y, t, c, lw, nd)[0]
    y[im + 1] = 0.0
    if t_hold - t_own <= 0.0:
        y[im] = TABLE_FREE
    elif t_hold <= c[C_TORQUE_MAX]:
        y[im + 1] = t_hold
    else:
        y[im] = TABLE_REVERSING


@jit(_nrt=False)
def _locate(table, y, t, remaining, phase, pslip, g0, g1, c, lw, k_el, m_off, cp, inv, alpha, ylo, k1, k2, k3, k4,
            tmp, r, g):
    """The event time in (0, remaining] of the bit's event function (``table`` False: :func:`_event_g`) or the
    table's (:func:`_table_g`), by Illinois regula falsi on re-integrated steps; returns the bracket's end on
    the side where the event has happened."""
    a, fa = 0.0, g0
    b, fb = remaining, g1
    side = 0
    h = b
    for _it in range(_ROOT_ITERS):
        h = (a * fb - b * fa) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (a < h < b):
            h = 0.5 * (a + b)
        _rk4(y, t, h, phase, c, lw, k_el, m_off, cp, inv, alpha, ylo, k1, k2, k3, k4, tmp, r, g)
        if table:
            fh = _table_g(ylo, t + h, phase, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)
        else:
            fh = _event_g(ylo, t + h, phase, pslip, c, lw, k_el)
        if (fh < 0.0) == (fb < 0.0):
            b, fb = h, fh
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = h, fh
            if side == 1:
                fb *= 0.5
            side = 1
        if b - a < _ROOT_TOL_S or fh == 0.0:
            break
    return b


@jit(_nrt=False)
def _advance_one(y, phase, t, n_steps, dt, c, lw, k_el, m_off, cp, inv, alpha, rec, rec_every, work):
    """Advance one system by n_steps fixed steps of dt, handling stick/slip events (and the anti-reverse
    drive's, with ``C_ANTI_REVERSE``). Returns (phase, t, ok)."""
    ns = y.shape[0]
    nd = k_el.shape[0] + 1
    im = 2 * nd + N_ACC + N_ACT
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    y1 = work[5]
    ylo = work[6]
    r = work[7]
    g = work[8]
    anti_reverse = c[C_ANTI_REVERSE] != 0.0
    if not anti_reverse and y[im] != TABLE_FREE:  # the drive was switched off: the table is free
        y[im] = TABLE_FREE
        y[im + 1] = 0.0
    nrec = 0
    for step in range(n_steps):
        remaining = dt
        for _ev in range(_MAX_EVENTS_PER_STEP):
            if phase == 0:
                p = _release_direction(y, t, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)
                if p != 0:
                    phase = p
            if anti_reverse:
                if y[im] == TABLE_FREE and y[nd] <= 0.0:  # a free table at rest or turning backwards
                    if y[nd] < 0.0:
                        y[im] = TABLE_REVERSING
                    else:
                        _table_at_rest(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)
                elif y[im] == TABLE_HELD and _table_g(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g) < 0.0:
                    _table_at_rest(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)  # new inputs let go
            pslip = phase
            g0 = _event_g(y, t, phase, pslip, c, lw, k_el)
            _rk4(y, t, remaining, phase, c, lw, k_el, m_off, cp, inv, alpha, y1, k1, k2, k3, k4, tmp, r, g)
            g1 = _event_g(y1, t + remaining, phase, pslip, c, lw, k_el)
            crossed = (g1 < 0.0) if phase != 0 else (g0 <= 0.0 and g1 > 0.0)
            crossed_table = False
            gt0, gt1 = 0.0, 0.0
            if anti_reverse:
                gt1 = _table_g(y1, t + remaining, phase, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)
                crossed_table = gt1 < 0.0
                if crossed_table:
                    gt0 = _table_g(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)
            if not crossed and not crossed_table:
                for i in range(ns):
                    y[i] = y1[i]
                t += remaining
                break
            b = remaining
            if crossed:
                b = _locate(False, y, t, remaining, phase, pslip, g0, g1, c, lw, k_el, m_off, cp, inv, alpha, ylo,
                            k1, k2, k3, k4, tmp, r, g)
            table_event = False
            if crossed_table:
                bt = _locate(True, y, t, remaining, phase, pslip, gt0, gt1, c, lw, k_el, m_off, cp, inv, alpha,
                             ylo, k1, k2, k3, k4, tmp, r, g)
                if not crossed or bt < b:
                    b = bt
                    table_event = True
            # land just past the event: integrate to b (the side where the event has happened)
            _rk4(y, t, b, phase, c, lw, k_el, m_off, cp, inv, alpha, ylo, k1, k2, k3, k4, tmp, r, g)
            for i in range(ns):
                y[i] = ylo[i]
            t += b
            remaining -= b
            if table_event:
                y[nd] = 0.0  # the table has come to rest (or is held at rest)
                _table_at_rest(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)
            elif phase != 0:
                y[2 * nd - 1] = 0.0  # the bit has come to rest
                phase = _release_direction(y, t, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)
            else:
                p = _release_direction(y, t, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)
                if p != 0:
                    phase = p
            if remaining <= 1e-12:
                break
        finite = True
        for i in range(ns):
            if not np.isfinite(y[i]):
                finite = False
        if not finite:
            return phase, t, False
        if anti_reverse and y[im] == TABLE_HELD:  # the holding torque at the step's end state (outputs)
            y[im + 1] = _rhs(y, t, phase, c, lw, k_el, m_off, cp, inv, alpha, k1, r, g)[0]
        if rec_every > 0 and (step + 1) % rec_every == 0:
            _outputs(y, t, phase, c, lw, k_el, rec[nrec])
            nrec += 1
    return phase, t, True


@jit
def _advance_range(lo, hi, state, phase, t, status, ctrl, law, k_el, m_off, cp, inv, alpha, dt, n_steps,
                   rec, rec_every):
    ns = state.shape[1]
    work = np.empty((9, ns))
    for b in range(lo, hi):
        if status[b] != STATUS_OK:
            continue
        ph, tb, ok = _advance_one(state[b], phase[b], t[b], n_steps, dt, ctrl[b], law[b], k_el, m_off, cp,
                                  inv, alpha, rec[b], rec_every, work)
        phase[b] = ph
        t[b] = tb
        if not ok:
            status[b] = STATUS_NONFINITE


@jit
def _advance_serial(state, phase, t, status, ctrl, law, k_el, m_off, cp, inv, alpha, dt, n_steps, rec,
                    rec_every):
    _advance_range(0, state.shape[0], state, phase, t, status, ctrl, law, k_el, m_off, cp, inv, alpha, dt,
                   n_steps, rec, rec_every)


@jit(parallel=True)
def _advance_parallel(state, phase, t, status, ctrl, law, k_el, m_off, cp, inv, alpha, dt, n_steps, rec,
                      rec_every, n_chunks):
    nb = state.shape[0]
    for ch in prange(n_chunks):
        lo = ch * nb // n_chunks
        hi = (ch + 1) * nb // n_chunks
        _advance_range(lo, hi, state, phase, t, status, ctrl, law, k_el, m_off, cp, inv, alpha, dt,
                       n_steps, rec, rec_every)


@jit
def _outputs_batch(state, phase, t, ctrl, law, k_el, out):
    for b in range(state.shape[0]):
        _outputs(state[b], t[b], phase[b], ctrl[b], law[b], k_el, out[b])


# --------------------------------------------------------------------------------------------------
# Python API

PARALLEL_MIN_BATCH = 32


def advance(
    sp: StringPack,
    state: np.ndarray,
    phase: np.ndarray,
    t: np.ndarray,
    status: np.ndarray,
    ctrl: np.ndarray,
    law: np.ndarray,
    dt: float,
    n_steps: int,
    rec: np.ndarray | None = None,
    rec_every: int = 0,
    parallel: bool | None = None,
) -> None:
    """Advance every system in place by ``n_steps`` steps of ``dt`` seconds with ``ctrl`` held.

    The actuator flag columns of ``ctrl`` are (re)derived first (:func:`set_actuator_flags`).

    With ``rec`` of shape (B, n_steps // rec_every, N_OUT) and ``rec_every`` > 0, the outputs
    (``OUTPUT_NAMES``) are written every ``rec_every`` steps. Systems whose ``status`` is not 0 are skipped.
    """
    nb = state.shape[0]
    _check_rows(state, ctrl, law)
    set_actuator_flags(ctrl)
    if rec is None or rec_every <= 0:
        rec_arr, rec_every = np.zeros((nb, 0, N_OUT)), 0
    else:
        rec_arr = rec
    if parallel is None:
        parallel = nb >= PARALLEL_MIN_BATCH
    if parallel:
        from numba import get_num_threads

        n_chunks = min(nb, 8 * get_num_threads())
        _advance_parallel(state, phase, t, status, ctrl, law, sp.k_el, sp.m_off, sp.cp, sp.inv, sp.alpha,
                          dt, n_steps, rec_arr, rec_every, n_chunks)
    else:
        _advance_serial(state, phase, t, status, ctrl, law, sp.k_el, sp.m_off, sp.cp, sp.inv, sp.alpha, dt,
                        n_steps, rec_arr, rec_every)


def _check_rows(state, ctrl, law) -> None:
    """The compiled code does not check bounds (and writes the eq. (6) memo into ``law``): refuse rows of
    the wrong shape with one clear line instead of reading or writing past them."""
    nb = state.shape[0]
    for name, a, cols in (("ctrl", ctrl, N_CTRL), ("law", law, N_LAW)):
        if a.shape != (nb, cols):
            raise ValueError(f"{name} must have shape ({nb}, {cols}) (kernel.N_{name.upper()} columns per "
                             f"system), got {a.shape}")


def set_actuator_flags(ctrl: np.ndarray) -> np.ndarray:
    """Fill the flag columns of ``ctrl`` rows (shape (N_CTRL,) or (B, N_CTRL)) from their lag and slew
    columns: 1.0 where the actuator has a lag or a slew limit, else 0.0. Returns ``ctrl``."""
    c = ctrl.reshape(-1, N_CTRL)
    c[:, C_TORQUE_LAGGED] = (c[:, C_TORQUE_TAU] > 0.0) | (c[:, C_TORQUE_SLEW] < np.inf)
    c[:, C_WOB_LAGGED] = (c[:, C_WOB_TAU] > 0.0) | (c[:, C_WOB_SLEW] < np.inf)
    return ctrl


def outputs(sp: StringPack, state, phase, t, ctrl, law, out: np.ndarray | None = None) -> np.ndarray:
    """Outputs (``OUTPUT_NAMES``) of every system at its current state, shape (B, N_OUT)."""
    _check_rows(state, ctrl, law)
    if out is None:
        out = np.empty((state.shape[0], N_OUT))
    _outputs_batch(state, phase, t, ctrl, law, sp.k_el, out)
    return out


def n_state(n_dof: int) -> int:
    """Length of a system's state: u, v (n_dof each), the energy accumulators, the actuator states, the
    anti-reverse drive's table mode and holding torque."""
    return 2 * n_dof + N_ACC + N_ACT + N_TABLE


def i_torque_applied(n_dof: int) -> int:
    """Index in the state of the applied table torque, N m (the top drive's output; used with a lag)."""
    return 2 * n_dof + N_ACC


def i_table_mode(n_dof: int) -> int:
    """Index in the state of the anti-reverse drive's table mode (``TABLE_FREE``, ``TABLE_HELD``,
    ``TABLE_REVERSING``)."""
    return 2 * n_dof + N_ACC + N_ACT


def i_table_hold(n_dof: int) -> int:
    """Index in the state of the anti-reverse drive's holding torque, N m (0 unless the table is held)."""
    return 2 * n_dof + N_ACC + N_ACT + 1


def i_wob_applied(n_dof: int) -> int:
    """Index in the state of the applied WOB, N (the hook load's output; used with a lag)."""
    return 2 * n_dof + N_ACC + 1
