"""An SB3 ``VecEnv`` on a Gymnasium vector env: SB3 trains on the native ``DrillStringVectorEnv`` (N systems
advanced by one compiled call) instead of a ``DummyVecEnv`` looping over N wrapped single envs.

:class:`GymnasiumVecEnv` takes any Gymnasium 1.x ``VectorEnv`` stepped in ``AutoresetMode.SAME_STEP`` --
the mode with SB3's own semantics: a sub-env whose episode ends is reset in that same step, the returned
observation is the new episode's first, and the last one is in ``infos[i]["terminal_observation"]``;
``infos[i]["TimeLimit.truncated"]`` tells a truncation from a termination (so SAC and PPO bootstrap at the
horizon). It also plays the part of SB3's ``Monitor``: each finished episode puts
``infos[i]["episode"] = {"r", "l", "t"}`` (undiscounted return of the raw rewards, length, wall time),
which SB3 logs as ``rollout/ep_rew_mean``, and, with ``monitor_dir``, appends a row to
``<monitor_dir>/<i>.monitor.csv`` -- one file per sub-env, in the format of SB3's ``Monitor`` (readable by
``stable_baselines3.common.monitor.load_results``). ``VecNormalize`` wraps it like any VecEnv.

Seeds: ``seed(s)`` then ``reset()`` seed sub-env i with ``s + i``, as ``make_vec_env`` does for a
DummyVecEnv, so that both give the same episodes step for step (``tests/test_train_hardening.py``).

Per-step infos carry only the keys above plus the env info keys named in ``info_keys`` (building N
dictionaries of every info key each step would cost more than the step itself); ``reset_infos`` has
every key. ``get_attr`` returns an attribute of the vector env itself, once per requested index.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn


def _same_step() -> Any:
    from gymnasium.vector import AutoresetMode

    return AutoresetMode.SAME_STEP


class GymnasiumVecEnv(VecEnv):
    """SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` in ``AutoresetMode.SAME_STEP`` (see the module docstring).

    :param vector_env: the Gymnasium vector env (e.g. ``gymnasium.make_vec(id, n, autoreset_mode=SAME_STEP)``)
    :param monitor_dir: folder of the per-sub-env ``<i>.monitor.csv`` files (None: no files)
    :param env_id: written in the monitor files' header
    :param append: continue existing monitor files (e.g. on resume) instead of starting them anew
    :param info_keys: env info keys copied into each step's per-env info dicts
    """

    def __init__(
        self,
        vector_env,
        monitor_dir: str | Path | None = None,
        env_id: str = "",
        append: bool = False,
        info_keys: Sequence[str] = (),
    ):
        mode = vector_env.metadata.get("autoreset_mode")
        if mode != _same_step():
            raise ValueError(f"GymnasiumVecEnv needs a vector env in AutoresetMode.SAME_STEP, got {mode!r}")
        self.venv = vector_env
        self.info_keys = tuple(info_keys)
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)
        n = self.num_envs
        self._actions: np.ndarray | None = None
        self._ep_return = np.zeros(n, dtype=np.float64)
        self._ep_length = np.zeros(n, dtype=np.int64)
        self.t_start = time.time()
        self._writers: list[Any] = []
        if monitor_dir is not None:
            self._open_monitors(Path(monitor_dir), env_id, append)

    # --------------------------------------------------------------------------------------------
    # monitor files (SB3's Monitor format)

    def _open_monitors(self, folder: Path, env_id: str, append: bool) -> None:
        from stable_baselines3.common.monitor import ResultsWriter

        folder.mkdir(parents=True, exist_ok=True)
        for i in range(self.num_envs):
            path = folder / f"{i}.monitor.csv"
            keep = append and path.is_file() and path.stat().st_size > 0
            if keep:  # the episode times keep counting from the run's start
                try:
                    self.t_start = float(json.loads(path.read_text().splitlines()[0][1:])["t_start"])
                except (ValueError, KeyError, IndexError):
                    pass
            self._writers.append(
                ResultsWriter(str(path), header={"t_start": self.t_start, "env_id": env_id}, override_existing=not keep)
            )

    # --------------------------------------------------------------------------------------------
    # VecEnv API

    def reset(self):
        seeds = self._seeds
        seed = None if all(s is None for s in seeds) else list(seeds)
        opts = self._options
        if any(opts) and any(o != opts[0] for o in opts):
            raise ValueError("GymnasiumVecEnv: reset options must be the same for every sub-env")
        obs, infos = self.venv.reset(seed=seed, options=dict(opts[0]) if opts[0] else None)
        self.reset_infos = self._split(infos, None)
        self._reset_seeds()
        self._reset_options()
        self._ep_return[:] = 0.0
        self._ep_length[:] = 0
        return np.asarray(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, infos = self.venv.step(self._actions)
        reward = np.asarray(reward, dtype=np.float64)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        dones = terminated | truncated
        self._ep_return += reward
        self._ep_length += 1
        out = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        for key in self.info_keys:
            if key in infos:
                col = infos[key]
                for i in range(self.num_envs):
                    out[i][key] = col[i]
        if dones.any():
            final_obs = infos.get("final_obs")
            final_info = infos.get("final_info") or {}
            now = time.time()
            for i in np.flatnonzero(dones):
                d = out[i]
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                if final_obs is not None:
                    d["terminal_observation"] = np.asarray(final_obs[i])
                for key in self.info_keys:  # the ending step's own values
                    if key in final_info:
                        d[key] = final_info[key][i]
                if "reason" in final_info and final_info.get("_reason", np.zeros(1, bool))[i]:
                    d["reason"] = final_info["reason"][i]
                ep = {"r": round(float(self._ep_return[i]), 6), "l": int(self._ep_length[i]),
                      "t": round(now - self.t_start, 6)}
                d["episode"] = ep
                if self._writers:
                    self._writers[i].write_row(ep)
                self._ep_return[i] = 0.0
                self._ep_length[i] = 0
            self._fill_reset_infos(infos, dones)
        return np.asarray(obs), reward.astype(np.float32), dones, out

    def _split(self, infos: dict[str, Any], rows) -> list[dict[str, Any]]:
        """Gymnasium's dict of arrays (with ``_key`` masks) as one dict per sub-env (``rows`` only, if given)."""
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        idx = range(self.num_envs) if rows is None else rows
        for key, col in infos.items():
            if key.startswith("_") or key in ("final_obs", "final_info"):
                continue
            mask = infos.get("_" + key)
            for i in idx:
                if mask is None or mask[i]:
                    out[i][key] = col[i]
        return out

    def _fill_reset_infos(self, infos: dict[str, Any], rows) -> None:
        split = self._split(infos, np.flatnonzero(rows))
        for i in np.flatnonzero(rows):
            self.reset_infos[i] = split[i]

    def close(self) -> None:
        for w in self._writers:
            w.close()
        self._writers = []
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        """True for SB3's ``Monitor`` (this adapter reports episodes as it does), else False."""
        from stable_baselines3.common.monitor import Monitor

        return [wrapper_class is Monitor for _ in self._get_indices(indices)]


def native_vec_env(
    env_id: str,
    n_envs: int,
    env_kwargs: dict[str, Any],
    seed: int | None = None,
    monitor_dir: str | Path | None = None,
    append: bool = False,
) -> GymnasiumVecEnv:
    """``gymnasium.make_vec(env_id, n_envs)`` on its vector entry point, in SAME_STEP mode, as an SB3 VecEnv
    seeded like ``make_vec_env(..., seed=seed)``. ``ValueError``/``TypeError`` from the env pass through."""
    import gymnasium as gym

    venv = gym.make_vec(
        env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", autoreset_mode=_same_step(), **env_kwargs
    )
    out = GymnasiumVecEnv(venv, monitor_dir=monitor_dir, env_id=env_id, append=append)
    if seed is not None:
        out.seed(seed)
    return out


def has_native_vector_env(env_id: str) -> bool:
    """True when ``env_id`` is registered with a vector entry point that accepts ``autoreset_mode``."""
    import inspect

    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        return False
    ep = spec.vector_entry_point
    if ep is None:
        return False
    try:
        creator = load_env_creator(ep) if isinstance(ep, str) else ep
        params = inspect.signature(creator).parameters
    except (ImportError, AttributeError, TypeError, ValueError):
        return False
    return "autoreset_mode" in params or "vector_kwargs" in params
