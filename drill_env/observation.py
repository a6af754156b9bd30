"""The observation layout and scales of the env, as plain data (no numba, no gymnasium): what the compiled
tick (:mod:`drill_env._envstep`) writes, what the env documents, and what the baselines and agents read
(:data:`OBS_INDEX`, :data:`OMEGA_SCALE`, ...) without importing the env.

The surface channels, in order (:data:`SURFACE_NAMES`); with ``obs_mode="full"`` the downhole ones follow
(bit speed, stuck flag, element speeds, element twists; see :func:`obs_bounds`).
"""

from __future__ import annotations

import numpy as np

from .params import RAD_S_TO_RPM

OMEGA_SCALE = 100.0 / RAD_S_TO_RPM  #: 100 rpm in rad/s
WOB_SCALE = 100e3  #: 100 kN in N
ANGLE_SCALE = 100.0  #: rad
TWIST_SCALE = 10.0  #: rad
OBS_LIMIT = 50.0  #: bound of the unbounded (scaled) channels

SURFACE_NAMES = (
    "table_speed",  # w_t / 100 rpm
    "table_speed_error",  # (w_t - w_ref) / w_ref
    "table_accel",  # (w_t - w_t of the previous tick) / (control_dt w_ref), 1/s
    "angle_error",  # (w_ref t - theta_t) / 100 rad
    "table_torque",  # T_t / T_max
    "wob_error",  # (WOB - WOB_ref) / WOB_ref
    "omega_ref",  # w_ref / 100 rpm
    "wob_ref",  # WOB_ref / 100 kN
    "time",  # t / t_end
)
N_SURFACE = len(SURFACE_NAMES)
#: Channels 0 .. N_MEASURED - 1 come from the rig's sensors (noise and delay apply to them); the others
#: are the set points and the clock, known exactly.
N_MEASURED = 6
SURFACE_LOW = (-OBS_LIMIT, -OBS_LIMIT, -OBS_LIMIT, -OBS_LIMIT, 0.0, -1.0, 0.0, 0.0, 0.0)
SURFACE_HIGH = (OBS_LIMIT, OBS_LIMIT, OBS_LIMIT, OBS_LIMIT, 1.0, 1.0, 10.0, 10.0, 1.0)
#: Position of each surface channel in the observation.
OBS_INDEX = {name: i for i, name in enumerate(SURFACE_NAMES)}


def surface_batch(obs, dtype=np.float64) -> tuple[np.ndarray, bool]:
    """``obs`` (one observation (n_obs,) or a batch (B, n_obs)) as a (B, n_obs) array of ``dtype``, and whether
    it was one; ValueError unless it holds at least the surface channels."""
    x = np.asarray(obs, dtype=dtype)
    single = x.ndim == 1
    x2 = x[None, :] if single else x
    if x2.ndim != 2 or x2.shape[1] < N_SURFACE:
        raise ValueError(f"obs must have shape (n_obs,) or (B, n_obs) with n_obs >= {N_SURFACE}, got shape {x.shape}")
    return x2, single


def obs_bounds(n_elements: int, full: bool) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the observation: the surface channels, then with ``full`` the downhole ones."""
    lo, hi = list(SURFACE_LOW), list(SURFACE_HIGH)
    if full:
        n, lim = n_elements, OBS_LIMIT
        lo += [-lim, 0.0] + [-lim] * n + [-lim] * (n - 1)
        hi += [lim, 1.0] + [lim] * n + [lim] * (n - 1)
    return np.array(lo, dtype=np.float32), np.array(hi, dtype=np.float32)
