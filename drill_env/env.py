"""``DrillString-v0`` and ``DrillStringRig-v0``: the Gymnasium environment on the physics core.

The env is a thin shell over three modules: :mod:`drill_env.env_config` (validated settings, the draw of an
episode), :mod:`drill_env.batch` (the packed arrays of B systems, advanced one control tick per call of
the compiled :mod:`drill_env._envstep`) and :mod:`drill_env.env_reference` (the observation and the reward
in plain numpy, which the compiled tick mirrors). The single env is a batch of one;
:class:`drill_env.vector_env.DrillStringVectorEnv` is a batch of N.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _envstep as envstep
from . import kernel
from .batch import SystemBatch
from .env_config import EnvConfig, draw_system
from .observation import OBS_INDEX
from .params import BitRockLaw, DrillString, Scenario

#: Index of each surface observation channel (see the DrillStringEnv docstring).
INFO_NAMES = envstep.INFO_NAMES
OMEGA_SCALE, WOB_SCALE = envstep.OMEGA_SCALE, envstep.WOB_SCALE
ANGLE_SCALE, TWIST_SCALE = envstep.ANGLE_SCALE, envstep.TWIST_SCALE
FAILURE_REASON = "non-finite state"


_NON_INTERACTIVE_BACKENDS = frozenset({"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"})


def headless_reason() -> str | None:
    """Why a matplotlib window cannot be shown here, or None if it (probably) can.

    Decided without importing matplotlib (the env import stays light): the backend already chosen if
    matplotlib is loaded, else ``MPLBACKEND``, else, on Linux, whether ``DISPLAY`` or ``WAYLAND_DISPLAY``
    is set (matplotlib's own rule for falling back to "agg").
    """
    name = os.environ.get("MPLBACKEND")
    mpl = sys.modules.get("matplotlib")
    if mpl is not None:
        chosen = getattr(mpl.rcParams, "_get_backend_or_none", lambda: None)()
        name = chosen or name
    if name:
        if name.lower().startswith("module://") or name.lower() not in _NON_INTERACTIVE_BACKENDS:
            return None
        return f"the matplotlib backend is {name.lower()!r}, which cannot show a window"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "there is no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    return None


class DrillStringEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Torsional stick-slip of an oil-well drillstring: the finite-element model of Monteiro & Trindade
    (2017) -- a 3000 m drill pipe in 10 torsional elements between the rotary table (J_t = 500 kg m^2)
    and the bottom-hole assembly (J_b = 394 kg m^2), damping D = 0.01 K, and the non-regularized dry
    friction of eq. (2) at the bit, whose stick phase holds the bit still until the string torque exceeds
    a2 WOB. The agent drives the table torque and the weight on bit (WOB) every control tick; the goal is
    to keep the *bit* turning at the target speed omega_ref, which stick-slip makes hard: with plain PI
    control the bit stops, then spins at more than twice the target (paper Fig. 6).

    The paper's PI controller (eq. 3) and dynamic-WOB law (eq. 4) are the baselines
    (:class:`baselines.PIPolicy`, :class:`baselines.DynamicWOBPolicy`); through this env they reproduce
    the continuous-time J of :func:`drill_env.simulate.simulate` on the same bit-rock law within 0.3
    points.

    Between ticks the one physics kernel (:mod:`drill_env.kernel`, fixed-step RK4 with stick/slip event
    location) integrates with the action held (zero-order hold), in steps of at most
    ``drill_env.simulate.DEFAULT_DT``.

    **Bit-rock law: one law for every policy.** The default, `friction_source="eq6"`, takes a1, a2, beta
    from eq. (6) of the *instantaneous* WOB, for every policy and every WOB_ref: J is continuous in WOB_ref
    and in the WOB action, so policies that hold the WOB and policies that move it are scored on the same
    physics. `"table2"` uses the Table 2 constants of WOB_ref (one of 80/100/120/140/160 kN) for the whole
    episode, even if the WOB moves: it reproduces the paper's Table 3 at constant WOB. An episode never
    switches law. (The paper's own protocol -- Table 2 for its PI runs, eq. (6) for its dynamic-WOB runs --
    is therefore "table2" for the one and "eq6" for the other, chosen per run: see `drill_env.demo`.)

    **Three registered ids.** `DrillString-v0` is the paper's ideal model: the commanded torque and WOB act
    at once, the sensors are exact. `DrillStringRig-v0` is the same class with the rig preset of
    :mod:`drill_env.presets`: top-drive torque lag and slew limit, hook-load WOB lag and slew limit, 1 %
    sensor noise, a 2-tick measurement delay, and domain randomization of the scenario, the friction law
    and the actuator time constants. `DrillStringRig-v1` adds the drive's anti-reverse (`anti_reverse`):
    what rigs forbid, a table turned backwards, the drive prevents.

    ## Action Space

    `Box(-1, 1, (2,), float32)`, mapped linearly to the *commands*, held over the tick. Values outside
    [-1, 1] are clipped; NaN or infinite actions raise `ValueError` and leave the state untouched.

    | Num | Action                          | -1                            | +1                            |
    |-----|---------------------------------|-------------------------------|-------------------------------|
    | 0   | table torque command T_cmd      | 0 N m                         | `torque_max_knm` (40 kN m)    |
    | 1   | WOB command offset (0 at a = 0) | -`wob_offset_frac` WOB_ref    | +`wob_offset_frac` WOB_ref    |

    With the actuator settings at their defaults (v0) the applied torque and WOB are the commands. With a
    lag tau > 0 and/or a slew limit S, each applied value x follows dx/dt = clip((x_cmd - x) / tau, -S, S),
    integrated exactly for the held command (the kernel's actuator states; see :mod:`drill_env.kernel`).

    ## Observation Space

    `Box(low, high, (9,), float32)` in the default `obs_mode="surface"`: only what a rig measures at the
    surface (the paper notes that the bit speed is generally not measurable). Every channel is scaled to
    order one and clipped to the bounds below (a NaN of a failed run is reported as 0).

    | Num | Observation                                                         | Min  | Max |
    |-----|---------------------------------------------------------------------|------|-----|
    | 0   | table speed w_t / (100 rpm)                                         | -50  | 50  |
    | 1   | table speed error (w_t - w_ref) / w_ref                             | -50  | 50  |
    | 2   | table acceleration (w_t - w_t one tick earlier) / (control_dt w_ref) | -50  | 50  |
    | 3   | integrated angle error (w_ref t - theta_t) / (100 rad)              | -50  | 50  |
    | 4   | applied table torque T_t / T_max                                    | 0    | 1   |
    | 5   | applied WOB error (WOB - WOB_ref) / WOB_ref                         | -1   | 1   |
    | 6   | target speed w_ref / (100 rpm)                                      | 0    | 10  |
    | 7   | target WOB WOB_ref / (100 kN)                                       | 0    | 10  |
    | 8   | time t / t_end                                                      | 0    | 1   |

    Channels 1, 3 and 6 give the PI law of eq. (3) exactly, T = K_p (w_ref - w_t) + K_i (w_ref t -
    theta_t), and 1, 6, 7 the dynamic WOB of eq. (4). `obs_mode="full"` appends the downhole state,
    shape (30,): 9 bit speed error (w_b - w_ref) / w_ref [-50, 50]; 10 stuck flag [0, 1]; 11-20 twist
    (u_0 - u_i) / (10 rad) of nodes i = 1..10 (node 10 is the bit) [-50, 50]; 21-29 node speed errors
    (w_i - w_ref) / w_ref of the interior nodes i = 1..9 [-50, 50]. `OBS_INDEX` names the surface channels;
    :func:`drill_env.env_reference.observe_reference` states every channel in plain numpy.

    **Sensors.** Channels 0-5 are measurements; 6-8 (set points, clock) and the downhole channels are
    exact. With `sensor_noise` = s > 0 each of the four measured quantities gets independent Gaussian noise
    every tick, of standard deviation s w_ref (table speed), s w_ref (1 s) (table angle), s T_max (torque)
    and s WOB_ref (WOB); channels 1 and 2 are computed from the noisy speed (so channel 2 differentiates
    the noise, as a rig's would). The noise comes from a counter-based stream (SplitMix64 + Box-Muller)
    whose key is drawn from `self.np_random` at every reset. With `sensor_delay_ticks` = d > 0, channels
    0-5 are those of d ticks earlier (before t = 0 the sensors read the initial state). Noise and delay
    change what is observed, not the physics, the reward or `info`.

    ## Rewards

    Per tick, with the bit speed w_b at the end of the tick (the true state, not the sensors):

    *r = -|w_b - w_ref| / w_ref - torque_penalty T_t / T_max - wob_penalty max(0, WOB_ref - WOB) / WOB_ref*

    so with the penalties at their default 0 the mean reward over an episode of N ticks is exactly -J of
    eq. (5) in discrete time (rectangle rule on the tick grid): -(1/N) sum_k |w_b(t_k) - w_ref| / w_ref.
    The trapezoidal J of :func:`drill_env.metrics.compute` on the samples t_0..t_N (reset info, then
    every step's info) is larger by (e_0 - e_N) / (2N), e_k the deviation at t_k (1.5e-5 for the paper's
    start at 70 rpm and N = 10 000). `info` carries each term (`reward_deviation`, `reward_torque`,
    `reward_wob`). A tick that ends in a numerical failure is scored as a bit standing still for the rest
    of the horizon: reward -(N - k + 1).

    ## Starting State

    The paper's section 4.1: the whole system (table, string, BHA) rotates freely and untwisted at
    `initial_rpm` (70 rpm) with zero table torque (the applied torque starts at 0), and the bit touches the
    rock at t = 0 with WOB = WOB_ref (the applied WOB starts there). Without `randomize` the start is
    deterministic; with it, the quantities below are drawn from `self.np_random` at every reset, in this
    order (each only if randomized): WOB_ref, w_ref, initial rpm, the friction factors of a1, a2, beta, the
    factors of the torque and WOB lags; then the noise key (only with `sensor_noise` > 0).

    With `startup="off_bottom"` the episode starts where a driller's start-up ends instead (the scripted
    procedure of :mod:`drill_env.startup`, run with the episode's draws): from rest off bottom (WOB = 0, a
    free bit), the drive's PI speed loop (K_p = 675 N m s, K_i = 175 N m, Table 3 at 120 kN; torque within
    +-T_max) spins the string up to w_ref until table and bit are within 1 % of it for 2 s; then the WOB is
    set down to WOB_ref at the drawworks' 10 kN/s (through the hook load's lag on the rig) while the speed
    loop holds. t = 0 is the end of the set-down: every node's angle and speed, the bit's stick/slip phase
    and the actuator states are the procedure's, the angles shifted by a rigid rotation so that the angle
    error (channel 3) continues the speed loop's integrator; `initial_rpm` is unused (reported as 0). The
    reset `info` adds the procedure's phases and summary (`drill_env.startup.STARTUP_INFO_NAMES`:
    `startup_spinup_s`, `startup_setdown_s`, `startup_duration_s`, end speeds and WOB of each phase, the
    largest WOB rate, ...). J and the reward count from the agent's first step, as for the paper's start.

    ## Episode End

    * Truncation: at the horizon `t_end` (100 s = 10 000 ticks by default), by the env itself, for any
      `t_end` and `control_dt`: the ids are registered without a `TimeLimit` (`spec.max_episode_steps` is
      None). A `max_episode_steps` given to `gymnasium.make` adds a `TimeLimit` as usual.
    * Termination: only on a numerical failure (non-finite state), with `info["reason"]`.

    ## Arguments

    ```python
    gymnasium.make("DrillString-v0", wob_kn=120.0, rpm=100.0, initial_rpm=70.0, t_end=100.0,
                   control_dt=0.01, obs_mode="surface", torque_max_knm=40.0, wob_offset_frac=0.2,
                   torque_penalty=0.0, wob_penalty=0.0, randomize=None, friction_source="eq6",
                   torque_lag_s=0.0, torque_slew_knm_s=inf, wob_lag_s=0.0, wob_slew_kn_s=inf,
                   sensor_noise=0.0, sensor_delay_ticks=None, sensor_delay_s=None,
                   friction_factors=(1.0, 1.0, 1.0), string_length_m=3000.0, startup="on_bottom",
                   anti_reverse=False, action_mode="torque", setpoint_frac=0.5, initial_mix=None,
                   render_mode=None)
    ```

    | Argument             | Meaning                                            | Allowed    | v0   | Rig-v0 |
    |----------------------|----------------------------------------------------|------------|------|--------|
    | `wob_kn`             | WOB_ref, kN (the eq. 6 fit range)                  | [60, 200]  | 120  | 120    |
    | `rpm`                | w_ref, rpm                                         | [10, 300]  | 100  | 100    |
    | `initial_rpm`        | initial free rotation, rpm                         | [0, 300]   | 70   | 70     |
    | `t_end`              | horizon, s (a whole multiple of `control_dt`)      | (0, 1e4]   | 100  | 100    |
    | `control_dt`         | control tick, s                                    | [0.001, 1] | 0.01 | 0.01   |
    | `obs_mode`           | "surface" or "full"                                |            |      |        |
    | `torque_max_knm`     | torque at action +1 (the drive's rating), kN m     | (0, 200]   | 40   | 40     |
    | `wob_offset_frac`    | WOB offset at action +-1, fraction of WOB_ref      | [0, 0.5]   | 0.2  | 0.2    |
    | `torque_penalty`     | reward weight of the table torque                  | [0, 1000]  | 0    | 0      |
    | `wob_penalty`        | reward weight of a WOB below WOB_ref               | [0, 1000]  | 0    | 0      |
    | `friction_source`    | "eq6" or "table2" (see Description)                |            | eq6  | eq6    |
    | `torque_lag_s`       | top-drive torque lag tau_T, s                      | [0, 10]    | 0    | 0.08   |
    | `torque_slew_knm_s`  | top-drive torque slew limit, kN m/s (inf: none)    | (0, inf]   | inf  | 100    |
    | `wob_lag_s`          | hook-load WOB lag tau_W, s                         | [0, 10]    | 0    | 1.0    |
    | `wob_slew_kn_s`      | WOB slew limit, kN/s (inf: none)                   | (0, inf]   | inf  | 10     |
    | `sensor_noise`       | relative standard deviation of the sensor noise    | [0, 0.2]   | 0    | 0.01   |
    | `sensor_delay_ticks` | measurement delay, ticks (< t_end / control_dt)    | [0, 1000]  | 0    |        |
    | `sensor_delay_s`     | the same in s, rounded up to ticks (not with ticks)| [0, 10]    |      | 0.02   |
    | `friction_factors`   | nominal factors of a1, a2, beta (eq. 2 / 6)        | [0.5, 2]   | 1    | 1      |
    | `string_length_m`    | drillstring length L, m (Table 1: 3000)            | [1000, 1e4]| 3000 | 3000   |
    | `startup`            | "on_bottom" (section 4.1) or "off_bottom" (above)  |            | on   | on     |
    | `anti_reverse`       | the drive holds the table at 0 rpm (below)         | bool       | off  | off; v1: on |
    | `action_mode`        | what action 0 commands (below)                     | see below  | torque | torque |
    | `setpoint_frac`      | speed set-point offset at action +-1, x w_ref      | (0, 1]     | 0.5  | 0.5    |
    | `initial_mix`        | fractions of initial states drawn at reset (below) |            | None | None   |
    | `randomize`          | domain randomization (below)                       |            | None | below  |

    * `action_mode` (opt-in; action 1 is the WOB offset in every mode):
      - "torque" (default, the mission's interface): the table above, T_cmd = (a0 + 1) T_max / 2.
      - "centred_torque": T_cmd = clip(T_0 + a0 max(T_0, T_max - T_0), 0, T_max), so action 0 is T_0, the
        torque that holds w_ref at the nominal friction (:func:`drill_env.env_config.hold_torque`: in rigid
        rotation the string's damping does no work, so T_0 is the bit torque of eq. (2) at w_ref with eq. (6)
        (or Table 2) at WOB_ref and the nominal `friction_factors`), and the whole 0..T_max is reachable.
      - "speed_setpoint": action 0 sets the set point w_sp = w_ref (1 + `setpoint_frac` a0) of the top
        drive's own speed loop, the continuous PI of eq. (3) in the kernel (K_p = 675 N m s, K_i = 175 N m:
        Table 3 at 120 kN, the off-bottom start-up's loop), torque within 0..T_max. The set point's angle
        (the integral of w_sp - w_ref) advances per tick and enters the loop as the feed-forward
        K_p (w_sp - w_ref) + K_i (D + (w_sp - w_ref) dt / 2), D its value at the tick's start: action 0
        throughout is exactly the paper's continuous PI (Table 3, 120 kN gains).
    * `initial_mix` (opt-in): None (the paper's start) or {"sliding": p1, "stuck": p2, "steady": p3},
      fractions summing to 1: at every reset one uniform, drawn after all other draws, picks "sliding" (the
      paper's start: free rotation at `initial_rpm`, the bit slipping), "stuck" (string at rest, untwisted,
      the bit held) or "steady" (rigid rotation at w_ref with the twist u_0 - u_i that carries the bit torque of eq. (2)
      at w_ref in every element, the applied torque equal to it: the steady state of the episode's own,
      possibly randomized, friction). J and the reward count from the first step as for the paper's start,
      so the mean reward is still -J; the reset `info` adds `initial_state`. Not with `startup="off_bottom"`.

    * `anti_reverse`: the top drive's anti-reverse. When the string would unwind the table backwards, the
      drive holds it at 0 rpm with the torque that takes, up to its rating `torque_max_knm`; it lets go when
      its own (commanded) torque takes over, or turns backwards at the rating when the string overpowers it
      (events located in the kernel, :mod:`drill_env.kernel`). `info["torque_table"]` and observation 4 are
      the drive's torque, holding torque included.
    * `randomize`: None, `"train"` or a dict with any of `wob_kn`, `rpm`, `initial_rpm` -- each `(lo, hi)`
      (uniform) or `{"choice": [v, ...]}` (uniform among the values: one `rng.integers` draw), inside the
      ranges above -- `friction_scale: x` in [0, 0.5] (a1, a2, beta each scaled by a factor
      drawn in [1 - x, 1 + x], times `friction_factors`) and `actuator_scale: x` in [0, 0.5] (tau_T and
      tau_W likewise). `"train"` is the benchmark's training grid (:data:`drill_env.protocol.TRAINING_GRID`,
      :func:`drill_env.protocol.grid_randomize`): WOB_ref {100, 120, 140, 160} kN, w_ref {60, 80, 100, 120}
      rpm and initial speed {50, 70, 90} rpm as choices, `friction_scale` 0.15 (no `actuator_scale`; on the
      rig it replaces the registered randomization). Rig-v0:
      `{"wob_kn": (100, 160), "rpm": (60, 120), "initial_rpm": (50, 90), "friction_scale": 0.15,
      "actuator_scale": 0.3}`.
    * `friction_factors` and `string_length_m` set a context off the paper's nominal one (the benchmark
      suites of :mod:`drill_env.protocol`): a bit-rock law with a1, a2, beta scaled, and the string of
      Table 1 with another length L (same section, 10 elements).
    * The delay is set once, in ticks or in seconds (both: `ValueError`). `sensor_delay_s` = s gives
      ceil(s / control_dt) ticks (:func:`drill_env.presets.delay_ticks`, tolerance 1e-9), so Rig-v0's 20 ms
      is 2 ticks at 10 ms and 1 tick at 0.1 s. Rig-v0's registered 20 ms yields to an explicit
      `sensor_delay_ticks` (configs written in ticks load unchanged). The reset `info` reports the delay
      applied: `sensor_delay_s` (ticks x control_dt) and `sensor_delay_ticks`.
    * `reset(options=...)` takes `wob_kn`, `rpm`, `initial_rpm` and `randomize` for *that reset only*
      (Gymnasium's convention; persistent settings are the constructor's kwargs). An explicit value stops
      the randomization of that quantity for that reset. Invalid kwargs or options raise `ValueError`
      naming the field and its range, and leave the env untouched.
    * `render_mode`: None, "rgb_array" (uint8 frame: twist along the depth, bit and table rpm history) or
      "human" (the same frame in a matplotlib window, refreshed every 0.1 s of simulated time). Where no
      window can be shown (no display, or a non-interactive matplotlib backend such as "agg"), "human"
      raises `ValueError` saying why, and the instance's `metadata["render_modes"]` lists only "rgb_array".

    `info` (step and reset) holds the true state in SI units: `t` (s), `omega_bit`, `omega_table` (rad/s),
    `bit_rpm`, `table_rpm`, `torque_table` (applied), `torque_bit` (N m), `wob` (applied, N), `stuck`
    (bool), `angle_error` (rad), `twist` (table minus bit, rad) and the reward terms (0 at reset); plus
    `reason` on termination -- enough for :func:`drill_env.metrics.compute`. The safe-RL cost (0 where nothing
    is violated; not part of the reward): `cost_reverse` is the fraction of the tick's kernel steps (one per
    10 ms tick; `control_dt` / 10 ms in general) that end with the table turning backwards (w_t < 0),
    `cost_overspeed` the fraction that end with the bit above 3 w_ref, and `cost` their sum, in [0, 2]
    (0 at reset). The reset `info` also reports
    the episode (`RESET_INFO_NAMES` of :mod:`drill_env.env_config`): the drawn `wob_ref_kn`, `rpm_ref`,
    `initial_rpm`, friction factors `scale_a1`, `scale_a2`, `scale_beta`, and the rig parameters
    `torque_max_knm`, `torque_lag_s`, `torque_slew_knm_s`, `wob_lag_s`, `wob_slew_kn_s`, `sensor_noise`,
    `sensor_delay_s`, `sensor_delay_ticks`, `string_length_m`. The unwrapped env exposes `omega_ref`
    (rad/s), `wob_ref` (N), `scenario` (:class:`drill_env.params.Scenario`), `friction`
    (:class:`BitRockLaw`), `actuators` (:class:`drill_env.params.Actuators`), `uses_eq6` and `config`
    (:class:`EnvConfig`, the constructor's settings).

    ## Version History

    * v0: Initial version (Monteiro & Trindade 2017 model, 10 ms tick, surface/full observations).
      Default law eq. (6) for every policy (it was the paper's Table 2 / eq. (6) switch, "auto"); the
      horizon truncates by the env, not a registered TimeLimit; reset options apply to one reset.
    * Rig-v0: v0 with the rig actuator and sensor preset and domain randomization.
    * Rig-v1: Rig-v0 with the drive's anti-reverse (`anti_reverse=True`): the table never turns backwards
      below the drive's rating. All ids report the per-tick `cost` in `info` (observation and reward
      unchanged; v0 and Rig-v0 otherwise bit for bit as before).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        wob_kn: float = 120.0,
        rpm: float = 100.0,
        initial_rpm: float = 70.0,
        t_end: float = 100.0,
        control_dt: float = 0.01,
        obs_mode: str = "surface",
        torque_max_knm: float = 40.0,
        wob_offset_frac: float = 0.2,
        torque_penalty: float = 0.0,
        wob_penalty: float = 0.0,
        randomize: dict | None = None,
        friction_source: str = "eq6",
        torque_lag_s: float = 0.0,
        torque_slew_knm_s: float = float("inf"),
        wob_lag_s: float = 0.0,
        wob_slew_kn_s: float = float("inf"),
        sensor_noise: float = 0.0,
        sensor_delay_ticks: int | None = None,
        sensor_delay_s: float | None = None,
        friction_factors: tuple[float, float, float] = (1.0, 1.0, 1.0),
        string_length_m: float = 3000.0,
        startup: str = "on_bottom",
        anti_reverse: bool = False,
        action_mode: str = "torque",
        setpoint_frac: float = 0.5,
        initial_mix: dict | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r} is not allowed; allowed: None, 'human', 'rgb_array'")
        headless = headless_reason()
        if headless is not None:  # "human" cannot work here: say so, and do not declare it
            if render_mode == "human":
                raise ValueError(f'render_mode = "human" cannot show a window: {headless}. Use '
                                 f'render_mode="rgb_array" (frames as arrays), or run where a display is available')
            self.metadata = {**type(self).metadata, "render_modes": ["rgb_array"]}
        cfg = EnvConfig(wob_kn=wob_kn, rpm=rpm, initial_rpm=initial_rpm, t_end=t_end, control_dt=control_dt,
                        obs_mode=obs_mode, torque_max_knm=torque_max_knm, wob_offset_frac=wob_offset_frac,
                        torque_penalty=torque_penalty, wob_penalty=wob_penalty, randomize=randomize,
                        friction_source=friction_source, torque_lag_s=torque_lag_s,
                        torque_slew_knm_s=torque_slew_knm_s, wob_lag_s=wob_lag_s, wob_slew_kn_s=wob_slew_kn_s,
                        sensor_noise=sensor_noise, sensor_delay_ticks=sensor_delay_ticks,
                        sensor_delay_s=sensor_delay_s, friction_factors=friction_factors,
                        string_length_m=string_length_m, startup=startup,
                        anti_reverse=anti_reverse, action_mode=action_mode, setpoint_frac=setpoint_frac,
                        initial_mix=initial_mix)
        self.config = cfg
        self.render_mode = render_mode
        self._batch = SystemBatch(cfg, 1, cfg.n_ticks)
        self.observation_space = spaces.Box(self._batch.obs_low, self._batch.obs_high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._renderer = None
        self._hist: np.ndarray | None = None
        self._human_every = max(1, round(1.0 / (self.metadata["render_fps"] * cfg.control_dt)))
        # a nominal episode, so that the attributes exist before the first reset (no random draws)
        self._start(draw_system(EnvConfig(**{**cfg.as_kwargs(), "randomize": None, "sensor_noise": 0.0}),
                                np.random.default_rng(0)))

    # ---------------------------------------------------------------------------------------------
    # episode quantities

    @property
    def scenario(self) -> Scenario:
        """The current episode's scenario (WOB_ref, rpm, initial rpm, horizon)."""
        return self._batch.scenario(0)

    @property
    def friction(self) -> BitRockLaw:
        """The current episode's bit-rock law (source and scale factors)."""
        return self._batch.friction(0)

    @property
    def actuators(self):
        """The current episode's actuators (:class:`drill_env.params.Actuators`, after randomization)."""
        return self._batch.episodes[0].actuators

    @property
    def omega_ref(self) -> float:
        """Target bit speed, rad/s."""
        return self.scenario.omega_ref

    @property
    def wob_ref(self) -> float:
        """Target weight on bit, N."""
        return self.scenario.wob_ref

    @property
    def uses_eq6(self) -> bool:
        """True when the episode follows eq. (6) of the instantaneous WOB (False: Table 2 constants)."""
        return self._batch.uses_eq6(0)

    @property
    def t(self) -> float:
        """Time since the bit touched the rock, s."""
        return float(self._batch.t[0])

    @property
    def control_dt(self) -> float:
        return self.config.control_dt

    # ---------------------------------------------------------------------------------------------
    # Gymnasium API

    def _start(self, episode) -> None:
        self._batch.load(0, episode)
        self._batch.observe_started(np.zeros(1, dtype=np.int64))
        if self.render_mode is not None:
            self._hist = np.full((3, self.config.n_ticks + 1), np.nan)
            self._record()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        cfg = self.config.with_options(options)  # validate before touching anything
        super().reset(seed=seed)
        episode = draw_system(cfg, self.np_random)
        self._start(episode)
        if self.render_mode == "human":
            self.render()
        info = self._info()
        info.update(episode.info(self.config))
        if cfg.initial_mix is not None:
            info["initial_state"] = episode.start
        if self._batch.startups[0] is not None:
            info.update(self._batch.startups[0].info)
        return self._batch.obs[0].copy(), info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,), got shape {a.shape}")
        b = self._batch
        b.action[0] = a
        if b.tick() >= 0:
            raise ValueError(f"action must be finite, got {action!r}")
        info = self._info()
        terminated = bool(b.terminated[0])
        if terminated:
            info["reason"] = FAILURE_REASON
        if self.render_mode is not None:
            self._record()
            if self.render_mode == "human" and b.ticks[0] % self._human_every == 0:
                self.render()
        return b.obs[0].copy(), float(b.reward[0]), terminated, bool(b.truncated[0]), info

    def _info(self) -> dict[str, Any]:
        info = dict(zip(INFO_NAMES, self._batch.info[0].tolist(), strict=True))
        info["stuck"] = info["stuck"] != 0.0
        return info

    # ---------------------------------------------------------------------------------------------
    # rendering

    def _record(self) -> None:
        k = int(self._batch.ticks[0])
        h = self._hist
        if h is not None and k < h.shape[1]:
            row = self._batch.info[0]
            h[0, k] = row[kernel.O_TIME]
            h[1, k] = row[envstep.INFO_BIT_RPM]
            h[2, k] = row[envstep.INFO_TABLE_RPM]

    def twist_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """(depth of each node in m, twist u_0 - u_i in rad) at the current state."""
        nd = self._batch.sp.n_dof
        u = self._batch.state[0, :nd]
        depth = np.arange(nd) * DrillString().element_length
        return depth, u[0] - u

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'You can specify the render_mode at initialization, e.g. gym.make("DrillString-v0", '
                'render_mode="rgb_array")'
            )
            return None
        from .render import EnvRenderer

        if self._renderer is None:
            self._renderer = EnvRenderer(t_end=self.config.t_end, human=self.render_mode == "human")
        depth, twist = self.twist_profile()
        k = int(self._batch.ticks[0])
        h = self._hist[:, : min(k + 1, self._hist.shape[1])]
        row = self._batch.info[0]
        stuck = "   STUCK" if row[kernel.O_STUCK] else ""
        status = (f"t = {row[kernel.O_TIME]:6.2f} s   T_t = {row[kernel.O_TORQUE_TABLE] * 1e-3:5.1f} kN m"
                  f"   WOB = {row[kernel.O_WOB] * 1e-3:5.1f} kN{stuck}")
        frame = self._renderer.draw(
            depth=depth,
            twist_rad=twist,
            t=h[0],
            bit_rpm=h[1],
            table_rpm=h[2],
            rpm_ref=self.scenario.rpm,
            status=status,
        )
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None
        return d


__all__ = ["DrillStringEnv", "EnvConfig", "SystemBatch", "draw_system", "OBS_INDEX", "INFO_NAMES",
           "OMEGA_SCALE", "WOB_SCALE", "ANGLE_SCALE", "TWIST_SCALE", "FAILURE_REASON"]
