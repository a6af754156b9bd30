"""The paper's controllers as policies on the surface observation of ``DrillString-v0``, and their base.

* :class:`SurfacePolicy` -- the one copy of the machinery every baseline shares: it inverts the env's
  documented observation scaling (:class:`Surface`: speeds, angle error, table acceleration, torque, WOB in
  SI), maps a table torque (N m) and a WOB offset (N) to the action, handles one observation or a batch and
  ``episode_start``, and holds parameters that are floats or arrays of shape (B,) (one per batch row, for
  batched sweeps on the native vector env);
* :class:`PIPolicy` -- eq. (3), T_t = K_p (w_ref - w_t) + K_i (w_ref t - theta_t), constant WOB;
* :class:`DynamicWOBPolicy` -- eq. (3) plus eq. (4), WOB = WOB_ref + K_w (w_t - w_ref);
* :func:`paper_gains` -- the paper's gains per WOB (Table 3 and section 4.3, from :mod:`drill_env.paper`).

All have stable-baselines3's ``predict(obs, state=None, episode_start=None, deterministic=True) ->
(action, state)`` on one observation (shape (n_obs,)) or a batch (shape (B, n_obs)), surface or full (only
the surface channels are read). They need the env's ``torque_max_knm``, ``wob_offset_frac`` and
``control_dt``: the keyword defaults match the env defaults, and ``PIPolicy.for_env(env, kp=..., ki=...)``
reads them from an env (or vector env).

Sampling. The env holds each action over a control tick h (zero-order hold). Evaluating eq. (3) at the
tick start and holding it lags the continuous controller by h/2, which at 160 kN moves J by 0.8 points at
h = 10 ms. With ``delay_compensation=True`` (default) the policy applies instead the continuous law's
value at mid-tick, predicted from surface measurements: w_t(t + h/2) ~ w_t + a_t h/2 (a_t the table
acceleration over the last tick, observation channel 2) and (w_ref t - theta_t)(t + h/2) ~ (w_ref t -
theta_t) + (w_ref - w_t) h/2; the same for the WOB of eq. (4).

The prediction extrapolates the last tick's acceleration over half a tick. That is a small correction while
half a tick is short against the table's speed-loop time constant J_t / K_p, and it over-corrects beyond:
the sampled P loop on the table inertia is already near its margin there (it loses stability at K_p h /
J_t = 2). Measured at 120 kN, 675/175 (eq. 6 law): J 10.0 / 10.0 / 10.5 / 11.0 % with the prediction at
h = 0.01 / 0.1 / 0.5 / 0.625 s against 10.0 / 10.2 / 12.3 / 13.3 % without, but 34.7 % against 15.0 % at
0.8 s and 55.8 % against 18.8 % at 1 s. So the compensation is applied only where it helps, K_p h / J_t
<= 1 (:data:`COMPENSATION_MAX_KPH_JT`; per batch row when the gains are arrays); above it the policy is
the plain sample-and-hold of eq. (3)/(4). ``delay_compensation="always"`` forces it, ``False`` turns it off.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from drill_env.observation import ANGLE_SCALE, OBS_INDEX, OMEGA_SCALE, WOB_SCALE, surface_batch
from drill_env.paper import PAPER_CASES, PAPER_KW_KNS
from drill_env.params import LIMITS, DrillString, Limit

_I_W = OBS_INDEX["table_speed"]
_I_DW = OBS_INDEX["table_speed_error"]
_I_ACC = OBS_INDEX["table_accel"]
_I_ERR = OBS_INDEX["angle_error"]
_I_TQ = OBS_INDEX["table_torque"]
_I_WOB = OBS_INDEX["wob_error"]
_I_WREF = OBS_INDEX["omega_ref"]
_I_WOBREF = OBS_INDEX["wob_ref"]
_I_TIME = OBS_INDEX["time"]

#: Delay compensation is applied where K_p h / J_t is at most this (see the module docstring).
COMPENSATION_MAX_KPH_JT = 1.0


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


def check_param(name: str, value, limit: Limit):
    """``value`` as a float, or as a float array of shape (B,) (one per batch row), inside ``limit``.

    ``ValueError`` with one line naming ``name``, the offending value and the allowed range.
    """
    arr = np.asarray(value, dtype=float) if not isinstance(value, (bool, np.bool_)) else None
    if arr is None or arr.ndim > 1:
        raise ValueError(f"{name} must be a finite number or a 1-D array of them, got {value!r}")
    if arr.ndim == 0:
        return limit.check(name, float(arr))
    if arr.size == 0:
        raise ValueError(f"{name} must not be an empty array")
    for v in arr:
        limit.check(name, float(v))
    return arr.copy()


def nyquist_rad_s(control_dt: float) -> float:
    """The Nyquist rate of a control tick h, pi / h in rad/s: no discrete filter resolves a higher frequency."""
    return float(np.pi / control_dt)


def check_cutoff(name: str, value, control_dt: float):
    """A filter cut-off (rad/s): inside ``LIMITS["cutoff_rad_s"]`` and below the tick's Nyquist rate."""
    ny = nyquist_rad_s(control_dt)
    return check_param(name, value, Limit(0.0, ny, "rad/s", lo_open=True, hi_open=True))


@dataclass(frozen=True)
class Surface:
    """The surface measurements of a batch, in SI (each an array of shape (B,)), from the observation."""

    omega_ref: np.ndarray  #: w_ref, rad/s
    omega_table: np.ndarray  #: w_t, rad/s
    speed_error: np.ndarray  #: w_ref - w_t, rad/s
    angle_error: np.ndarray  #: w_ref t - theta_t, rad
    accel: np.ndarray  #: (w_t - w_t one tick earlier) / h, rad/s^2
    torque: np.ndarray  #: applied table torque T_t, N m (0 .. T_max: the channel's bounds)
    wob_ref: np.ndarray  #: WOB_ref, N
    wob: np.ndarray  #: applied WOB, N
    time_frac: np.ndarray  #: t / t_end


class SurfacePolicy:
    """Base of every baseline: observation decoding, action mapping, batches, ``episode_start``.

    Subclasses implement :meth:`control` (surface measurements -> table torque in N m and WOB offset in N,
    or None for a constant WOB) and, if they hold internal state (filters), :meth:`reset_rows`. Parameters
    may be floats or arrays of shape (B,) (validated with :func:`check_param`).
    """

    _paper_policy: str | None = None

    def __init__(self, *, torque_max_knm: float = 40.0, wob_offset_frac: float = 0.2, control_dt: float = 0.01,
                 inertia_table: float | None = None):
        self.torque_max = LIMITS["torque_max_knm"].check("torque_max_knm", torque_max_knm) * 1e3
        self.wob_offset_frac = LIMITS["wob_offset_frac"].check("wob_offset_frac", wob_offset_frac)
        self.control_dt = Limit(0.0, 1.0, "s", lo_open=True).check("control_dt", control_dt)
        jt = DrillString().inertia_table if inertia_table is None else inertia_table
        self.inertia_table = Limit(0.0, None, "kg m^2", lo_open=True).check("inertia_table", jt)

    @classmethod
    def for_env(cls, env, **params: Any):
        """The policy with the action mapping and tick of ``env`` (a single or vector env, wrapped or not)."""
        cfg = env.unwrapped.config
        return cls(**params, torque_max_knm=cfg.torque_max_knm, wob_offset_frac=cfg.wob_offset_frac,
                   control_dt=cfg.control_dt)

    # ---------------------------------------------------------------------------------------------
    # the shared machinery

    @staticmethod
    def surface(x2: np.ndarray, torque_max: float) -> Surface:
        """Invert the env's observation scaling (channels of ``OBS_INDEX``) for a batch (B, n_obs)."""
        w_ref = x2[:, _I_WREF] * OMEGA_SCALE
        wob_ref = x2[:, _I_WOBREF] * WOB_SCALE
        return Surface(
            omega_ref=w_ref,
            omega_table=x2[:, _I_W] * OMEGA_SCALE,
            speed_error=-x2[:, _I_DW] * w_ref,
            angle_error=x2[:, _I_ERR] * ANGLE_SCALE,
            accel=x2[:, _I_ACC] * w_ref,  # channel 2 is (w_t(k) - w_t(k-1)) / (h w_ref)
            torque=x2[:, _I_TQ] * torque_max,
            wob_ref=wob_ref,
            wob=(1.0 + x2[:, _I_WOB]) * wob_ref,
            time_frac=x2[:, _I_TIME],
        )

    def _batch(self, obs) -> tuple[np.ndarray, bool]:
        x2, single = surface_batch(obs, np.float64)
        for name, v in self._array_params().items():
            if v.shape[0] != x2.shape[0]:
                raise ValueError(f"{name} holds {v.shape[0]} values (one per batch row) but obs has "
                                 f"{x2.shape[0]} rows")
        return x2, single

    def _array_params(self) -> dict[str, np.ndarray]:
        return {k: v for k, v in vars(self).items() if isinstance(v, np.ndarray) and not k.startswith("_")}

    def action(self, s: Surface, torque: np.ndarray, wob_offset: np.ndarray | None) -> np.ndarray:
        """The env action (B, 2) float32 for a table torque (N m, clipped to [0, T_max]) and a WOB offset
        (N, clipped to +-``wob_offset_frac`` WOB_ref; None = 0)."""
        n = torque.shape[0]
        act = np.empty((n, 2), dtype=np.float32)
        tq = np.clip(torque, 0.0, self.torque_max)
        act[:, 0] = 2.0 * tq / self.torque_max - 1.0
        if wob_offset is None or self.wob_offset_frac == 0.0:
            act[:, 1] = 0.0
        else:
            span = self.wob_offset_frac * s.wob_ref
            with np.errstate(divide="ignore", invalid="ignore"):
                a = wob_offset / span
            act[:, 1] = np.clip(np.nan_to_num(a, nan=0.0), -1.0, 1.0)
        return act

    def compensated(self, kp) -> np.ndarray | bool:
        """Where the half-tick delay compensation applies for speed gain ``kp`` (see the module docstring)."""
        mode = self.delay_compensation
        if mode == "always":
            return True
        if not mode:
            return False
        return np.asarray(kp) * self.control_dt / self.inertia_table <= COMPENSATION_MAX_KPH_JT

    # ---------------------------------------------------------------------------------------------
    # what a subclass provides

    delay_compensation: bool | str = True

    def control(self, s: Surface) -> tuple[np.ndarray, np.ndarray | None]:
        raise NotImplementedError

    def reset_rows(self, rows: np.ndarray, s: Surface, n: int) -> None:
        """Reset the internal state of batch ``rows`` (bool mask of length n) at an episode start."""

    # ---------------------------------------------------------------------------------------------

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style ``(action, state)``: action float32 of shape (2,) or (B, 2); ``state`` passed through.

        ``episode_start`` (bool, or bool array of length B) resets the internal state of those rows (only
        policies with filters have any); rows whose state was never set up start as if at an episode start.
        """
        x2, single = self._batch(obs)
        s = self.surface(x2, self.torque_max)
        n = x2.shape[0]
        rows = np.zeros(n, dtype=bool)
        if episode_start is not None:
            es = np.asarray(episode_start, dtype=bool).reshape(-1)
            if es.size == 1:
                rows[:] = es[0]
            elif es.size == n:
                rows = es.copy()
            else:
                raise ValueError(f"episode_start must have 1 or {n} entries, got {es.size}")
        self.reset_rows(rows, s, n)
        tq, dwob = self.control(s)
        act = self.action(s, tq, dwob)
        return (act[0] if single else act), state


class PIPolicy(SurfacePolicy):
    """PI control of the table torque, eq. (3), at constant WOB (action[1] = 0).

    ``kp`` in N m s, ``ki`` in N m (floats, or arrays of shape (B,) for one gain pair per batch row);
    ``torque_max_knm``, ``wob_offset_frac`` and ``control_dt`` must match the env (defaults do; or use
    :meth:`for_env`). See the module docstring for ``delay_compensation``.
    """

    kw_kns: float = 0.0
    _paper_policy = "pi"

    def __init__(self, kp=675.0, ki=175.0, *, torque_max_knm: float = 40.0, wob_offset_frac: float = 0.2,
                 control_dt: float = 0.01, delay_compensation: bool | str = True,
                 inertia_table: float | None = None):
        super().__init__(torque_max_knm=torque_max_knm, wob_offset_frac=wob_offset_frac, control_dt=control_dt,
                         inertia_table=inertia_table)
        self.kp = check_param("kp", kp, LIMITS["kp"])
        self.ki = check_param("ki", ki, LIMITS["ki"])
        if delay_compensation not in (True, False, "always"):
            raise ValueError(f"delay_compensation = {delay_compensation!r} is not allowed; allowed: True "
                             "(where K_p h / J_t <= 1), False, 'always'")
        self.delay_compensation = delay_compensation

    @classmethod
    def from_paper(cls, wob_kn: float, **kwargs: Any):
        """The policy with the paper's gains at ``wob_kn`` (see :func:`paper_gains`)."""
        g = paper_gains(wob_kn, cls._paper_policy)
        if cls._paper_policy == "pi":
            g.pop("kw")
        return cls(**g, **kwargs)

    def __repr__(self) -> str:
        kw = f", kw={self.kw_kns}" if np.any(self.kw_kns) else ""
        return f"{type(self).__name__}(kp={self.kp}, ki={self.ki}{kw})"

    def top_impedance(self, omega):
        """Z_top(i w) = K_p + i (w J_t - K_i / w) that this PI presents to the string (complex, N m s)."""
        w = np.asarray(omega, dtype=float)
        return self.kp + 1j * (w * self.inertia_table - self.ki / w)

    def errors(self, s: Surface, kp) -> tuple[np.ndarray, np.ndarray]:
        """(w_ref - w_t, w_ref t - theta_t) at mid-tick where compensated (see the module docstring)."""
        e_w, e_th = s.speed_error, s.angle_error
        on = self.compensated(kp)
        if np.any(on):
            half = 0.5 * self.control_dt * np.asarray(on, dtype=float)
            e_th = e_th + e_w * half
            e_w = e_w - s.accel * half
        return e_w, e_th

    def torque(self, obs) -> np.ndarray:
        """Unclipped table torque of eq. (3), N m, for a batch of observations (B, n_obs)."""
        return self.control(self.surface(np.asarray(obs, dtype=float), self.torque_max))[0]

    def control(self, s: Surface):
        e_w, e_th = self.errors(s, self.kp)
        return self.kp * e_w + self.ki * e_th, self.wob_offset(s, e_w)

    def wob_offset(self, s: Surface, e_w: np.ndarray) -> np.ndarray | None:
        return None


class DynamicWOBPolicy(PIPolicy):
    """PI torque (eq. 3) with the dynamic WOB of eq. (4), WOB = WOB_ref + K_w (w_t - w_ref).

    ``kw`` in kN s/rad as in the paper (float or array of shape (B,)). The WOB offset is clipped to the
    env's +-``wob_offset_frac`` WOB_ref.
    """

    _paper_policy = "dynwob"

    def __init__(self, kp=675.0, ki=175.0, kw=1.4, **kwargs: Any):
        super().__init__(kp, ki, **kwargs)
        self.kw_kns = check_param("kw", kw, LIMITS["kw_kns"])

    def wob_offset(self, s: Surface, e_w: np.ndarray) -> np.ndarray:
        return self.kw_kns * 1e3 * (-e_w)


__all__ = ["SurfacePolicy", "Surface", "PIPolicy", "DynamicWOBPolicy", "paper_gains", "check_param",
           "check_cutoff", "nyquist_rad_s", "COMPENSATION_MAX_KPH_JT"]
