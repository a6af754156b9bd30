"""The one protocol for a policy that *acts on raw observations* of the env, and its SB3 implementation.

Every policy the evaluation layer, the callbacks and the trainers step through :mod:`drill_env.rollout` has
SB3's ``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)`` on the env's
own observations (one (n_obs,) or a batch (B, n_obs)): the classical baselines and the direct policies
(:class:`agents.direct.policy.DirectPolicy`) do so natively; an SB3 model trained behind an observation
history and VecNormalize does so through :class:`SB3OnRaw`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class RawObsPolicy(Protocol):
    """Acts on raw env observations (SB3's ``predict`` signature)."""

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True) -> tuple[np.ndarray, Any]:
        ...


def stats_normalizer(mean, var, clip_obs: float = 10.0, epsilon: float = 1e-8) -> Callable[[np.ndarray], np.ndarray]:
    """VecNormalize's observation normalization with frozen statistics: clip((x - mean) / sqrt(var + eps))."""

    def normalize(x: np.ndarray) -> np.ndarray:
        z = (x - mean) / np.sqrt(var + epsilon)
        return np.clip(z, -clip_obs, clip_obs).astype(np.float32)

    return normalize


def live_normalizer(model) -> Callable[[np.ndarray], np.ndarray]:
    """The normalization of the model's own (training) VecNormalize as it is at each call (none without one)."""

    def normalize(x: np.ndarray) -> np.ndarray:
        vn = model.get_vec_normalize_env()
        return x if vn is None else vn.normalize_obs(x)

    return normalize


class SB3OnRaw:
    """An SB3 model acting on raw observations: the observation history (:mod:`agents.sb3.obs_history`, when
    ``lags``), then the normalization (``normalize``, e.g. :func:`stats_normalizer`), then ``model.predict``."""

    def __init__(self, model, normalize: Callable[[np.ndarray], np.ndarray] | None = None, lags: tuple[int, ...] = ()):
        from agents.sb3.obs_history import PredictHistory

        self.model = model
        self.normalize = normalize
        self.history = PredictHistory(lags) if lags else None

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        x = np.asarray(obs, dtype=np.float32)
        if self.history is not None:
            x = self.history(x, episode_start)
        if self.normalize is not None:
            x = self.normalize(x)
        return self.model.predict(x, state=state, episode_start=episode_start, deterministic=deterministic)


__all__ = ["RawObsPolicy", "SB3OnRaw", "live_normalizer", "stats_normalizer"]
