"""The actors of J*'s batched episodes (:meth:`agents.direct.evaluator.BatchEvaluator.evaluate`'s ``actor``):
a known policy plus open-loop knot offsets, the starts side by side, the direct policy's specialist."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.direct.policy import load_policy_file

from .problem import KNOTS_S, REPO, _is_agent


class PolicyActor:
    """A known policy (a baseline built for the evaluator's vector env, or a direct policy) on every row, plus
    the open-loop offsets of each row's parameters (``rows`` (n, 2 m): torque knots, then WOB knots, m =
    len(knots) - 1) interpolated at t = k dt: a = clip(a_policy + offset, -1, 1). Rows of zeros are the
    policy itself."""

    def __init__(self, name: str, knots_s=KNOTS_S, control_dt: float = 0.01):
        self.name, self.dt = name, float(control_dt)
        self.knots = np.asarray(knots_s, dtype=float)
        self.policy = None

    @property
    def n_params(self) -> int:
        return 2 * (self.knots.size - 1)

    def start(self, env, n: int):
        if _is_agent(self.name):
            self.policy = load_policy_file(REPO / self.name if not Path(self.name).is_absolute() else self.name)
            self.policy.reset()
        else:
            from baselines.registry import make_baseline

            self.policy = make_baseline(self.name, env, **({"log": None} if "tuned" in self.name else {}))
        return {"state": None, "start": np.ones(n, dtype=bool)}

    def weights(self, k: int) -> np.ndarray | None:
        """Hat-function weights (m,) of the free knots at t = k dt; None past the last knot."""
        t = k * self.dt
        if t >= self.knots[-1]:
            return None
        i = int(np.searchsorted(self.knots, t, side="right")) - 1
        f = (t - self.knots[i]) / (self.knots[i + 1] - self.knots[i])
        w = np.zeros(self.knots.size)
        w[i], w[i + 1] = 1.0 - f, f
        return w[:-1]

    def offsets(self, k: int, rows: np.ndarray) -> np.ndarray | None:
        w = self.weights(k)
        if w is None or rows.shape[1] == 0:
            return None
        m = self.knots.size - 1
        return np.stack([rows[:, :m] @ w, rows[:, m: 2 * m] @ w], axis=1)

    def act(self, k: int, rows: np.ndarray, obs, st) -> np.ndarray:
        a, st["state"] = self.policy.predict(obs, state=st["state"], episode_start=st["start"])
        st["start"] = np.zeros_like(st["start"])
        off = self.offsets(k, rows)
        if off is None:
            return a
        return np.clip(np.asarray(a, dtype=np.float64) + off, -1.0, 1.0).astype(np.float32)


class StartsActor:
    """Several known policies side by side, row i the policy ``names[i]`` (the starts in one batched episode)."""

    def __init__(self, names, control_dt: float = 0.01):
        self.actors = [PolicyActor(n, KNOTS_S, control_dt) for n in names]

    def start(self, env, n: int):
        assert n == len(self.actors)
        return [a.start(env, 1) for a in self.actors]

    def act(self, k: int, rows: np.ndarray, obs, states) -> np.ndarray:
        return np.concatenate([a.act(k, rows[i: i + 1], obs[i: i + 1], st)
                               for i, (a, st) in enumerate(zip(self.actors, states, strict=True))])


class SpecialistActor(PolicyActor):
    """The direct policy of ``config`` with each row's parameters (the specialist's candidates) plus the open-loop
    offsets of ``knots`` (the refinement on top of a fixed specialist: ``fixed`` its parameters)."""

    def __init__(self, config, fixed: np.ndarray | None = None, knots_s=KNOTS_S):
        super().__init__("specialist", knots_s, config.control_dt)
        self.config, self.fixed = config, fixed

    def start(self, env, n: int):
        from agents.direct.features import new_history

        return new_history(self.config, n)

    def act(self, k: int, rows: np.ndarray, obs, hist) -> np.ndarray:
        from agents.direct.features import act

        if self.fixed is None:
            return act(self.config, rows, obs, hist)
        a = act(self.config, self.fixed, obs, hist)
        off = self.offsets(k, rows)
        if off is None:
            return a
        return np.clip(np.asarray(a, dtype=np.float64) + off, -1.0, 1.0).astype(np.float32)
