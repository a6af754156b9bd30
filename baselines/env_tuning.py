"""``pi-tuned`` / ``dynwob-tuned`` where the env has sensor noise or delay (``DrillStringRig-v0``): the gains
re-tuned *through the env*, which sees what the kernel search of :mod:`baselines.tuning` does not.

The kernel search (:func:`baselines.tuning.tune`) sees the env's law and its actuators (lags, slew limits); the
sensor noise and delay live in the env shell. On an env with either, a second stage scores gains by running
the sampled PI / dynamic-WOB policy (:class:`~baselines.policies.PIPolicy`, :class:`~baselines.policies.
DynamicWOBPolicy`, with their delay compensation) through the env's native vector env with every setting of
the env -- actuators, noise, delay, tick -- on its *nominal* scenario (``randomize`` off), as the tuned
observer + LQR is (:mod:`baselines.observer_lqr_tuning`). Each candidate is scored by the mean J over the
noise streams of the reset seeds :data:`NOISE_SEEDS` (common random numbers: every candidate sees the same
three streams; without noise one seed, the episode being deterministic). J is eq. (5) in the env's rectangle
rule (the mean of the reward's deviation term), the observer tuner's score.

Candidates (:func:`candidates`): the kernel search's optimum and the paper's gains for the scenario; a coarse
grid over the kernel search's range (K_p 0:1000:11, K_i 0:500:11, and K_w 0:4:5 for dynamic WOB), so that an
optimum far from the kernel's is found; a lattice around the kernel's optimum (K_p +-25/50/100 N m s, K_i
+-12.5/25/50 N m, K_w +-1 kN s/rad). Then a refinement around the best of those (K_p +-12.5/25, K_i
+-6.25/12.5, K_w +-0.5). The least mean J wins.

**Cached** as the kernel search is: JSON under :func:`baselines.tuning.cache_dir`, keyed by the env settings,
the seeds, the kernel result's key, the compiled kernel's fingerprint and the sources of this module and of
:mod:`baselines.policies`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .policies import DynamicWOBPolicy, PIPolicy
from .tuning import TunedGains, cache_dir, cache_key, load_cached, published_candidates, save_cached

CACHE_VERSION = 1
#: Reset seeds of the noise streams every candidate is scored on (the training range of drill_env.protocol: never
#: a test or selection seed; the first is observer-lqr-tuned's one tuning seed, TUNING_SEED).
NOISE_SEEDS = (1_000_003, 1_000_004, 1_000_005)
#: The coarse grid over the kernel search's range: (start, stop, n) of K_p, K_i, K_w.
COARSE = {"kp": (0.0, 1000.0, 11), "ki": (0.0, 500.0, 11), "kw": (0.0, 4.0, 5)}
#: Offsets of the lattice around the kernel's optimum, and of the refinement around the best.
LATTICE = {"kp": (-100.0, -50.0, -25.0, 0.0, 25.0, 50.0, 100.0), "ki": (-50.0, -25.0, -12.5, 0.0, 12.5, 25.0, 50.0),
           "kw": (-1.0, 0.0, 1.0)}
REFINE = {"kp": (-25.0, -12.5, 0.0, 12.5, 25.0), "ki": (-12.5, -6.25, 0.0, 6.25, 12.5), "kw": (-0.5, 0.0, 0.5)}
#: Rows per vector env (bounds memory; the rows of one call share nothing but the env settings).
CHUNK = 1024


def needs_env_stage(cfg) -> bool:
    """True when an env (its EnvConfig) has what the kernel search cannot see: sensor noise or delay."""
    return cfg.sensor_noise > 0.0 or cfg.sensor_delay_ticks > 0


@dataclass
class EnvTunedGains:
    """The result of :func:`tune_through_env`."""

    kp: float
    ki: float
    kw: float  #: kN s/rad (0 for PI)
    J: float  #: mean J (fraction) over the seeds, through the env
    kernel: dict[str, Any]  #: the kernel search's result (:class:`baselines.tuning.TunedGains` as a dict)
    kernel_env_J: float  #: the kernel optimum's mean J through the env (what the env stage gained over it)
    seeds: list[int]
    dynamic: bool
    n_points: int
    wall_s: float
    key: str
    from_cache: bool = False
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def source(self) -> str:
        return f"through the env, mean of {len(self.seeds)} noise seed{'s' if len(self.seeds) > 1 else ''}"

    def gains(self) -> dict[str, float]:
        g = {"kp": self.kp, "ki": self.ki}
        if self.dynamic:
            g["kw"] = self.kw
        return g


@lru_cache(maxsize=1)
def _source_fingerprint() -> str:
    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in ("policies.py", "env_tuning.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


def env_j(env_kwargs: dict[str, Any], pts: np.ndarray, dynamic: bool, seeds: tuple[int, ...] = NOISE_SEEDS,
          **policy_kwargs: Any) -> np.ndarray:
    """Mean J (fraction, rectangle rule) over ``seeds`` of each row (K_p, K_i, K_w) of ``pts``, run through
    ``DrillString-v0``'s native vector env with ``env_kwargs`` (rows x seeds side by side, :data:`CHUNK` at a
    time). A row whose episode fails numerically scores inf."""
    import gymnasium as gym

    import drill_env  # noqa: F401  (registers the ids)
    from drill_env.rollout import deviation_sums_vec

    pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
    rows = np.repeat(pts, len(seeds), axis=0)
    seed_rows = np.tile(np.asarray(seeds, dtype=np.int64), len(pts))
    J = np.empty(len(rows))
    for lo in range(0, len(rows), CHUNK):
        r, s = rows[lo:lo + CHUNK], seed_rows[lo:lo + CHUNK]
        n = len(r)
        venv = gym.make_vec("DrillString-v0", num_envs=n, vectorization_mode="vector_entry_point", **env_kwargs)
        try:
            gains = {"kp": r[:, 0].copy(), "ki": r[:, 1].copy()}
            if dynamic:
                gains["kw"] = r[:, 2].copy()
            pol = (DynamicWOBPolicy if dynamic else PIPolicy).for_env(venv, **gains, **policy_kwargs)
            total, failed, n_ticks = deviation_sums_vec(venv, pol, [int(x) for x in s])
        finally:
            venv.close()
        J[lo:lo + n] = np.where(failed, np.inf, total / n_ticks)
    return J.reshape(len(pts), len(seeds)).mean(axis=1)


def _lattice(centre: np.ndarray, offsets: dict[str, tuple[float, ...]], dynamic: bool) -> np.ndarray:
    kw = [centre[2] + d for d in offsets["kw"]] if dynamic else [0.0]
    pts = [(centre[0] + a, centre[1] + b, c) for a, b, c in itertools.product(offsets["kp"], offsets["ki"], kw)]
    return np.array([p for p in pts if p[0] >= 0.0 and p[1] >= 0.0 and p[2] >= 0.0])


def candidates(kernel: TunedGains, dynamic: bool) -> np.ndarray:
    """The first stage's points (module docstring), unique rows, the kernel optimum first."""
    centre = np.array([kernel.kp, kernel.ki, kernel.kw if dynamic else 0.0])
    ax = [np.linspace(*COARSE["kp"]), np.linspace(*COARSE["ki"]), np.linspace(*COARSE["kw"]) if dynamic
          else np.zeros(1)]
    coarse = np.stack([g.reshape(-1) for g in np.meshgrid(*ax, indexing="ij")], axis=1)
    paper = published_candidates(kernel.wob_kn, kernel.rpm, dynamic)
    allp = np.concatenate([centre[None], paper, coarse, _lattice(centre, LATTICE, dynamic)])
    _, first = np.unique(np.round(allp, 9), axis=0, return_index=True)
    return allp[np.sort(first)]


def tune_through_env(env_kwargs: dict[str, Any], kernel: TunedGains, *, dynamic: bool,
                     seeds: tuple[int, ...] = NOISE_SEEDS, cache: bool = True, cache_path: Path | str | None = None,
                     log=None, **policy_kwargs: Any) -> EnvTunedGains:
    """The gains of least mean J through the env of ``env_kwargs`` (nominal: ``randomize`` dropped), starting
    from the kernel search's ``kernel`` result (module docstring)."""
    from drill_env._jit import source_fingerprint

    kwargs = {k: v for k, v in env_kwargs.items() if k not in ("randomize", "render_mode")}
    kwargs["randomize"] = None
    seeds = tuple(int(s) for s in seeds) if kwargs.get("sensor_noise", 0.0) > 0.0 else tuple(int(s) for s in seeds[:1])
    settings = {"version": CACHE_VERSION, "env": kwargs, "dynamic": bool(dynamic), "seeds": list(seeds),
                "kernel_key": kernel.key, "coarse": COARSE, "lattice": LATTICE, "refine": REFINE,
                "policy_kwargs": policy_kwargs, "kernel": source_fingerprint(), "design": _source_fingerprint()}
    settings = json.loads(json.dumps(settings, default=float))  # the form it has when read back
    key = cache_key(settings)
    path = (Path(cache_path) if cache_path is not None else cache_dir()) / \
        f"{'dynwob' if dynamic else 'pi'}-env-{key}.json"
    if cache and path.is_file() and (hit := load_cached(path, settings, EnvTunedGains)) is not None:
        return hit
    t0 = time.perf_counter()
    pts = candidates(kernel, dynamic)
    J = env_j(kwargs, pts, dynamic, seeds, **policy_kwargs)
    i = int(np.argmin(J))
    near = _lattice(pts[i], REFINE, dynamic)
    near = near[~np.any(np.all(np.isclose(near[:, None, :], pts[None, :, :]), axis=2), axis=1)]
    if len(near):
        pts, J = np.concatenate([pts, near]), np.concatenate([J, env_j(kwargs, near, dynamic, seeds,
                                                                        **policy_kwargs)])
        i = int(np.argmin(J))
    res = EnvTunedGains(kp=float(pts[i, 0]), ki=float(pts[i, 1]), kw=float(pts[i, 2]), J=float(J[i]),
                        kernel={k: v for k, v in asdict(kernel).items() if k != "from_cache"},
                        kernel_env_J=float(J[0]), seeds=list(seeds), dynamic=bool(dynamic), n_points=len(pts),
                        wall_s=time.perf_counter() - t0, key=key, settings=settings)
    if log is not None:
        log(f"[tune] {'dynwob' if dynamic else 'pi'} through the env, WOB {kwargs.get('wob_kn', 120.0):g} kN, "
            f"{kwargs.get('rpm', 100.0):g} rpm: kp {res.kp:g}, ki {res.ki:g}{f', kw {res.kw:g}' if dynamic else ''}, "
            f"mean J {100 * res.J:.2f} % over seeds {list(seeds)} (kernel optimum kp {kernel.kp:g}, ki "
            f"{kernel.ki:g}: {100 * res.kernel_env_J:.2f} %; {len(pts)} points, {res.wall_s:.0f} s)")
    if cache:
        save_cached(path, res)
    return res


def _tuned(env, dynamic: bool, grid, cache: bool, log, policy_kwargs: dict[str, Any]):
    """The kernel search for ``env``'s nominal scenario and law (:func:`baselines.tuning.tune`); on an env with
    sensor noise or delay (the rig) then the search through the env, which sees them."""
    from .tuning import _nominal, env_law, tune

    r = tune(**_nominal(env), dynamic=dynamic, law=env_law(env), grid=grid, cache=cache, log=log)
    cfg = env.unwrapped.config
    if needs_env_stage(cfg):
        r = tune_through_env(cfg.as_kwargs(), r, dynamic=dynamic, cache=cache, log=log, **policy_kwargs)
    return r


def tuned_pi(env, *, grid=None, cache: bool = True, log=None, **policy_kwargs: Any) -> PIPolicy:
    """``pi-tuned``: the PI with the gains tuned for ``env``'s nominal scenario and law -- the kernel search,
    then, on an env with sensor noise or delay, the search through the env."""
    r = _tuned(env, False, grid, cache, log, policy_kwargs)
    pol = PIPolicy.for_env(env, kp=r.kp, ki=r.ki, **policy_kwargs)
    pol.tuning = r
    return pol


def tuned_dynwob(env, *, grid=None, cache: bool = True, log=None, **policy_kwargs: Any) -> DynamicWOBPolicy:
    """``dynwob-tuned``: the dynamic-WOB policy with K_p, K_i, K_w tuned likewise."""
    r = _tuned(env, True, grid, cache, log, policy_kwargs)
    pol = DynamicWOBPolicy.for_env(env, kp=r.kp, ki=r.ki, kw=r.kw, **policy_kwargs)
    pol.tuning = r
    return pol


_source_fingerprint()  # read at import: an edit after it cannot label the old code's results

__all__ = ["tune_through_env", "env_j", "candidates", "needs_env_stage", "EnvTunedGains", "NOISE_SEEDS", "tuned_pi",
           "tuned_dynwob"]
