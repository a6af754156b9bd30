"""Model-based rival: a switched Kalman filter of the downhole state from the surface measurements, and LQR
state feedback designed on the linearised FE model (``observer-lqr``).

Every other classical baseline is model-free. This one is what a control engineer builds from the model of
the paper (Monteiro & Trindade 2017, eq. 1-2, 6): estimate the string and bit from what the rig measures at
the surface, and feed the estimate back through a gain that is optimal for the linearised string.

**Model** (all from :mod:`drill_env.fe` and :mod:`drill_env.params`, nothing fitted). In deviation
coordinates from a rigid rotation at w_ref, x = u - w_ref t 1 and e = v - w_ref 1 (n = n_elements + 1 nodes;
K 1 = D 1 = 0, so the string's equations keep their form), eq. (1) reads

    x' = e,    M e' = -K x - D e + e_0 T_t - e_n T_b,       D = alpha K,                         (1)

with the bit-rock law of eq. (2) while the bit slips, T_b = [a1 + (a2 - a1) exp(-beta w_b)] WOB, a1, a2,
beta from eq. (6) of the WOB (the env's default law; Table 2's constants with ``friction_source="table2"``).
Its slope at the operating point is the negative damping c = dT_b/dw_b = -(a2 - a1) beta exp(-beta w_ref)
WOB_ref (-131 .. -364 N m s/rad at 100 .. 160 kN, 100 rpm; physics notes), so the *linearised* slip model
replaces e_n T_b by T_b0 + c e_n. While the bit sticks (eq. 2: w_b = 0 while |T| <= a2 WOB, T = (GJ/L_e)
(u_{n-1} - u_n)) the bit row is removed: e_n = -w_ref is held and M_ff e_f' = -(K x)_f - (D e)_f + e_0 T_t.
Both models are discretised exactly for a held input at the control tick h (matrix exponential).

**Observer** (state z = [x, e, d], 2n + 1 entries; d a slowly varying bit-torque offset, T_ref units, that
absorbs a wrong friction law -- the rig scales a1, a2, beta by up to +-15 %). Measured: the table angle
deviation x_0 = -(w_ref t - theta_t) (observation channel 3) and the table speed deviation e_0 (channel 1):
exactly the surface channels the env provides, nothing downhole. The prediction runs the nonlinear eq. (2)
at the estimated bit speed and the measured WOB (channel 5), held over the tick, in the slip or the stick
model; the estimate switches slip -> stick when the predicted bit speed crosses zero with the string torque
below a2 WOB, stick -> slip when the estimated string torque exceeds a2 WOB. The correction is a steady-state
Kalman gain of each model (scipy's discrete Riccati solver; in the stick model the held bit speed and d are
not corrected), for process noise of standard deviation ``observer_ratio`` x (0.02, 0.1) T_ref on the table
and bit torques and 0.02 T_ref per tick on d, and measurement noise 1 % of w_ref (speed) and of w_ref x 1 s
(angle) -- the rig's sensor noise, also used on the noiseless v0. The table torque the observer feeds in is
the policy's own command, clipped to the drive's [0, T_max] and passed through the env's nominal top-drive
lag and slew limit (none on v0). With a measurement delay of d_s ticks (the rig's 2) the filter estimates
the state d_s ticks ago and predicts it to now with the commands sent since.

**State feedback** (LQR, eq. numbers of this docstring). On the linearised slip model (1) -- with the top
drive's torque lag as an extra state where the env has one -- the discrete LQR gain K minimises

    sum_k [ (e_n / w_ref)^2 + q_i (x_0 / (w_ref 1 s))^2 + (T_t - T_ss)^2 r / (Z w_ref)^2 ]           (2)

(Z = J_p sqrt(G rho), so Z w_ref is the torque of a matched damper at w_ref; a weight of 1e-6 on every
other speed keeps the Riccati problem regular): the bit-speed deviation, which J of eq. (5) integrates,
against the torque effort. The weight q_i on the table angle deviation x_0 (the integral of the table speed
error, measured directly) is the integral action that makes the table track w_ref on average whatever the
model's error. The law is

    T_t = T_ss - K (z - z_ss(T_ss)),    T_ss = T_b(w_ref, WOB) + d_hat,                            (3)

z_ss the static twist that carries T_ss down the string (x_0 = 0, e = 0). The gain is **scheduled** on the
operating point: K and the Kalman gains are recomputed (and cached) for every (w_ref, WOB_ref) an episode
draws, through the slope c above.

**No reverse rotation.** Rigs forbid the table turning backwards, and the drive can only push (T_t >= 0):
after a stick the unwinding string can drag a table at zero drive torque backwards. The command is
therefore never below the torque that holds the estimated table speed at or above ``min_table_rpm``
against the estimated string torque at the top, with the time constant tau_g = 0.2 s (:data:`GUARD_TAU_S`,
longer than the rig's 80 ms torque lag plus 20 ms delay); the default floor, 5 rpm, is a margin for what (G)
neglects (the consistent mass's coupling to node 1, damping):

    T_t >= clip((GJ/L_e)(x_0 - x_1), 0, a2 WOB) + M_00 (w_min - w_t_hat) / tau_g                      (G)

The estimated string torque is bounded by what a held bit can resist, a2 WOB: with the friction law off by
the rig's randomization the estimate can go wrong, and an unbounded (G) then spun the table up itself (one
randomized 160 kN rig episode ran away to 20 000 bit rpm before the bound).

**Start** (``startup``, read from the env by ``for_env``). On the paper's on-bottom start the prior is its
initial state: free rotation at the measured table speed, untwisted. After the off-bottom start-up
(:mod:`drill_env.startup`) the string is wound up and the bit slowed or held; the prior (P) is then built
from the first observation alone: every node at the measured table speed, the static twist that carries the
measured table torque T_0 down the string (x = x_0 1 + T_0 x_s, K x_s = e_0 - e_n), and the bit held
(e_n = -w_ref) if T_0 exceeds what the slipping bit of eq. (2) resists at the table's speed and a2 WOB can
hold it. The integral action then counts from the episode's start (x_0 measured against the first angle
error): the policy does not catch up the angle the start-up lost (J of eq. 5 sees the bit speed only).

**Runaway protection** (both starts). The offset d is bounded by ``OFFSET_BOUND`` a2 WOB; an estimate with
the bit above ``RUNAWAY_FRAC`` w_ref or a string torque on the bit above ``RUNAWAY_FRAC`` a2 WOB (R) restarts
from (P) on the current measurements (``resets`` counts them); and the command never exceeds the ceiling

    T_t <= clip((GJ/L_e)(x_0 - x_1), 0, a2 WOB) + M_00 (3 w_ref - w_t_hat) / tau_g                   (C)

(``TABLE_CEILING_FRAC`` = 3, the env's overspeed cost level): the drive does not push the table above
3 w_ref (an unwinding string can still drag it faster at zero drive torque).

**WOB**: the dynamic WOB of eq. (4) on the *estimated bit* speed, WOB = WOB_ref + K_w (w_b_hat - w_ref),
clipped to the env's +-``wob_offset_frac`` WOB_ref (K_w = ``kw`` in kN s/rad; 0 holds WOB_ref). It lowers
the WOB, and with it a2 WOB, while the bit is stuck or slow.

**Knobs** (floats, or arrays of shape (B,) for one design per batch row): ``torque_weight`` r,
``integral_weight`` q_i, ``observer_ratio`` and ``kw``. :mod:`baselines.observer_lqr_tuning` tunes them per
scenario (``observer-lqr-tuned``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from drill_env.fe import assemble
from drill_env.params import (
    EQ6_WOB_RANGE_KN,
    LIMITS,
    RPM_TO_RAD_S,
    TABLE2_FRICTION,
    DrillString,
    Limit,
    friction_eq6,
)
from drill_env.startup import check_startup

from .impedance import characteristic_impedance
from .policies import Surface, SurfacePolicy, check_param

#: The knobs' allowed ranges (dimensionless weights; kw in the paper's kN s/rad).
KNOB_LIMITS = {
    "torque_weight": Limit(0.0, 1e6, lo_open=True),
    "integral_weight": Limit(0.0, 1e6, lo_open=True),
    "observer_ratio": Limit(0.0, 1e3, lo_open=True),
    "kw": LIMITS["kw_kns"],
}
#: The untuned design (``observer-lqr``).
DEFAULT_KNOBS = {"torque_weight": 1.0, "integral_weight": 0.01, "observer_ratio": 1.0, "kw": 0.0}
#: Relative standard deviations of the observer's noise model (see the module docstring).
PROCESS_TABLE, PROCESS_BIT, PROCESS_OFFSET = 0.02, 0.1, 0.02
MEASUREMENT_REL = 0.01
#: Time constant of the no-reverse guard (G), s: longer than the rig's torque lag and delay.
GUARD_TAU_S = 0.2
#: The guard's floor, rpm: a margin above zero for what (G) neglects (the mass coupling to node 1, damping).
DEFAULT_MIN_TABLE_RPM = 5.0
#: Bound on the bit-torque offset d, in units of a2 WOB (the rig's friction is off by at most +-15 %).
OFFSET_BOUND = 0.5
#: (R): an estimated bit speed above RUNAWAY_FRAC w_ref, or a string torque on the bit above RUNAWAY_FRAC a2 WOB,
#: is outside the physical range (stick-slip peaks are 2-3 w_ref); the estimate restarts from the measurements.
RUNAWAY_FRAC = 5.0
#: (C): the drive never pushes the table above TABLE_CEILING_FRAC w_ref.
TABLE_CEILING_FRAC = 3.0
#: Weight on the speeds the cost (2) does not name (keeps the Riccati problem regular).
SPEED_REGULARISATION = 1e-6


def _zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of x' = A x + B u for u held over h: (Phi, Gamma)."""
    from scipy.linalg import expm

    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = a, b
    e = expm(big * h)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True)
class StringModel:
    """The FE string of eq. (1) in deviation coordinates, discretised at the tick h (slip and stick models).

    State z = [x (n), e (n), d]: ``phi_slip``, ``phi_stick`` (2n + 1, 2n + 1); the table-torque input
    ``g_table`` (2n + 1,) of each; the bit-torque input ``g_bit`` (2n + 1,) of the slip model (N m).
    """

    n: int
    h: float
    k_bit: float  #: GJ/L_e of the bit element, N m/rad
    a_cont: np.ndarray  #: continuous slip A (2n, 2n), bit friction not included
    b_table: np.ndarray  #: continuous B of T_t (2n,)
    b_bit: np.ndarray  #: continuous B of T_b (2n,), sign included (-e_n M^-1)
    static_twist: np.ndarray  #: x of the static string carrying 1 N m (x_0 = 0), (n,)
    phi_slip: np.ndarray
    g_table_slip: np.ndarray
    g_bit_slip: np.ndarray
    phi_stick: np.ndarray
    g_table_stick: np.ndarray
    impedance: float  #: Z = J_p sqrt(G rho), N m s
    k_table: float  #: GJ/L_e of the top element, N m/rad
    inertia_table_node: float  #: M[0, 0], the table node's inertia (J_t + rho J L_e / 3), kg m^2

    @property
    def i_bit_speed(self) -> int:
        return 2 * self.n - 1

    @property
    def i_offset(self) -> int:
        return 2 * self.n


def string_model(string: DrillString, h: float) -> StringModel:
    """:class:`StringModel` of ``string`` at tick ``h`` (s)."""
    fe = assemble(string)
    m, k = fe.mass.dense(), fe.stiffness.dense()
    d = string.damping_alpha * k
    n = m.shape[0]
    minv = np.linalg.inv(m)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n], a[n:, n:] = -minv @ k, -minv @ d
    e0, en = np.eye(n)[0], np.eye(n)[-1]
    bt = np.concatenate([np.zeros(n), minv @ e0])
    bb = np.concatenate([np.zeros(n), -minv @ en])
    phi, g = _zoh(a, np.stack([bt, bb], axis=1), h)
    nz = 2 * n + 1
    phi_slip = np.eye(nz)
    phi_slip[:-1, :-1] = phi
    # stick: the bit row removed, e_n held (its derivative 0); M_ff e_f' = -(K x)_f - (D e)_f + e_0 T_t
    f = np.arange(n - 1)
    mff_inv = np.linalg.inv(m[np.ix_(f, f)])
    a_s = np.zeros((2 * n, 2 * n))
    a_s[:n, n:] = np.eye(n)
    a_s[n + f, :n] = -mff_inv @ k[f, :]
    a_s[n + f, n:] = -mff_inv @ d[f, :]
    bts = np.zeros(2 * n)
    bts[n + f] = mff_inv @ e0[f]
    phi_s, g_s = _zoh(a_s, bts[:, None], h)
    phi_stick = np.eye(nz)
    phi_stick[:-1, :-1] = phi_s
    twist = np.zeros(n)
    twist[1:] = np.linalg.solve(k[1:, 1:], -en[1:])  # K x = (e_0 - e_n) T with x_0 = 0, T = 1 N m
    pad = np.zeros(1)
    return StringModel(
        n=n, h=h, k_bit=float(fe.element_stiffness[-1]), a_cont=a, b_table=bt, b_bit=bb, static_twist=twist,
        phi_slip=phi_slip, g_table_slip=np.concatenate([g[:, 0], pad]), g_bit_slip=np.concatenate([g[:, 1], pad]),
        phi_stick=phi_stick, g_table_stick=np.concatenate([g_s[:, 0], pad]),
        impedance=characteristic_impedance(string), k_table=float(fe.element_stiffness[0]),
        inertia_table_node=float(m[0, 0]))


def friction(wob: np.ndarray, coeffs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a1, a2, beta) of eq. (6) at the WOB (N, clamped to the fit's range as the kernel does), or the
    constant rows ``coeffs`` (B, 3) of Table 2."""
    if coeffs is not None:
        return coeffs[:, 0], coeffs[:, 1], coeffs[:, 2]
    w = np.clip(np.asarray(wob, dtype=float) * 1e-3, *EQ6_WOB_RANGE_KN)
    return friction_eq6(w)


def bit_torque(omega_bit, wob, coeffs=None) -> np.ndarray:
    """Eq. (2) while slipping forward: [a1 + (a2 - a1) exp(-beta |w_b|)] WOB, N m."""
    a1, a2, beta = friction(wob, coeffs)
    return (a1 + (a2 - a1) * np.exp(-beta * np.abs(omega_bit))) * wob


def bit_slope(omega_ref: float, wob_ref: float, coeffs=None) -> float:
    """c = dT_b/dw_b at (w_ref, WOB_ref), N m s/rad: the velocity weakening of eq. (2)/(6) (negative)."""
    a1, a2, beta = friction(np.array([wob_ref]), None if coeffs is None else np.asarray(coeffs)[None, :])
    return float(-(a2 - a1)[0] * beta[0] * np.exp(-beta[0] * omega_ref) * wob_ref)


@dataclass(frozen=True)
class Design:
    """The gains of one operating point and knob set."""

    gain: np.ndarray  #: LQR K on [x, e] (2n,), N m per unit state
    gain_lag: float  #: K on the applied-torque state (0 without a torque lag)
    gain_ss: float  #: K z_ss(1 N m): T_t = T_ss (1 + gain_ss + gain_lag) - K z - K_lag T_a
    kalman_slip: np.ndarray  #: (2n + 1, 2) posterior gain on [x_0, e_0]
    kalman_stick: np.ndarray  #: (2n + 1, 2)
    slope: float  #: c, N m s/rad
    closed_loop: np.ndarray  #: eigenvalues of the LQR closed loop on its design model


def linearised(model: StringModel, slope: float) -> np.ndarray:
    """Continuous slip A (2n, 2n) with the bit torque linearised, T_b ~ T_b0 + c e_n (c = ``slope``)."""
    n = model.n
    return model.a_cont + slope * np.outer(model.b_bit, np.eye(2 * n)[2 * n - 1])


def lqr_gain(model: StringModel, omega_ref: float, slope: float, *, torque_weight: float, integral_weight: float,
             torque_lag_s: float = 0.0) -> tuple[np.ndarray, float, float, np.ndarray]:
    """(K on [x, e], K on the applied torque, K z_ss(1 N m), closed-loop eigenvalues) of cost (2)."""
    from scipy.linalg import solve_discrete_are

    n, h = model.n, model.h
    t_ref = model.impedance * omega_ref
    a_lin = linearised(model, slope)
    nx = 2 * n
    if torque_lag_s > 0.0:  # the top drive's lag as a state: T_a' = (T_cmd - T_a) / tau
        a_d = np.zeros((nx + 1, nx + 1))
        a_d[:nx, :nx], a_d[:nx, nx] = a_lin, model.b_table
        a_d[nx, nx] = -1.0 / torque_lag_s
        b_d = np.zeros(nx + 1)
        b_d[nx] = 1.0 / torque_lag_s
    else:
        a_d, b_d = a_lin, model.b_table
    phi, gam = _zoh(a_d, b_d[:, None], h)
    nd = phi.shape[0]
    # scaled coordinates: angles per (w_ref 1 s), speeds per w_ref, torques per T_ref
    scale = np.concatenate([np.full(nx, omega_ref), np.full(nd - nx, t_ref)])
    phi_s = phi * (1.0 / scale)[:, None] * scale[None, :]
    gam_s = gam * t_ref / scale[:, None]
    q = np.zeros(nd)
    q[n:] = SPEED_REGULARISATION  # the other speeds (and the applied torque)
    q[nx - 1] = 1.0  # the bit speed deviation
    q[0] = integral_weight  # the table angle deviation
    r = np.array([[torque_weight]])
    p = solve_discrete_are(phi_s, gam_s, np.diag(q), r)
    k_s = np.linalg.solve(r + gam_s.T @ p @ gam_s, gam_s.T @ p @ phi_s)[0]
    k = t_ref * k_s / scale
    closed = np.linalg.eigvals(phi - gam @ k[None, :])
    gain = k[:nx]
    return gain, (float(k[nx]) if nd > nx else 0.0), float(gain[:n] @ model.static_twist), closed


def kalman_gains(model: StringModel, omega_ref: float, slope: float, *,
                 observer_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state posterior Kalman gains (slip, stick), each (2n + 1, 2) on y = [x_0, e_0] in SI."""
    n, h = model.n, model.h
    nx, nz = 2 * n, 2 * n + 1
    t_ref = model.impedance * omega_ref
    zs = np.concatenate([np.full(nx, omega_ref), [1.0]])  # scaled coordinates; d is already in T_ref units
    a_lin_d, g_lin = _zoh(linearised(model, slope), np.stack([model.b_table, model.b_bit], axis=1), h)
    phi_k = np.eye(nz)
    phi_k[:nx, :nx] = a_lin_d
    phi_k[:nx, nx] = g_lin[:, 1] * t_ref  # d enters as a bit torque
    phi_k = phi_k / zs[:, None] * zs[None, :]
    gw = np.zeros((nz, 3))  # process noise: table torque, bit torque (T_ref units), the drift of d
    gw[:nx, 0] = g_lin[:, 0] * t_ref
    gw[:nx, 1] = g_lin[:, 1] * t_ref
    gw[nx, 2] = 1.0
    gw = gw / zs[:, None]
    w = (observer_ratio * np.array([PROCESS_TABLE, PROCESS_BIT, PROCESS_OFFSET])) ** 2
    qn = gw @ np.diag(w) @ gw.T
    cm = np.zeros((2, nz))
    cm[0, 0], cm[1, n] = 1.0, 1.0
    rn = np.diag([MEASUREMENT_REL**2, MEASUREMENT_REL**2])
    l_slip = _kalman(phi_k, cm, qn, rn) * zs[:, None]
    # stick: the held bit speed and the offset are known; filter the rest
    keep = np.array([i for i in range(nz) if i not in (nx - 1, nx)])
    phi_st = model.phi_stick / zs[:, None] * zs[None, :]
    gst = (model.g_table_stick * t_ref / zs)[:, None]
    qs = (observer_ratio * PROCESS_TABLE) ** 2 * (gst @ gst.T) + 1e-12 * np.eye(nz)
    l_st = np.zeros((nz, 2))
    l_st[keep] = _kalman(phi_st[np.ix_(keep, keep)], cm[:, keep], qs[np.ix_(keep, keep)], rn)
    # the gains act on measurements in SI: y_s = y / w_ref for both channels (angle per w_ref 1 s)
    return l_slip / omega_ref, l_st * zs[:, None] / omega_ref


def design(model: StringModel, omega_ref: float, wob_ref: float, *, torque_weight: float, integral_weight: float,
           observer_ratio: float, torque_lag_s: float = 0.0, coeffs=None) -> Design:
    """LQR (cost (2)) and Kalman gains at the operating point (module docstring)."""
    c = bit_slope(omega_ref, wob_ref, coeffs)
    gain, gain_lag, gain_ss, closed = lqr_gain(model, omega_ref, c, torque_weight=torque_weight,
                                               integral_weight=integral_weight, torque_lag_s=torque_lag_s)
    l_slip, l_stick = kalman_gains(model, omega_ref, c, observer_ratio=observer_ratio)
    return Design(gain=gain, gain_lag=gain_lag, gain_ss=gain_ss, kalman_slip=l_slip, kalman_stick=l_stick,
                  slope=c, closed_loop=closed)


def _kalman(phi: np.ndarray, c: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Steady-state posterior Kalman gain P C^T (C P C^T + R)^-1 of x+ = Phi x + w, y = C x + v."""
    from scipy.linalg import solve_discrete_are

    p = solve_discrete_are(phi.T, c.T, q, r)
    return p @ c.T @ np.linalg.inv(c @ p @ c.T + r)


class ObserverLQRPolicy(SurfacePolicy):
    """Switched Kalman filter + scheduled LQR on the FE model, from the surface channels (module docstring).

    Knobs (floats or arrays of shape (B,)): ``torque_weight`` r, ``integral_weight`` q_i, ``observer_ratio``,
    ``kw`` (kN s/rad). Env settings the design needs (``for_env`` reads them): ``friction_source``,
    ``torque_lag_s`` and ``torque_slew_knm_s`` (the nominal top drive), ``sensor_delay_ticks``.
    ``min_table_rpm``: the floor of the no-reverse guard (G), rpm (None: no guard).
    """

    delay_compensation = False  # the model's own prediction replaces the PI's half-tick correction

    def __init__(self, torque_weight=DEFAULT_KNOBS["torque_weight"], integral_weight=DEFAULT_KNOBS["integral_weight"],
                 observer_ratio=DEFAULT_KNOBS["observer_ratio"], kw=DEFAULT_KNOBS["kw"], *,
                 friction_source: str = "eq6", torque_lag_s: float = 0.0, torque_slew_knm_s: float = math.inf,
                 sensor_delay_ticks: int = 0, min_table_rpm: float | None = DEFAULT_MIN_TABLE_RPM,
                 startup: str = "on_bottom",
                 string: DrillString | None = None, **kwargs: Any):
        self.string = string or DrillString()
        kwargs.setdefault("inertia_table", self.string.inertia_table)
        super().__init__(**kwargs)
        for name, lim in KNOB_LIMITS.items():
            setattr(self, name, check_param(name, locals()[name], lim))
        if friction_source not in ("eq6", "table2"):
            raise ValueError(f"friction_source = {friction_source!r} is not allowed; allowed: 'eq6', 'table2'")
        self.friction_source = friction_source
        self.startup = check_startup(startup)
        self.torque_lag_s = LIMITS["lag_s"].check("torque_lag_s", torque_lag_s)
        if not (isinstance(torque_slew_knm_s, (int, float)) and torque_slew_knm_s > 0.0):
            raise ValueError(f"torque_slew_knm_s = {torque_slew_knm_s!r} is out of range; allowed: (0, inf]")
        self.torque_slew = float(torque_slew_knm_s) * 1e3
        self.sensor_delay_ticks = int(LIMITS["sensor_delay_ticks"].check("sensor_delay_ticks", sensor_delay_ticks))
        self.min_table_rpm = None if min_table_rpm is None else LIMITS["initial_rpm"].check("min_table_rpm",
                                                                                            min_table_rpm)
        self.min_table_speed = -math.inf if min_table_rpm is None else self.min_table_rpm * RPM_TO_RAD_S
        self.model = string_model(self.string, self.control_dt)
        self._lqr: dict[tuple, tuple] = {}
        self._kf: dict[tuple, tuple] = {}
        self._n = -1

    @classmethod
    def for_env(cls, env, **params: Any):
        cfg = env.unwrapped.config
        for k in ("friction_source", "torque_lag_s", "torque_slew_knm_s", "sensor_delay_ticks", "startup"):
            params.setdefault(k, getattr(cfg, k))
        return super().for_env(env, **params)

    def __repr__(self) -> str:
        return (f"ObserverLQRPolicy(torque_weight={self.torque_weight}, integral_weight={self.integral_weight}, "
                f"observer_ratio={self.observer_ratio}, kw={self.kw})")

    # ---------------------------------------------------------------------------------------------

    def knobs(self, row: int) -> dict[str, float]:
        return {k: float(np.asarray(getattr(self, k)).reshape(-1)[row] if np.ndim(getattr(self, k)) else
                         getattr(self, k)) for k in KNOB_LIMITS}

    def _coeffs(self, wob_ref: float):
        if self.friction_source != "table2":
            return None
        kn = min(TABLE2_FRICTION, key=lambda k: abs(k - wob_ref * 1e-3))  # the observation is float32
        if abs(kn - wob_ref * 1e-3) > 1e-3:
            raise ValueError(f"friction_source = 'table2' needs WOB_ref in {sorted(TABLE2_FRICTION)} kN, got "
                             f"{wob_ref * 1e-3:.6g} kN")
        return np.array(TABLE2_FRICTION[kn])

    def design_for(self, omega_ref: float, wob_ref: float, row: int = 0) -> Design:
        """The design of batch row ``row``'s knobs at (w_ref rad/s, WOB_ref N); its LQR and Kalman parts are
        cached separately (a knob grid shares the Kalman gains of one observer_ratio)."""
        kn = self.knobs(row)
        op = (round(omega_ref, 9), round(wob_ref, 6))
        c = bit_slope(omega_ref, wob_ref, self._coeffs(wob_ref))
        kl = (*op, kn["torque_weight"], kn["integral_weight"])
        if kl not in self._lqr:
            self._lqr[kl] = lqr_gain(self.model, omega_ref, c, torque_weight=kn["torque_weight"],
                                     integral_weight=kn["integral_weight"], torque_lag_s=self.torque_lag_s)
        kk = (*op, kn["observer_ratio"])
        if kk not in self._kf:
            self._kf[kk] = kalman_gains(self.model, omega_ref, c, observer_ratio=kn["observer_ratio"])
        gain, gain_lag, gain_ss, closed = self._lqr[kl]
        l_slip, l_stick = self._kf[kk]
        return Design(gain=gain, gain_lag=gain_lag, gain_ss=gain_ss, kalman_slip=l_slip, kalman_stick=l_stick,
                      slope=c, closed_loop=closed)

    def reset_rows(self, rows: np.ndarray, s: Surface, n: int) -> None:
        nz = 2 * self.model.n + 1
        nd = self.sensor_delay_ticks
        if self._n != n:
            rows = np.ones(n, dtype=bool)
            self._n = n
            self._z = np.zeros((n, nz))  # estimate at the measurements' time (nd ticks ago), prior
            self._stuck = np.zeros(n, dtype=bool)
            self._gain = np.zeros((n, nz - 1))
            self._gain_lag = np.zeros(n)
            self._gain_ss = np.zeros(n)
            self._l_slip = np.zeros((n, nz, 2))
            self._l_stick = np.zeros((n, nz, 2))
            self._applied = np.zeros(n)  # the observer's model of the applied torque now, N m
            self._hist = np.zeros((n, nd + 1))  # applied torque at the start of each of the last ticks
            self._hist_end = np.zeros((n, nd + 1))  # ... and at their end
            self._coeff_rows = np.full((n, 3), np.nan)
            self._angle0 = np.zeros(n)  # the angle error at the episode's start, rad
            self.resets = np.zeros(n, dtype=int)  # restarts of the estimate by (R) since the policy was built
        if not rows.any():
            return
        for b in np.flatnonzero(rows):
            d = self.design_for(float(s.omega_ref[b]), float(s.wob_ref[b]), int(b))
            self._gain[b], self._gain_lag[b], self._gain_ss[b] = d.gain, d.gain_lag, d.gain_ss
            self._l_slip[b], self._l_stick[b] = d.kalman_slip, d.kalman_stick
            cf = self._coeffs(float(s.wob_ref[b]))
            if cf is not None:
                self._coeff_rows[b] = cf
        if self.startup == "off_bottom":  # the integral action counts from the episode's start
            self._angle0[rows] = s.angle_error[rows]
        self._z[rows], self._stuck[rows] = self.prior(s, rows)
        self._applied[rows] = s.torque[rows]
        self._hist[rows] = s.torque[rows, None]
        self._hist_end[rows] = s.torque[rows, None]

    def prior(self, s: Surface, rows: np.ndarray, measured: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(z, stuck) of ``rows`` from the surface measurements alone: the paper's untwisted start, or with
        ``measured`` (default: off bottom) the wound string of (P) in the module docstring."""
        md = self.model
        m = md.n
        x0 = -(s.angle_error[rows] - self._angle0[rows])
        e0 = s.omega_table[rows] - s.omega_ref[rows]
        z = np.zeros((int(rows.sum()), 2 * m + 1))
        z[:, :m] = x0[:, None]  # free rotation at the table's speed ...
        z[:, m:2 * m] = e0[:, None]
        t0 = s.torque[rows]
        # ... untwisted at the paper's start; after the off-bottom start-up twisted to carry the measured torque
        wound = (t0 > 0.0) & ((self.startup == "off_bottom") if measured is None else measured)
        stuck = np.zeros(z.shape[0], dtype=bool)
        if wound.any():
            z[wound, :m] += t0[wound, None] * md.static_twist[None, :]
            # the bit held if the string carries more than the slipping bit at the table's speed would resist
            # (and no more than a2 WOB can hold)
            coeffs = None if self.friction_source != "table2" else self._coeff_rows[rows]
            a1, a2, beta = friction(s.wob[rows], coeffs)
            w_t = np.maximum(s.omega_table[rows], 0.0)
            slip = (a1 + (a2 - a1) * np.exp(-beta * w_t)) * s.wob[rows]
            stuck = wound & (t0 > slip) & (t0 <= a2 * s.wob[rows])
            z[stuck, md.i_bit_speed] = -s.omega_ref[rows][stuck]
        return z, stuck

    def _law_coeffs(self):
        return None if self.friction_source != "table2" else self._coeff_rows

    def _predict(self, z: np.ndarray, stuck: np.ndarray, torque: np.ndarray, wob: np.ndarray,
                 omega_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One tick of the switched model from z with the mean applied torque ``torque`` over it (the
        friction parameters of this tick's measured WOB ``wob``: ``self._fr``)."""
        md = self.model
        ib, io = md.i_bit_speed, md.i_offset
        a1, a2, beta = self._fr
        any_stuck = stuck.any()
        if not any_stuck or not stuck.all():
            tb = (a1 + (a2 - a1) * np.exp(-beta * np.abs(z[:, ib] + omega_ref))) * wob  # eq. (2), slipping
            tb += z[:, io] * (md.impedance * omega_ref)
            new = z @ md.phi_slip.T + torque[:, None] * md.g_table_slip + tb[:, None] * md.g_bit_slip
        if any_stuck:
            stick = z @ md.phi_stick.T + torque[:, None] * md.g_table_stick
            new = stick if stuck.all() else np.where(stuck[:, None], stick, new)
        ts = md.k_bit * (new[:, md.n - 2] - new[:, md.n - 1])  # string torque on the bit
        hold = a2 * wob
        stopped = ~stuck & (new[:, ib] + omega_ref <= 0.0)  # a forward slip ends at w_b = 0 ...
        new[stopped, ib] = -omega_ref[stopped]
        to_stick = stopped & (np.abs(ts) <= hold)  # ... and sticks unless the string torque breaks it free
        to_slip = stuck & (ts > hold)
        stuck = (stuck | to_stick) & ~to_slip
        return new, stuck

    def _correct(self, s: Surface) -> None:
        md = self.model
        y0 = -(s.angle_error - self._angle0) - self._z[:, 0]
        y1 = (s.omega_table - s.omega_ref) - self._z[:, md.n]
        nu = np.stack([y0, y1], axis=1)
        gain = np.where(self._stuck[:, None, None], self._l_stick, self._l_slip) if self._stuck.any() else self._l_slip
        self._z += np.einsum("bij,bj->bi", gain, nu)
        a2 = self._fr[1]
        ts = md.k_bit * (self._z[:, md.n - 2] - self._z[:, md.n - 1])
        self._stuck &= ts <= a2 * s.wob
        self._z[self._stuck, md.i_bit_speed] = -s.omega_ref[self._stuck]
        # the offset stands for a friction law off by the rig's +-15 %: bounded by OFFSET_BOUND a2 WOB
        lim = OFFSET_BOUND * a2 * s.wob / (md.impedance * s.omega_ref)
        self._z[:, md.i_offset] = np.clip(self._z[:, md.i_offset], -lim, lim)
        # an estimate outside the physical range (R) starts again from the measurements (P)
        w_b = self._z[:, md.i_bit_speed] + s.omega_ref
        lost = (~np.isfinite(self._z).all(axis=1) | (w_b > RUNAWAY_FRAC * s.omega_ref)
                | (np.abs(ts) > RUNAWAY_FRAC * a2 * s.wob))
        if lost.any():
            self._z[lost], self._stuck[lost] = self.prior(s, lost, measured=True)
            self.resets += lost

    def _actuate(self, cmd: np.ndarray) -> np.ndarray:
        """The nominal top drive: applied torque at the end of the tick under the held command (lag + slew)."""
        h = self.control_dt
        x = self._applied
        if self.torque_lag_s > 0.0:
            step = (cmd - x) * (1.0 - math.exp(-h / self.torque_lag_s))
        else:
            step = cmd - x
        if math.isfinite(self.torque_slew):
            step = np.clip(step, -self.torque_slew * h, self.torque_slew * h)
        return x + step

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """(z now, stuck now): the estimate predicted over the measurement delay (deviation coordinates)."""
        z, stuck = self._z.copy(), self._stuck.copy()
        nd = self.sensor_delay_ticks
        for j in range(1, nd + 1):  # the ticks since the measurement, with the torques applied over them
            tq = 0.5 * (self._hist[:, j] + self._hist_end[:, j])
            z, stuck = self._predict(z, stuck, tq, self._wob_now, self._wref_now)
        return z, stuck

    def feedback(self, s: Surface, z: np.ndarray) -> np.ndarray:
        """The LQR law (3) on the estimate z (deviation coordinates), N m (before the drive's clip)."""
        md = self.model
        t_ref = md.impedance * s.omega_ref
        a1, a2, beta = self._fr
        t_ss = (a1 + (a2 - a1) * np.exp(-beta * s.omega_ref)) * s.wob + z[:, md.i_offset] * t_ref
        fb = np.einsum("bi,bi->b", self._gain, z[:, :2 * md.n])
        return t_ss * (1.0 + self._gain_ss + self._gain_lag) - fb - self._gain_lag * self._applied

    def guard(self, s: Surface, z: np.ndarray) -> np.ndarray:
        """The least table torque that keeps the table turning forward, (G) of the module docstring: N m."""
        md = self.model
        if self.min_table_rpm is None:
            return np.full(z.shape[0], -np.inf)
        # what the string pulls back on the table, bounded by what the bit can hold (a2 WOB): a wrong estimate
        # must not make the guard itself spin the table up
        string_torque = np.clip(md.k_table * (z[:, 0] - z[:, 1]), 0.0, self._fr[1] * s.wob)
        omega_t = z[:, md.n] + s.omega_ref
        return string_torque + md.inertia_table_node * (self.min_table_speed - omega_t) / GUARD_TAU_S

    def ceiling(self, s: Surface, z: np.ndarray) -> np.ndarray:
        """The most table torque that keeps the table below ``TABLE_CEILING_FRAC`` w_ref, (C): N m."""
        md = self.model
        string_torque = np.clip(md.k_table * (z[:, 0] - z[:, 1]), 0.0, self._fr[1] * s.wob)
        omega_t = z[:, md.n] + s.omega_ref
        return string_torque + md.inertia_table_node * (TABLE_CEILING_FRAC * s.omega_ref - omega_t) / GUARD_TAU_S

    def control(self, s: Surface):
        md = self.model
        self._fr = friction(s.wob, self._law_coeffs())  # eq. (6) at the measured WOB, for this tick
        self._correct(s)
        self._wob_now, self._wref_now = s.wob, s.omega_ref
        z, _ = self.estimate()
        cmd = np.clip(np.minimum(np.maximum(self.feedback(s, z), self.guard(s, z)), self.ceiling(s, z)), 0.0,
                      self.torque_max)
        start = self._applied.copy()
        end = self._actuate(cmd)
        self._applied = end
        # advance the delayed estimate by one tick with the torque applied at its time
        nd = self.sensor_delay_ticks
        self._hist = np.concatenate([self._hist[:, 1:], start[:, None]], axis=1) if nd else start[:, None]
        self._hist_end = np.concatenate([self._hist_end[:, 1:], end[:, None]], axis=1) if nd else end[:, None]
        tq = 0.5 * (self._hist[:, 0] + self._hist_end[:, 0])
        self._z, self._stuck = self._predict(self._z, self._stuck, tq, s.wob, s.omega_ref)
        wob = None
        if np.any(self.kw):
            wob = self.kw * 1e3 * z[:, md.i_bit_speed]
        return cmd, wob


__all__ = ["ObserverLQRPolicy", "StringModel", "Design", "string_model", "design", "lqr_gain", "kalman_gains",
           "linearised", "bit_torque", "bit_slope", "DEFAULT_KNOBS", "KNOB_LIMITS", "GUARD_TAU_S",
           "DEFAULT_MIN_TABLE_RPM"]
