"""A direct policy as an object with SB3's ``predict`` (:class:`DirectPolicy`, acting on raw observations) and
its file: JSON with the format tag, the policy config and the parameter vector (no pickle, no code);
:func:`agents.loading.load_direct_agent` makes it an agent for ``evaluate.py``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.direct.features import FORMAT, History, PolicyConfig, act, new_history
from drill_env.observation import surface_batch
from drill_env.params import DrillString

# --------------------------------------------------------------------------------------------------
# the policy object and its file


class DirectPolicy:
    """A direct policy with SB3's ``predict``; ``params`` of shape (P,).

    ``predict(obs, state=None, episode_start=None, deterministic=True)`` on one observation (n_obs,) or a
    batch (B, n_obs). The history (lags, the start-up clock) lives in a :class:`History`: the one passed as
    ``state`` (as returned by the previous call), else the policy's own; rows with ``episode_start`` True
    start afresh, and a new batch size starts every row afresh. :meth:`reset` forgets the policy's own.
    """

    def __init__(self, config: PolicyConfig, params, meta: dict[str, Any] | None = None):
        self.config = config
        self.params = np.asarray(params, dtype=np.float64).reshape(-1).copy()
        if self.params.size != config.n_params or not np.all(np.isfinite(self.params)):
            raise ValueError(f"params must be {config.n_params} finite numbers, got {self.params.size}")
        self.meta = dict(meta or {})
        self._history: History | None = None

    # gym spaces, for agents.loading.check_spaces
    @property
    def observation_space(self):
        from gymnasium import spaces

        from drill_env.observation import obs_bounds

        lo, hi = obs_bounds(DrillString().n_elements, self.config.obs_mode == "full")
        return spaces.Box(lo, hi, dtype=np.float32)

    @property
    def action_space(self):
        from gymnasium import spaces

        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def reset(self) -> None:
        self._history = None

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        x2, single = surface_batch(obs, np.float32)
        hist = state if isinstance(state, History) else self._history
        if hist is None or hist.n != x2.shape[0]:
            hist = new_history(self.config, x2.shape[0])
        if episode_start is not None:
            start = np.asarray(episode_start, dtype=bool).reshape(-1)
            if start.size == 1 and x2.shape[0] > 1:
                start = np.repeat(start, x2.shape[0])
            hist.fresh |= start
        self._history = hist
        a = act(self.config, self.params, x2, hist)
        return (a[0] if single else a), hist

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, **self.meta, "policy": self.config.to_dict(),
                "param_names": self.config.param_names(), "params": [float(v) for v in self.params]}

    def save(self, path: str | Path) -> Path:
        """Write the policy file (atomically: a temporary file, then rename)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> DirectPolicy:
        """Read a policy file; ValueError if it is not one."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: not a readable JSON policy file ({exc})") from None
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ValueError(f"{path}: not a direct policy file (format {FORMAT!r} expected)")
        meta = {k: v for k, v in d.items() if k not in ("format", "policy", "params", "param_names")}
        try:
            config = PolicyConfig.from_dict(d.get("policy"))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path}: {exc}") from None
        return cls(config, _checked_params(path, config, d.get("params")), meta)

    def __repr__(self) -> str:
        c = self.config
        return f"DirectPolicy({c.policy_class}, {c.n_params} params, features {list(c.base_features)})"


def _checked_params(path: Path, config: PolicyConfig, params) -> np.ndarray:
    """The ``params`` of a policy file as a vector; ValueError naming the file and the first bad entry (by its
    name in ``param_names``) unless they are ``config.n_params`` finite numbers."""
    n = config.n_params
    if not isinstance(params, list):
        raise ValueError(f"{path}: params must be a list of {n} numbers, got {type(params).__name__}")
    if len(params) != n:
        raise ValueError(f"{path}: params must be {n} numbers for this policy config, got {len(params)}")
    names = config.param_names()
    for i, v in enumerate(params):
        name = names[i] if i < len(names) else str(i)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{path}: params[{i}] ({name}) = {v!r} is not a number")
        if not np.isfinite(v):
            raise ValueError(f"{path}: params[{i}] ({name}) = {v!r}; allowed: a finite number (no NaN / inf)")
    return np.asarray(params, dtype=np.float64)


# --------------------------------------------------------------------------------------------------
# evaluate.py: a policy file or a cmaes run folder as an agent

#: Names of the policy file in a run folder (the best policy found) and in a shipped folder.
RUN_POLICY_FILE = "best_policy.json"
SHIPPED_POLICY_FILE = "policy.json"


def policy_file(path: str | Path) -> Path | None:
    """The direct-policy file of ``path`` (a policy .json, a cmaes run folder or a shipped folder), or None."""
    path = Path(path)
    if path.is_file():
        if path.suffix != ".json":
            return None
        try:
            with open(path) as fh:
                head = fh.read(200)
        except OSError:
            return None
        return path if FORMAT in head else None
    if path.is_dir():
        for name in (RUN_POLICY_FILE, SHIPPED_POLICY_FILE):
            if (path / name).is_file():
                return path / name
    return None


def load_policy_file(path: str | Path) -> DirectPolicy:
    """The direct policy of ``path`` (:func:`policy_file`); CLIError if there is none or it is unusable."""
    from drill_env.cli import CLIError

    f = policy_file(path)
    if f is None:
        raise CLIError(f"{path}: no direct policy file ({RUN_POLICY_FILE} or {SHIPPED_POLICY_FILE})")
    try:
        return DirectPolicy.load(f)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
