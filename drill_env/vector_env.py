"""Native vector env of ``DrillString-v0``: N systems advanced by ONE call of the compiled tick.

``gymnasium.make_vec("DrillString-v0", num_envs=N)`` builds :class:`DrillStringVectorEnv`. It follows the
Gymnasium 1.x ``VectorEnv`` API with the default autoreset mode ``NEXT_STEP`` and gives, step for step and
bit for bit, what ``SyncVectorEnv`` of N ``gymnasium.make("DrillString-v0")`` gives with the same seeds
(sub-env i seeded ``seed + i``), including autoresets and infos -- without a Python loop over sub-envs.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _envstep as E
from .env import FAILURE_REASON, INFO_NAMES, EnvConfig, SystemBatch, draw_system

#: Batches at least this large are stepped by numba's threads (prange over chunks); measured on 2 cores:
#: serial wins at 64 envs (424k vs 204k env-steps/s), threads win at 128 (557k vs 445k).
PARALLEL_MIN_ENVS = 128
_STUCK = INFO_NAMES.index("stuck")


class DrillStringVectorEnv(VectorEnv):
    """N independent ``DrillString-v0`` systems stepped together (see :class:`drill_env.env.DrillStringEnv`).

    Arguments: ``num_envs``; ``max_episode_steps`` (passed by ``make_vec`` from the registration; the
    episode truncates at ``min(max_episode_steps, t_end / control_dt)`` ticks, as the ``TimeLimit``-wrapped
    single env does); ``parallel`` (None: threads from :data:`PARALLEL_MIN_ENVS` envs); ``render_mode``
    (None or "rgb_array": ``render()`` returns a tuple of frames, one per sub-env); and every single-env
    keyword argument, shared by all sub-envs (use ``randomize`` to vary the scenarios).

    ``reset(seed=s)`` seeds sub-env i with ``s + i`` (or ``seed`` may be a list), ``options`` go to every
    sub-env and persist (``options["reset_mask"]``, a bool array, resets only those sub-envs, and only they
    take the options). ``step`` returns arrays;
    ``infos`` has every single-env info key as an array of length N with its ``_key`` mask (all True, one
    shared mask array per call), and ``reason`` / ``_reason`` when a sub-env terminated. Sub-envs whose
    episode ended on the previous step are reset instead of stepped (their action is ignored, reward 0).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        parallel: bool | None = None,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} is out of range; allowed: integer >= 1")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r} is not allowed; allowed: None, 'rgb_array'")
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
        self.parallel = bool(n >= PARALLEL_MIN_ENVS if parallel is None else parallel)
        self._batch = SystemBatch(cfg, n, n_trunc, parallel=self.parallel)
        lo, hi = self._batch.obs_low, self._batch.obs_high
        self.single_observation_space = spaces.Box(lo, hi, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._cfgs: list[EnvConfig] = [cfg] * n  # per sub-env: options given with a reset_mask stay local
        self._autoreset = np.zeros(n, dtype=np.bool_)
        self._all = np.arange(n, dtype=np.int64)
        self._renderers: list | None = None
        self._hist: np.ndarray | None = None
        nominal = EnvConfig(**{**cfg.as_kwargs(), "randomize": None})
        for i in range(n):  # nominal episodes until the first reset (no random draws)
            self._batch.load(i, *draw_system(nominal, np.random.default_rng(0)))
        self._batch.observe(self._all)

    # ---------------------------------------------------------------------------------------------

    @property
    def sub_np_random(self) -> tuple[np.random.Generator | None, ...]:
        """The random generator of each sub-env (None until its first reset)."""
        return tuple(self._rngs)

    @property
    def scenarios(self):
        """The current scenario of each sub-env."""
        return tuple(self._batch.scenarios)

    @property
    def omega_ref(self) -> np.ndarray:
        return self._batch.par[:, E.P_OMEGA_REF].copy()

    @property
    def wob_ref(self) -> np.ndarray:
        return self._batch.par[:, E.P_WOB_REF].copy()

    def _load(self, i: int) -> None:
        if self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(None)
        self._batch.load(i, *draw_system(self._cfgs[i], self._rngs[i]))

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
        opts = dict(options) if options else {}
        mask = opts.pop("reset_mask", None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) with a True")
        if opts and not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict, got {options!r}")
        rows = self._all if mask is None else np.flatnonzero(mask).astype(np.int64)
        # validate before touching anything
        new_cfgs = {int(i): self._cfgs[i].with_options(opts) for i in rows}
        for i, s in enumerate(seeds):
            if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0):
                raise ValueError(f"seed[{i}] = {s!r} must be a non-negative integer or None")
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        if mask is None:
            self.config = new_cfgs[0]
        for i in rows:
            self._cfgs[i] = new_cfgs[int(i)]
            if seeds[i] is not None:
                self._rngs[i], _ = seeding.np_random(int(seeds[i]))
            self._load(int(i))
        self._batch.observe(rows)
        self._autoreset[rows] = False
        if self._hist is not None or self.render_mode is not None:
            self._start_history(rows)
        infos = self._infos(None if mask is None else mask.copy(), with_reason=False)
        return self._batch.obs.copy(), infos

    def step(self, actions):
        b = self._batch
        n = self.num_envs
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (n, 2):
            raise ValueError(f"actions must have shape ({n}, 2), got shape {a.shape}")
        np.copyto(b.act, a)
        resetting = self._autoreset.any()
        if resetting:
            np.logical_not(self._autoreset, out=b.active)
        bad = b.tick()
        if bad >= 0:
            b.active[:] = True
            raise ValueError(f"actions[{bad}] must be finite, got {actions[bad]!r}")
        if resetting:
            rows = np.flatnonzero(self._autoreset).astype(np.int64)
            for i in rows:
                self._load(int(i))
            b.observe(rows)
            b.active[:] = True
            if self._hist is not None:
                self._start_history(rows)
        if self._hist is not None:
            self._record()
        term = b.term.copy()
        trunc = b.trunc.copy()
        np.logical_or(term, trunc, out=self._autoreset)
        return b.obs.copy(), b.rew.copy(), term, trunc, self._infos(None, with_reason=True)

    def _infos(self, mask: np.ndarray | None, with_reason: bool) -> dict[str, Any]:
        b = self._batch
        cols = b.info.T.copy()
        if mask is None:
            m = np.ones(self.num_envs, dtype=np.bool_)
        else:  # partial reset: like SyncVectorEnv, entries of the sub-envs not reset are zero
            m = mask
            cols[:, ~mask] = 0.0
        infos: dict[str, Any] = {}
        for j, name in enumerate(INFO_NAMES):
            infos[name] = cols[j] if j != _STUCK else cols[j] != 0.0
            infos["_" + name] = m
        if with_reason and b.term.any():
            reason = np.full(self.num_envs, None, dtype=object)
            reason[b.term] = FAILURE_REASON
            infos["reason"] = reason
            infos["_reason"] = b.term.copy()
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
        rows = self._all if rows is None else rows
        k = b.steps[rows].astype(np.int64)
        ok = k < self._hist.shape[2]
        rows, k = rows[ok], k[ok]
        self._hist[0, rows, k] = b.info[rows, 0]
        self._hist[1, rows, k] = b.info[rows, E.I_BIT_RPM]
        self._hist[2, rows, k] = b.info[rows, E.I_TABLE_RPM]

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
            k = min(int(b.steps[i]) + 1, self._hist.shape[2])
            u = b.state[i, :nd]
            frames.append(r.draw(depth, u[0] - u, self._hist[0, i, :k], self._hist[1, i, :k],
                                 self._hist[2, i, :k], b.scenarios[i].rpm, f"env {i}  t = {b.t[i]:6.2f} s"))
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
