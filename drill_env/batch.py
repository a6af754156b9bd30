"""The packed arrays of B drillstring systems and the compiled tick that advances them.

:class:`SystemBatch` owns the six arrays of :mod:`drill_env._envstep` (``systems``, ``flags``, ``string``,
``settings``, ``sensor_log``, ``obs``) and names views into them in the kernel's layouts. The single env is
a batch of one, :class:`drill_env.vector_env.DrillStringVectorEnv` a batch of N; both load episodes with
:meth:`SystemBatch.load` and step them with :meth:`SystemBatch.tick`.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from . import _envstep as envstep
from . import kernel
from . import simulate as _sim
from .env_config import EnvConfig, Episode, hold_torque
from .fe import assemble
from .params import BitRockLaw, Controller, DrillString, Scenario


@lru_cache(maxsize=8)
def string_pack(length_m: float = DrillString.length) -> kernel.StringPack:
    """The paper's string (Table 1, 10 elements; ``length_m`` its length L) in kernel form, shared read-only."""
    return kernel.StringPack(assemble(DrillString(length=float(length_m))))


class SystemBatch:
    """Kernel arrays of B independent drillstring systems, one control tick per :meth:`tick`.

    Views (rebuilt after unpickling): ``t``, ``ticks``, ``reward``, ``action``, ``ctrl``, ``law``,
    ``episode``, ``info``, ``state`` (float rows of ``systems``); ``phase``, ``status``, ``terminated``,
    ``truncated``, ``active`` (columns of ``flags``). ``n_trunc``: the tick count at which an episode
    truncates.
    """

    def __init__(self, cfg: EnvConfig, n: int, n_trunc: int, parallel: bool = False):
        sp = string_pack(cfg.string_length_m)
        self.sp = sp
        self.cfg = cfg
        self.n = n
        self.parallel = parallel
        nd = sp.n_dof
        self.systems = np.zeros((n, envstep.COL_STATE + kernel.n_state(nd)))
        self.flags = np.zeros((n, envstep.N_FLAGS), dtype=np.int8)
        self.string = np.zeros((envstep.N_STRING, nd))
        self.string[envstep.STRING_K_EL, : nd - 1] = sp.k_el
        self.string[envstep.STRING_M_OFF, : nd - 1] = sp.m_off
        self.string[envstep.STRING_CP] = sp.cp
        self.string[envstep.STRING_INV] = sp.inv
        lo, hi = envstep.obs_bounds(nd - 1, cfg.obs_mode == "full")
        self.obs_low, self.obs_high = lo, hi
        s = np.zeros(envstep.SET_OBS_BOUNDS + 2 * lo.size)
        s[envstep.SET_CONTROL_DT] = cfg.control_dt
        s[envstep.SET_T_END] = cfg.t_end
        s[envstep.SET_FULL_OBS] = 1.0 if cfg.obs_mode == "full" else 0.0
        s[envstep.SET_N_TICKS] = cfg.n_ticks
        s[envstep.SET_N_TRUNC] = n_trunc
        s[envstep.SET_ALPHA] = sp.alpha
        s[envstep.SET_DT] = cfg.dt
        s[envstep.SET_N_SUB] = cfg.n_sub
        s[envstep.SET_NOISE] = cfg.sensor_noise
        s[envstep.SET_DELAY] = cfg.sensor_delay_ticks
        s[envstep.SET_ACTION_MODE] = {"torque": envstep.ACTION_TORQUE, "centred_torque": envstep.ACTION_CENTRED_TORQUE,
                                      "speed_setpoint": envstep.ACTION_SPEED_SETPOINT}[cfg.action_mode]
        s[envstep.SET_OBS_BOUNDS:envstep.SET_OBS_BOUNDS + lo.size] = lo
        s[envstep.SET_OBS_BOUNDS + lo.size:] = hi
        self.settings = s
        self.sensor_log = np.zeros((n, cfg.sensor_delay_ticks + 1, envstep.N_MEASURED))
        self.obs = np.zeros((n, lo.size), dtype=np.float32)
        self._make_views()
        self.active[:] = True
        self.episodes: list[Episode | None] = [None] * n
        self.startups: list = [None] * n  # the off-bottom procedure's result of each system's episode

    _VIEWS = ("t", "ticks", "reward", "action", "ctrl", "law", "episode", "info", "state", "phase", "status",
              "terminated", "truncated", "active", "_args")

    def _make_views(self) -> None:
        """Views in the kernel's layouts (rebuilt after unpickling: pickle would copy them apart)."""
        f, g = self.systems, self.flags
        self.t = f[:, envstep.COL_TIME]
        self.ticks = f[:, envstep.COL_TICKS]
        self.reward = f[:, envstep.COL_REWARD]
        self.action = f[:, envstep.COL_ACTION:envstep.COL_ACTION + 2]
        self.ctrl = f[:, envstep.COL_CTRL:envstep.COL_CTRL + kernel.N_CTRL]
        self.law = f[:, envstep.COL_LAW:envstep.COL_LAW + kernel.N_LAW]
        self.episode = f[:, envstep.COL_EPISODE:envstep.COL_EPISODE + envstep.N_EPISODE]
        self.info = f[:, envstep.COL_INFO:envstep.COL_INFO + envstep.N_INFO]
        self.state = f[:, envstep.COL_STATE:]
        self.phase = g[:, envstep.FLAG_PHASE]
        self.status = g[:, envstep.FLAG_STATUS]
        self.terminated = g[:, envstep.FLAG_TERMINATED].view(np.bool_)
        self.truncated = g[:, envstep.FLAG_TRUNCATED].view(np.bool_)
        self.active = g[:, envstep.FLAG_ACTIVE].view(np.bool_)
        self._args = (self.systems, self.flags, self.string, self.settings, self.sensor_log, self.obs)

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, d):
        self.__dict__.update(d)
        self._make_views()

    def scenario(self, b: int) -> Scenario:
        return self.episodes[b].scenario

    def friction(self, b: int) -> BitRockLaw:
        return self.episodes[b].law

    def load(self, b: int, episode: Episode) -> None:
        """Put system b at the start of ``episode``: free rotation at the initial rpm, t = 0, zero table
        torque, the bit touching the rock with WOB = WOB_ref; with ``startup="off_bottom"`` the end state of
        the off-bottom procedure (:mod:`drill_env.startup`). Call :meth:`observe_started` after."""
        cfg = self.cfg
        sc = episode.scenario
        state, phase, t = _sim.initial_state(self.sp.n_dof, sc.initial_rpm, 1, wob_ref=sc.wob_ref)
        self.state[b] = state[0]
        self.phase[b] = phase[0]
        self.t[b] = 0.0
        self.status[b] = kernel.STATUS_OK
        self.ticks[b] = 0.0
        tmax = cfg.torque_max_knm * 1e3
        if cfg.action_mode == "speed_setpoint":  # the drive's own speed loop: the PI of eq. (3), Table 3 gains
            from .startup import SPEED_LOOP_KI, SPEED_LOOP_KP

            kp, ki = SPEED_LOOP_KP, SPEED_LOOP_KI
        else:
            kp, ki = 0.0, 0.0
        controller = Controller(kp=kp, ki=ki, torque_cmd=0.0, torque_min=0.0, torque_max=tmax)
        self.ctrl[b] = _sim.ctrl_row(sc, controller, episode.actuators)
        self.law[b] = _sim.law_row(episode.law, sc.wob_kn, dynamic_wob=False)
        # the centred torque's T_0: nominal friction (what the drive knows), not the episode's random draw
        t_hold = 0.0
        if cfg.action_mode == "centred_torque":
            t_hold = hold_torque(sc.wob_kn, sc.rpm, cfg.friction_source, cfg.friction_factors)
        if episode.start == "steady":  # rigid rotation at w_ref (initial_rpm = rpm), twisted to carry the bit
            law = episode.law  # torque of this episode's (drawn) friction: a true steady state
            t_bit = hold_torque(sc.wob_kn, sc.rpm, cfg.friction_source, (law.scale_a1, law.scale_a2, law.scale_beta))
            nd = self.sp.n_dof
            self.state[b, 1:nd] = -np.cumsum(t_bit / self.sp.k_el)
            self.state[b, kernel.i_torque_applied(nd)] = t_bit
        self.startups[b] = None
        if cfg.startup == "off_bottom":
            from .startup import off_bottom_cached

            res = off_bottom_cached(DrillString(length=cfg.string_length_m), sc, tuple(self.law[b]),
                                    episode.actuators, tmax, cfg.dt)
            self.state[b] = res.state
            self.phase[b] = res.phase
            self.ctrl[b, kernel.C_TORQUE_CMD] = res.torque_table  # the drive's torque at the handover
            self.startups[b] = res
        ep = self.episode[b]
        ep[envstep.EP_OMEGA_REF] = sc.omega_ref
        ep[envstep.EP_WOB_REF] = sc.wob_ref
        ep[envstep.EP_TORQUE_MAX] = tmax
        ep[envstep.EP_WOB_FRAC] = cfg.wob_offset_frac
        ep[envstep.EP_TORQUE_PENALTY] = cfg.torque_penalty
        ep[envstep.EP_WOB_PENALTY] = cfg.wob_penalty
        ep[envstep.EP_NOISE_KEY] = float(episode.noise_key)
        ep[envstep.EP_LAST_TABLE_SPEED] = 0.0
        ep[envstep.EP_TORQUE_HOLD] = t_hold
        ep[envstep.EP_SETPOINT_FRAC] = cfg.setpoint_frac
        ep[envstep.EP_SETPOINT_ANGLE] = 0.0
        self.reward[b] = 0.0
        self.terminated[b] = False
        self.truncated[b] = False
        self.episodes[b] = episode

    def observe_started(self, rows: np.ndarray) -> None:
        """Info and observation of the given (just loaded) systems; reward terms 0."""
        envstep.observe_started(np.asarray(rows, dtype=np.int64), *self._args)

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """The six packed arrays (systems, flags, string, settings, sensor_log, obs), in the order the compiled
        tick takes them (:data:`drill_env._envstep.tick_range`)."""
        return self._args

    def n_chunks(self) -> int:
        """Chunks of systems for numba's threads (:func:`drill_env._envstep.tick_parallel`)."""
        from numba import get_num_threads

        return min(self.n, 4 * get_num_threads())

    def tick(self) -> int:
        """Advance every active system one control tick; -1, or the index of a non-finite action."""
        if self.parallel:
            return envstep.tick_parallel(*self._args, self.n_chunks())
        return envstep.tick_serial(*self._args)

    def uses_eq6(self, b: int) -> bool:
        """True when system b follows eq. (6) of the instantaneous WOB (False: Table 2 constants)."""
        return bool(self.law[b, kernel.L_USE_FIT] != 0.0)
