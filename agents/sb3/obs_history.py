"""Memory for the SB3 agents: the surface observation augmented with copies of itself from a few control ticks
ago (issue 10: the surface observation is a partial view of the string's state).

The training config key ``obs_history: {lags_s: [0.5, 1.0, 1.5, 2.0]}`` makes the agent see

    x_k = [o_k, o_{k - L_1}, ..., o_{k - L_m}],   L_i = lag_i / control_dt ticks (the nearest, halves up),

with :func:`agents.config.lag_in_ticks` (a warning when a lag is not a whole number of ticks): the current
observation first (so its channels keep their :data:`drill_env.observation.OBS_INDEX` positions), and before the
episode has L_i ticks the first observation of the episode in place of the missing ones (the direct policies of
:mod:`agents.direct` use the same rules).

One implementation, :class:`ObsHistory` (a ring buffer per row, numpy), serves both sides: the training VecEnv
:class:`VecObsHistory` (inside VecNormalize, so the statistics cover the augmented vector and SB3's replay buffer
stores it) and the loaded agent's ``predict`` (:class:`agents.loading.LoadedAgent`, reset by ``episode_start``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.config import lag_in_ticks

#: the one accepted key of ``obs_history``
KEYS = ("lags_s",)
MAX_LAG_S = 30.0


def lag_ticks(obs_history: dict[str, Any] | None, control_dt: float) -> tuple[int, ...]:
    """The lags in ticks of a config's ``obs_history`` (empty: no history); ValueError naming a bad entry."""
    if not obs_history:
        return ()
    if not isinstance(obs_history, dict) or set(obs_history) - set(KEYS):
        raise ValueError(f"obs_history = {obs_history!r}: expected a mapping with the key lags_s "
                         "(a list of lags in seconds, e.g. {lags_s: [0.5, 1.0]})")
    lags = obs_history.get("lags_s") or []
    if not isinstance(lags, (list, tuple)):
        raise ValueError(f"obs_history.lags_s = {lags!r}: expected a list of seconds")
    out = []
    for lag in lags:
        if isinstance(lag, bool) or not isinstance(lag, (int, float)) or not (0 < lag <= MAX_LAG_S):
            raise ValueError(f"obs_history.lags_s entry {lag!r} is out of range; allowed: 0 < lag <= {MAX_LAG_S:g} s")
        try:
            dt = float(control_dt)
        except (TypeError, ValueError):
            dt = float("nan")
        if not (np.isfinite(dt) and dt > 0):  # a bad tick is the env's error to report, not the history's
            out.append(1)
            continue
        k = lag_in_ticks(lag, dt, "obs_history.lags_s entry")
        if k < 1:
            raise ValueError(f"obs_history.lags_s entry {lag!r} is shorter than the control tick {control_dt:g} s")
        out.append(k)
    return tuple(out)


class ObsHistory:
    """Ring buffer of the last ``max(lags) + 1`` observations of ``n`` rows."""

    def __init__(self, n: int, n_obs: int, lags: tuple[int, ...]):
        if not lags:
            raise ValueError("ObsHistory needs at least one lag")
        self.n, self.n_obs, self.lags = int(n), int(n_obs), tuple(int(k) for k in lags)
        self.size = max(self.lags) + 1
        self.buf = np.zeros((self.size, self.n, self.n_obs), dtype=np.float32)
        self.pos = 0  # slot of the newest observation

    @property
    def n_out(self) -> int:
        return self.n_obs * (1 + len(self.lags))

    def reset(self, obs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Start the rows of ``mask`` (all rows if None) at ``obs``: every past slot holds it. Returns x."""
        obs = np.asarray(obs, dtype=np.float32).reshape(self.n, self.n_obs)
        if mask is None:
            self.buf[:] = obs[None]
        else:
            m = np.asarray(mask, dtype=bool).reshape(self.n)
            self.buf[:, m] = obs[m][None]
        return self.augmented()

    def push(self, obs: np.ndarray) -> np.ndarray:
        """Append the newest observation of every row. Returns x."""
        self.pos = (self.pos + 1) % self.size
        self.buf[self.pos] = np.asarray(obs, dtype=np.float32).reshape(self.n, self.n_obs)
        return self.augmented()

    def augmented(self) -> np.ndarray:
        parts = [self.buf[self.pos]] + [self.buf[(self.pos - k) % self.size] for k in self.lags]
        return np.concatenate(parts, axis=1)


def augmented_space(space, lags: tuple[int, ...]):
    """The Box of the augmented observation of ``space`` (its bounds repeated)."""
    from gymnasium import spaces

    reps = 1 + len(lags)
    return spaces.Box(np.tile(space.low, reps), np.tile(space.high, reps), dtype=space.dtype)


def make_vec_obs_history(venv, lags: tuple[int, ...]):
    """``venv`` (an SB3 VecEnv) with the augmented observation."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class VecObsHistory(VecEnvWrapper):
        """SB3 VecEnv wrapper: observations x_k of :class:`ObsHistory`; on an episode's end the
        ``terminal_observation`` of its info is the augmented one too (for the bootstrap of truncated
        episodes), then the row restarts at the reset observation."""

        def __init__(self, venv):
            super().__init__(venv, observation_space=augmented_space(venv.observation_space, lags))
            self.hist = ObsHistory(venv.num_envs, int(np.prod(venv.observation_space.shape)), lags)

        def reset(self):
            return self.hist.reset(self.venv.reset())

        def step_wait(self):
            obs, rew, done, infos = self.venv.step_wait()
            if np.any(done):
                last = np.array(obs, dtype=np.float32, copy=True)
                for i in np.flatnonzero(done):
                    term = infos[i].get("terminal_observation")
                    if term is not None:
                        last[i] = term
                x_term = self.hist.push(last)
                for i in np.flatnonzero(done):
                    if infos[i].get("terminal_observation") is not None:
                        infos[i]["terminal_observation"] = x_term[i].copy()
                x = self.hist.reset(obs, mask=done)
            else:
                x = self.hist.push(obs)
            return x, rew, done, infos

    return VecObsHistory(venv)


class PredictHistory:
    """The agent side: ``x = hist(obs, episode_start)`` augments what ``predict`` is given (one observation
    or a batch), restarting the rows whose ``episode_start`` is True (every row on the first call)."""

    def __init__(self, lags: tuple[int, ...]):
        self.lags = tuple(lags)
        self.hist: ObsHistory | None = None

    def __call__(self, obs, episode_start=None) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        x2 = x.reshape(1 if single else -1, x.shape[-1])
        n = x2.shape[0]
        if self.hist is None or self.hist.n != n:
            self.hist = ObsHistory(n, x2.shape[1], self.lags)
            out = self.hist.reset(x2)
        else:
            out = self.hist.push(x2)
            if episode_start is not None:
                start = np.asarray(episode_start, dtype=bool).reshape(-1)
                if start.size == 1 and n > 1:
                    start = np.repeat(start, n)
                if start.any():
                    out = self.hist.reset(x2, mask=start)
        return out[0] if single else out
