"""Warm-up exploration for SAC: randomly tuned PI controllers instead of uniform random actions.

SB3's SAC fills its replay buffer with uniformly random actions for its first ``learning_starts`` steps. On
DrillString-v0 that data is nearly useless: a random table torque (mean T_max / 2) spins the bit up to many
times the target speed, the critic learns that torque is ruinous, and the actor settles on a torque too low
to free the bit (J = 100 %, a stuck bit) -- a plateau it rarely leaves, because every torque below the
break-away torque a2 WOB scores the same.

:class:`PIWarmupSAC` instead acts, while ``num_timesteps < learning_starts``, with a PI controller of
eq. (3) per env whose gains are drawn uniformly from a box at every episode start (plus Gaussian noise on
both actions), acting on the surface observation like :class:`baselines.PIPolicy`. The box spans poor and
good controllers (J from ~5 % to > 100 %); after the warm-up the agent learns from its own actions only.
The trained model is a plain SAC model (``SAC.load`` reads it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3 import SAC


class PIWarmup:
    """Per-env PI controllers with gains redrawn at each episode start, and action noise."""

    def __init__(
        self,
        n_envs: int,
        env_kwargs: dict[str, Any],
        kp: tuple[float, float] = (0.0, 1000.0),
        ki: tuple[float, float] = (0.0, 300.0),
        noise: float = 0.1,
        seed: int = 0,
    ):
        from drill_env.observation import OBS_INDEX

        self.n_envs = n_envs
        self.kp_range = (float(kp[0]), float(kp[1]))
        self.ki_range = (float(ki[0]), float(ki[1]))
        self.noise = float(noise)
        self.rng = np.random.default_rng(seed)
        self.env_kwargs = {
            "torque_max_knm": float(env_kwargs.get("torque_max_knm", 40.0)),
            "wob_offset_frac": float(env_kwargs.get("wob_offset_frac", 0.2)),
            "control_dt": float(env_kwargs.get("control_dt", 0.01)),
        }
        self.t_channel = OBS_INDEX["time"]
        self.policies: list[Any] = [None] * n_envs
        self.last_t = np.full(n_envs, np.inf)

    def _draw(self, i: int) -> None:
        from baselines import PIPolicy

        kp = self.rng.uniform(*self.kp_range)
        ki = self.rng.uniform(*self.ki_range)
        self.policies[i] = PIPolicy(kp=kp, ki=ki, **self.env_kwargs)

    def act(self, raw_obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(raw_obs, dtype=np.float64).reshape(self.n_envs, -1)
        t = obs[:, self.t_channel]
        out = np.empty((self.n_envs, 2), dtype=np.float32)
        for i in range(self.n_envs):
            if self.policies[i] is None or t[i] < self.last_t[i]:  # a new episode
                self._draw(i)
            self.last_t[i] = t[i]
            out[i] = self.policies[i].predict(obs[i])[0]
        out += self.rng.normal(0.0, self.noise, size=out.shape).astype(np.float32)
        return np.clip(out, -1.0, 1.0)


class PIWarmupMixin:
    """An off-policy SB3 learner (SAC, TQC) whose warm-up actions come from :class:`PIWarmup` (set ``warmup``
    after construction)."""

    warmup: PIWarmup | None = None

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "warmup"]

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        if self.warmup is not None and self.num_timesteps < learning_starts:
            raw = self._last_original_obs if self._vec_normalize_env is not None else self._last_obs
            action = self.warmup.act(raw)
            return action, action  # Box(-1, 1): the buffer action is the action
        return super()._sample_action(learning_starts, action_noise, n_envs)


class PIWarmupSAC(PIWarmupMixin, SAC):
    """SAC with the PI warm-up (:class:`PIWarmupMixin`); the saved model is a plain SAC model."""


def with_pi_warmup(algo_cls):
    """The class of ``algo_cls`` (SAC or TQC) acting with the PI warm-up; PIWarmupSAC for SAC."""
    if algo_cls is SAC:
        return PIWarmupSAC
    return type(f"PIWarmup{algo_cls.__name__}", (PIWarmupMixin, algo_cls), {"__module__": __name__})
