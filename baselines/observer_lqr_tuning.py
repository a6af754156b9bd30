"""``observer-lqr-tuned``: the knobs of :mod:`baselines.observer_lqr` tuned for the scenario at hand.

Like ``dynwob-tuned`` (:mod:`baselines.tuning`), the design is tuned for the env's *nominal* scenario
(its ``wob_kn``, ``rpm``, ``initial_rpm``, ``t_end`` kwargs) and then applied to every episode it draws. The
knobs are searched on a small grid -- the torque weight r, the integral weight q_i, the observer's noise
ratio and the WOB gain K_w (:data:`DEFAULT_GRID`, 5 x 3 x 4 x 4 = 240 designs) -- then refined around the
best (r and q_i by half a grid step each way, K_w by +-0.5 kN s/rad). Unlike the PI it cannot run inside the
compiled kernel (the observer is a Python policy), so every candidate runs one episode *through the env*
with the env's own settings: the native vector env steps all candidates together, one batched ``predict``
per tick, the policy holding one knob set per row. The rig's actuators, sensor noise and delay are therefore
seen by the search (``dynwob-tuned``'s kernel search sees the actuators, not the sensors); randomization is
off (the nominal scenario), and every candidate sees the same noise, that of reset seed :data:`TUNING_SEED`,
which no evaluation uses. The score is J of eq. (5) in the env's rectangle rule (the mean of the reward's
deviation term); the least J wins.

**Cached** like the tuned PI: JSON under :func:`baselines.tuning.cache_dir`, keyed by the env settings, the
grid, the compiled kernel's fingerprint and the sources of this module and :mod:`baselines.observer_lqr`
(an edit of the design invalidates it).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .observer_lqr import KNOB_LIMITS, ObserverLQRPolicy
from .tuning import cache_dir, cache_key, load_cached, save_cached

CACHE_VERSION = 1
#: The search grid (knob -> values).
DEFAULT_GRID: dict[str, tuple[float, ...]] = {
    "torque_weight": (0.01, 0.03, 0.1, 0.3, 1.0),
    "integral_weight": (0.001, 0.01, 0.1),
    "observer_ratio": (0.03, 0.1, 0.3, 1.0),
    "kw": (0.0, 1.0, 2.0, 4.0),
}
#: Reset seed of every tuning episode (its sensor noise on the rig): not one of the evaluation's seeds 0, 1, ...
TUNING_SEED = 1_000_003
#: Settings of the env that are not part of the tuned scenario.
_NOT_TUNED = ("randomize",)


@dataclass
class TunedKnobs:
    """The result of :func:`tune_observer_lqr`."""

    knobs: dict[str, float]
    J: float  #: the chosen knobs' J (fraction), through the env
    grid_J: float  #: the grid's best J (before the refinement)
    n_points: int
    wall_s: float
    key: str
    from_cache: bool = False
    settings: dict[str, Any] = field(default_factory=dict)


@lru_cache(maxsize=1)
def _source_fingerprint() -> str:
    """sha256 of the design's sources, read once per process (the code that runs is the code that was read)."""
    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in ("observer_lqr.py", "observer_lqr_tuning.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


def check_grid(grid: dict[str, Any]) -> dict[str, tuple[float, ...]]:
    """The grid with every knob present and every value inside :data:`KNOB_LIMITS` (``ValueError`` else)."""
    if set(grid) != set(KNOB_LIMITS):
        raise ValueError(f"grid must give values for exactly {', '.join(KNOB_LIMITS)}; got {', '.join(grid)}")
    out = {}
    for k, vals in grid.items():
        vals = tuple(float(KNOB_LIMITS[k].check(k, v)) for v in np.atleast_1d(vals))
        if not vals:
            raise ValueError(f"grid {k} must hold at least one value")
        out[k] = vals
    return out


def episode_j(env_kwargs: dict[str, Any], knobs: dict[str, np.ndarray], seed: int = TUNING_SEED) -> np.ndarray:
    """J (fraction, the env's rectangle rule) of one episode per row of ``knobs`` (arrays of one length),
    all rows stepped together through ``DrillString-v0``'s native vector env with ``env_kwargs``, every row
    reset with the same ``seed`` (the same sensor noise: common random numbers)."""
    import gymnasium as gym

    import drill_env  # noqa: F401  (registers the ids)
    from drill_env.rollout import run_episodes_vec

    n = len(next(iter(knobs.values())))
    venv = gym.make_vec("DrillString-v0", num_envs=n, **env_kwargs)
    try:
        pol = ObserverLQRPolicy.for_env(venv, **knobs)
        trajs = run_episodes_vec(venv, pol, [int(seed)] * n, step_keys=("reward_deviation",))
        ticks = venv.unwrapped.config.n_ticks
    finally:
        venv.close()
    # the deviations summed tick by tick, in order (np.cumsum is sequential)
    total = np.array([np.cumsum(-tr["reward_deviation"])[-1] for tr in trajs])
    return total / ticks


def _rows(points: list[dict[str, float]]) -> dict[str, np.ndarray]:
    return {k: np.array([p[k] for p in points]) for k in KNOB_LIMITS}


def _refinement(best: dict[str, float], grid: dict[str, tuple[float, ...]]) -> list[dict[str, float]]:
    """Half a (geometric) grid step either side of the best r and q_i, and K_w +- 0.5, around ``best``."""
    def around(k, geometric):
        vals = sorted(grid[k])
        v = best[k]
        if len(vals) < 2:
            return [v]
        i = vals.index(v) if v in vals else 0
        j = min(i + 1, len(vals) - 1) if i == 0 else i - 1
        step = abs(np.log(vals[j] / vals[i])) / 2.0 if geometric else abs(vals[j] - vals[i]) / 2.0
        cand = [v * np.exp(-step), v, v * np.exp(step)] if geometric else [v - step, v, v + step]
        return [c for c in cand if c in KNOB_LIMITS[k]]

    pts = []
    for r, q, w in itertools.product(around("torque_weight", True), around("integral_weight", True),
                                     around("kw", False)):
        p = {**best, "torque_weight": float(r), "integral_weight": float(q), "kw": float(w)}
        if p != best:
            pts.append(p)
    return pts


def tune_observer_lqr(env_kwargs: dict[str, Any], *, grid: dict[str, Any] | None = None, refine: bool = True,
                      cache: bool = True, cache_path: Path | str | None = None, log=None) -> TunedKnobs:
    """The knobs of least J for the env built from ``env_kwargs`` (nominal: ``randomize`` is dropped)."""
    from drill_env._jit import source_fingerprint

    kwargs = {k: v for k, v in env_kwargs.items() if k not in _NOT_TUNED}
    kwargs.update(randomize=None, render_mode=None)
    kwargs.pop("render_mode")
    g = check_grid(grid or DEFAULT_GRID)
    settings = {"version": CACHE_VERSION, "env": kwargs, "grid": {k: list(v) for k, v in g.items()},
                "refine": bool(refine), "kernel": source_fingerprint(), "design": _source_fingerprint()}
    settings = json.loads(json.dumps(settings))  # the form it has when read back
    key = cache_key(settings)
    folder = Path(cache_path) if cache_path is not None else cache_dir()
    path = folder / f"observer-lqr-{key}.json"
    if cache and path.is_file() and (hit := load_cached(path, settings, TunedKnobs)) is not None:
        return hit
    t0 = time.perf_counter()
    pts = [dict(zip(g, v, strict=True)) for v in itertools.product(*g.values())]
    J = episode_j(kwargs, _rows(pts))
    i = int(np.argmin(J))
    grid_j = float(J[i])
    if refine:
        near = _refinement(pts[i], g)
        if near:
            Jn = episode_j(kwargs, _rows(near))
            pts, J = pts + near, np.concatenate([J, Jn])
            i = int(np.argmin(J))
    res = TunedKnobs(knobs=pts[i], J=float(J[i]), grid_J=grid_j, n_points=len(pts),
                     wall_s=time.perf_counter() - t0, key=key, settings=settings)
    if log is not None:
        log(f"[tune] observer-lqr WOB {kwargs.get('wob_kn', 120.0):g} kN, {kwargs.get('rpm', 100.0):g} rpm: "
            + ", ".join(f"{k} {v:g}" for k, v in res.knobs.items())
            + f", J {100 * res.J:.2f} % ({res.n_points} designs, {res.wall_s:.1f} s)")
    if cache:
        save_cached(path, res)
    return res


def tuned_observer_lqr(env, *, grid: dict[str, Any] | None = None, cache: bool = True, log=None,
                       **policy_kwargs: Any) -> ObserverLQRPolicy:
    """``observer-lqr-tuned``: :class:`ObserverLQRPolicy` with the knobs tuned for ``env``'s nominal scenario."""
    r = tune_observer_lqr(env.unwrapped.config.as_kwargs(), grid=grid, cache=cache, log=log)
    pol = ObserverLQRPolicy.for_env(env, **{**r.knobs, **policy_kwargs})
    pol.tuning = r
    return pol


_source_fingerprint()  # read at import: an edit after it cannot label the old code's results

__all__ = ["tune_observer_lqr", "tuned_observer_lqr", "episode_j", "TunedKnobs", "DEFAULT_GRID", "check_grid",
           "TUNING_SEED"]
