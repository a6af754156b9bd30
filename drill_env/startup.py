"""Start-up of an episode: the paper's on-bottom start, or a scripted off-bottom procedure (issue 18 item 4).

``startup="on_bottom"`` (the default) is the paper's section 4.1: every node turns freely at the initial
speed, untwisted, and the bit touches the rock at t = 0 under the full WOB_ref
(:func:`drill_env.simulate.initial_state`).

``startup="off_bottom"`` is how a driller starts (and how the published top-drive benchmarks start,
Aarsnes, di Meglio & Shor 2018, IFAC-PapersOnLine 51(8)): rotation is started with the bit off bottom,
then the weight is set down. The episode begins when this scripted procedure (:func:`off_bottom`) ends:

1. **Spin-up off bottom.** The string starts at rest, untwisted, WOB = 0. With WOB = 0 the bit-rock law
   of eq. (2) gives no torque (slipping: T_b = (...) WOB = 0; held: the bit stays held only while the
   string torque is exactly 0, since a2 WOB = 0), so the bit is free and only the string's damping
   D = alpha K acts. The drive's speed loop -- the kernel's own PI of eq. (3), columns K_p, K_i, with the
   reference angle w_ref t -- steps to w_ref at t = 0. The phase ends when table and bit speed have
   stayed within :data:`STEADY_TOL_FRAC` of w_ref for :data:`STEADY_HOLD_S`, or after
   :data:`SPINUP_MAX_S` (then ``startup_spinup_steady`` = 0).
2. **Set-down.** The WOB command steps to WOB_ref and the applied WOB rises at the drawworks' rate
   :data:`SETDOWN_RATE_KN_S` (the kernel's WOB actuator with its slew limit at min(rate, the hook load's
   own slew limit) and the hook load's lag tau_W: on v0 an exact ramp WOB = r t, on the rig the rig's
   lag and slew as in an episode), while the speed loop holds. The phase ends when the ramp is complete
   (WOB_ref / r after it began) and the applied WOB is within :data:`SETDOWN_TOL_FRAC` of WOB_ref (on v0
   it is exactly WOB_ref), or after WOB_ref / r + :data:`SETDOWN_EXTRA_MAX_S`.
3. **Settle** (optional, :data:`SETTLE_S` = 0 by default): the speed loop holds a further ``settle_s``.

The drive's speed loop reads its own encoder (exact, undelayed); sensor noise and delay are the agent's.
Every kernel step of the procedure has the episode's kernel step ``dt``; the top drive's lag and slew
limit act throughout (the rig's; none on v0).

**End state = the episode's initial state.** All nodal angles and speeds, the bit's stick/slip phase and
the actuator states are the procedure's. The angles are shifted by the rigid rotation -w_ref t_end
(physically immaterial: the equations of motion see only the twist), so that the episode's PI angle
error at t = 0, w_ref 0 - theta_t, equals the speed loop's integrator state w_ref t_end - theta_t(t_end):
a PI policy with the speed loop's gains continues it without a bump. The energy accumulators restart at
0 (the episode's energy balance counts from t = 0). J, J_start and J_steady count from the agent's first
step, so "mean reward = -J" holds for the episode as for the on-bottom start.

The procedure is deterministic given the string, the scenario (w_ref, WOB_ref), the bit-rock law, the
actuators, the torque rating and the kernel step; :func:`off_bottom_cached` caches it on exactly these
(a randomized episode draws new values, hence a new procedure).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from . import kernel
from .fe import assemble
from .params import RAD_S_TO_RPM, Actuators, Controller, DrillString, Scenario
from .rows import ctrl_row

#: The start-up options of the env (``startup`` kwarg) and of :func:`drill_env.simulate.simulate`.
STARTUPS = ("on_bottom", "off_bottom")

#: Speed-loop gains of the procedure, N m s and N m: the paper's Table 3 optimum at 120 kN (K_p = 675 is
#: also its value at 100 kN), the ``pi`` baseline's defaults. On the rigid string (J = J_t + J_s + J_b
#: = 1180 kg m^2) they give w_n = sqrt(K_i / J) = 0.39 rad/s, zeta = K_p / (2 sqrt(K_i J)) = 0.74.
SPEED_LOOP_KP = 675.0
SPEED_LOOP_KI = 175.0
#: The drive brakes as well as it drives during the procedure: torque within +-T_max. A four-quadrant AC
#: top drive (VFD with braking) is rated alike both ways; off bottom nothing else can slow the string
#: (the model has no drag), and a PI step from rest must overshoot to make up the angle it lost.
BRAKING = True
#: Spin-up steady criterion: table and bit speed within 1 % of w_ref ...
STEADY_TOL_FRAC = 0.01
#: ... for 2 s: a documented choice, a quarter of the period of the lowest table-held mode (7.9 s, the
#: physics notes), so that a passing oscillation of the bit does not count as steady (measured: 20.3 s of
#: spin-up at 100 rpm on v0, reported as ``startup_spinup_s``).
STEADY_HOLD_S = 2.0
#: Cap on the spin-up, s (the closed loop settles in ~4 / (zeta w_n) = 14 s).
SPINUP_MAX_S = 60.0
#: The drawworks' set-down rate, kN/s. The order of magnitude of issue 8 (also the rig's WOB slew limit,
#: :mod:`drill_env.presets`). Physically: the WOB is the string weight slacked off at the hook; the pipe's
#: axial stiffness E A / L = 207 GPa x 3.40e-3 m^2 / 3000 m = 235 kN/m turns 10 kN/s into lowering the
#: block at 4.3 cm/s (2.6 m/min) after tagging bottom -- a slow, controlled slack-off (a drawworks runs
#: the block at metres per second when tripping), 120 kN in 12 s over 0.51 m of slack-off.
SETDOWN_RATE_KN_S = 10.0
#: Set-down end: the applied WOB within 1 % of WOB_ref (the rig's sensor-noise level; with a lag tau_W the
#: WOB approaches WOB_ref only exponentially; on v0 it arrives exactly).
SETDOWN_TOL_FRAC = 0.01
#: Cap on the set-down beyond the ramp's WOB_ref / r, s (3 tau_W at the largest lag kwarg, 10 s).
SETDOWN_EXTRA_MAX_S = 30.0
#: Settle after the set-down, s: none by default -- from full WOB on, the bit's behaviour is the agent's.
SETTLE_S = 0.0

#: Reset-info entries of an off-bottom start (floats; absent for the on-bottom start). The state at the
#: end of the procedure is the reset info's usual channels (t = 0).
STARTUP_INFO_NAMES = (
    "startup_kp",  # speed-loop K_p, N m s
    "startup_ki",  # speed-loop K_i, N m
    "startup_setdown_rate_kn_s",  # drawworks rate r, kN/s
    "startup_spinup_s",  # phase 1 duration, s
    "startup_spinup_steady",  # 1: the steady criterion was met (0: capped)
    "startup_spinup_table_rpm",  # at the end of phase 1
    "startup_spinup_bit_rpm",
    "startup_setdown_s",  # phase 2 duration, s
    "startup_setdown_complete",  # 1: the WOB reached WOB_ref within the tolerance (0: capped)
    "startup_setdown_wob_kn",  # applied WOB at the end of phase 2, kN
    "startup_setdown_table_rpm",
    "startup_setdown_bit_rpm",
    "startup_settle_s",  # phase 3 duration, s
    "startup_duration_s",  # total, s
    "startup_max_wob_rate_kn_s",  # largest rise of the applied WOB over one kernel step / dt, kN/s
    "startup_max_bit_rpm",  # over the procedure
    "startup_max_torque_knm",  # largest |applied table torque| over the procedure, kN m
    "startup_integrator_rad",  # the speed loop's w_ref t - theta_t at the end = the episode's angle error
)

_CHUNK_STEPS = 100  #: kernel steps per call while a phase watches for its end


def check_startup(value) -> str:
    """``value`` if it is one of :data:`STARTUPS`, else ``ValueError`` naming the allowed values."""
    if not isinstance(value, str) or value not in STARTUPS:
        raise ValueError(f"startup = {value!r} is not allowed; allowed: 'on_bottom', 'off_bottom'")
    return value


@dataclass(frozen=True)
class StartupResult:
    """End state of the off-bottom procedure, in the episode's coordinates (t = 0, angles shifted).

    ``state`` (read-only) is one row of the kernel's state layout; ``phase`` the bit's stick/slip phase;
    ``torque_table`` the applied table torque at the end, N m; ``info`` the :data:`STARTUP_INFO_NAMES`
    entries; ``trace`` the recorded outputs of every kernel step (``kernel.OUTPUT_NAMES``, time from the
    start of the spin-up) when asked for, else None.
    """

    state: np.ndarray
    phase: int
    torque_table: float
    info: dict
    trace: dict | None = None


@lru_cache(maxsize=8)
def _pack(string: DrillString) -> kernel.StringPack:
    return kernel.StringPack(assemble(string))


def procedure_ctrl(scenario: Scenario, actuators: Actuators, torque_max: float, kp: float = SPEED_LOOP_KP,
                   ki: float = SPEED_LOOP_KI) -> np.ndarray:
    """The kernel ``ctrl`` row of the procedure's set-down (WOB command WOB_ref; the spin-up sets it to 0):
    the speed loop (eq. 3, T_cmd = 0, torque within +-``torque_max``), the actuators with the WOB slew at
    min(its own, the drawworks' rate)."""

    slew = min(actuators.wob_slew_kn_s, SETDOWN_RATE_KN_S)
    tmin = -torque_max if BRAKING else 0.0
    return ctrl_row(scenario, Controller(kp=kp, ki=ki, torque_min=tmin, torque_max=torque_max),
                    replace(actuators, wob_slew_kn_s=slew))


def off_bottom(string: DrillString, scenario: Scenario, law_row: tuple, actuators: Actuators = Actuators(),
               torque_max: float = 40e3, dt: float = 0.01, *, kp: float = SPEED_LOOP_KP,
               ki: float = SPEED_LOOP_KI, settle_s: float = SETTLE_S, record: bool = False) -> StartupResult:
    """Run the off-bottom procedure (module docstring) with the fast kernel; its end state.

    ``law_row``: the episode's kernel law row (``drill_env.simulate.law_row``) as a tuple; ``torque_max``:
    the drive's rating, N m; ``dt``: the kernel step, s; ``record``: keep every step's outputs in
    ``trace``.
    """
    sp = _pack(string)
    nd = sp.n_dof
    wr, wob_ref = scenario.omega_ref, scenario.wob_ref
    state = np.zeros((1, kernel.n_state(nd)))  # at rest, untwisted, zero applied torque and WOB
    phase = np.zeros(1, dtype=np.int8)  # the bit at rest (held until the string torque moves it)
    t = np.zeros(1)
    status = np.zeros(1, dtype=np.int8)
    ctrl = procedure_ctrl(scenario, actuators, torque_max, kp, ki)[None, :].copy()
    law = np.array(law_row, dtype=np.float64)[None, :]
    trace: list[np.ndarray] = []
    peaks = {"wob_rate": 0.0, "bit": 0.0, "torque": 0.0}
    last = kernel.outputs(sp, state, phase, t, ctrl, law)[0].copy()

    def run(n_max: int, done) -> tuple[int, bool]:
        """Advance up to n_max steps, stopping at the first step after which ``done(out_row)`` holds."""
        nonlocal last
        n = 0
        while n < n_max:
            k = min(_CHUNK_STEPS, n_max - n)
            saved = (state.copy(), phase.copy(), t.copy())
            rec = np.empty((1, k, kernel.N_OUT))
            kernel.advance(sp, state, phase, t, status, ctrl, law, dt, k, rec, 1, parallel=False)
            if status[0] != kernel.STATUS_OK:
                raise RuntimeError(f"off-bottom start-up failed: non-finite state at t = {t[0]:.3f} s")
            hit = next((j for j in range(k) if done(rec[0, j])), None)
            if hit is not None and hit < k - 1:  # replay up to the step that met the criterion
                state[:], phase[:], t[:] = saved
                k = hit + 1
                rec = np.empty((1, k, kernel.N_OUT))
                kernel.advance(sp, state, phase, t, status, ctrl, law, dt, k, rec, 1, parallel=False)
            r = rec[0]
            prev = np.concatenate(([last[kernel.O_WOB]], r[:-1, kernel.O_WOB]))
            peaks["wob_rate"] = max(peaks["wob_rate"], float(np.max((r[:, kernel.O_WOB] - prev) / dt)))
            peaks["bit"] = max(peaks["bit"], float(np.max(np.abs(r[:, kernel.O_OMEGA_BIT]))))
            peaks["torque"] = max(peaks["torque"], float(np.max(np.abs(r[:, kernel.O_TORQUE_TABLE]))))
            if record:
                trace.append(r.copy())
            last = r[-1].copy()
            n += k
            if hit is not None:
                return n, True
        return n, False

    # 1. spin-up off bottom
    ctrl[0, kernel.C_WOB_CMD] = 0.0
    n_hold = max(1, round(STEADY_HOLD_S / dt))
    run_len = [0]

    def steady(o) -> bool:
        ok = abs(o[kernel.O_OMEGA_TABLE] - wr) <= STEADY_TOL_FRAC * wr and \
            abs(o[kernel.O_OMEGA_BIT] - wr) <= STEADY_TOL_FRAC * wr
        run_len[0] = run_len[0] + 1 if ok else 0
        return run_len[0] >= n_hold

    # run() evaluates the criterion step by step up to its first hit only (the replay is not evaluated
    # again), so the run length counts every step once
    n1, ok1 = run(round(SPINUP_MAX_S / dt), steady)
    o1 = last.copy()
    # 2. set-down at the drawworks' rate while the speed loop holds
    ctrl[0, kernel.C_WOB_CMD] = wob_ref
    n_ramp = math.ceil(wob_ref / (SETDOWN_RATE_KN_S * 1e3) / dt - 1e-9)
    t_ramp_start = float(t[0])
    tol = SETDOWN_TOL_FRAC * wob_ref if (actuators.wob_lag_s > 0.0) else 0.0

    def set_down(o) -> bool:
        return o[kernel.O_TIME] - t_ramp_start >= n_ramp * dt - 0.5 * dt and abs(o[kernel.O_WOB] - wob_ref) <= tol

    n2, ok2 = run(n_ramp + round(SETDOWN_EXTRA_MAX_S / dt), set_down)
    o2 = last.copy()
    # 3. settle
    n3 = round(settle_s / dt)
    if n3 > 0:
        run(n3, lambda o: False)
    # the end state in the episode's coordinates
    t_end = float(t[0])
    end = state[0].copy()
    end[:nd] -= wr * t_end
    end[2 * nd : 2 * nd + kernel.N_ACC] = 0.0
    out = last
    end[kernel.i_torque_applied(nd)] = out[kernel.O_TORQUE_TABLE]
    end[kernel.i_wob_applied(nd)] = out[kernel.O_WOB]
    end.setflags(write=False)
    info = {
        "startup_kp": kp,
        "startup_ki": ki,
        "startup_setdown_rate_kn_s": SETDOWN_RATE_KN_S,
        "startup_spinup_s": n1 * dt,
        "startup_spinup_steady": 1.0 if ok1 else 0.0,
        "startup_spinup_table_rpm": o1[kernel.O_OMEGA_TABLE] * RAD_S_TO_RPM,
        "startup_spinup_bit_rpm": o1[kernel.O_OMEGA_BIT] * RAD_S_TO_RPM,
        "startup_setdown_s": n2 * dt,
        "startup_setdown_complete": 1.0 if ok2 else 0.0,
        "startup_setdown_wob_kn": o2[kernel.O_WOB] * 1e-3,
        "startup_setdown_table_rpm": o2[kernel.O_OMEGA_TABLE] * RAD_S_TO_RPM,
        "startup_setdown_bit_rpm": o2[kernel.O_OMEGA_BIT] * RAD_S_TO_RPM,
        "startup_settle_s": n3 * dt,
        "startup_duration_s": t_end,
        "startup_max_wob_rate_kn_s": peaks["wob_rate"] * 1e-3,
        "startup_max_bit_rpm": peaks["bit"] * RAD_S_TO_RPM,
        "startup_max_torque_knm": peaks["torque"] * 1e-3,
        "startup_integrator_rad": out[kernel.O_ANGLE_ERROR],
    }
    info = {k: float(info[k]) for k in STARTUP_INFO_NAMES}
    tr = None
    if record:
        r = np.concatenate(trace)
        tr = {name: r[:, i].copy() for i, name in enumerate(kernel.OUTPUT_NAMES)}
    return StartupResult(end, int(phase[0]), float(out[kernel.O_TORQUE_TABLE]), info, tr)


def off_bottom_cached(string: DrillString, scenario: Scenario, law_row: tuple, actuators: Actuators,
                      torque_max: float, dt: float, kp: float = SPEED_LOOP_KP, ki: float = SPEED_LOOP_KI,
                      settle_s: float = SETTLE_S) -> StartupResult:
    """:func:`off_bottom` (without a trace), cached on what it depends on (the result is read-only; the
    scenario's initial rpm and horizon do not matter)."""
    sc = Scenario(wob_kn=scenario.wob_kn, rpm=scenario.rpm, initial_rpm=0.0, t_end=1.0)
    return _off_bottom_cached(string, sc, tuple(float(x) for x in law_row), actuators, float(torque_max),
                              float(dt), float(kp), float(ki), float(settle_s))


@lru_cache(maxsize=256)
def _off_bottom_cached(string, scenario, law_row, actuators, torque_max, dt, kp, ki, settle_s):
    return off_bottom(string, scenario, law_row, actuators, torque_max, dt, kp=kp, ki=ki, settle_s=settle_s)


__all__ = ["STARTUPS", "STARTUP_INFO_NAMES", "StartupResult", "off_bottom", "off_bottom_cached",
           "check_startup", "procedure_ctrl", "SPEED_LOOP_KP", "SPEED_LOOP_KI", "SETDOWN_RATE_KN_S",
           "STEADY_TOL_FRAC", "STEADY_HOLD_S", "SPINUP_MAX_S", "SETDOWN_TOL_FRAC", "SETDOWN_EXTRA_MAX_S",
           "SETTLE_S", "BRAKING"]
