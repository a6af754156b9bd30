"""Every classical baseline by its short name: ``make_baseline(name, env, **params)``.

* ``pi`` -- the paper's PI, Table 3 gains at the env's WOB_ref (``kp``, ``ki`` override);
* ``dynwob`` -- the paper's dynamic WOB, section 4.3 gains (``kp``, ``ki``, ``kw`` override);
* ``fig6`` -- the Figure 6 PI, K_p 200 N m s, K_i 100 N m at any WOB (``kp``, ``ki`` override);
* ``pi-tuned`` -- PI tuned for the env's nominal scenario and law (``grid``, ``cache``, ``log``; see
  :mod:`baselines.tuning`; on an env with sensor noise or delay re-tuned through the env,
  :mod:`baselines.env_tuning`);
* ``dynwob-tuned`` -- dynamic WOB tuned likewise, K_p, K_i and K_w (``grid``, ``cache``, ``log``);
* ``softspeed`` -- SoftSpeed impedance-tuned PI, :mod:`baselines.softspeed` (``impedance_factor``,
  ``frequency_factor``);
* ``ztorque`` -- Z-Torque / soft torque, :mod:`baselines.ztorque` (``impedance_factor``, ``highpass_factor``,
  ``lowpass_rad_s``, ``speed_bandwidth_rad_s``, ``max_correction``);
* ``observer-lqr`` -- Kalman filter + scheduled LQR on the FE model, :mod:`baselines.observer_lqr`
  (``torque_weight``, ``integral_weight``, ``observer_ratio``, ``kw``);
* ``observer-lqr-tuned`` -- its knobs tuned for the env's nominal scenario through the env
  (:mod:`baselines.observer_lqr_tuning`; ``grid``, ``cache``, ``log``).

Every baseline also takes ``delay_compensation``.

Every factory reads the env's action mapping and tick (``torque_max_knm``, ``wob_offset_frac``,
``control_dt``) and, where it needs one, its nominal scenario (``wob_kn``, ``rpm``: the kwargs, not a
randomized draw) from ``env.unwrapped.config``; a single env or a native vector env both work. An unknown
name or parameter, or a bad value, raises ``ValueError`` with one line naming it and what is allowed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .env_tuning import EnvTunedGains, tuned_dynwob, tuned_pi
from .observer_lqr import ObserverLQRPolicy
from .observer_lqr_tuning import tuned_observer_lqr
from .policies import DynamicWOBPolicy, PIPolicy, paper_gains
from .softspeed import SoftSpeedPolicy
from .ztorque import ZTorquePolicy

#: The paper's Figure 6 PI (J = 81.5 % at 120 kN), the same at every WOB.
FIG6_GAINS = {"kp": 200.0, "ki": 100.0}


def _cfg(env):
    return env.unwrapped.config


def _pi(env, **params):
    g = paper_gains(_cfg(env).wob_kn, "pi")
    return PIPolicy.for_env(env, **{"kp": g["kp"], "ki": g["ki"], **params})


def _dynwob(env, **params):
    return DynamicWOBPolicy.for_env(env, **{**paper_gains(_cfg(env).wob_kn, "dynwob"), **params})


def _fig6(env, **params):
    return PIPolicy.for_env(env, **{**FIG6_GAINS, **params})


def _softspeed(env, **params):
    return SoftSpeedPolicy.for_env(env, **params)


def _ztorque(env, **params):
    return ZTorquePolicy.for_env(env, **params)


def _observer_lqr(env, **params):
    return ObserverLQRPolicy.for_env(env, **params)


#: name -> (factory(env, **params) -> policy, allowed parameter names)
BASELINES: dict[str, Callable[..., Any]] = {
    "pi": _pi,
    "dynwob": _dynwob,
    "fig6": _fig6,
    "pi-tuned": tuned_pi,
    "dynwob-tuned": tuned_dynwob,
    "softspeed": _softspeed,
    "ztorque": _ztorque,
    "observer-lqr": _observer_lqr,
    "observer-lqr-tuned": tuned_observer_lqr,
}

PARAMETERS: dict[str, tuple[str, ...]] = {
    "pi": ("kp", "ki", "delay_compensation"),
    "dynwob": ("kp", "ki", "kw", "delay_compensation"),
    "fig6": ("kp", "ki", "delay_compensation"),
    "pi-tuned": ("grid", "cache", "log", "delay_compensation"),
    "dynwob-tuned": ("grid", "cache", "log", "delay_compensation"),
    "softspeed": ("impedance_factor", "frequency_factor", "delay_compensation"),
    "ztorque": ("impedance_factor", "highpass_factor", "lowpass_rad_s", "speed_bandwidth_rad_s", "max_correction",
                "delay_compensation"),
    "observer-lqr": ("torque_weight", "integral_weight", "observer_ratio", "kw"),
    "observer-lqr-tuned": ("grid", "cache", "log"),
}


def check_name(name: str) -> str:
    """``name`` if it is a baseline, else ``ValueError`` listing the allowed names."""
    if name not in BASELINES:
        raise ValueError(f"baseline = {name!r} is not allowed; allowed: {', '.join(BASELINES)}")
    return name


def make_baseline(name: str, env, **params: Any):
    """The baseline ``name`` for ``env`` (single or native vector env), with ``params`` (see the table)."""
    check_name(name)
    bad = [k for k in params if k not in PARAMETERS[name]]
    if bad:
        raise ValueError(f"{name}: unknown parameter {bad[0]!r}; allowed: {', '.join(PARAMETERS[name])}")
    return BASELINES[name](env, **params)


def describe(name: str, policy) -> str:
    """One line with the gains / design of a baseline built by :func:`make_baseline`."""
    import numpy as np

    def f(x):
        return np.array2string(np.asarray(x), precision=4) if np.ndim(x) else f"{float(x):.4g}"

    if isinstance(policy, SoftSpeedPolicy):
        return (f"SoftSpeed: K_p = {f(policy.kp)} N m s ({f(policy.impedance_factor)} Z, Z = {policy.impedance:.1f}), "
                f"K_i = {f(policy.ki)} N m (Z_top real at {f(policy.omega_tune)} rad/s; omega_s = "
                f"{policy.omega_s:.3f} rad/s)")
    if isinstance(policy, ZTorquePolicy):
        return (f"Z-Torque: Z_g = {f(policy.z_gain)} N m s ({f(policy.impedance_factor)} Z), band-pass "
                f"{f(policy.omega_c)}-{f(policy.omega_lp)} rad/s, speed loop K_ps = {f(policy.kps)} N m s, "
                f"K_is = {f(policy.kis)} N m, correction <= {f(policy.max_correction)} w_ref")
    if isinstance(policy, ObserverLQRPolicy):
        s = (f"observer + LQR: torque weight r = {f(policy.torque_weight)}, integral weight q_i = "
             f"{f(policy.integral_weight)}, observer noise ratio {f(policy.observer_ratio)}, K_w = {f(policy.kw)} "
             f"kN s/rad on the estimated bit speed")
        tuning = getattr(policy, "tuning", None)
        if tuning is not None:
            s += f" (tuned: env J = {100 * tuning.J:.2f} %{', cached' if tuning.from_cache else ''})"
        return s
    s = f"K_p = {f(policy.kp)} N m s, K_i = {f(policy.ki)} N m"
    if isinstance(policy, DynamicWOBPolicy):
        s += f", K_w = {f(policy.kw_kns)} kN s/rad"
    tuning = getattr(policy, "tuning", None)
    if isinstance(tuning, EnvTunedGains):
        s += (f" (tuned: {tuning.source} {tuning.seeds}, env J = {100 * tuning.J:.2f} %; kernel optimum "
              f"{tuning.kernel['kp']:g} / {tuning.kernel['ki']:g}{', cached' if tuning.from_cache else ''})")
    elif tuning is not None:
        s += (f" (tuned: {tuning.source}, kernel J = {100 * tuning.J:.2f} %"
              f"{', cached' if tuning.from_cache else ''})")
    return s


__all__ = ["BASELINES", "PARAMETERS", "FIG6_GAINS", "make_baseline", "check_name", "describe"]
