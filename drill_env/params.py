"""Parameters of the drilling system: frozen, validated dataclasses.

One place for each of the paper's parameter tables (Monteiro & Trindade 2017):

* :class:`DrillString` -- Table 1 (geometry and material), damping D = alpha K, FE mesh size;
* :data:`TABLE2_FRICTION` and :func:`friction_eq6` -- the bit-rock law parameters of Table 2 and eq. (6);
* :class:`BitRockLaw` -- which of the two applies, the stick threshold delta of eq. (2) and scale factors;
* :class:`Scenario` -- target WOB and speed, initial state, horizon (section 4.1);
* :class:`Controller` -- PI gains of eq. (3) and the dynamic-WOB gain of eq. (4).

SI units inside. Where a field is in another unit its name says so (``wob_kn``, ``rpm``, ``kw_kns``).
Invalid values raise :class:`ValueError` naming the field, the value and the allowed range.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
RAD_S_TO_RPM = 1.0 / RPM_TO_RAD_S

#: Range of WOB (kN) over which the eq. (6) fit of the friction parameters is valid (paper, section 4.3).
EQ6_WOB_RANGE_KN = (60.0, 200.0)

#: Table 2: dry-friction parameters (a1 [m], a2 [m], beta [s/rad]) identified for five constant WOB (kN).
TABLE2_FRICTION: dict[float, tuple[float, float, float]] = {
    80.0: (0.037, 0.057, 0.082),
    100.0: (0.032, 0.070, 0.093),
    120.0: (0.029, 0.079, 0.097),
    140.0: (0.026, 0.085, 0.098),
    160.0: (0.025, 0.089, 0.099),
}


def _check_finite(name: str, value: float) -> None:
    if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def check_range(
    name: str,
    value: float,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> None:
    """Raise ``ValueError`` unless ``value`` is finite and inside the interval (open or closed ends)."""
    _check_finite(name, value)
    bad = (
        (lo is not None and (value <= lo if lo_open else value < lo))
        or (hi is not None and (value >= hi if hi_open else value > hi))
    )
    if bad:
        left = "-inf" if lo is None else f"{lo:g}"
        right = "inf" if hi is None else f"{hi:g}"
        interval = f"{'(' if lo_open or lo is None else '['}{left}, {right}{')' if hi_open or hi is None else ']'}"
        u = f" {unit}" if unit else ""
        raise ValueError(f"{name} = {value!r}{u} is out of range; allowed: {interval}{u}")


@dataclass(frozen=True)
class Limit:
    """An allowed interval for a setting, in the unit of its name (closed ends unless ``*_open``)."""

    lo: float | None
    hi: float | None
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    def check(self, name: str, value) -> float:
        """``float(value)``, or ``ValueError`` naming ``name``, the value and the allowed interval."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
        check_range(name, value, self.lo, self.hi, lo_open=self.lo_open, hi_open=self.hi_open, unit=self.unit)
        return float(value)

    def __contains__(self, value) -> bool:
        try:
            self.check("value", value)
        except ValueError:
            return False
        return True

    def __str__(self) -> str:
        left = "-inf" if self.lo is None else f"{self.lo:g}"
        right = "inf" if self.hi is None else f"{self.hi:g}"
        a = "(" if self.lo_open or self.lo is None else "["
        b = ")" if self.hi_open or self.hi is None else "]"
        return f"{a}{left}, {right}{b}" + (f" {self.unit}" if self.unit else "")


#: The one table of allowed ranges, shared by the parameter classes, the env, the policies and every CLI.
LIMITS: dict[str, Limit] = {
    "wob_kn": Limit(*EQ6_WOB_RANGE_KN, "kN"),  # WOB_ref: the range of the eq. (6) fit
    "rpm": Limit(10.0, 300.0, "rpm"),  # omega_ref
    "initial_rpm": Limit(0.0, 300.0, "rpm"),
    "t_end": Limit(0.0, 1e4, "s", lo_open=True),
    "control_dt": Limit(1e-3, 1.0, "s"),
    "torque_max_knm": Limit(0.0, 200.0, "kN m", lo_open=True),
    "wob_offset_frac": Limit(0.0, 0.5),
    "setpoint_frac": Limit(0.0, 1.0, lo_open=True),  # env action_mode "speed_setpoint": offset at +-1, x w_ref
    "penalty": Limit(0.0, 1e3),
    "friction_scale": Limit(0.0, 0.5),
    "kp": Limit(0.0, 1e6, "N m s"),
    "ki": Limit(0.0, 1e6, "N m"),
    "kw_kns": Limit(0.0, 1e3, "kN s/rad"),
    "torque_cmd": Limit(-1e7, 1e7, "N m"),
    "lag_s": Limit(0.0, 10.0, "s"),  # actuator time constants
    "sensor_noise": Limit(0.0, 0.2),  # env: relative standard deviation of the sensor noise
    "sensor_delay_ticks": Limit(0, 1000, "ticks"),  # env: measurement delay (also < the episode's ticks)
    "sensor_delay_s": Limit(0.0, 10.0, "s"),  # env: the same in seconds (rounded up to ticks)
    "actuator_scale": Limit(0.0, 0.5),  # env randomize: actuator time constants scaled in [1 - x, 1 + x]
    "friction_factor": Limit(0.5, 2.0),  # env: nominal scale factor of a1, a2 or beta (eq. 2 / 6)
    "string_length_m": Limit(1000.0, 10000.0, "m"),  # env: drillstring length L (paper 3000 m; the fixed
    # kernel step is checked against the reference integrator at 2400 and 3600 m, tests/test_protocol.py)
    # baselines (SoftSpeed, Z-Torque): factors on the designed Z and omega_s, and filter / loop cut-offs
    "detuning_factor": Limit(0.0, 100.0, lo_open=True),
    "cutoff_rad_s": Limit(0.0, 1e4, "rad/s", lo_open=True),  # also below the Nyquist rate pi / control_dt
    "speed_correction_frac": Limit(0.0, 10.0, lo_open=True),  # Z-Torque set-point correction, x w_ref
}


@dataclass(frozen=True)
class DrillString:
    """Drillstring, rotary table and BHA (paper Table 1), with damping D = alpha K and the FE mesh size."""

    density: float = 8010.0  #: rho, kg/m^3
    shear_modulus: float = 79.6e9  #: G, Pa
    length: float = 3000.0  #: L, m
    radius_outer: float = 0.0635  #: R_o, m
    radius_inner: float = 0.0543  #: R_i, m
    inertia_table: float = 500.0  #: J_t, kg m^2
    inertia_bha: float = 394.0  #: J_b, kg m^2
    damping_alpha: float = 0.01  #: alpha in D = alpha K, s
    n_elements: int = 10  #: number of two-node torsional finite elements

    def __post_init__(self) -> None:
        for name in ("density", "shear_modulus", "length", "radius_outer", "inertia_table", "inertia_bha"):
            check_range(name, getattr(self, name), 0.0, None, lo_open=True)
        check_range("radius_inner", self.radius_inner, 0.0, self.radius_outer, hi_open=True, unit="m")
        check_range("damping_alpha", self.damping_alpha, 0.0, None, unit="s")
        n = self.n_elements
        if not isinstance(n, numbers.Integral) or isinstance(n, bool) or n < 1:
            raise ValueError(f"n_elements = {self.n_elements!r} is out of range; allowed: integer >= 1")

    @property
    def polar_moment(self) -> float:
        """J = (pi/2)(R_o^4 - R_i^4), m^4 (section 2)."""
        return 0.5 * math.pi * (self.radius_outer**4 - self.radius_inner**4)

    @property
    def element_length(self) -> float:
        """L_e = L / n_elements, m."""
        return self.length / self.n_elements

    @property
    def element_stiffness(self) -> float:
        """GJ / L_e, N m/rad: the stiffness used for the stick-phase torque T of eq. (2)."""
        return self.shear_modulus * self.polar_moment / self.element_length

    @property
    def wave_speed(self) -> float:
        """Torsional wave speed sqrt(G / rho), m/s."""
        return math.sqrt(self.shear_modulus / self.density)

    @property
    def n_nodes(self) -> int:
        return self.n_elements + 1


def friction_eq6(wob_kn: float) -> tuple[float, float, float]:
    """Eq. (6): (a1 [m], a2 [m], beta [s/rad]) as functions of WOB in kN (fitted for 60-200 kN)."""
    a1 = 0.0119 + 2.034 / wob_kn
    a2 = 0.1222 - 5.254 / wob_kn
    beta = 0.1 - 0.007 * (wob_kn / 100.0) ** -4.3
    return a1, a2, beta


@dataclass(frozen=True)
class BitRockLaw:
    """Non-regularized dry-friction bit-rock law, eq. (2).

    ``source`` selects the parameters (a1, a2, beta):

    * ``"auto"`` (default): Table 2 exactly when WOB is constant (``dynamic_wob=False`` at resolution)
      and equal to one of 80/100/120/140/160 kN, eq. (6) of the instantaneous WOB otherwise;
    * ``"table2"``: Table 2 (the WOB must be one of its columns and constant);
    * ``"eq6"``: always eq. (6) of the instantaneous WOB.

    ``scale_a1``, ``scale_a2``, ``scale_beta`` multiply the parameters (domain randomization).
    """

    stick_threshold: float = 1e-4  #: delta, rad/s
    source: str = "auto"
    scale_a1: float = 1.0
    scale_a2: float = 1.0
    scale_beta: float = 1.0

    def __post_init__(self) -> None:
        check_range("stick_threshold", self.stick_threshold, 0.0, 1.0, lo_open=True, unit="rad/s")
        if self.source not in ("auto", "table2", "eq6"):
            raise ValueError(f"source = {self.source!r} is not allowed; allowed: 'auto', 'table2', 'eq6'")
        for name in ("scale_a1", "scale_a2", "scale_beta"):
            check_range(name, getattr(self, name), 0.0, 10.0, lo_open=True)

    def uses_fit(self, wob_kn: float, dynamic_wob: bool) -> bool:
        """True when the parameters follow eq. (6) of the instantaneous WOB, False for Table 2 constants."""
        if self.source == "eq6":
            return True
        in_table = float(wob_kn) in TABLE2_FRICTION
        if self.source == "table2":
            if not in_table or dynamic_wob:
                raise ValueError(
                    f"source = 'table2' needs a constant WOB in {sorted(TABLE2_FRICTION)} kN, "
                    f"got wob_kn = {wob_kn!r} with dynamic_wob = {dynamic_wob}"
                )
            return False
        return dynamic_wob or not in_table

    def coefficients(self, wob_kn: float, dynamic_wob: bool = False) -> tuple[float, float, float]:
        """Scaled (a1, a2, beta) at ``wob_kn``, following ``source`` (see the class docstring)."""
        if self.uses_fit(wob_kn, dynamic_wob):
            a1, a2, beta = friction_eq6(wob_kn)
        else:
            a1, a2, beta = TABLE2_FRICTION[float(wob_kn)]
        return a1 * self.scale_a1, a2 * self.scale_a2, beta * self.scale_beta


@dataclass(frozen=True)
class Scenario:
    """Drilling condition of section 4.1: target WOB and speed, initial free rotation, horizon."""

    wob_kn: float = 120.0  #: WOB_ref, kN
    rpm: float = 100.0  #: omega_ref, rpm
    initial_rpm: float = 70.0  #: whole system rotating freely, untwisted, bit touching rock at t = 0
    t_end: float = 100.0  #: horizon, s

    def __post_init__(self) -> None:
        for name in ("wob_kn", "rpm", "initial_rpm", "t_end"):
            LIMITS[name].check(name, getattr(self, name))

    @property
    def omega_ref(self) -> float:
        """omega_ref, rad/s."""
        return self.rpm * RPM_TO_RAD_S

    @property
    def wob_ref(self) -> float:
        """WOB_ref, N."""
        return self.wob_kn * 1e3


@dataclass(frozen=True)
class Controller:
    """PI control of the table, eq. (3), and dynamic WOB, eq. (4).

    T_t = torque_cmd + kp (omega_ref - omega_t) + ki (omega_ref t - theta_t), clipped to
    [torque_min, torque_max]; WOB = WOB_ref + kw (omega_t - omega_ref), clipped at zero.
    """

    kp: float = 200.0  #: K_p, N m s
    ki: float = 100.0  #: K_i, N m
    kw_kns: float = 0.0  #: K_w, kN s/rad (the paper's unit)
    torque_cmd: float = 0.0  #: feed-forward table torque, N m
    torque_min: float = -math.inf  #: N m
    torque_max: float = math.inf  #: N m

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kw_kns", "torque_cmd"):
            LIMITS[name].check(name, getattr(self, name))
        for name in ("torque_min", "torque_max"):
            v = getattr(self, name)
            if not isinstance(v, numbers.Real) or math.isnan(v):
                raise ValueError(f"{name} must be a number or +-inf, got {v!r}")
        if self.torque_min > self.torque_max:
            raise ValueError(f"torque_min = {self.torque_min!r} must not exceed torque_max = {self.torque_max!r}")

    @property
    def kw(self) -> float:
        """K_w in SI, N s/rad."""
        return self.kw_kns * 1e3

    @property
    def dynamic_wob(self) -> bool:
        return self.kw_kns > 0.0


@dataclass(frozen=True)
class Actuators:
    """Top-drive and hook-load dynamics between the commanded and the applied table torque and WOB.

    Each is a first-order lag with a slew limit, dx/dt = clip((x_cmd - x) / tau, -slew, slew); ``tau = 0``
    and ``slew = inf`` (the defaults) is the paper's ideal actuation, the command acting at once.
    ``wob_max_kn`` caps the WOB (the hook load can only set down so much; inf = no cap, as in eq. 4).
    """

    torque_lag_s: float = 0.0  #: tau_T: VFD + motor torque response, s
    torque_slew_knm_s: float = math.inf  #: top-drive torque slew limit, kN m/s
    wob_lag_s: float = 0.0  #: tau_W: hook load / WOB response, s
    wob_slew_kn_s: float = math.inf  #: WOB slew limit (drawworks / autodriller), kN/s
    wob_max_kn: float = math.inf  #: WOB ceiling, kN
    #: the drive's anti-reverse: it holds the table at 0 rpm instead of letting the string unwind it backwards,
    #: up to the torque rating (the controller's ``torque_max``); see :mod:`drill_env.kernel`
    anti_reverse: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.anti_reverse, bool):
            raise ValueError(f"anti_reverse = {self.anti_reverse!r} is not allowed; allowed: True, False")
        for name in ("torque_lag_s", "wob_lag_s"):
            LIMITS["lag_s"].check(name, getattr(self, name))
        for name in ("torque_slew_knm_s", "wob_slew_kn_s", "wob_max_kn"):
            v = getattr(self, name)
            if not isinstance(v, numbers.Real) or isinstance(v, bool) or math.isnan(v) or v <= 0.0:
                raise ValueError(f"{name} = {v!r} is out of range; allowed: (0, inf]")

    @property
    def ideal(self) -> bool:
        """True when the applied torque and WOB are the commands (no lag, no slew limit)."""
        return (self.torque_lag_s == 0.0 and self.wob_lag_s == 0.0 and math.isinf(self.torque_slew_knm_s)
                and math.isinf(self.wob_slew_kn_s))


def as_dict(obj) -> dict:
    """Plain dict of a parameter dataclass (for JSON)."""
    return {f.name: getattr(obj, f.name) for f in fields(obj)}


__all__ = [
    "RPM_TO_RAD_S",
    "RAD_S_TO_RPM",
    "EQ6_WOB_RANGE_KN",
    "TABLE2_FRICTION",
    "DrillString",
    "BitRockLaw",
    "Scenario",
    "Controller",
    "Actuators",
    "friction_eq6",
    "check_range",
    "Limit",
    "LIMITS",
    "as_dict",
]
