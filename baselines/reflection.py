"""Physics checks of the industrial designs on the linear string: how much of a torsional wave packet
launched at the bit comes back down from the top, per controller.

The experiment (the kernel, :func:`drill_env.kernel.advance`, in a Python loop at the control tick):

* **Linear string, friction off.** The bit-rock law is replaced by a pure torque source: law row with
  a1 = a2 = 1 m and beta = 0, so T_b = WOB_cmd (N m per N) whatever the bit speed -- no velocity weakening,
  no stick (the bit keeps turning forward at ~w_ref). The string is the paper's FE model with its D = alpha K.
* **Drive.** Every controller is a discrete-time policy on the surface observation (built here exactly as
  the env builds it: :mod:`drill_env.env_reference`'s formulas, ideal sensors), its torque applied as the
  held ``C_TORQUE_CMD`` with ``C_KP = C_KI = 0``.
* **Excitation from the bit end.** A mean bit torque T0 (raised over 40 s, then held, so every controller
  settles) plus a tone burst A g(t - t_c) sin(w_p (t - t_c)), g a Gaussian of width sigma_t = 12 periods /
  (2 pi) (relative bandwidth 1/12). Each controller is run twice, with and without the burst; the
  difference is the burst's response alone (the system is linear, checked: no clipping, the bit never near
  standstill, the Z-Torque correction below its cap).
* **Wave split at the top.** With T_s = T_t - J_t dw_t/dt (tick means) and dw_t the table speed, the
  up-going (incident) and down-going (returned) speed waves at the top are w_u = (dw_t - dT_s / Z) / 2 and
  w_d = (dw_t + dT_s / Z) / 2 (a down-going wave carries T_s = +Z w, an up-going one -Z w). The returned
  energy fraction is R = int Z w_d^2 dt / int Z w_u^2 dt over the whole run: every pass of the packet
  between the BHA and the top is counted, and for a narrow-band packet each is reflected with |r(w_p)|^2.
* **Comparison.** R against |r|^2 = |(Z - Z_top) / (Z + Z_top)|^2 with the controller's design impedance
  at w_p (``policy.top_impedance``: K_p + i (w J_t - K_i / w) for a PI), and the impedance measured in the
  run, Z_top = -DFT[dT_s](w_p) / DFT[dw_t](w_p).

``python -m baselines.reflection`` prints the table for the paper's Table 3 PI (675/175, the 100/120 kN
gains), SoftSpeed and Z-Torque at omega_s and at the second held-table mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drill_env import kernel
from drill_env.fe import assemble
from drill_env.observation import ANGLE_SCALE, OMEGA_SCALE, WOB_SCALE
from drill_env.params import RPM_TO_RAD_S, Controller, DrillString, Scenario
from drill_env.simulate import ctrl_row, initial_state

from .impedance import characteristic_impedance, reflection

#: Periods of the burst's Gaussian envelope per radian of its width (sigma_t = BURST_PERIODS / w_p).
BURST_PERIODS = 12.0
RAMP_S = 40.0


@dataclass(frozen=True)
class ReflectionResult:
    """One controller's answer to one burst."""

    name: str
    omega: float  #: burst frequency w_p, rad/s
    energy_fraction: float  #: R: returned / incident wave energy at the top
    z_top_design: complex  #: the controller's design impedance at w_p, N m s
    z_top_measured: complex  #: -DFT[dT_s] / DFT[dw_t] at w_p, N m s
    r2_design: float  #: |r|^2 from the design impedance
    r2_measured: float  #: |r|^2 from the measured impedance
    linear: bool  #: no clipping, bit turning forward throughout

    @property
    def phase_deg(self) -> float:
        """Phase of the measured Z_top, degrees (0: purely resistive)."""
        return math.degrees(np.angle(self.z_top_measured))


def _observations(w_t, w_prev, theta_err, torque, t, w_ref, torque_max, t_end, h):
    """The env's surface observation (ideal sensors) of a batch, from the table state."""
    n = w_t.shape[0]
    obs = np.zeros((n, 9))
    obs[:, 0] = w_t / OMEGA_SCALE
    obs[:, 1] = (w_t - w_ref) / w_ref
    obs[:, 2] = (w_t - w_prev) / (h * w_ref)
    obs[:, 3] = theta_err / ANGLE_SCALE
    obs[:, 4] = torque / torque_max
    obs[:, 5] = 0.0
    obs[:, 6] = w_ref / OMEGA_SCALE
    obs[:, 7] = 100e3 / WOB_SCALE
    obs[:, 8] = t / t_end
    return obs.astype(np.float32)


def run_burst(policies: dict, omega: float, *, amplitude: float = 200.0, mean_torque: float = 1000.0,
              rpm: float = 100.0, control_dt: float = 0.01, string: DrillString | None = None,
              torque_max_knm: float = 40.0) -> list[ReflectionResult]:
    """The burst experiment (module doc) for each ``name -> policy`` (built for ``control_dt``)."""
    s = string or DrillString()
    z = characteristic_impedance(s)
    jt = s.inertia_table
    sp = kernel.StringPack(assemble(s))
    nd = sp.n_dof
    h = float(control_dt)
    w_ref = rpm * RPM_TO_RAD_S
    sigma = BURST_PERIODS / omega
    t_c = RAMP_S + 30.0 + 4.0 * sigma
    t_end = t_c + 4.0 * sigma + 80.0
    n_ticks = int(round(t_end / h))
    names = list(policies)
    nb = 2 * len(names)  # rows 2i: with the burst, 2i + 1: without
    state, phase, t = initial_state(nd, np.full(nb, rpm), wob_ref=0.0)
    status = np.zeros(nb, dtype=np.int8)
    row = ctrl_row(Scenario(rpm=rpm), Controller(kp=0.0, ki=0.0, torque_min=0.0, torque_max=torque_max_knm * 1e3))
    ctrl = np.tile(row, (nb, 1))
    law = np.zeros((nb, kernel.N_LAW))
    law[:, kernel.L_A1] = law[:, kernel.L_A2] = 1.0  # T_b = WOB_cmd: a pure torque source at the bit
    law[:, kernel.L_BETA] = 0.0
    law[:, kernel.L_USE_FIT] = 0.0
    law[:, kernel.L_SCALE_A1] = law[:, kernel.L_SCALE_A2] = law[:, kernel.L_SCALE_BETA] = 1.0
    w_t = np.zeros((n_ticks + 1, nb))
    tq = np.zeros((n_ticks, nb))
    w_bit_min = np.full(nb, np.inf)
    w_t[0] = state[:, nd]
    w_prev = state[:, nd].copy()
    torque_prev = np.zeros(nb)
    tmax = torque_max_knm * 1e3
    clipped = np.zeros(nb, dtype=bool)
    burst = np.zeros(nb)
    burst[0::2] = 1.0
    for k in range(n_ticks):
        tk = k * h
        obs = _observations(state[:, nd], w_prev, w_ref * tk - state[:, 0], torque_prev, tk, w_ref, tmax, t_end, h)
        torque = np.empty(nb)
        for i, name in enumerate(names):
            pol = policies[name]
            act, _ = pol.predict(obs[2 * i : 2 * i + 2], episode_start=np.array([k == 0, k == 0]))
            torque[2 * i : 2 * i + 2] = (act[:, 0].astype(np.float64) + 1.0) * 0.5 * tmax
        if tk >= RAMP_S:  # (before the mean bit torque is up, 0 N m is the steady torque, not a clip)
            clipped |= (torque <= 0.0) | (torque >= tmax)
        tm = tk + 0.5 * h
        ramp = 0.5 * (1.0 - math.cos(math.pi * min(tm / RAMP_S, 1.0)))
        g = math.exp(-0.5 * ((tm - t_c) / sigma) ** 2) * math.sin(omega * (tm - t_c))
        ctrl[:, kernel.C_TORQUE_CMD] = torque
        ctrl[:, kernel.C_WOB_CMD] = mean_torque * ramp + amplitude * g * burst
        w_prev = state[:, nd].copy()
        kernel.advance(sp, state, phase, t, status, ctrl, law, h, 1)
        w_t[k + 1] = state[:, nd]
        tq[k] = torque
        torque_prev = torque
        w_bit_min = np.minimum(w_bit_min, state[:, 2 * nd - 1])
    if np.any(status != 0):
        raise RuntimeError("the linear-string burst run went non-finite")
    ts = tq - jt * np.diff(w_t, axis=0) / h  # tick-mean string torque at the top
    wm = 0.5 * (w_t[1:] + w_t[:-1])  # tick-mean table speed
    times = (np.arange(n_ticks) + 0.5) * h
    e = np.exp(-1j * omega * times)
    out = []
    for i, name in enumerate(names):
        dw = wm[:, 2 * i] - wm[:, 2 * i + 1]
        dts = ts[:, 2 * i] - ts[:, 2 * i + 1]
        w_u = 0.5 * (dw - dts / z)
        w_d = 0.5 * (dw + dts / z)
        frac = float(np.sum(w_d**2) / np.sum(w_u**2))
        z_meas = complex(-np.sum(dts * e) / np.sum(dw * e))
        pol = policies[name]
        z_design = complex(np.asarray(pol.top_impedance(omega)).reshape(-1)[0])
        corr_ok = True
        if hasattr(pol, "max_correction"):
            corr_ok = bool(np.max(np.abs(dts)) / pol.z_gain < 0.5 * np.min(pol.max_correction) * w_ref)
        linear = bool(not clipped[2 * i : 2 * i + 2].any() and w_bit_min[2 * i : 2 * i + 2].min() > 0.2 * w_ref
                      and corr_ok)
        out.append(ReflectionResult(
            name=name, omega=float(omega), energy_fraction=frac, z_top_design=z_design, z_top_measured=z_meas,
            r2_design=float(abs(reflection(z_design, z)) ** 2), r2_measured=float(abs(reflection(z_meas, z)) ** 2),
            linear=linear))
    return out


def default_policies(control_dt: float = 0.01) -> dict:
    """The paper's Table 3 PI (675/175: the 120 kN gains), SoftSpeed and Z-Torque at their designs."""
    from .policies import PIPolicy
    from .softspeed import SoftSpeedPolicy
    from .ztorque import ZTorquePolicy

    return {
        "pi 675/175 (Table 3)": PIPolicy(675.0, 175.0, control_dt=control_dt),
        "softspeed": SoftSpeedPolicy(control_dt=control_dt),
        "ztorque": ZTorquePolicy(control_dt=control_dt),
    }


def format_results(results: list[ReflectionResult]) -> str:
    lines = ["| controller | w_p rad/s | R measured | abs(r)^2 design | abs(r)^2 from measured Z_top | "
             "Z_top measured N m s | phase deg | linear |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results:
        zm = r.z_top_measured
        lines.append(f"| {r.name} | {r.omega:.3f} | {r.energy_fraction:.4f} | {r.r2_design:.4f} | "
                     f"{r.r2_measured:.4f} | {zm.real:.1f} {zm.imag:+.1f}i | {r.phase_deg:+.1f} | {r.linear} |")
    return "\n".join(lines)


def main() -> int:
    from .impedance import _modes

    held = _modes(DrillString(), table_held=True)
    print(f"Z = {characteristic_impedance():.1f} N m s; held-table modes {np.round(held[:3], 3)} rad/s")
    for w in held[:2]:
        print(format_results(run_burst(default_policies(), float(w))))
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["ReflectionResult", "run_burst", "default_policies", "format_results", "BURST_PERIODS"]
