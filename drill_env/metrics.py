"""Performance metrics of a simulated drilling run -- the one set used by the CLI, sweeps, env and reports.

All functions take sampled trajectories: ``t`` of shape (n,) with n >= 2 samples (t_0 and at least one
more; a one-tick run is enough) and channels of shape (..., n) (a batch of systems in the leading axes), in
SI units. Time averages use the trapezoidal rule on the samples. Fewer than two samples raise ``ValueError``.

Every metric is finite for every run whose state stayed finite (a stuck or stalled bit included), so that
tables, CSV files and JSON summaries never hold NaN for a finished run. The conventions:

* ``J`` (eq. 5): mean of |w_b - w_ref| / w_ref, a fraction (1 for a bit standing still).
* ``stick_fraction``: fraction of the time the bit is in the stick phase of eq. (2).
* ``max_bit_rpm``: peak bit speed.
* ``severity``: the stick-slip index (max w_b - min w_b) / (2 w_ref) over the second half of the run, i.e.
  the industry's SSI with the surface set-point speed in the denominator. It equals the
  (max - min) / (2 mean) form whenever the bit's mean speed is the target (which the PI's integral action
  enforces in sustained stick-slip), but unlike that form it never divides by zero: 1 means the bit swings
  between standstill and twice the target speed, 0 means no oscillation -- also for a bit stalled through
  the whole second half, whose stall shows as ``stick_fraction`` near 1 and ``J`` near 1.
* ``max_torque_knm``, ``mean_torque_knm``: table torque peak and time mean.
* ``mean_wob_kn``: time-mean WOB.
* ``rop_ratio``: the ROP proxy mean(WOB w_b) / (WOB_ref w_ref).

Plausibility of the actuation (what a rig can do), next to J in every table:

* ``min_table_rpm``, ``min_bit_rpm``: lowest speeds (negative: reverse rotation);
* ``max_torque_rate_knm_s``, ``max_wob_rate_kn_s``: peak |dT_t/dt| and |dWOB/dt| between samples (a top
  drive slews its torque at tens of kN m/s at most, a hook load its WOB at ~10 kN/s);
* ``startup_stick_s``: duration of the first stick phase (the stuck start), until the first release; 0 if
  the bit never sticks, the rest of the run if it never breaks free.

J split into start-up and steady state (issue 18), on J's window [tau, tau + dt_window] (default from t_0):

* ``J_start``: the mean of |w_b - w_ref| / w_ref over the first :data:`START_S` = 5 s of the window (J's
  normalisation, eq. 5, on that interval);
* ``J_steady``: the same over t >= tau + :data:`STEADY_S` = 20 s, to the end of J's window;
* ``J_start_share``: the share of J that comes from the first 5 s, i.e. the first 5 s' part of J's integral
  divided by the whole: (integral of |w_b - w_ref| / w_ref over the first 5 s) / (integral over J's window)
  = J_start x 5 s / (J x T), T the window's length. So ``J_start_share * J * T`` is the first 5 s' integral
  (exactly, when 5 s is a sample time, as on the 10 ms grids of the env and the CLI); 0 when J = 0.

These three are the exception to "finite": a window too short for them gives NaN (``null`` in strict JSON,
``nan`` in CSV), documented, not a failure -- ``J_start`` and ``J_start_share`` when J's window is shorter
than 5 s, ``J_steady`` when it does not extend past 20 s (:func:`undefined_metrics`).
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
    "min_table_rpm",
    "min_bit_rpm",
    "max_torque_rate_knm_s",
    "max_wob_rate_kn_s",
    "startup_stick_s",
    "J_start",
    "J_steady",
    "J_start_share",
)
#: The J split (module docstring): NaN by definition when J's window is too short for it.
SPLIT_NAMES = ("J_start", "J_steady", "J_start_share")
#: Length of the start-up part of J's window, s.
START_S = 5.0
#: Start of the steady-state part of J's window, s after its start.
STEADY_S = 20.0


def _check_samples(t: np.ndarray) -> None:
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"metrics need a time axis of at least two samples (t_0 and t_1), got shape {t.shape}")


def _window(t: np.ndarray, tau: float, dt_window: float | None) -> np.ndarray:
    _check_samples(t)
    t1 = t[-1] if dt_window is None else tau + dt_window
    sel = (t >= tau - 1e-9) & (t <= t1 + 1e-9)
    if sel.sum() < 2:
        raise ValueError(f"the window [{tau}, {t1}] s holds fewer than two samples of t in [{t[0]}, {t[-1]}] s")
    return sel


def time_mean(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(1/(t_n - t_0)) * integral of x dt by the trapezoidal rule along the last axis (n >= 2 samples)."""
    _check_samples(t)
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


def undefined_metrics(window_s: float) -> tuple[str, ...]:
    """The metrics that are NaN by definition for a J window of ``window_s`` seconds (too short for them)."""
    out = []
    if window_s < START_S - 1e-9:
        out += ["J_start", "J_start_share"]
    if window_s <= STEADY_S + 1e-9:
        out.append("J_steady")
    return tuple(out)


def j_split(t: np.ndarray, omega_bit: np.ndarray, omega_ref, tau: float = 0.0,
            dt_window: float | None = 100.0) -> dict[str, np.ndarray]:
    """``J_start``, ``J_steady`` and ``J_start_share`` (module docstring) on J's window [tau, tau + dt_window].

    Trapezoidal integrals on the samples of each part (as :func:`deviation_index`); NaN where the window is
    too short (:func:`undefined_metrics`).
    """
    sel = _window(t, tau, dt_window)
    tw = t[sel]
    w_ref = np.asarray(omega_ref, dtype=float)[..., None]
    dev = np.abs(omega_bit[..., sel] - w_ref) / w_ref
    nan = np.full(dev.shape[:-1], np.nan)
    out = {name: nan.copy() for name in SPLIT_NAMES}
    first = tw <= tw[0] + START_S + 1e-9
    if tw[-1] - tw[0] >= START_S - 1e-9 and first.sum() >= 2:
        t_first = tw[first][-1] - tw[0]
        out["J_start"] = time_mean(tw[first], dev[..., first])
        total = time_mean(tw, dev) * (tw[-1] - tw[0])  # J x T
        part = out["J_start"] * t_first
        out["J_start_share"] = np.divide(part, total, out=np.zeros_like(part, dtype=float), where=total > 0)
    late = tw >= tw[0] + STEADY_S - 1e-9
    if tw[-1] - tw[0] > STEADY_S + 1e-9 and late.sum() >= 2:
        out["J_steady"] = time_mean(tw[late], dev[..., late])
    return {k: out[k] for k in SPLIT_NAMES}


def stick_fraction(t: np.ndarray, stuck: np.ndarray, tau: float = 0.0, dt_window: float | None = None):
    """Fraction of time the bit is stuck (stick phase of eq. 2)."""
    sel = _window(t, tau, dt_window)
    return time_mean(t[sel], stuck[..., sel].astype(float))


def second_half(t: np.ndarray) -> slice:
    """The samples of the second half of the run, t >= (t_0 + t_n) / 2, and never fewer than the last two."""
    _check_samples(t)
    first = int(np.searchsorted(t, t[0] + 0.5 * (t[-1] - t[0]), side="left"))
    return slice(min(first, t.size - 2), t.size)


def severity(t: np.ndarray, omega_bit: np.ndarray, omega_ref) -> np.ndarray:
    """Stick-slip index (max w_b - min w_b) / (2 w_ref) over the second half of the run (see the module doc).

    Finite for every finite trajectory, 0 for a bit that does not oscillate (stalled or steady).
    """
    w = omega_bit[..., second_half(t)]
    return (w.max(axis=-1) - w.min(axis=-1)) / (2.0 * np.asarray(omega_ref, dtype=float))


def rop_ratio(t: np.ndarray, wob: np.ndarray, omega_bit: np.ndarray, wob_ref, omega_ref) -> np.ndarray:
    """Rate-of-penetration proxy mean(WOB w_b) / (WOB_ref w_ref): ROP ~ WOB x bit speed (paper, section 3)."""
    return time_mean(t, wob * omega_bit) / (np.asarray(wob_ref, float) * np.asarray(omega_ref, float))


def max_rate(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Peak |dx/dt| between consecutive samples."""
    _check_samples(t)
    return np.max(np.abs(np.diff(x, axis=-1)) / np.diff(t), axis=-1)


def startup_stick(t: np.ndarray, stuck: np.ndarray) -> np.ndarray:
    """Duration of the first stick phase, s: from the first stuck sample to the first free one after it."""
    _check_samples(t)
    s = np.asarray(stuck, dtype=bool)
    onset = np.argmax(s, axis=-1)
    ever = s.any(axis=-1)
    after = s & (np.arange(t.size) >= onset[..., None])
    free_after = ~after & (np.arange(t.size) > onset[..., None])
    released = free_after.any(axis=-1)
    release = np.where(released, np.argmax(free_after, axis=-1), t.size - 1)
    return np.where(ever, t[release] - t[onset], 0.0)


def compute(
    traj: Mapping[str, np.ndarray],
    omega_ref,
    wob_ref,
    tau: float = 0.0,
    dt_window: float | None = 100.0,
) -> dict[str, np.ndarray]:
    """All of :data:`METRIC_NAMES` from a trajectory mapping with keys t, omega_bit, omega_table,
    torque_table, wob, stuck.

    ``omega_ref`` (rad/s) and ``wob_ref`` (N) are scalars or arrays matching the batch shape. J uses the
    window [tau, tau + dt_window] (eq. 5; ``None`` = to the end), and so does its split (:func:`j_split`); the
    other metrics use the whole run.
    ``t`` needs at least two samples (``ValueError`` otherwise).
    """
    t = np.asarray(traj["t"], dtype=float)
    _check_samples(t)
    wb = np.asarray(traj["omega_bit"], dtype=float)
    tq = np.asarray(traj["torque_table"], dtype=float)
    wob = np.asarray(traj["wob"], dtype=float)
    stuck = np.asarray(traj["stuck"])
    wt = np.asarray(traj["omega_table"], dtype=float)
    return {
        "J": deviation_index(t, wb, omega_ref, tau, dt_window),
        "stick_fraction": stick_fraction(t, stuck),
        "max_bit_rpm": wb.max(axis=-1) * RAD_S_TO_RPM,
        "severity": severity(t, wb, omega_ref),
        "max_torque_knm": tq.max(axis=-1) * 1e-3,
        "mean_torque_knm": time_mean(t, tq) * 1e-3,
        "mean_wob_kn": time_mean(t, wob) * 1e-3,
        "rop_ratio": rop_ratio(t, wob, wb, wob_ref, omega_ref),
        "min_table_rpm": wt.min(axis=-1) * RAD_S_TO_RPM,
        "min_bit_rpm": wb.min(axis=-1) * RAD_S_TO_RPM,
        "max_torque_rate_knm_s": max_rate(t, tq) * 1e-3,
        "max_wob_rate_kn_s": max_rate(t, wob) * 1e-3,
        "startup_stick_s": startup_stick(t, stuck),
        **j_split(t, wb, omega_ref, tau, dt_window),
    }
