"""Named, documented env settings: the ideal model of ``DrillString-v0`` and the rig of ``DrillStringRig-v0``.

``DrillString-v0`` is the paper's model as published: the commanded table torque and WOB act at once and
the sensors are exact (:data:`IDEAL` = the env defaults). ``DrillStringRig-v0`` adds what a land rig with
an AC top drive and an autodriller puts between a controller and the string (:data:`RIG`):

| setting              | value | physical reasoning (source)                                                  |
|----------------------|-------|------------------------------------------------------------------------------|
| `torque_max_knm`     | 40    | the top drive's continuous torque rating. A 350-ton, 600 hp AC top drive is  |
|                      |       | rated 30,000 ft lbf = 40.7 kN m (Tesco 350 EXI 600; Pettapiece & Beierbach,  |
|                      |       | Drilling Contractor, May/June 2008); 500-ton units reach 40-60 kN m. Also    |
|                      |       | v0's value, so that both ids map the action alike.                           |
| `torque_lag_s`       | 0.08  | tau_T, commanded to applied torque: the VFD's current loop answers in ~10 ms,|
|                      |       | the drive's torque filtering and the gearbox add tens of ms; 50-100 ms is    |
|                      |       | the order issue 8 gives for VFD and motor. No published step response found. |
| `torque_slew_knm_s`  | 100   | torque ramp limit of the drive: zero to the 40 kN m rating in 0.4 s. A       |
|                      |       | setting, not a published figure; it binds only for steps above 8 kN m       |
|                      |       | (= slew x tau_T), i.e. for bang-bang actions, not for PI-like control.       |
| `wob_lag_s`          | 1.0   | tau_W, hook-load / autodriller command to WOB at the bit. The WOB is set by  |
|                      |       | slacking off string weight at the surface; the change reaches the bit as an  |
|                      |       | axial wave, L / sqrt(E / rho) = 3000 m / 5080 m/s = 0.59 s one way (E =      |
|                      |       | 2 (1 + nu) G = 207 GPa, nu = 0.3; physics notes), 1.2 s for the round trip   |
|                      |       | that settles it. An autodriller's WOB loop is tuned slower than that.        |
| `wob_slew_kn_s`      | 10    | drawworks / autodriller rate limit of the order of 10 kN/s (issue 8): a      |
|                      |       | +-20 % swing of 120 kN takes 2.4 s instead of one 10 ms tick.                |
| `sensor_noise`       | 0.01  | 1 % relative standard deviation on the surface measurements (speed, angle,   |
|                      |       | torque from the drive's current, hook-load WOB); rig sensors are quoted at   |
|                      |       | about 1-2 % of reading or full scale.                                         |
| `sensor_delay_s`     | 0.02  | 20 ms from the measurement to the controller: sampling, the drive's fieldbus |
|                      |       | and the PLC cycle, each of the order of 5-10 ms. A time, so that every       |
|                      |       | `control_dt` gets it: ceil(0.02 s / control_dt) ticks (2 at the default      |
|                      |       | 10 ms, as the rig's `sensor_delay_ticks` = 2 before; 1 at 0.1 s; 20 at 1 ms).|
|                      |       | An explicit `sensor_delay_ticks` replaces it (configs written in ticks load  |
|                      |       | unchanged); an explicit `sensor_delay_s` with it is an error.                |
| `randomize`          | below | domain randomization (issue 8): WOB_ref 100-160 kN, omega_ref 60-120 rpm,    |
|                      |       | initial speed 50-90 rpm, a1, a2, beta each x [0.85, 1.15], tau_T and tau_W   |
|                      |       | each x [0.7, 1.3].                                                            |

Everything else is v0's. The values are env kwargs: any of them can be overridden, e.g.
``gymnasium.make("DrillStringRig-v0", randomize=None)`` for the nominal rig scenario.
"""

from __future__ import annotations

import math
from types import MappingProxyType


class PresetDelay(float):
    """A preset's sensor delay in seconds (a ``float``) that yields to an explicit ``sensor_delay_ticks``: the
    registered default of ``DrillStringRig-v0``, so that ``gymnasium.make("DrillStringRig-v0",
    sensor_delay_ticks=1)`` (the shipped 0.1 s configs) means 1 tick, while a plain ``sensor_delay_s`` given
    together with ``sensor_delay_ticks`` is refused as ambiguous."""

    def __repr__(self) -> str:
        return f"PresetDelay({float(self)!r})"


#: The rig's measurement delay, s (see the table above).
RIG_SENSOR_DELAY_S = 0.02


def delay_ticks(delay_s: float, control_dt: float) -> int:
    """A delay of ``delay_s`` seconds in control ticks of ``control_dt``: ceil(delay_s / control_dt), rounded up
    (never shorter than asked), with a relative tolerance of 1e-9 so that float error does not add a tick
    (0.02 / 0.01 = 2, not 3). The one conversion of the env's ``sensor_delay_s`` and the evaluation's."""
    return max(0, math.ceil(float(delay_s) / float(control_dt) - 1e-9))


#: ``DrillString-v0``: the paper's ideal model (the env defaults, spelled out).
IDEAL = MappingProxyType({
    "torque_max_knm": 40.0,
    "torque_lag_s": 0.0,
    "torque_slew_knm_s": math.inf,
    "wob_lag_s": 0.0,
    "wob_slew_kn_s": math.inf,
    "sensor_noise": 0.0,
    "sensor_delay_ticks": 0,
    "randomize": None,
})

#: Domain randomization of ``DrillStringRig-v0`` (keys of the env's ``randomize``).
RIG_RANDOMIZE = MappingProxyType({
    "wob_kn": (100.0, 160.0),
    "rpm": (60.0, 120.0),
    "initial_rpm": (50.0, 90.0),
    "friction_scale": 0.15,
    "actuator_scale": 0.3,
})

#: ``DrillStringRig-v0``: the rig actuator and sensor preset (see the module docstring for each value).
RIG = MappingProxyType({
    "torque_max_knm": 40.0,
    "torque_lag_s": 0.08,
    "torque_slew_knm_s": 100.0,
    "wob_lag_s": 1.0,
    "wob_slew_kn_s": 10.0,
    "sensor_noise": 0.01,
    "sensor_delay_s": PresetDelay(RIG_SENSOR_DELAY_S),
    "randomize": RIG_RANDOMIZE,
})


def rig_sensor_delay_ticks(control_dt: float) -> int:
    """The rig's measurement delay, :data:`RIG_SENSOR_DELAY_S` = 20 ms, in ticks of a controller running at
    ``control_dt``, rounded up (:func:`delay_ticks`; 2 at the default 10 ms tick, 1 at 0.1 s) -- what
    ``DrillStringRig-v0`` itself applies when no ``sensor_delay_ticks`` is given."""
    return max(1, delay_ticks(RIG_SENSOR_DELAY_S, control_dt))


def env_kwargs(preset) -> dict:
    """A plain, mutable copy of a preset (for ``register`` and ``gymnasium.make``)."""
    out = dict(preset)
    if out.get("randomize") is not None:
        out["randomize"] = dict(out["randomize"])
    return out


__all__ = ["IDEAL", "RIG", "RIG_RANDOMIZE", "RIG_SENSOR_DELAY_S", "PresetDelay", "delay_ticks", "env_kwargs",
           "rig_sensor_delay_ticks"]
