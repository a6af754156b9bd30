"""The slow, literal reference integrator: scipy ``solve_ivp`` of eq. (1)-(4) exactly as the paper states them.

Nothing here is shared with :mod:`drill_env.kernel` except the assembled FE matrices: the right-hand side
is written out again with dense matrices, and the bit-rock law is eq. (2) verbatim, including the stick
band |w_b| <= delta in which T_b = T (the string torque) up to a2 N_b. That band makes the equations stiff
in the paper's sense -- the step size collapses whenever the bit sticks -- which is why this integrator is
slow and why it is the truth the fast kernel is tested against. The actuator lags are ODEs here,
dx/dt = clip((x_cmd - x) / tau, -slew, slew) of the command at every instant; the kernel instead samples
the command once per step and uses the exact solution, which is the same thing for a held command
(Kp = Ki = Kw = 0, an env action). RK45 with rtol = 1e-3 mirrors the paper's
ode45 (tighter on request).

The anti-reverse drive (``HeldInputs.anti_reverse``) is a constraint, stated here with dense matrices as
what it is: while the table is held, w_t = 0 and the drive adds the torque lam that makes the table's
acceleration zero, lam = -(M^-1 f)_0 / (M^-1)_00 (f the load with the drive's own torque T_a), so
T_t = T_a + lam, up to the rating T_max; reversing (overpowered), T_t = T_max. Its mode changes are
scipy events: the free table's speed falling through zero, lam falling to zero, T_a + lam rising through
T_max, the reversing table's speed rising through zero. The kernel instead solves the reduced tridiagonal
system and locates the same events inside its fixed RK4 step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .fe import FEModel
from .params import EQ6_WOB_RANGE_KN, Actuators, BitRockLaw, Controller, Scenario, friction_eq6


@dataclass(frozen=True)
class HeldInputs:
    """Control inputs held over an interval (same meaning as the kernel's ``ctrl`` row)."""

    torque_cmd: float
    kp: float
    ki: float
    omega_ref: float
    wob_cmd: float  #: N
    kw: float  #: N s/rad
    torque_min: float = -math.inf
    torque_max: float = math.inf
    torque_tau: float = 0.0  #: top-drive lag, s
    torque_slew: float = math.inf  #: N m/s
    wob_tau: float = 0.0  #: hook-load lag, s
    wob_slew: float = math.inf  #: N/s
    wob_max: float = math.inf  #: N
    anti_reverse: bool = False  #: the drive holds the table at 0 rpm, up to torque_max

    @property
    def torque_lagged(self) -> bool:
        return self.torque_tau > 0.0 or self.torque_slew < math.inf

    @property
    def wob_lagged(self) -> bool:
        return self.wob_tau > 0.0 or self.wob_slew < math.inf


#: Time constant standing in for a pure rate limiter (tau = 0 with a finite slew) in the ODE form, s.
RATE_LIMITER_TAU = 1e-4


def actuator_rate(x: float, command: float, tau: float, slew: float) -> float:
    """dx/dt = clip((command - x) / tau, -slew, slew): first-order lag with a slew limit, written out."""
    rate = (command - x) / max(tau, RATE_LIMITER_TAU)
    return min(max(rate, -slew), slew)


@dataclass(frozen=True)
class FrictionSpec:
    """Bit-rock parameters: constants (a1, a2, beta), or eq. (6) of the instantaneous WOB times scales."""

    a1: float
    a2: float
    beta: float
    use_fit: bool
    scale_a1: float = 1.0
    scale_a2: float = 1.0
    scale_beta: float = 1.0

    def at(self, wob_n: float) -> tuple[float, float, float]:
        if not self.use_fit:
            return self.a1, self.a2, self.beta
        w = min(max(wob_n * 1e-3, EQ6_WOB_RANGE_KN[0]), EQ6_WOB_RANGE_KN[1])
        a1, a2, beta = friction_eq6(w)
        return a1 * self.scale_a1, a2 * self.scale_a2, beta * self.scale_beta

    @classmethod
    def from_law(cls, law: BitRockLaw, wob_kn: float, dynamic_wob: bool) -> FrictionSpec:
        fit = law.uses_fit(wob_kn, dynamic_wob)
        a1, a2, beta = law.coefficients(wob_kn, dynamic_wob)
        return cls(a1, a2, beta, fit, law.scale_a1, law.scale_a2, law.scale_beta)


def held_inputs(scenario: Scenario, controller: Controller, actuators: Actuators = Actuators()) -> HeldInputs:
    return HeldInputs(
        torque_cmd=controller.torque_cmd,
        kp=controller.kp,
        ki=controller.ki,
        omega_ref=scenario.omega_ref,
        wob_cmd=scenario.wob_ref,
        kw=controller.kw,
        torque_min=controller.torque_min,
        torque_max=controller.torque_max,
        torque_tau=actuators.torque_lag_s,
        torque_slew=actuators.torque_slew_knm_s * 1e3,
        wob_tau=actuators.wob_lag_s,
        wob_slew=actuators.wob_slew_kn_s * 1e3,
        wob_max=actuators.wob_max_kn * 1e3,
        anti_reverse=actuators.anti_reverse,
    )


class ReferenceModel:
    """Literal right-hand side of eq. (1) with eq. (2)-(4), the actuator lags and the anti-reverse drive;
    state y = (u, v, W_in, W_damp, W_fric, applied table torque, applied WOB, table mode, holding torque),
    the kernel's layout (table mode: 0 free, 1 held, -1 reversing against the drive at its rating)."""

    def __init__(self, model: FEModel, stick_threshold: float, friction: FrictionSpec):
        self.n = model.n_dof
        self.M = model.mass.dense()
        self.K = model.stiffness.dense()
        self.D = model.damping_alpha * self.K
        self.Minv = np.linalg.inv(self.M)
        self.k_bit = float(model.element_stiffness[-1])  # GJ/L_e of the element adjacent to the bit
        self.delta = stick_threshold
        self.friction = friction

    def table_torque(self, t, u0, v0, inp: HeldInputs) -> float:
        tq = inp.torque_cmd + inp.kp * (inp.omega_ref - v0) + inp.ki * (inp.omega_ref * t - u0)  # eq. (3)
        return min(max(tq, inp.torque_min), inp.torque_max)

    def wob(self, v0, inp: HeldInputs) -> float:
        return min(max(0.0, inp.wob_cmd + inp.kw * (v0 - inp.omega_ref)), inp.wob_max)  # eq. (4)

    def applied(self, t: float, y: np.ndarray, inp: HeldInputs) -> tuple[float, float]:
        """(table torque, WOB) acting on the string: the commands, or the actuator states when lagged."""
        n = self.n
        tq = y[2 * n + 3] if inp.torque_lagged else self.table_torque(t, y[0], y[n], inp)
        wob = y[2 * n + 4] if inp.wob_lagged else self.wob(y[n], inp)
        return tq, wob

    def torque_on_bit(self, u: np.ndarray, wb: float, wob_n: float) -> float:
        """Eq. (2), verbatim."""
        a1, a2, beta = self.friction.at(wob_n)
        if abs(wb) <= self.delta:
            T = self.k_bit * (u[-2] - u[-1])
            if abs(T) <= a2 * wob_n:
                return T
            return a2 * wob_n * math.copysign(1.0, T)
        return (a1 + (a2 - a1) * math.exp(-beta * abs(wb))) * wob_n * math.copysign(1.0, wb)

    def table_drive(self, t: float, y: np.ndarray, inp: HeldInputs) -> tuple[float, np.ndarray]:
        """(T_t, M^-1 f): the torque the drive applies to the table in the state's mode, and the nodal
        accelerations under it (held: the constraint's multiplier added, a_0 = 0)."""
        n = self.n
        u, v = y[:n], y[n : 2 * n]
        tq, wob = self.applied(t, y, inp)
        mode = y[2 * n + 5]
        if mode < 0.0:
            tq = inp.torque_max
        f = -self.D @ v - self.K @ u
        f[0] += tq
        f[-1] -= self.torque_on_bit(u, v[-1], wob)
        a = self.Minv @ f
        if mode > 0.0:
            lam = -a[0] / self.Minv[0, 0]
            a = a + lam * self.Minv[:, 0]
            a[0] = 0.0
            tq += lam
        return tq, a

    def rhs(self, t: float, y: np.ndarray, inp: HeldInputs) -> np.ndarray:
        n = self.n
        u, v = y[:n], y[n : 2 * n]
        _, wob = self.applied(t, y, inp)
        tb = self.torque_on_bit(u, v[-1], wob)
        tq, a = self.table_drive(t, y, inp)
        dy = np.empty_like(y)
        dy[:n] = v
        dy[n : 2 * n] = a
        dy[2 * n] = tq * v[0]
        dy[2 * n + 1] = v @ self.D @ v
        dy[2 * n + 2] = tb * v[-1]
        dy[2 * n + 3] = (actuator_rate(y[2 * n + 3], self.table_torque(t, u[0], v[0], inp), inp.torque_tau,
                                       inp.torque_slew) if inp.torque_lagged else 0.0)
        dy[2 * n + 4] = (actuator_rate(y[2 * n + 4], self.wob(v[0], inp), inp.wob_tau, inp.wob_slew)
                         if inp.wob_lagged else 0.0)
        dy[2 * n + 5 :] = 0.0  # the table mode and holding torque change at events only
        return dy

    def table_margins(self, t: float, y: np.ndarray, inp: HeldInputs) -> tuple[float, float]:
        """For a held table: (T_hold - T_a, T_max - T_hold)."""
        y = y.copy()
        y[2 * self.n + 5] = 1.0
        t_hold, _ = self.table_drive(t, y, inp)
        t_own, _ = self.applied(t, y, inp)
        return t_hold - t_own, inp.torque_max - t_hold

    def table_at_rest(self, t: float, y: np.ndarray, inp: HeldInputs) -> None:
        """Set the mode (and holding torque) of a table at rest in y: held while that takes a torque above
        the drive's own and within the rating, free if the drive's own torque suffices, else reversing."""
        n = self.n
        y[n] = 0.0
        extra, margin = self.table_margins(t, y, inp)
        y[2 * n + 5], y[2 * n + 6] = 0.0, 0.0
        if extra > 0.0:
            if margin >= 0.0:
                y[2 * n + 5], y[2 * n + 6] = 1.0, inp.torque_max - margin
            else:
                y[2 * n + 5] = -1.0

    def outputs(self, t: float, y: np.ndarray, inp: HeldInputs) -> dict[str, float]:
        n = self.n
        u, v = y[:n], y[n : 2 * n]
        tq, wob = self.applied(t, y, inp)
        if inp.anti_reverse and y[2 * n + 5] != 0.0:
            tq, _ = self.table_drive(t, y, inp)
        return {
            "t": t,
            "omega_bit": v[-1],
            "omega_table": v[0],
            "torque_table": tq,
            "torque_bit": self.torque_on_bit(u, v[-1], wob),
            "wob": wob,
            "stuck": float(abs(v[-1]) <= self.delta),
            "angle_error": inp.omega_ref * t - u[0],
            "twist": u[0] - u[-1],
        }


def integrate(
    ref: ReferenceModel,
    y0: np.ndarray,
    t0: float,
    t1: float,
    inp: HeldInputs,
    t_eval: np.ndarray | None = None,
    rtol: float = 1e-3,
    atol: float = 1e-6,
    method: str = "RK45",
):
    """Integrate from (t0, y0) to t1 with ``inp`` held; returns scipy's OdeResult (with the anti-reverse
    drive: its segments between mode changes joined, ``t`` and ``y`` at ``t_eval`` or at every step)."""
    if inp.anti_reverse:
        return _integrate_anti_reverse(ref, y0, t0, t1, inp, t_eval, rtol, atol, method)
    sol = solve_ivp(
        ref.rhs, (t0, t1), y0, method=method, t_eval=t_eval, args=(inp,), rtol=rtol, atol=atol,
    )
    if sol.status != 0:
        raise RuntimeError(f"reference integration failed at t = {sol.t[-1]:.6g} s: {sol.message}")
    return sol


def _integrate_anti_reverse(ref, y0, t0, t1, inp, t_eval, rtol, atol, method, max_segments: int = 10_000):
    n = ref.n
    y = np.array(y0, dtype=float)
    if y[2 * n + 5] == 0.0 and y[n] <= 0.0:  # a free table at rest or turning backwards
        if y[n] < 0.0:
            y[2 * n + 5] = -1.0
        else:
            ref.table_at_rest(t0, y, inp)
    elif y[2 * n + 5] > 0.0 and min(ref.table_margins(t0, y, inp)) < 0.0:  # the new inputs let go of it
        ref.table_at_rest(t0, y, inp)
    ts, ys, t = [], [], t0
    if t_eval is None:
        ts.append(np.array([t0]))
        ys.append(y[:, None].copy())
    for _ in range(max_segments):
        mode = y[2 * n + 5]
        if mode == 0.0:
            events = [lambda tt, yy, _i: yy[n]]
            events[0].direction = -1.0
        elif mode < 0.0:
            events = [lambda tt, yy, _i: yy[n]]
            events[0].direction = 1.0
        else:
            events = [lambda tt, yy, i: ref.table_margins(tt, yy, i)[0],
                      lambda tt, yy, i: ref.table_margins(tt, yy, i)[1]]
            for e in events:
                e.direction = -1.0
        for e in events:
            e.terminal = True
        te = None
        if t_eval is not None:  # the sample times of this segment: from t0 on in the first, after t later
            te = t_eval[((t_eval >= t) if not ts else (t_eval > t)) & (t_eval <= t1)]
        sol = solve_ivp(ref.rhs, (t, t1), y, method=method, t_eval=te, args=(inp,), rtol=rtol, atol=atol,
                        events=events)
        if sol.status == -1:
            raise RuntimeError(f"reference integration failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        k0 = 0 if t_eval is not None else 1  # without t_eval: every step, the segment's start already kept
        ts.append(np.asarray(sol.t)[k0:])
        ys.append(np.asarray(sol.y).reshape(y.size, -1)[:, k0:])
        if sol.status == 0:
            break
        k = next(i for i, e in enumerate(sol.t_events) if e.size)
        t, y = float(sol.t_events[k][0]), sol.y_events[k][0].copy()
        if mode > 0.0 and k == 1:  # overpowered: the string turns the held table backwards
            y[2 * n + 5], y[2 * n + 6] = -1.0, 0.0
        elif mode > 0.0:  # the drive's own torque takes over
            y[2 * n + 5], y[2 * n + 6] = 0.0, 0.0
        else:
            ref.table_at_rest(t, y, inp)
    else:
        raise RuntimeError(f"reference integration: more than {max_segments} anti-reverse events")
    tt = np.concatenate(ts)
    yy = np.concatenate(ys, axis=1)
    if yy.shape[1] and yy[2 * n + 5, -1] > 0.0:
        yy[2 * n + 6, -1] = ref.table_drive(tt[-1], yy[:, -1], inp)[0]
    return _Segments(t=tt, y=yy, status=0, message="anti-reverse segments joined")


@dataclass
class _Segments:
    t: np.ndarray
    y: np.ndarray
    status: int
    message: str
