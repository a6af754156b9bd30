"""Performance metrics of a simulated drilling run -- the one set used by the CLI, sweeps, env and reports.

All functions take sampled trajectories: ``t`` of shape (n,) and channels of shape (..., n) (a batch of
systems in the leading axes), in SI units. Time averages use the trapezoidal rule on the samples.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .params import RAD_S_TO_RPM

#: Names (and order) of the metrics returned by :func:`compute`. J is a fraction, not a percent.
METRIC_NAMES = (
    "J",
    "stick_fraction",
    "max_bit_rpm",
    "severity",
    "max_torque_knm",
    "mean_torque_knm",
    "mean_wob_kn",
    "rop_ratio",
)


def _window(t: np.ndarray, tau: float, dt_window: float | None) -> np.ndarray:
    t1 = t[-1] if dt_window is None else tau + dt_window
    sel = (t >= tau - 1e-9) & (t <= t1 + 1e-9)
    if sel.sum() < 2:
        raise ValueError(f"the window [{tau}, {t1}] s holds fewer than two samples of t in [{t[0]}, {t[-1]}] s")
    return sel


def time_mean(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(1/(t_n - t_0)) * integral of x dt by the trapezoidal rule along the last axis."""
    steps = np.diff(t)
    if np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):  # uniform samples: one pass, no temporaries
        return (x.sum(axis=-1) - 0.5 * (x[..., 0] + x[..., -1])) / (t.size - 1)
    return np.trapezoid(x, t, axis=-1) / (t[-1] - t[0])


def deviation_index(
    t: np.ndarray, omega_bit: np.ndarray, omega_ref, tau: float = 0.0, dt_window: float | None = 100.0
) -> np.ndarray:
    """J of eq. (5): mean of |w_b - w_ref| / w_ref over [tau, tau + dt_window] (a fraction)."""
    sel = _window(t, tau, dt_window)
    w_ref = np.asarray(omega_ref, dtype=float)[..., None]
    return time_mean(t[sel], np.abs(omega_bit[..., sel] - w_ref) / w_ref)


def stick_fraction(t: np.ndarray, stuck: np.ndarray, tau: float = 0.0, dt_window: float | None = None):
    """Fraction of time the bit is stuck (stick phase of eq. 2)."""
    sel = _window(t, tau, dt_window)
    return time_mean(t[sel], stuck[..., sel].astype(float))


def severity(t: np.ndarray, omega_bit: np.ndarray) -> np.ndarray:
    """Stick-slip severity (max - min) / (2 mean) of the bit speed over the second half of the run."""
    sel = t >= t[0] + 0.5 * (t[-1] - t[0])
    w = omega_bit[..., sel]
    mean = time_mean(t[sel], w)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (w.max(axis=-1) - w.min(axis=-1)) / (2.0 * mean)


def rop_ratio(t: np.ndarray, wob: np.ndarray, omega_bit: np.ndarray, wob_ref, omega_ref) -> np.ndarray:
    """Rate-of-penetration proxy mean(WOB w_b) / (WOB_ref w_ref): ROP ~ WOB x bit speed (paper, section 3)."""
    return time_mean(t, wob * omega_bit) / (np.asarray(wob_ref, float) * np.asarray(omega_ref, float))


def compute(
    traj: Mapping[str, np.ndarray],
    omega_ref,
    wob_ref,
    tau: float = 0.0,
    dt_window: float | None = 100.0,
) -> dict[str, np.ndarray]:
    """All of :data:`METRIC_NAMES` from a trajectory mapping with keys t, omega_bit, torque_table, wob, stuck.

    ``omega_ref`` (rad/s) and ``wob_ref`` (N) are scalars or arrays matching the batch shape. J uses the
    window [tau, tau + dt_window] (eq. 5; ``None`` = to the end); the other metrics use the whole run.
    """
    t = np.asarray(traj["t"], dtype=float)
    wb = np.asarray(traj["omega_bit"], dtype=float)
    tq = np.asarray(traj["torque_table"], dtype=float)
    wob = np.asarray(traj["wob"], dtype=float)
    stuck = np.asarray(traj["stuck"])
    return {
        "J": deviation_index(t, wb, omega_ref, tau, dt_window),
        "stick_fraction": stick_fraction(t, stuck),
        "max_bit_rpm": wb.max(axis=-1) * RAD_S_TO_RPM,
        "severity": severity(t, wb),
        "max_torque_knm": tq.max(axis=-1) * 1e-3,
        "mean_torque_knm": time_mean(t, tq) * 1e-3,
        "mean_wob_kn": time_mean(t, wob) * 1e-3,
        "rop_ratio": rop_ratio(t, wob, wb, wob_ref, omega_ref),
    }
