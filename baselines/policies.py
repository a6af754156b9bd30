"""The paper's controllers as policies on the surface observation of ``DrillString-v0``.

* :class:`PIPolicy` -- eq. (3), T_t = K_p (w_ref - w_t) + K_i (w_ref t - theta_t), constant WOB;
* :class:`DynamicWOBPolicy` -- eq. (3) plus eq. (4), WOB = WOB_ref + K_w (w_t - w_ref);
* :func:`paper_gains` -- the paper's gains per WOB (Table 3 and section 4.3, from :mod:`drill_env.paper`).

Both have stable-baselines3's ``predict(obs, state=None, episode_start=None, deterministic=True) ->
(action, state)`` on one observation (shape (n_obs,)) or a batch (shape (B, n_obs)), surface or full (only
the surface channels are read). They invert the env's documented observation scaling and action mapping, so
they need the env's ``torque_max_knm``, ``wob_offset_frac`` and ``control_dt``: the keyword defaults match
the env defaults, and ``PIPolicy.for_env(env, kp=..., ki=...)`` reads them from an env (or vector env).

Sampling. The env holds each action over a control tick h (zero-order hold). Evaluating eq. (3) at the
tick start and holding it lags the continuous controller by h/2, which at 160 kN moves J by 0.8 points at
h = 10 ms. With ``delay_compensation=True`` (default) the policy applies instead the continuous law's
value at mid-tick, predicted from surface measurements: w_t(t + h/2) ~ w_t + a_t h/2 (a_t the table
acceleration over the last tick, observation channel 2) and (w_ref t - theta_t)(t + h/2) ~ (w_ref t -
theta_t) + (w_ref - w_t) h/2; the same for the WOB of eq. (4). ``delay_compensation=False`` is the plain
sample-and-hold of eq. (3)/(4).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drill_env.env import ANGLE_SCALE, OBS_INDEX, OMEGA_SCALE, WOB_SCALE
from drill_env.paper import PAPER_CASES, PAPER_KW_KNS
from drill_env.params import check_range

_I_DW = OBS_INDEX["table_speed_error"]
_I_ACC = OBS_INDEX["table_accel"]
_I_ERR = OBS_INDEX["angle_error"]
_I_WREF = OBS_INDEX["omega_ref"]
_I_WOBREF = OBS_INDEX["wob_ref"]
_N_SURFACE = len(OBS_INDEX)


def paper_gains(wob_kn: float, policy: str = "pi") -> dict[str, float]:
    """The paper's gains at ``wob_kn`` (kN) for ``policy`` "pi" (Table 3) or "dynwob" (section 4.3).

    Returns ``dict(kp=N m s, ki=N m, kw=kN s/rad)`` (kw = 0 for "pi"). For "dynwob" at 100 kN the paper
    keeps the Table 3 gains with K_w = 1.2 kN s/rad. Raises ValueError for a WOB without published gains.
    """
    if policy not in ("pi", "dynwob"):
        raise ValueError(f"policy = {policy!r} is not allowed; allowed: 'pi', 'dynwob'")
    w = float(wob_kn)
    pi_rows = {c.wob_kn: c for c in PAPER_CASES if c.policy == "pi"}
    if policy == "pi":
        if w not in pi_rows:
            raise ValueError(
                f"the paper gives no PI gains for wob_kn = {wob_kn!r}; available (Table 3): "
                f"{', '.join(f'{k:g}' for k in sorted(pi_rows))} kN")
        c = pi_rows[w]
        return {"kp": c.kp, "ki": c.ki, "kw": 0.0}
    dyn_rows = {c.wob_kn: c for c in PAPER_CASES if c.policy == "dynwob"}
    if w in dyn_rows:
        c = dyn_rows[w]
        return {"kp": c.kp, "ki": c.ki, "kw": c.kw_kns}
    if w in pi_rows and w in PAPER_KW_KNS:  # 100 kN: Table 3 gains, K_w from the section 4.3 list
        c = pi_rows[w]
        return {"kp": c.kp, "ki": c.ki, "kw": PAPER_KW_KNS[w]}
    available = sorted(set(dyn_rows) | (set(pi_rows) & set(PAPER_KW_KNS)))
    extra = (f" (section 4.3 lists K_w = {PAPER_KW_KNS[w]:g} kN s/rad for {w:g} kN but no PI gains)"
             if w in PAPER_KW_KNS else "")
    raise ValueError(f"the paper gives no dynamic-WOB gains for wob_kn = {wob_kn!r}{extra}; available: "
                     f"{', '.join(f'{k:g}' for k in available)} kN")


class PIPolicy:
    """PI control of the table torque, eq. (3), at constant WOB (action[1] = 0).

    ``kp`` in N m s, ``ki`` in N m; ``torque_max_knm``, ``wob_offset_frac`` and ``control_dt`` must match
    the env (defaults do; or use :meth:`for_env`). See the module docstring for ``delay_compensation``.
    """

    kw_kns: float = 0.0
    _paper_policy = "pi"

    def __init__(self, kp: float = 675.0, ki: float = 175.0, *, torque_max_knm: float = 40.0,
                 wob_offset_frac: float = 0.2, control_dt: float = 0.01, delay_compensation: bool = True):
        check_range("kp", float(kp), 0.0, 1e6, unit="N m s")
        check_range("ki", float(ki), 0.0, 1e6, unit="N m")
        check_range("torque_max_knm", float(torque_max_knm), 0.0, 200.0, lo_open=True, unit="kN m")
        check_range("wob_offset_frac", float(wob_offset_frac), 0.0, 0.5)
        check_range("control_dt", float(control_dt), 0.0, 1.0, lo_open=True, unit="s")
        self.kp = float(kp)
        self.ki = float(ki)
        self.torque_max = float(torque_max_knm) * 1e3
        self.wob_offset_frac = float(wob_offset_frac)
        self.control_dt = float(control_dt)
        self.delay_compensation = bool(delay_compensation)

    @classmethod
    def for_env(cls, env, **gains: Any):
        """The policy with the action mapping and tick of ``env`` (a single or vector env, wrapped or not)."""
        cfg = env.unwrapped.config
        return cls(**gains, torque_max_knm=cfg.torque_max_knm, wob_offset_frac=cfg.wob_offset_frac,
                   control_dt=cfg.control_dt)

    @classmethod
    def from_paper(cls, wob_kn: float, **kwargs: Any):
        """The policy with the paper's gains at ``wob_kn`` (see :func:`paper_gains`)."""
        g = paper_gains(wob_kn, cls._paper_policy)
        if cls._paper_policy == "pi":
            g.pop("kw")
        return cls(**g, **kwargs)

    def __repr__(self) -> str:
        kw = f", kw={self.kw_kns:g}" if self.kw_kns else ""
        return f"{type(self).__name__}(kp={self.kp:g}, ki={self.ki:g}{kw})"

    def _terms(self, obs: np.ndarray):
        w_ref = obs[:, _I_WREF] * OMEGA_SCALE
        e_w = -obs[:, _I_DW] * w_ref  # w_ref - w_t, rad/s
        e_th = obs[:, _I_ERR] * ANGLE_SCALE  # w_ref t - theta_t, rad
        if self.delay_compensation:
            half = 0.5 * self.control_dt
            e_th = e_th + e_w * half
            e_w = e_w - obs[:, _I_ACC] * w_ref * half
        return e_w, e_th

    def torque(self, obs) -> np.ndarray:
        """Unclipped table torque of eq. (3), N m, for a batch of observations (B, n_obs)."""
        e_w, e_th = self._terms(obs)
        return self.kp * e_w + self.ki * e_th

    def _wob_action(self, obs: np.ndarray, e_w: np.ndarray) -> np.ndarray:
        return np.zeros(obs.shape[0])

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style ``(action, state)``: action float32 of shape (2,) or (B, 2); ``state`` passed through."""
        x = np.asarray(obs, dtype=np.float64)
        single = x.ndim == 1
        x2 = x[None, :] if single else x
        if x2.ndim != 2 or x2.shape[1] < _N_SURFACE:
            raise ValueError(f"obs must have shape (n_obs,) or (B, n_obs) with n_obs >= {_N_SURFACE}, "
                             f"got shape {x.shape}")
        e_w, e_th = self._terms(x2)
        tq = np.clip(self.kp * e_w + self.ki * e_th, 0.0, self.torque_max)
        act = np.empty((x2.shape[0], 2), dtype=np.float32)
        act[:, 0] = 2.0 * tq / self.torque_max - 1.0
        act[:, 1] = self._wob_action(x2, e_w)
        return (act[0] if single else act), state


class DynamicWOBPolicy(PIPolicy):
    """PI torque (eq. 3) with the dynamic WOB of eq. (4), WOB = WOB_ref + K_w (w_t - w_ref).

    ``kw`` in kN s/rad as in the paper. The WOB offset is clipped to the env's +-``wob_offset_frac`` WOB_ref.
    """

    _paper_policy = "dynwob"

    def __init__(self, kp: float = 675.0, ki: float = 175.0, kw: float = 1.4, **kwargs: Any):
        super().__init__(kp, ki, **kwargs)
        check_range("kw", float(kw), 0.0, 1e3, unit="kN s/rad")
        self.kw_kns = float(kw)

    def _wob_action(self, obs: np.ndarray, e_w: np.ndarray) -> np.ndarray:
        span = self.wob_offset_frac * obs[:, _I_WOBREF] * WOB_SCALE
        if self.wob_offset_frac == 0.0:
            return np.zeros(obs.shape[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            a = self.kw_kns * 1e3 * (-e_w) / span
        return np.clip(np.nan_to_num(a, nan=0.0), -1.0, 1.0)


__all__ = ["PIPolicy", "DynamicWOBPolicy", "paper_gains"]
