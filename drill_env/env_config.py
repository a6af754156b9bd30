"""Settings of ``DrillString-v0`` and the draw of one episode.

* :class:`EnvConfig` -- the env's keyword arguments, validated (ranges from :data:`drill_env.params.LIMITS`);
* :meth:`EnvConfig.with_options` -- the settings of one ``reset(options=...)``;
* :func:`draw_system` -- one episode's scenario, bit-rock law, actuators and sensor-noise key, drawn from
  the env's random generator in a fixed, documented order;
* :data:`RESET_INFO_NAMES` -- what the reset ``info`` reports of the episode (:meth:`Episode.info`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from . import simulate as _sim
from .params import LIMITS, TABLE2_FRICTION, Actuators, BitRockLaw, Scenario
from .protocol import TRAIN_RANDOMIZE, grid_randomize

OBS_MODES = ("surface", "full")
#: The bit-rock laws an env episode can follow (one for the whole episode, never switched).
FRICTION_SOURCES = ("eq6", "table2")
RANDOMIZE_KEYS = ("wob_kn", "rpm", "initial_rpm", "friction_scale", "actuator_scale")
OPTION_KEYS = ("wob_kn", "rpm", "initial_rpm", "randomize")
#: What action[0] commands (the env's ``action_mode``): "torque" -- the table torque, 0 at -1 and T_max at
#: +1 (the default, the mission's interface); "centred_torque" -- the table torque centred on T_0, the torque
#: that holds w_ref at the nominal friction (:func:`hold_torque`); "speed_setpoint" -- the set point of the
#: top drive's own PI speed loop (Table 3 gains). action[1] is the WOB offset in every mode.
ACTION_MODES = ("torque", "centred_torque", "speed_setpoint")
#: The initial states of ``initial_mix`` (fractions drawn at reset): "sliding" -- the paper's start (free
#: rotation at the initial rpm, the bit slipping on the rock); "stuck" -- the string at rest, untwisted, the bit
#: held; "steady" -- rigid rotation at w_ref under the twist that carries T_0, the table torque at T_0.
INITIAL_STATES = ("sliding", "stuck", "steady")
_RANGED = ("wob_kn", "rpm", "initial_rpm")  # settings that randomize draws as (low, high) or a choice
_SCALES = ("friction_scale", "actuator_scale")  # settings that randomize draws as factors in [1 - x, 1 + x]

#: Reset-info entries describing the episode (the draws and the rig parameters), all floats.
RESET_INFO_NAMES = (
    "wob_ref_kn",
    "rpm_ref",
    "initial_rpm",
    "scale_a1",
    "scale_a2",
    "scale_beta",
    "torque_max_knm",
    "torque_lag_s",
    "torque_slew_knm_s",
    "wob_lag_s",
    "wob_slew_kn_s",
    "sensor_noise",
    "sensor_delay_s",
    "sensor_delay_ticks",
    "string_length_m",
)

_NOISE_KEY_END = 2**52  # keys are exact in a float64 column of the packed arrays


def _check(limit: str, name: str, value: Any) -> float:
    """``LIMITS[limit].check``, with the allowed range in the message for a non-number or NaN as well."""
    lim = LIMITS[limit]
    try:
        return lim.check(name, value)
    except ValueError as exc:
        if "allowed" in str(exc):
            raise
        raise ValueError(f"{exc}; allowed: {lim}") from None


_RANDOMIZE_ALLOWED = (f"None, {TRAIN_RANDOMIZE!r} (the training grid of drill_env.protocol) or a dict with keys in "
                      f"{', '.join(RANDOMIZE_KEYS)}")


def _normalize_choice(key: str, val: Any) -> dict[str, tuple[float, ...]]:
    lim = LIMITS[key]
    c = val.get("choice") if len(val) == 1 else None
    if c is None or isinstance(c, (str, bytes)) or not hasattr(c, "__len__") or len(c) < 1:
        raise ValueError(f"randomize[{key!r}] = {val!r} is not allowed; allowed: {{'choice': [v, ...]}} (at least "
                         f"one value in {lim}) or a (low, high) pair")
    return {"choice": tuple(lim.check(f"randomize[{key!r}]['choice'][{i}]", v) for i, v in enumerate(c))}


def _normalize_randomize(r: Any) -> dict[str, Any] | None:
    """``randomize`` checked: None; ``"train"`` (:func:`drill_env.protocol.grid_randomize` of the training grid);
    or a dict -- wob_kn / rpm / initial_rpm each a (low, high) pair (uniform) or ``{"choice": [v, ...]}``
    (uniform among the values), friction_scale / actuator_scale a number x (factors in [1 - x, 1 + x])."""
    if r is None:
        return None
    if isinstance(r, str) and r == TRAIN_RANDOMIZE:
        r = grid_randomize()
    if not isinstance(r, Mapping):
        raise ValueError(f"randomize = {r!r} is not allowed; allowed: {_RANDOMIZE_ALLOWED}")
    out: dict[str, Any] = {}
    for key, val in r.items():
        if key not in RANDOMIZE_KEYS:
            raise ValueError(f"randomize has unknown key {key!r}; allowed: {', '.join(RANDOMIZE_KEYS)}")
        if key in _SCALES:
            x = _check(key, f"randomize[{key!r}]", val)
            if x > 0.0:
                out[key] = x
            continue
        lim = LIMITS[key]
        if isinstance(val, Mapping):
            out[key] = _normalize_choice(key, val)
            continue
        if isinstance(val, (str, bytes)) or not hasattr(val, "__len__") or len(val) != 2:
            raise ValueError(f"randomize[{key!r}] must be a (low, high) pair in {lim} or {{'choice': [v, ...]}}, "
                             f"got {val!r}")
        a = lim.check(f"randomize[{key!r}][0]", val[0])
        b = lim.check(f"randomize[{key!r}][1]", val[1])
        if a > b:
            raise ValueError(f"randomize[{key!r}] = {tuple(val)!r} has low > high")
        out[key] = (a, b)
    return out or None


def _normalize_mix(mix: Any) -> dict[str, float] | None:
    """``initial_mix`` as {state: fraction} summing to 1 (None: the paper's start only)."""
    if mix is None:
        return None
    if not isinstance(mix, Mapping) or not mix:
        raise ValueError(f"initial_mix must be None or a dict of fractions with keys in {INITIAL_STATES}, got {mix!r}")
    out = {}
    for key, val in mix.items():
        if key not in INITIAL_STATES:
            raise ValueError(f"initial_mix has unknown key {key!r}; allowed: {', '.join(INITIAL_STATES)}")
        if isinstance(val, bool) or not isinstance(val, numbers.Real) or not (0.0 <= val <= 1.0):
            raise ValueError(f"initial_mix[{key!r}] = {val!r} is out of range; allowed: [0, 1]")
        out[key] = float(val)
    total = sum(out.values())
    if not math.isclose(total, 1.0, abs_tol=1e-6):
        raise ValueError(f"initial_mix fractions sum to {total:g}; allowed: they sum to 1")
    return {k: out.get(k, 0.0) for k in INITIAL_STATES}


def hold_torque(wob_kn: float, rpm: float, friction_source: str = "eq6",
                friction_factors: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> float:
    """T_0, N m: the table torque that holds the whole string at w_ref = ``rpm`` under WOB_ref = ``wob_kn``.

    In rigid rotation at w_ref the string's damping D = alpha K (eq. 1) acts on no twist rate and the model
    has no other viscous term, so the table torque equals the bit torque of eq. (2) while slipping:
    T_0 = [a1 + (a2 - a1) exp(-beta w_ref)] WOB_ref, with (a1, a2, beta) of eq. (6) at WOB_ref (or Table 2
    with ``friction_source="table2"``) times the nominal ``friction_factors`` (not an episode's random draw).
    """
    from .params import RAD_S_TO_RPM

    law = BitRockLaw(source=friction_source, scale_a1=friction_factors[0], scale_a2=friction_factors[1],
                     scale_beta=friction_factors[2])
    a1, a2, beta = law.coefficients(wob_kn, dynamic_wob=False)
    return float((a1 + (a2 - a1) * math.exp(-beta * rpm / RAD_S_TO_RPM)) * wob_kn * 1e3)


def _draw(rng: np.random.Generator, spec) -> float:
    """One ranged quantity: ``rng.uniform(low, high)`` of a pair, or one ``rng.integers`` index of a choice."""
    if isinstance(spec, Mapping):
        c = spec["choice"]
        return float(c[int(rng.integers(len(c)))])
    return float(rng.uniform(*spec))


@dataclass(frozen=True)
class EnvConfig:
    """Validated settings of ``DrillString-v0`` (the env kwargs; see :class:`drill_env.env.DrillStringEnv`).

    Invalid values raise ``ValueError`` naming the field and the allowed range. The measurement delay is
    given once: ``sensor_delay_ticks`` (control ticks) or ``sensor_delay_s`` (seconds, rounded up to ticks
    by :func:`drill_env.presets.delay_ticks`; a :class:`~drill_env.presets.PresetDelay` yields to explicit
    ticks). After validation ``sensor_delay_ticks`` holds the delay and ``sensor_delay_s`` is None.
    """

    wob_kn: float = 120.0
    rpm: float = 100.0
    initial_rpm: float = 70.0
    t_end: float = 100.0
    control_dt: float = 0.01
    obs_mode: str = "surface"
    torque_max_knm: float = 40.0
    wob_offset_frac: float = 0.2
    torque_penalty: float = 0.0
    wob_penalty: float = 0.0
    randomize: dict | None = None
    friction_source: str = "eq6"
    torque_lag_s: float = 0.0
    torque_slew_knm_s: float = math.inf
    wob_lag_s: float = 0.0
    wob_slew_kn_s: float = math.inf
    sensor_noise: float = 0.0
    sensor_delay_ticks: int | None = None
    sensor_delay_s: float | None = None
    friction_factors: tuple[float, float, float] = (1.0, 1.0, 1.0)
    string_length_m: float = 3000.0
    startup: str = "on_bottom"
    anti_reverse: bool = False
    action_mode: str = "torque"
    setpoint_frac: float = 0.5
    initial_mix: dict | None = None

    def __post_init__(self) -> None:
        def put(name, value):
            object.__setattr__(self, name, value)

        for name in ("wob_kn", "rpm", "initial_rpm", "t_end", "control_dt", "torque_max_knm", "wob_offset_frac",
                     "sensor_noise"):
            put(name, _check(name, name, getattr(self, name)))
        for name in ("torque_penalty", "wob_penalty"):
            put(name, _check("penalty", name, getattr(self, name)))
        n = round(self.t_end / self.control_dt)
        if n < 1 or not math.isclose(n * self.control_dt, self.t_end, rel_tol=1e-9):
            raise ValueError(
                f"t_end = {self.t_end!r} s must be a whole multiple of control_dt = {self.control_dt!r} s")
        if not isinstance(self.obs_mode, str) or self.obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode = {self.obs_mode!r} is not allowed; allowed: 'surface', 'full'")
        if self.friction_source == "auto":
            raise ValueError(
                "friction_source = 'auto' is not an env setting: an env episode follows one bit-rock law "
                "throughout; allowed: 'eq6' (default, every policy) or 'table2' (the Table 2 constants of "
                "WOB_ref, the paper's law for its constant-WOB PI runs)")
        if not isinstance(self.friction_source, str) or self.friction_source not in FRICTION_SOURCES:
            raise ValueError(
                f"friction_source = {self.friction_source!r} is not allowed; allowed: 'eq6', 'table2'")
        put("randomize", _normalize_randomize(self.randomize))
        if self.friction_source == "table2":
            if self.randomize and "wob_kn" in self.randomize:
                raise ValueError("friction_source = 'table2' needs WOB_ref in Table 2; it cannot be combined "
                                 "with randomize['wob_kn'] (use 'eq6')")
            if self.wob_kn not in TABLE2_FRICTION:
                raise ValueError(f"friction_source = 'table2' needs wob_kn in {sorted(TABLE2_FRICTION)} kN, "
                                 f"got {self.wob_kn!r}")
        if not isinstance(self.anti_reverse, (bool, np.bool_)):
            raise ValueError(f"anti_reverse = {self.anti_reverse!r} is not allowed; allowed: True, False")
        put("anti_reverse", bool(self.anti_reverse))
        for name in ("torque_lag_s", "wob_lag_s"):
            put(name, _check("lag_s", name, getattr(self, name)))
        act = self.actuators  # validates the slew limits
        xa = (self.randomize or {}).get("actuator_scale", 0.0)
        for name in ("torque_lag_s", "wob_lag_s"):
            LIMITS["lag_s"].check(f"{name} * (1 + randomize['actuator_scale'])", getattr(act, name) * (1.0 + xa))
        for name in ("torque_lag_s", "torque_slew_knm_s", "wob_lag_s", "wob_slew_kn_s"):
            put(name, float(getattr(act, name)))
        d, secs = self.sensor_delay_ticks, self.sensor_delay_s
        from_s = ""
        if secs is not None:
            from .presets import PresetDelay, delay_ticks

            if d is not None and not isinstance(secs, PresetDelay):
                raise ValueError(f"sensor_delay_ticks = {d!r} and sensor_delay_s = {secs!r} are both set; give the "
                                 "measurement delay once, in ticks or in seconds")
            if d is None:
                secs = _check("sensor_delay_s", "sensor_delay_s", secs)
                d = delay_ticks(secs, self.control_dt)
                from_s = f" (sensor_delay_s = {secs:g} s at control_dt = {self.control_dt:g} s, rounded up)"
        d = 0 if d is None else d
        lim = LIMITS["sensor_delay_ticks"]
        hi = min(lim.hi, self.n_ticks - 1)
        if isinstance(d, bool) or not isinstance(d, numbers.Integral) or not lim.lo <= d <= hi:
            raise ValueError(f"sensor_delay_ticks = {d!r}{from_s} is out of range; allowed: integers in "
                             f"[{lim.lo:g}, {hi:g}] (at most {lim.hi:g}, and shorter than the episode's "
                             f"{self.n_ticks} ticks)")
        put("sensor_delay_s", None)  # folded into the ticks: the delay is sensor_delay_ticks * control_dt
        ff = self.friction_factors
        if isinstance(ff, (str, bytes)) or not hasattr(ff, "__len__") or len(ff) != 3:
            raise ValueError(f"friction_factors must be three factors (a1, a2, beta) in {LIMITS['friction_factor']}"
                             f", got {ff!r}")
        put("friction_factors", tuple(_check("friction_factor", f"friction_factors[{i}]", v)
                                      for i, v in enumerate(ff)))
        put("string_length_m", _check("string_length_m", "string_length_m", self.string_length_m))
        put("sensor_delay_ticks", int(d))
        from .startup import check_startup

        check_startup(self.startup)
        if not isinstance(self.action_mode, str) or self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode = {self.action_mode!r} is not allowed; allowed: "
                             f"{', '.join(repr(m) for m in ACTION_MODES)}")
        put("setpoint_frac", _check("setpoint_frac", "setpoint_frac", self.setpoint_frac))
        put("initial_mix", _normalize_mix(self.initial_mix))
        if self.initial_mix is not None and self.startup != "on_bottom":
            raise ValueError("initial_mix needs startup = 'on_bottom' (the off-bottom procedure sets the initial "
                             "state itself)")

    @property
    def n_ticks(self) -> int:
        """Control ticks in the horizon t_end."""
        return round(self.t_end / self.control_dt)

    @property
    def n_sub(self) -> int:
        """Kernel steps per control tick (the kernel step is at most ``simulate.DEFAULT_DT``)."""
        return max(1, math.ceil(self.control_dt / _sim.DEFAULT_DT - 1e-9))

    @property
    def dt(self) -> float:
        """Kernel integration step, s."""
        return self.control_dt / self.n_sub

    @property
    def actuators(self) -> Actuators:
        """The nominal actuators (before any ``randomize['actuator_scale']``)."""
        return Actuators(torque_lag_s=self.torque_lag_s, torque_slew_knm_s=self.torque_slew_knm_s,
                         wob_lag_s=self.wob_lag_s, wob_slew_kn_s=self.wob_slew_kn_s,
                         anti_reverse=self.anti_reverse)

    def with_options(self, options: Mapping[str, Any] | None) -> EnvConfig:
        """The settings of one ``reset(options=...)`` (keys wob_kn, rpm, initial_rpm, randomize).

        They apply to that reset only. An explicit wob_kn / rpm / initial_rpm also stops the randomization
        of that quantity for that reset; ``randomize`` replaces the constructor's.
        """
        if not options:
            return self
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict with keys in {OPTION_KEYS}, got {options!r}")
        unknown = [k for k in options if k not in OPTION_KEYS]
        if unknown:
            raise ValueError(
                f"reset options has unknown key {unknown[0]!r}; allowed: {', '.join(OPTION_KEYS)}")
        changes = dict(options)
        rnd = dict(_normalize_randomize(changes.pop("randomize", self.randomize)) or {})
        for key in _RANGED:
            if key in changes:
                rnd.pop(key, None)
        return replace(self, **changes, randomize=rnd or None)

    def as_kwargs(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Episode:
    """One episode's draw: scenario, bit-rock law, actuators, and the key of its sensor-noise stream."""

    scenario: Scenario
    law: BitRockLaw
    actuators: Actuators
    noise_key: int = 0
    start: str = "sliding"  #: the initial state (:data:`INITIAL_STATES`; "sliding" is the paper's start)

    def info(self, cfg: EnvConfig) -> dict[str, float]:
        """The reset-info entries (:data:`RESET_INFO_NAMES`) of this episode under ``cfg``."""
        sc, law, act = self.scenario, self.law, self.actuators
        vals = (sc.wob_kn, sc.rpm, sc.initial_rpm, law.scale_a1, law.scale_a2, law.scale_beta,
                cfg.torque_max_knm, act.torque_lag_s, act.torque_slew_knm_s, act.wob_lag_s, act.wob_slew_kn_s,
                cfg.sensor_noise, cfg.sensor_delay_ticks * cfg.control_dt, cfg.sensor_delay_ticks,
                cfg.string_length_m)
        return {k: float(v) for k, v in zip(RESET_INFO_NAMES, vals, strict=True)}


def draw_system(cfg: EnvConfig, rng: np.random.Generator) -> Episode:
    """One episode, drawn from ``rng`` in a fixed order (each draw only if that quantity is randomized).

    Uniform draws: WOB_ref, omega_ref, initial rpm (``randomize`` pairs: ``rng.uniform``; choices: one
    ``rng.integers`` index each); the friction scale factors of
    a1, a2, beta in [1 - x, 1 + x] (``friction_scale`` x; times the nominal ``friction_factors``); the scale
    factors of the torque and WOB lags (``actuator_scale``); then, with ``sensor_noise`` > 0, the integer key
    of the noise stream; then, with ``initial_mix``, one uniform that picks the initial state.
    """
    r = cfg.randomize or {}
    vals = {key: _draw(rng, r[key]) if key in r else getattr(cfg, key) for key in _RANGED}
    x = r.get("friction_scale", 0.0)
    s1, s2, s3 = (float(v) for v in rng.uniform(1.0 - x, 1.0 + x, size=3)) if x > 0.0 else (1.0, 1.0, 1.0)
    if cfg.friction_factors != (1.0, 1.0, 1.0):  # the nominal factors, times the drawn ones
        s1, s2, s3 = (f * s for f, s in zip(cfg.friction_factors, (s1, s2, s3), strict=True))
    act = cfg.actuators
    xa = r.get("actuator_scale", 0.0)
    if xa > 0.0:
        f_tq, f_wob = (float(v) for v in rng.uniform(1.0 - xa, 1.0 + xa, size=2))
        act = replace(act, torque_lag_s=act.torque_lag_s * f_tq, wob_lag_s=act.wob_lag_s * f_wob)
    key = int(rng.integers(0, _NOISE_KEY_END)) if cfg.sensor_noise > 0.0 else 0
    start = "sliding"
    if cfg.initial_mix is not None:  # drawn last: the draws above are those of an env without the mixture
        u = float(rng.uniform())
        acc = 0.0
        for name in INITIAL_STATES:
            acc += cfg.initial_mix[name]
            if cfg.initial_mix[name] > 0.0:
                start = name
                if u < acc:
                    break
    # off bottom the string starts at rest (the initial rpm is drawn all the same: the draw order holds)
    initial_rpm = 0.0 if cfg.startup == "off_bottom" else vals["initial_rpm"]
    initial_rpm = {"sliding": initial_rpm, "stuck": 0.0, "steady": vals["rpm"]}[start]
    scenario = Scenario(wob_kn=vals["wob_kn"], rpm=vals["rpm"], initial_rpm=initial_rpm, t_end=cfg.t_end)
    law = BitRockLaw(source=cfg.friction_source, scale_a1=s1, scale_a2=s2, scale_beta=s3)
    return Episode(scenario, law, act, key, start)


__all__ = ["EnvConfig", "Episode", "draw_system", "hold_torque", "RESET_INFO_NAMES", "FRICTION_SOURCES",
           "OBS_MODES", "RANDOMIZE_KEYS", "OPTION_KEYS", "ACTION_MODES", "INITIAL_STATES"]
