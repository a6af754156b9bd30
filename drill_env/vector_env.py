"""Native vector env of ``DrillString-v0`` / ``DrillStringRig-v0``: N systems advanced by ONE compiled call.

``gymnasium.make_vec(id, num_envs=N)`` builds :class:`DrillStringVectorEnv`. It follows the Gymnasium 1.x
``VectorEnv`` API and gives, step for step and bit for bit, what ``SyncVectorEnv`` of N
``gymnasium.make(id)`` gives with the same seeds and the same ``autoreset_mode`` (sub-env i seeded
``seed + i``), including autoresets and infos -- without a Python loop over sub-envs.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _envstep as envstep
from .batch import SystemBatch
from .env import FAILURE_REASON, INFO_NAMES
from .env_config import RESET_INFO_NAMES, EnvConfig, draw_system
from .startup import STARTUP_INFO_NAMES

#: Batches at least this large are stepped by numba's threads (prange over chunks); measured on 2 cores:
#: serial wins at 64 envs (424k vs 204k env-steps/s), threads win at 128 (557k vs 445k).
PARALLEL_MIN_ENVS = 128
_STUCK = INFO_NAMES.index("stuck")
#: The ``SyncVectorEnv`` keywords this env takes (as kwargs, or in ``vector_kwargs``).
VECTOR_KWARGS = ("autoreset_mode", "copy", "observation_mode")


def _autoreset_mode(value) -> AutoresetMode:
    try:
        return value if isinstance(value, AutoresetMode) else AutoresetMode(value)
    except ValueError:
        allowed = ", ".join(f"AutoresetMode.{m.name}" for m in AutoresetMode)
        raise ValueError(f"autoreset_mode = {value!r} is not allowed; allowed: {allowed}") from None


class DrillStringVectorEnv(VectorEnv):
    """N independent ``DrillString-v0`` systems stepped together (see :class:`drill_env.env.DrillStringEnv`).

    Arguments:

    * ``num_envs``; every single-env keyword argument, shared by all sub-envs (``randomize`` varies the
      scenarios);
    * ``max_episode_steps`` (optional): truncate at ``min(max_episode_steps, t_end / control_dt)`` ticks,
      as a ``TimeLimit``-wrapped single env does (the registered ids have none: the horizon governs);
    * ``parallel`` (None: numba's threads from :data:`PARALLEL_MIN_ENVS` envs);
    * ``render_mode``: None or "rgb_array" (``render()`` returns a tuple of frames, one per sub-env);
    * ``SyncVectorEnv``'s keywords, directly or in a ``vector_kwargs`` dict (``gymnasium.make_vec`` itself
      refuses ``vector_kwargs`` for a vector entry point, so through ``make_vec`` give them as kwargs):
      ``autoreset_mode`` -- ``AutoresetMode.NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``, with
      SyncVectorEnv's semantics; ``copy`` -- True (default): fresh observation arrays every call, False:
      the env's own buffer; ``observation_mode`` -- "same" only (all sub-envs share one space; "different"
      is refused).

    Refused with ``ValueError``: any other keyword, ``render_mode="human"``, ``wrappers`` (a native vector
    env has no per-sub-env wrappers; use ``vectorization_mode="sync"``), bad values.

    ``reset(seed=s)`` seeds sub-env i with ``s + i`` (or ``seed`` may be a list). ``options`` apply to that
    reset only, like the single env's (``options["reset_mask"]``, a bool array, resets only those sub-envs).
    ``step`` returns arrays; ``infos`` has every single-env info key as an array of length N with its
    ``_key`` mask, the reset-info keys for the sub-envs that reset in that call, and ``reason`` /
    ``_reason`` when a sub-env terminated. NEXT_STEP: a sub-env whose episode ended on the previous step is
    reset instead of stepped (its action is ignored, reward 0). SAME_STEP: it is reset in the step that
    ends it; the ending observation and info are in ``infos["final_obs"]`` and ``infos["final_info"]``.
    DISABLED: stepping a sub-env whose episode ended raises ``ValueError`` until it is reset (by mask).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        parallel: bool | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        copy: bool = True,
        observation_mode: str = "same",
        vector_kwargs: Mapping[str, Any] | None = None,
        **env_kwargs: Any,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} is out of range; allowed: integer >= 1")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r} is not allowed; allowed: None, 'rgb_array'")
        if "wrappers" in env_kwargs:
            raise ValueError("wrappers are not supported by the native vector env; use "
                             "gymnasium.make_vec(..., vectorization_mode='sync', wrappers=...)")
        vk = dict(vector_kwargs or {})
        unknown = [k for k in vk if k not in VECTOR_KWARGS]
        if unknown:
            raise ValueError(f"vector_kwargs has unknown key {unknown[0]!r}; allowed: {', '.join(VECTOR_KWARGS)}")
        mode = _autoreset_mode(vk.get("autoreset_mode", autoreset_mode))
        copy = vk.get("copy", copy)
        if not isinstance(copy, (bool, np.bool_)):
            raise ValueError(f"copy must be True or False, got {copy!r}")
        observation_mode = vk.get("observation_mode", observation_mode)
        if observation_mode != "same":
            raise ValueError(f"observation_mode = {observation_mode!r} is not allowed; allowed: 'same' (every "
                             f"sub-env has the same observation space)")
        cfg = EnvConfig(**env_kwargs)
        n = int(num_envs)
        n_trunc = cfg.n_ticks
        if max_episode_steps is not None:
            m = max_episode_steps
            if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1:
                raise ValueError(f"max_episode_steps = {m!r} is out of range; allowed: integer >= 1")
            n_trunc = min(int(max_episode_steps), n_trunc)
        self.num_envs = n
        self.config = cfg
        self.max_episode_steps = n_trunc
        self.render_mode = render_mode
        self.autoreset_mode = mode
        self.copy = bool(copy)
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.parallel = bool(n >= PARALLEL_MIN_ENVS if parallel is None else parallel)
        self._batch = SystemBatch(cfg, n, n_trunc, parallel=self.parallel)
        lo, hi = self._batch.obs_low, self._batch.obs_high
        self.single_observation_space = spaces.Box(lo, hi, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._ended = np.zeros(n, dtype=np.bool_)  # episode over: autoreset (NEXT_STEP) or refuse (DISABLED)
        self._all = np.arange(n, dtype=np.int64)
        self._renderers: list | None = None
        self._hist: np.ndarray | None = None
        nominal = EnvConfig(**{**cfg.as_kwargs(), "randomize": None, "sensor_noise": 0.0})
        for i in range(n):  # nominal episodes until the first reset (no random draws)
            self._batch.load(i, draw_system(nominal, np.random.default_rng(0)))
        self._batch.observe_started(self._all)

    # ---------------------------------------------------------------------------------------------

    @property
    def sub_np_random(self) -> tuple[np.random.Generator | None, ...]:
        """The random generator of each sub-env (None until its first reset)."""
        return tuple(self._rngs)

    @property
    def scenarios(self):
        """The current scenario of each sub-env."""
        return tuple(self._batch.scenario(i) for i in range(self.num_envs))

    @property
    def omega_ref(self) -> np.ndarray:
        return self._batch.episode[:, envstep.EP_OMEGA_REF].copy()

    @property
    def wob_ref(self) -> np.ndarray:
        return self._batch.episode[:, envstep.EP_WOB_REF].copy()

    @property
    def batch(self) -> SystemBatch:
        """The packed arrays of the N systems, for a compiled loop that ticks them itself
        (:data:`drill_env._envstep.tick_range`); call :meth:`stepped_externally` after such a loop."""
        return self._batch

    def stepped_externally(self) -> None:
        """After a compiled loop has ticked :attr:`batch`: the sub-envs whose episode ended (terminated or
        truncated flags) are marked ended, as :meth:`step` would leave them (NEXT_STEP resets them next step,
        DISABLED refuses to step them)."""
        b = self._batch
        self._ended[:] = (b.terminated | b.truncated) if self.autoreset_mode != AutoresetMode.SAME_STEP else False

    def _load(self, rows, cfg: EnvConfig | None = None) -> dict[str, np.ndarray]:
        """Start a new episode in each of ``rows``; their reset-info columns (zero elsewhere)."""
        cfg = cfg or self.config
        names = RESET_INFO_NAMES + (STARTUP_INFO_NAMES if self.config.startup == "off_bottom" else ())
        extra = np.zeros((len(names), self.num_envs))
        for i in rows:
            i = int(i)
            if self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(None)
            episode = draw_system(cfg, self._rngs[i])
            self._batch.load(i, episode)
            extra[:len(RESET_INFO_NAMES), i] = list(episode.info(self.config).values())
            if self._batch.startups[i] is not None:
                extra[len(RESET_INFO_NAMES):, i] = list(self._batch.startups[i].info.values())
        self._batch.observe_started(np.asarray(rows, dtype=np.int64))
        self._ended[rows] = False
        if self._hist is not None or self.render_mode is not None:
            self._start_history(rows)
        return dict(zip(names, extra, strict=True))

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        n = self.num_envs
        if seed is None:
            seeds: list = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed list has length {len(seeds)}; it must match num_envs = {n}")
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict, got {options!r}")
        opts = dict(options) if options else {}
        mask = opts.pop("reset_mask", None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) with a True")
        rows = self._all if mask is None else np.flatnonzero(mask).astype(np.int64)
        cfg = self.config.with_options(opts)  # validate before touching anything
        for i, s in enumerate(seeds):
            if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0):
                raise ValueError(f"seed[{i}] = {s!r} must be a non-negative integer or None")
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        for i in rows:
            if seeds[i] is not None:
                self._rngs[i], _ = seeding.np_random(int(seeds[i]))
        reset_mask = np.ones(n, dtype=np.bool_) if mask is None else mask.copy()
        extra = self._load(rows, cfg)
        infos = self._infos(reset_mask, None, extra, reset_mask)
        return self._out(self._batch.obs), infos

    def _out(self, a: np.ndarray) -> np.ndarray:
        return a.copy() if self.copy else a

    def step(self, actions):
        b = self._batch
        n = self.num_envs
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (n, 2):
            raise ValueError(f"actions must have shape ({n}, 2), got shape {a.shape}")
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._ended.any():
            i = int(np.flatnonzero(self._ended)[0])
            raise ValueError(f"sub-env {i}'s episode has ended and autoreset_mode is DISABLED: reset it with "
                             f"reset(options={{'reset_mask': mask}}) before stepping it")
        np.copyto(b.action, a)
        resetting = mode == AutoresetMode.NEXT_STEP and self._ended.any()
        if resetting:
            np.logical_not(self._ended, out=b.active)
        bad = b.tick()
        if bad >= 0:
            b.active[:] = True
            raise ValueError(f"actions[{bad}] must be finite, got {actions[bad]!r}")
        b.active[:] = True
        if self._hist is not None:
            self._record()
        term = b.terminated.copy()
        trunc = b.truncated.copy()
        done = term | trunc
        if resetting:  # NEXT_STEP: the sub-envs that ended last step start a new episode instead
            rows = np.flatnonzero(self._ended).astype(np.int64)
            term[rows] = False
            trunc[rows] = False
            b.terminated[rows] = False
            b.truncated[rows] = False
            reset_mask = self._ended.copy()
            extra = self._load(rows)
            infos = self._infos(np.ones(n, dtype=np.bool_), term, extra, reset_mask)
            np.logical_or(term, trunc, out=self._ended)
            return self._out(b.obs), b.reward.copy(), term, trunc, infos
        if mode == AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(n, None, dtype=object)
            rows = np.flatnonzero(done).astype(np.int64)
            for i in rows:
                final_obs[i] = b.obs[i].copy()
            final_info = self._infos(done.copy(), term, None, None)
            reward = b.reward.copy()
            extra = self._load(rows)
            infos = self._infos(np.ones(n, dtype=np.bool_), term & ~done, extra, done.copy())
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"], infos["_final_info"] = final_info, done.copy()
            return self._out(b.obs), reward, term, trunc, infos
        infos = self._infos(np.ones(n, dtype=np.bool_), term, None, None)
        self._ended[:] = done if mode != AutoresetMode.SAME_STEP else False
        return self._out(b.obs), b.reward.copy(), term, trunc, infos

    def _infos(self, mask: np.ndarray, reason: np.ndarray | None, extra: dict | None,
               extra_mask: np.ndarray | None) -> dict[str, Any]:
        """Infos as SyncVectorEnv builds them: ``mask`` rows carry the step / reset info (the others zero),
        ``extra`` (reset-info columns) for the ``extra_mask`` rows, ``reason`` for the True rows."""
        b = self._batch
        cols = b.info.T.copy()
        if not mask.all():
            cols[:, ~mask] = 0.0
        infos: dict[str, Any] = {}
        for j, name in enumerate(INFO_NAMES):
            infos[name] = cols[j] if j != _STUCK else cols[j] != 0.0
            infos["_" + name] = mask
        if extra is not None:
            for name, col in extra.items():
                infos[name], infos["_" + name] = col, extra_mask
        if reason is not None and reason.any():
            r = np.full(self.num_envs, None, dtype=object)
            r[reason] = FAILURE_REASON
            infos["reason"], infos["_reason"] = r, reason.copy()
        return infos

    # ---------------------------------------------------------------------------------------------
    # rendering: one frame per sub-env

    def _start_history(self, rows) -> None:
        if self._hist is None:
            self._hist = np.full((3, self.num_envs, self.config.n_ticks + 1), np.nan)
        self._hist[:, rows, :] = np.nan
        self._record(rows)

    def _record(self, rows=None) -> None:
        b = self._batch
        rows = self._all if rows is None else np.asarray(rows, dtype=np.int64)
        k = b.ticks[rows].astype(np.int64)
        ok = k < self._hist.shape[2]
        rows, k = rows[ok], k[ok]
        self._hist[0, rows, k] = b.info[rows, 0]
        self._hist[1, rows, k] = b.info[rows, envstep.INFO_BIT_RPM]
        self._hist[2, rows, k] = b.info[rows, envstep.INFO_TABLE_RPM]

    def render(self):
        if self.render_mode is None:
            return None
        from .params import DrillString
        from .render import EnvRenderer

        b = self._batch
        nd = b.sp.n_dof
        if self._renderers is None:
            self._renderers = [EnvRenderer(t_end=self.config.t_end) for _ in range(self.num_envs)]
        depth = np.arange(nd) * DrillString().element_length
        frames = []
        for i, r in enumerate(self._renderers):
            k = min(int(b.ticks[i]) + 1, self._hist.shape[2])
            u = b.state[i, :nd]
            frames.append(r.draw(depth, u[0] - u, self._hist[0, i, :k], self._hist[1, i, :k],
                                 self._hist[2, i, :k], b.scenario(i).rpm, f"env {i}  t = {b.t[i]:6.2f} s"))
        return tuple(frames)

    def close_extras(self, **kwargs):
        if self._renderers is not None:
            for r in self._renderers:
                r.close()
            self._renderers = None

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderers"] = None
        return d
