"""Direct policies on the surface observation of ``DrillString-v0``: the feature map, the policy classes and
their batched forward pass (what :mod:`agents.direct.trainer` searches over); the policy object and its JSON
file are :mod:`agents.direct.policy`.

**Features** (:attr:`PolicyConfig.base_features`), all from the surface channels of the observation plus a
short history the policy keeps itself (ring buffers per row, reset by ``episode_start``):

| name                    | value                                                                        |
|-------------------------|------------------------------------------------------------------------------|
| `bias`                  | 1                                                                            |
| `speed_error`           | (w_ref - w_t) / (100 rpm), at mid-tick with ``delay_compensation`` (below)   |
| `angle_error`           | (w_ref t - theta_t) / (100 rad), likewise at mid-tick                        |
| `string_torque`         | T_s / T_max, T_s = T_t - J_t dw_t/dt, the string torque at the surface       |
|                         | (table torque and table acceleration channels; J_t of paper Table 1)         |
| `speed_error_lag_<L>s`  | (w_ref - w_t) / (100 rpm) of L seconds ago (the first reading before that)   |
| `string_torque_lag_<L>s`| T_s / T_max of L seconds ago                                                 |
| `startup_<tau>s`        | exp(-t / tau), t the policy's own clock since the episode start (feed-forward)|

``delay_compensation`` evaluates the PI terms at mid-tick as :class:`baselines.PIPolicy` does (the env
holds an action over the tick): e_th + e_w h/2 and e_w - a_t h/2.

**Schedule.** Each base feature is multiplied by every function of a schedule basis on WOB_ref and
omega_ref (observation channels 7 and 6): ``schedule_wob`` "none" (1), "linear" (1, s_W with s_W =
(WOB_ref - 130 kN) / 30 kN) or "hat" (piecewise-linear hat functions on ``wob_knots_kn``, a partition of
unity: the policy is then a linear interpolation of one policy per knot); ``schedule_rpm`` "linear" adds
s_w = (omega_ref - 100 rpm) / 20 rpm to that basis.

**Policy classes.** ``linear``: u = Theta phi, Theta of shape (n_actions, n_features). ``mlp``: one hidden
layer of ``hidden`` tanh units on the base features (bias excluded) and the schedule variables (s_W, s_w),
u = W2 tanh(W1 x + b1), plus the linear policy in parallel when ``skip`` (default). Actions are u through
``squash`` "clip" (to [-1, 1]; the env's own mapping then gives the torque 0..T_max and the WOB offset) or
"tanh". ``actions`` ("torque", "wob") are the env's two action channels; without "wob" the WOB stays at
WOB_ref.

**Initialisation** (:func:`initial_params`): ``zero`` (all zero: constant half torque; from scratch),
``pi`` (Theta reproduces the paper's Table 3 PI, eq. 3, with the same sample-and-hold correction as
:class:`baselines.PIPolicy`: generation 0 of the search is the baseline -- a *warm start*), ``dynwob``
(likewise the paper's PI with dynamic WOB, eq. 4, section 4.3); ``pi-tuned`` / ``dynwob-tuned`` the same
structure with the tuned baselines' gains at each paper WOB (:func:`baselines.tuning.tune`, 100 rpm);
``pi-tuned-env`` / ``dynwob-tuned-env`` with the gains ``evaluate.py``'s ``pi-tuned`` / ``dynwob-tuned`` have on
the run's env at each paper WOB (its nominal scenario at 100 rpm from 70 rpm, 100 s, no randomization:
:mod:`baselines.env_tuning`, which on the rig -- noise, delay -- re-tunes them through the env; on v0 the same gains
as ``-tuned``). On the rig that start is the baseline's gains, not the baseline itself: the direct policy has no
delay compensation. With
``schedule_wob="hat"`` on the paper
WOBs the warm start is exactly the baseline at each paper WOB; with "linear" its gains are the
least-squares line through the paper's gains (the per-WOB baseline only approximately). The MLP's first
layer starts at seeded random weights, its output layer at zero, so its warm start is the linear one.

**Batched forward.** :func:`act` maps parameters of shape (B, P) (or (P,), shared) and observations (B,
n_obs) to actions (B, 2) in numpy, with no loop over rows; every row's result is bitwise independent of the
batch it is in (elementwise operations and fixed-length reductions only), so the trainer's batched
evaluation of a population equals each candidate's own episode in ``gymnasium.make`` bit for bit. ``act`` is
the reference of the compiled policy (:mod:`agents.direct.compiled`: the same numbers inside the env's
compiled tick); tanh is the C library's (:func:`libm_tanh`) in both.

**Policy file** (:meth:`DirectPolicy.save`): JSON with the format tag, the policy config (features,
schedule, class, env interface) and the parameter vector (Python floats round-trip exactly); no pickle, no
code. :func:`agents.loading.load_direct_agent` makes it an agent for ``evaluate.py``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from agents.config import lag_in_ticks
from drill_env.observation import ANGLE_SCALE, OBS_INDEX, OMEGA_SCALE
from drill_env.params import DrillString

FORMAT = "drill_env.direct_policy/1"
POLICY_CLASSES = ("linear", "mlp")
ACTIONS = ("torque", "wob")
SQUASHES = ("clip", "tanh")
SCHEDULE_WOB = ("none", "linear", "hat")
SCHEDULE_RPM = ("none", "linear")
INITS = ("zero", "pi", "dynwob", "pi-tuned", "dynwob-tuned", "pi-tuned-env", "dynwob-tuned-env")
#: Centre and half-width of the schedule variables s_W (kN) and s_w (rpm).
WOB_CENTER_KN, WOB_HALF_KN = 130.0, 30.0
RPM_CENTER, RPM_HALF = 100.0, 20.0
#: exp(-t / tau) is taken as 0 beyond this many tau (exp(-40) = 4e-18), so its table stays short.
STARTUP_CUTOFF = 40.0

_I_DW = OBS_INDEX["table_speed_error"]
_I_ACC = OBS_INDEX["table_accel"]
_I_ERR = OBS_INDEX["angle_error"]
_I_TQ = OBS_INDEX["table_torque"]
_I_WREF = OBS_INDEX["omega_ref"]
_I_WOBREF = OBS_INDEX["wob_ref"]


def _tuple_of_floats(name: str, v: Any) -> tuple[float, ...]:
    if v is None:
        return ()
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v]
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise ValueError(f"policy.{name} must be a list of numbers, got {v!r}") from None
    if not all(math.isfinite(x) and x > 0 for x in out):
        raise ValueError(f"policy.{name} = {list(out)} must hold finite numbers > 0")
    return out


@dataclass(frozen=True)
class PolicyConfig:
    """What a direct policy computes (see the module docstring); invalid values raise ``ValueError``.

    The last four fields are the env interface the features are scaled for (the trainer sets them from the
    training env; ``evaluate.py`` builds its envs with them).
    """

    policy_class: str = "linear"
    hidden: int = 8
    skip: bool = True
    squash: str = "clip"
    actions: tuple[str, ...] = ("torque", "wob")
    delay_compensation: bool = True
    string_torque: bool = True
    speed_lags_s: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0)
    torque_lags_s: tuple[float, ...] = ()
    startup_tau_s: tuple[float, ...] = (1.0, 3.0)
    schedule_wob: str = "hat"
    schedule_rpm: str = "linear"
    wob_knots_kn: tuple[float, ...] = (100.0, 120.0, 140.0, 160.0)
    control_dt: float = 0.01
    torque_max_knm: float = 40.0
    wob_offset_frac: float = 0.2
    obs_mode: str = "surface"

    def __post_init__(self) -> None:
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        if self.policy_class not in POLICY_CLASSES:
            raise ValueError(f"policy.class = {self.policy_class!r} is not allowed; allowed: "
                             f"{', '.join(POLICY_CLASSES)}")
        h = self.hidden
        if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or not 1 <= h <= 256:
            raise ValueError(f"policy.hidden = {h!r} is out of range; allowed: integer in [1, 256]")
        put("hidden", int(h))
        if self.squash not in SQUASHES:
            raise ValueError(f"policy.squash = {self.squash!r} is not allowed; allowed: {', '.join(SQUASHES)}")
        acts = (self.actions,) if isinstance(self.actions, str) else tuple(self.actions)
        if not acts or acts[0] != "torque" or any(a not in ACTIONS for a in acts) or len(set(acts)) != len(acts):
            raise ValueError(f"policy.actions = {list(acts)} is not allowed; allowed: [torque] or [torque, wob]")
        put("actions", acts)
        for name in ("skip", "delay_compensation", "string_torque"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"policy.{name} must be true or false, got {getattr(self, name)!r}")
            put(name, bool(getattr(self, name)))
        for name in ("speed_lags_s", "torque_lags_s", "startup_tau_s", "wob_knots_kn"):
            put(name, _tuple_of_floats(name, getattr(self, name)))
        if self.schedule_wob not in SCHEDULE_WOB:
            raise ValueError(f"policy.schedule_wob = {self.schedule_wob!r} is not allowed; allowed: "
                             f"{', '.join(SCHEDULE_WOB)}")
        if self.schedule_rpm not in SCHEDULE_RPM:
            raise ValueError(f"policy.schedule_rpm = {self.schedule_rpm!r} is not allowed; allowed: "
                             f"{', '.join(SCHEDULE_RPM)}")
        k = self.wob_knots_kn
        if self.schedule_wob == "hat" and (len(k) < 2 or any(b <= a for a, b in zip(k, k[1:], strict=False))):
            raise ValueError(f"policy.wob_knots_kn = {list(k)} must be at least two increasing WOBs (kN)")
        for name, lo, hi in (("control_dt", 0.0, 1.0), ("torque_max_knm", 0.0, 200.0), ("wob_offset_frac", 0.0, 0.5)):
            v = getattr(self, name)
            closed = name == "wob_offset_frac"
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and lo <= v <= hi and (closed or v > lo)
            if not ok:
                raise ValueError(f"policy.{name} = {v!r} is out of range; allowed: {'[' if closed else '('}"
                                 f"{lo:g}, {hi:g}]")
            put(name, float(v))
        if self.obs_mode not in ("surface", "full"):
            raise ValueError(f"policy.obs_mode = {self.obs_mode!r} is not allowed; allowed: surface, full")
        for lag in self.speed_lags_s + self.torque_lags_s:
            if lag_in_ticks(lag, self.control_dt, "policy lag") < 1:
                raise ValueError(f"a lag of {lag:g} s is shorter than the control tick {self.control_dt:g} s")

    # ---- construction and serialisation

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> PolicyConfig:
        """From a config mapping (``class`` is accepted for ``policy_class``); unknown keys raise ValueError."""
        d = dict(d or {})
        if "class" in d:
            d["policy_class"] = d.pop("class")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            allowed = ", ".join(["class", *sorted(names - {"policy_class"})])
            raise ValueError(f"policy has unknown key {unknown[0]!r}; allowed: {allowed}")
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["class"] = d.pop("policy_class")
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    def interface(self) -> dict[str, Any]:
        """The env kwargs of the agent's interface (what ``evaluate.py`` builds its envs with)."""
        return {"control_dt": self.control_dt, "torque_max_knm": self.torque_max_knm,
                "wob_offset_frac": self.wob_offset_frac, "obs_mode": self.obs_mode}

    # ---- shapes and names

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def base_features(self) -> tuple[str, ...]:
        names = ["bias", "speed_error", "angle_error"]
        if self.string_torque:
            names.append("string_torque")
        names += [f"speed_error_lag_{x:g}s" for x in self.speed_lags_s]
        names += [f"string_torque_lag_{x:g}s" for x in self.torque_lags_s]
        names += [f"startup_{x:g}s" for x in self.startup_tau_s]
        return tuple(names)

    @property
    def schedule_basis(self) -> tuple[str, ...]:
        basis = {"none": ["1"], "linear": ["1", "s_wob"], "hat": [f"hat_{k:g}kN" for k in self.wob_knots_kn]}
        out = basis[self.schedule_wob]
        if self.schedule_rpm == "linear":
            out = [*out, "s_rpm"]
        return tuple(out)

    @property
    def schedule_vars(self) -> tuple[str, ...]:
        """The MLP's schedule inputs."""
        return tuple(v for v, on in (("s_wob", self.schedule_wob != "none"), ("s_rpm", self.schedule_rpm != "none"))
                     if on)

    @property
    def features(self) -> tuple[str, ...]:
        """Names of the linear policy's features: each base feature times each schedule function."""
        return tuple(f if m == "1" else f"{f}*{m}" for f in self.base_features for m in self.schedule_basis)

    @property
    def has_linear(self) -> bool:
        return self.policy_class == "linear" or self.skip

    @property
    def n_inputs(self) -> int:
        """Inputs of the MLP: the base features but the bias, and the schedule variables."""
        return len(self.base_features) - 1 + len(self.schedule_vars)

    @property
    def n_params(self) -> int:
        n = self.n_actions * len(self.features) if self.has_linear else 0
        if self.policy_class == "mlp":
            n += self.hidden * (self.n_inputs + 1) + self.n_actions * self.hidden
        return n

    def param_names(self) -> list[str]:
        names = []
        if self.has_linear:
            names += [f"{a}:{f}" for a in self.actions for f in self.features]
        if self.policy_class == "mlp":
            inputs = [*self.base_features[1:], *self.schedule_vars]
            names += [f"W1[{h}]:{x}" for h in range(self.hidden) for x in inputs]
            names += [f"b1[{h}]" for h in range(self.hidden)]
            names += [f"W2:{a}[{h}]" for a in self.actions for h in range(self.hidden)]
        return names

    def lag_ticks(self, lags_s: tuple[float, ...]) -> tuple[int, ...]:
        return tuple(lag_in_ticks(x, self.control_dt, warn=False) for x in lags_s)  # (warned at the check)


# --------------------------------------------------------------------------------------------------
# history


@dataclass
class History:
    """The per-row memory of a batch of B policy rows: ticks since the episode start and the rings of the
    lagged channels (a shared write position: every row is written at every call)."""

    ticks: np.ndarray  #: (B,) int64
    speed: np.ndarray  #: (B, R_speed) float64 ring of speed_error (R = longest lag + 1)
    torque: np.ndarray  #: (B, R_torque) float64 ring of string_torque
    pos: int = 0
    fresh: np.ndarray = field(default=None)  #: (B,) bool: start the rows' history at the next call

    @property
    def n(self) -> int:
        return int(self.ticks.shape[0])


def new_history(cfg: PolicyConfig, n: int) -> History:
    rs = max(cfg.lag_ticks(cfg.speed_lags_s), default=0) + 1
    rt = max(cfg.lag_ticks(cfg.torque_lags_s), default=0) + 1
    return History(np.zeros(n, dtype=np.int64), np.zeros((n, rs)), np.zeros((n, rt)), 0, np.ones(n, dtype=bool))


_STARTUP_TABLES: dict[tuple[float, float], np.ndarray] = {}


def _startup_table(tau: float, dt: float) -> np.ndarray:
    """exp(-k dt / tau) for k = 0 .. STARTUP_CUTOFF tau / dt, by ``math.exp`` (the same bits for any batch)."""
    key = (tau, dt)
    t = _STARTUP_TABLES.get(key)
    if t is None:
        n = int(math.ceil(STARTUP_CUTOFF * tau / dt)) + 1
        t = np.array([math.exp(-k * dt / tau) for k in range(n)] + [0.0])
        _STARTUP_TABLES[key] = t
    return t


# --------------------------------------------------------------------------------------------------
# the batched forward pass


def features(cfg: PolicyConfig, obs: np.ndarray, hist: History) -> tuple[np.ndarray, np.ndarray]:
    """(base features (B, F_base), schedule (B, n_basis)) of a batch of observations; advances ``hist``.

    Rows whose ``hist.fresh`` is set start their history here (the rings take this reading, the clock 0).
    """
    x = np.asarray(obs, dtype=np.float64)
    b = x.shape[0]
    w_ref = x[:, _I_WREF] * OMEGA_SCALE
    e_w = -x[:, _I_DW] * w_ref  # w_ref - w_t, rad/s
    acc = x[:, _I_ACC] * w_ref  # dw_t/dt over the last tick, rad/s^2
    e_th = x[:, _I_ERR] * ANGLE_SCALE  # w_ref t - theta_t, rad
    if cfg.delay_compensation:
        half = 0.5 * cfg.control_dt
        e_th = e_th + e_w * half
        e_wc = e_w - acc * half
    else:
        e_wc = e_w
    tmax = cfg.torque_max_knm * 1e3
    t_s = x[:, _I_TQ] - DrillString().inertia_table * acc / tmax  # (T_t - J_t dw_t/dt) / T_max
    speed_now = e_w / OMEGA_SCALE
    fresh = hist.fresh
    if fresh.any():
        hist.ticks[fresh] = 0
        hist.speed[fresh] = speed_now[fresh, None]
        hist.torque[fresh] = t_s[fresh, None]
        fresh[:] = False
    cols = [np.ones(b), e_wc / OMEGA_SCALE, e_th / ANGLE_SCALE]
    if cfg.string_torque:
        cols.append(t_s)
    rs, rt = hist.speed.shape[1], hist.torque.shape[1]
    hist.speed[:, hist.pos % rs] = speed_now
    hist.torque[:, hist.pos % rt] = t_s
    cols += [hist.speed[:, (hist.pos - k) % rs] for k in cfg.lag_ticks(cfg.speed_lags_s)]
    cols += [hist.torque[:, (hist.pos - k) % rt] for k in cfg.lag_ticks(cfg.torque_lags_s)]
    for tau in cfg.startup_tau_s:
        table = _startup_table(tau, cfg.control_dt)
        cols.append(table[np.minimum(hist.ticks, table.size - 1)])
    hist.pos += 1
    hist.ticks += 1
    phi = np.stack(cols, axis=1)
    return phi, schedule(cfg, x)


def schedule_vars(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s_W, s_w) of a batch of float64 observations."""
    s_wob = (x[:, _I_WOBREF] * 100.0 - WOB_CENTER_KN) / WOB_HALF_KN
    s_rpm = (x[:, _I_WREF] * 100.0 - RPM_CENTER) / RPM_HALF
    return s_wob, s_rpm


def hat_functions(knots: tuple[float, ...], w: np.ndarray) -> list[np.ndarray]:
    """Piecewise-linear hats on ``knots`` at ``w`` (clamped to the knot range): they sum to 1."""
    w = np.clip(w, knots[0], knots[-1])
    out = []
    for i, k in enumerate(knots):
        h = np.zeros_like(w)
        if i > 0:
            lo = knots[i - 1]
            sel = (w >= lo) & (w <= k)
            h = np.where(sel, (w - lo) / (k - lo), h)
        if i < len(knots) - 1:
            hi = knots[i + 1]
            sel = (w >= k) & (w <= hi)
            h = np.where(sel, (hi - w) / (hi - k), h)
        out.append(h)
    return out


def schedule(cfg: PolicyConfig, x: np.ndarray) -> np.ndarray:
    """The schedule basis (B, n_basis) of a batch of float64 observations."""
    s_wob, s_rpm = schedule_vars(x)
    one = np.ones(x.shape[0])
    if cfg.schedule_wob == "none":
        cols = [one]
    elif cfg.schedule_wob == "linear":
        cols = [one, s_wob]
    else:
        cols = hat_functions(cfg.wob_knots_kn, x[:, _I_WOBREF] * 100.0)
    if cfg.schedule_rpm == "linear":
        cols.append(s_rpm)
    return np.stack(cols, axis=1)


def libm_tanh(z: np.ndarray) -> np.ndarray:
    """tanh elementwise by the C library (``math.tanh``), not ``np.tanh``: numpy's SIMD tanh (SVML-derived, chosen
    by the CPU) differs from the C library's in the last bit for about a third of float64 inputs, and the
    compiled policy (:mod:`agents.direct.compiled`) gets the C library's from numba; with this one both agree
    bit for bit on any CPU."""
    z = np.asarray(z, dtype=np.float64)
    return np.fromiter(map(math.tanh, z.ravel().tolist()), np.float64, z.size).reshape(z.shape)


def act(cfg: PolicyConfig, params: np.ndarray, obs: np.ndarray, hist: History) -> np.ndarray:
    """Actions (B, 2) float32 of a batch: ``params`` (B, P) one row per observation, or (P,) shared."""
    u = forward(cfg, params, obs, hist)
    a = np.zeros((u.shape[0], 2), dtype=np.float32)
    a[:, 0] = u[:, 0]
    if u.shape[1] > 1:
        a[:, 1] = u[:, 1]
    return a


def forward(cfg: PolicyConfig, params: np.ndarray, obs: np.ndarray, hist: History) -> np.ndarray:
    """The squashed outputs (B, n_actions) float64 of :func:`act`, before the float32 actions."""
    phi, basis = features(cfg, obs, hist)
    b = phi.shape[0]
    p = np.asarray(params, dtype=np.float64)
    p = p.reshape(1, -1) if p.ndim == 1 else p
    if p.shape[1] != cfg.n_params or p.shape[0] not in (1, b):
        raise ValueError(f"params must have shape ({cfg.n_params},) or ({b}, {cfg.n_params}), got {params.shape}")
    na = cfg.n_actions
    u = np.zeros((b, na))
    j = 0
    if cfg.has_linear:
        full = (phi[:, :, None] * basis[:, None, :]).reshape(b, -1)  # feature f * basis m at f * M + m
        nf = full.shape[1]
        theta = p[:, : na * nf].reshape(p.shape[0], na, nf)
        u = u + (theta * full[:, None, :]).sum(axis=-1)
        j = na * nf
    if cfg.policy_class == "mlp":
        h, d = cfg.hidden, cfg.n_inputs
        s_wob, s_rpm = schedule_vars(np.asarray(obs, dtype=np.float64))
        extra = [v for v, on in ((s_wob, cfg.schedule_wob != "none"), (s_rpm, cfg.schedule_rpm != "none")) if on]
        xin = np.concatenate([phi[:, 1:], *(e[:, None] for e in extra)], axis=1)
        w1 = p[:, j: j + h * d].reshape(p.shape[0], h, d)
        b1 = p[:, j + h * d: j + h * d + h]
        w2 = p[:, j + h * d + h: j + h * d + h + na * h].reshape(p.shape[0], na, h)
        z = (w1 * xin[:, None, :]).sum(axis=-1) + b1
        u = u + (w2 * libm_tanh(z)[:, None, :]).sum(axis=-1)
    return np.clip(u, -1.0, 1.0) if cfg.squash == "clip" else libm_tanh(u)


# --------------------------------------------------------------------------------------------------
# initialisation


def _env_tuned(env_id: str, wobs: list[float], dynamic: bool, cfg: PolicyConfig | None) -> list:
    """The tuned baseline's gains (``.kp``, ``.ki``, ``.kw``) on ``env_id``'s nominal scenario at each WOB of
    ``wobs``, 100 rpm from 70 rpm, 100 s, as ``evaluate.py`` builds ``pi-tuned`` / ``dynwob-tuned`` there (cached)."""
    import gymnasium as gym

    import drill_env  # noqa: F401 -- registers the ids
    from baselines.env_tuning import tuned_dynwob, tuned_pi

    kw = {} if cfg is None else {"torque_max_knm": cfg.torque_max_knm, "wob_offset_frac": cfg.wob_offset_frac}
    out = []
    for w in wobs:
        env = gym.make(env_id, wob_kn=w, rpm=100.0, initial_rpm=70.0, t_end=100.0, randomize=None, **kw)
        try:
            out.append((tuned_dynwob if dynamic else tuned_pi)(env).tuning)
        finally:
            env.close()
    return out


def _paper_gain_curves(init: str, cfg: PolicyConfig | None = None, env_id: str | None = None
                       ) -> tuple[list[float], list[float], list[float], list[float]]:
    """(WOBs kN, K_p N m s, K_i N m, K_w kN s/rad) of the baseline ``init`` at the paper WOBs: the paper's ("pi",
    "dynwob") or the tuned ones ("pi-tuned", "dynwob-tuned": :func:`baselines.tuning.tune` at each paper WOB,
    100 rpm from 70 rpm, eq. (6), ideal actuation -- ``DrillString-v0``'s nominal cases; cached on disk)."""
    wobs = [100.0, 120.0, 140.0, 160.0]
    if init.endswith("-tuned-env"):
        dyn = init.startswith("dynwob")
        g = _env_tuned(env_id or "DrillString-v0", wobs, dyn, cfg)
        return wobs, [x.kp for x in g], [x.ki for x in g], [x.kw if dyn else 0.0 for x in g]
    if init.endswith("-tuned"):
        from baselines.tuning import tune

        kw = {} if cfg is None else {"torque_max_knm": cfg.torque_max_knm, "wob_offset_frac": cfg.wob_offset_frac}
        g = [tune(wob_kn=w, rpm=100.0, dynamic=init == "dynwob-tuned", **kw) for w in wobs]
        return wobs, [x.kp for x in g], [x.ki for x in g], [x.kw if init == "dynwob-tuned" else 0.0 for x in g]
    from baselines import paper_gains

    g = [paper_gains(w, init) for w in wobs]
    return wobs, [x["kp"] for x in g], [x["ki"] for x in g], [x["kw"] for x in g]


def initial_params(cfg: PolicyConfig, init: str = "pi", seed: int = 0, env_id: str | None = None) -> np.ndarray:
    """The starting parameter vector (see the module docstring), one of :data:`INITS`; ``env_id`` is the env
    whose tuned baselines the ``-tuned-env`` inits take (default ``DrillString-v0``)."""
    if init not in INITS:
        raise ValueError(f"init = {init!r} is not allowed; allowed: {', '.join(INITS)}")
    p = np.zeros(cfg.n_params)
    if cfg.policy_class == "mlp":
        j0 = cfg.n_actions * len(cfg.features) if cfg.has_linear else 0
        d = cfg.n_inputs
        rng = np.random.default_rng(seed)
        p[j0: j0 + cfg.hidden * d] = rng.standard_normal(cfg.hidden * d) / math.sqrt(d)
    if init == "zero":
        return p
    if cfg.squash != "clip" or not cfg.has_linear:
        raise ValueError(f"init = {init!r} needs squash 'clip' and a linear part (class linear, or mlp with skip)")
    dynamic = init.startswith("dynwob")
    if dynamic and "wob" not in cfg.actions:
        raise ValueError(f"init = {init!r} needs the wob action (policy.actions [torque, wob])")
    wobs, kp, ki, kw = _paper_gain_curves(init, cfg, env_id)
    tmax = cfg.torque_max_knm * 1e3
    # per unit of gain, the feature coefficients: u0 = -1 + 2 K_p e_w / T_max + 2 K_i e_th / T_max
    curves = {
        (0, "bias"): lambda w: -1.0 + 0.0 * w,
        (0, "speed_error"): lambda w: 2.0 * np.interp(w, wobs, kp) * OMEGA_SCALE / tmax,
        (0, "angle_error"): lambda w: 2.0 * np.interp(w, wobs, ki) * ANGLE_SCALE / tmax,
    }
    if dynamic:
        # eq. (4): WOB offset K_w (w_t - w_ref) = a1 frac WOB_ref, so a1 = -K_w (100 rpm) speed_error / (frac WOB_ref)
        frac = cfg.wob_offset_frac
        if frac == 0.0:
            raise ValueError(f"init = {init!r} needs wob_offset_frac > 0")
        curves[(1, "speed_error")] = lambda w: -np.interp(w, wobs, kw) * 1e3 * OMEGA_SCALE / (frac * w * 1e3)
    basis, nf = cfg.schedule_basis, len(cfg.features)
    base = cfg.base_features
    for (a, feat), curve in curves.items():
        fi = base.index(feat)
        if cfg.schedule_wob == "hat":
            coef = [float(curve(np.asarray(k))) for k in cfg.wob_knots_kn]
        elif cfg.schedule_wob == "linear":  # least-squares line in s_W through the paper's four WOBs
            s = (np.asarray(wobs) - WOB_CENTER_KN) / WOB_HALF_KN
            c0, c1 = np.polynomial.polynomial.polyfit(s, curve(np.asarray(wobs)), 1)
            coef = [float(c0), float(c1)]
        else:  # one set of gains: the paper's at 120 kN
            coef = [float(curve(np.asarray(120.0)))]
        for m, c in enumerate(coef):
            p[a * nf + fi * len(basis) + m] = c
    return p
