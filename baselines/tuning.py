"""PI and dynamic-WOB gains tuned for the scenario at hand: ``pi-tuned`` and ``dynwob-tuned``.

A rig engineer tunes the speed loop for the WOB and rpm being drilled. :func:`tune` does it by a batched
grid search on the fast kernel: every (K_p, K_i) -- and, for dynamic WOB, every K_w -- of a regular grid
runs the scenario from the paper's start (free rotation at the initial rpm, untwisted), and the gains of the
least J of eq. (5) win. It searches:

* on the **same bit-rock law** the evaluation uses (``law``, default eq. (6) of the instantaneous WOB, the
  env's one law for every policy), passed explicitly to the kernel;
* with the env's **actuation**: table torque clipped to [0, T_max] as the env's action map does, the WOB
  of eq. (4) capped at (1 + ``wob_offset_frac``) WOB_ref (the kernel has no lower WOB clip; the env's
  action also clips at (1 - ``wob_offset_frac``) WOB_ref), and the env's nominal top-drive and hook-load
  lags and slew limits (``DrillStringRig-v0``'s; none for ``DrillString-v0``). Sensor noise and delay live
  in the env shell, not the kernel: this search does not see them -- on an env with either (the rig), the
  registry's ``pi-tuned`` / ``dynwob-tuned`` then re-tune through the env, noise and delay included, from this
  search's optimum (:mod:`baselines.env_tuning`: mean J over three fixed noise seeds);
* the continuous PI of eq. (3)/(4) (the kernel's, the env's policy reproduces it within 0.3 points at the
  10 ms tick through the delay compensation of :class:`~baselines.policies.PIPolicy`).

The default grids are the sweep's: K_p 0:1000:41, K_i 0:500:41 (steps 25 N m s and 12.5 N m), and for
dynamic WOB K_w 0:4:5 kN s/rad (0 = constant WOB; the paper's 1.0-2.0 inside; larger K_w soon meets the
env's +-20 % WOB range). Two more kinds of candidate join the grid:
the paper's published gains where it gives any for the scenario (a rig engineer starts from them), and a
finer lattice within one grid cell of the grid's optimum. Both matter where J is rugged in the gains: at
160 kN (eq. 6) the grid's best PI, 525/62.5, has J 38.3 %, its neighbours on the grid 70-90 %, and the
paper's 512/63 (inside that cell) 35.9 %. The chosen gains are always within one grid cell of the grid's
optimum or are the paper's; ``TunedGains.source`` says which.

**Exact, and fast: branch and bound on J.** J is a time mean of a non-negative deviation, so the part of the
trapezoidal sum accumulated up to time t, divided by the whole horizon's sample count, is a lower bound of
the final J. The grid runs in segments of ``segment_s`` seconds. After segments 1, 2, 4, 8 and 16 the most
promising points (least partial J; 0.5 % of the grid) run to the end, and the best of them is an upper
bound U on the optimum; after every segment every point whose lower bound exceeds U is dropped. No point that
could beat the optimum is ever dropped, so the result is the grid's optimum, the same as a full sweep's
(``tests/test_tuning.py`` checks it against :func:`drill_env.simulate.simulate_metrics`), at a fraction of
the cost: most of the grid is in stick-slip and is dropped within 10-30 s of simulated time.

**Cached.** The result is stored as JSON under :func:`cache_dir` (``$DRILL_ENV_CACHE``, else
``$XDG_CACHE_HOME/drill_env`` or ``~/.cache/drill_env``), keyed by the scenario (WOB_ref, rpm, initial
rpm, horizon), the grid, the law, the actuation limits, the kernel step and the fingerprint of the compiled
kernel sources (:func:`drill_env._jit.source_fingerprint`): a second evaluation reads it instead of
sweeping again, and any edit of the physics invalidates it.

**Under randomization** the gains are tuned for the env's *nominal* WOB_ref and omega_ref (its
``wob_kn``, ``rpm``, ``initial_rpm`` and ``t_end`` kwargs), as a rig engineer tunes them, and applied to
every drawn episode.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from drill_env import kernel
from drill_env.params import LIMITS, Actuators, BitRockLaw, Controller, DrillString, Limit, Scenario, as_dict
from drill_env.simulate import DEFAULT_DT, initial_state, make_problem, start_states
from drill_env.startup import check_startup

from .policies import DynamicWOBPolicy, PIPolicy

#: The paper's string length, m (Table 1): a tuning on it keeps the cache key it had before lengths were passed.
STRING_LENGTH_M = DrillString.length

CACHE_VERSION = 1
EQ6 = BitRockLaw(source="eq6")
DEFAULT_KP = (0.0, 1000.0, 41)
DEFAULT_KI = (0.0, 500.0, 41)
DEFAULT_KW = (0.0, 4.0, 5)
#: Systems per kernel call inside one segment (bounds the recorded samples' memory).
CHUNK = 1024


@dataclass(frozen=True)
class Axis:
    """``n`` evenly spaced values from ``start`` to ``stop`` inclusive, inside ``LIMITS[limit]``."""

    start: float
    stop: float
    n: int
    limit: str = "kp"

    def __post_init__(self) -> None:
        lim = LIMITS[self.limit]
        lim.check(f"{self.limit} grid start", self.start)
        lim.check(f"{self.limit} grid stop", self.stop)
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 1:
            raise ValueError(f"{self.limit} grid n = {self.n!r} is out of range; allowed: integer >= 1")
        if self.n > 1 and not self.start < self.stop:
            raise ValueError(f"{self.limit} grid start = {self.start:g} must be below stop = {self.stop:g}")

    @property
    def values(self) -> np.ndarray:
        return np.linspace(self.start, self.stop, self.n)

    @property
    def step(self) -> float:
        return (self.stop - self.start) / (self.n - 1) if self.n > 1 else 0.0


@dataclass(frozen=True)
class Grid:
    """The tuning grid: K_p (N m s) x K_i (N m) [x K_w (kN s/rad) for dynamic WOB]."""

    kp: Axis = Axis(*DEFAULT_KP, "kp")
    ki: Axis = Axis(*DEFAULT_KI, "ki")
    kw: Axis | None = None

    @classmethod
    def default(cls, dynamic: bool = False) -> Grid:
        return cls(kw=Axis(*DEFAULT_KW, "kw_kns") if dynamic else None)

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.kp.n, self.ki.n) + ((self.kw.n,) if self.kw is not None else ())

    def points(self) -> np.ndarray:
        """(n, 3) gains (kp, ki, kw), K_p outer, K_i, then K_w inner."""
        kw = self.kw.values if self.kw is not None else np.zeros(1)
        g = np.meshgrid(self.kp.values, self.ki.values, kw, indexing="ij")
        return np.stack([a.reshape(-1) for a in g], axis=1)

    def as_dict(self) -> dict:
        return {"kp": asdict(self.kp), "ki": asdict(self.ki), "kw": asdict(self.kw) if self.kw else None}


@dataclass
class TunedGains:
    """The result of :func:`tune`: the chosen gains and where they came from."""

    kp: float
    ki: float
    kw: float  #: kN s/rad (0 for PI)
    J: float  #: the chosen gains' J (a fraction), from the kernel
    source: str  #: "grid", "refined" (the neighbourhood search) or "paper" (the published gains)
    grid_kp: float  #: the grid's optimum (what a sweep of the same grid finds) ...
    grid_ki: float
    grid_kw: float
    grid_J: float
    grid_index: tuple[int, ...]  #: ... and its indices in the grid
    wob_kn: float
    rpm: float
    dynamic: bool
    n_points: int  #: points searched (grid, candidates and refinement)
    n_finished: int  #: points run to the end (the others were bounded out)
    simulated_fraction: float  #: simulated time / (points x horizon)
    wall_s: float
    key: str
    from_cache: bool = False
    settings: dict[str, Any] = field(default_factory=dict)

    def gains(self) -> dict[str, float]:
        g = {"kp": self.kp, "ki": self.ki}
        if self.dynamic:
            g["kw"] = self.kw
        return g


def cache_dir() -> Path:
    """Where tuned gains are cached: ``$DRILL_ENV_CACHE``, else ``$XDG_CACHE_HOME/drill_env`` or
    ``~/.cache/drill_env``; the ``tuning`` folder inside it."""
    root = os.environ.get("DRILL_ENV_CACHE")
    if root:
        return Path(root) / "tuning"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return Path(xdg or Path.home() / ".cache") / "drill_env" / "tuning"


def _settings(scenario: Scenario, grid: Grid, law: BitRockLaw, torque_max_knm: float, wob_offset_frac: float,
              dynamic: bool, dt: float, segment_s: float, actuators: Actuators) -> dict[str, Any]:
    from drill_env._jit import source_fingerprint

    return {
        "version": CACHE_VERSION,
        "scenario": as_dict(scenario),
        "grid": grid.as_dict(),
        "law": as_dict(law),
        "actuators": as_dict(actuators),
        "torque_max_knm": torque_max_knm,
        "wob_offset_frac": wob_offset_frac,
        "dynamic": dynamic,
        "dt": dt,
        "kernel": source_fingerprint(),
        "segment_s": segment_s,
    }


def cache_key(settings: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:24]


def actuation(scenario: Scenario, wob_offset_frac: float, dynamic: bool, actuators: Actuators | None) -> Actuators:
    """The actuators of a tuning run: the env's (lags, slew limits), the WOB capped at (1 + frac) WOB_ref."""
    act = actuators or Actuators()
    if dynamic:
        act = replace(act, wob_max_kn=min(act.wob_max_kn, (1.0 + wob_offset_frac) * scenario.wob_kn))
    return act


def _problem(scenario: Scenario, pts: np.ndarray, law: BitRockLaw, torque_max_knm: float, wob_offset_frac: float,
             dynamic: bool, actuators: Actuators | None = None, string_length_m: float = STRING_LENGTH_M):
    ctrls = [Controller(kp=float(a), ki=float(b), kw_kns=float(c), torque_min=0.0, torque_max=torque_max_knm * 1e3)
             for a, b, c in pts]
    act = actuation(scenario, wob_offset_frac, dynamic, actuators)
    string = None if string_length_m == STRING_LENGTH_M else DrillString(length=float(string_length_m))
    return make_problem(scenario, ctrls, string=string, law=law, actuators=act)


def _deviation_sums(sp, state, phase, t, status, ctrl, law, dt, n_steps, w_ref) -> np.ndarray:
    """Advance in place by n_steps; sum over the n_steps new samples of |w_b - w_ref| / w_ref per system."""
    out = np.zeros(state.shape[0])
    for lo in range(0, state.shape[0], CHUNK):
        hi = min(lo + CHUNK, state.shape[0])
        rec = np.empty((hi - lo, n_steps, kernel.N_OUT))
        s, p, tt, st = state[lo:hi], phase[lo:hi], t[lo:hi], status[lo:hi]
        kernel.advance(sp, s, p, tt, st, np.ascontiguousarray(ctrl[lo:hi]), np.ascontiguousarray(law[lo:hi]), dt,
                       n_steps, rec, 1)
        state[lo:hi], phase[lo:hi], t[lo:hi], status[lo:hi] = s, p, tt, st
        with np.errstate(invalid="ignore"):
            out[lo:hi] = np.sum(np.abs(rec[:, :, kernel.O_OMEGA_BIT] - w_ref) / w_ref, axis=1)
    out[status != 0] = np.inf
    return out


def _deviation_now(sp, state, phase, t, ctrl, law, w_ref) -> np.ndarray:
    """|w_b - w_ref| / w_ref of every system at its current state."""
    return np.abs(kernel.outputs(sp, state, phase, t, ctrl, law)[:, kernel.O_OMEGA_BIT] - w_ref) / w_ref


def branch_and_bound(scenario: Scenario, pts: np.ndarray, law: BitRockLaw = EQ6, *, torque_max_knm: float = 40.0,
                     wob_offset_frac: float = 0.2, dynamic: bool = False, dt: float = DEFAULT_DT,
                     segment_s: float = 5.0, n_probe: int | None = None, bound: float = math.inf,
                     actuators: Actuators | None = None, startup: str = "on_bottom",
                     string_length_m: float = STRING_LENGTH_M
                     ) -> tuple[np.ndarray, dict[str, float]]:
    """J of eq. (5) of every point that could be the optimum (inf for the points bounded out), exact.

    ``bound``: a J known to be reachable (an upper bound on the optimum from an earlier search), or inf.
    ``startup``: ``"on_bottom"`` (the paper's start) or ``"off_bottom"`` (t = 0 at the end of the off-bottom
    procedure, :mod:`drill_env.startup`, as the env with ``startup="off_bottom"`` starts).

    Returns (J per point, stats). The J of a finished point equals :func:`drill_env.simulate.simulate_metrics`'s
    (the same samples, t = 0 included, trapezoidal rule over the horizon).
    """
    prob = _problem(scenario, pts, law, torque_max_knm, wob_offset_frac, dynamic, actuators, string_length_m)
    sp = kernel.StringPack(prob.model)
    n = prob.size
    t_end = scenario.t_end
    n_total = round(t_end / dt)
    if not math.isclose(n_total * dt, t_end, rel_tol=1e-9):
        raise ValueError(f"t_end = {t_end!r} s must be a whole multiple of the kernel step dt = {dt} s")
    seg = max(1, min(n_total, round(segment_s / dt)))
    w_ref = scenario.omega_ref
    if startup == "on_bottom":
        state, phase, t = initial_state(sp.n_dof, np.full(n, scenario.initial_rpm), wob_ref=scenario.wob_ref)
    else:
        state, phase, t = start_states(prob, 0, n, startup, dt)
    status = np.zeros(n, dtype=np.int8)
    ctrl, lawr = prob.ctrl, prob.law_rows
    x0 = _deviation_now(sp, state, phase, t, ctrl, lawr, w_ref)
    sums = x0.copy()  # sum over the samples so far (t = 0 included)
    done = np.zeros(n, dtype=int)  # steps simulated
    J = np.full(n, np.inf)
    alive = np.arange(n)
    best = float(bound)
    simulated = 0
    n_probe = n_probe or max(4, n // 200)
    probe_at = {1, 2, 4, 8, 16}  # segment counts after which the most promising points run to the end
    n_seg = 0
    while alive.size:
        k = min(seg, n_total - done[alive[0]])
        idx = alive
        s_state, s_phase, s_t, s_status = state[idx], phase[idx], t[idx], status[idx]
        sums[idx] += _deviation_sums(sp, s_state, s_phase, s_t, s_status, ctrl[idx], lawr[idx], dt, k, w_ref)
        state[idx], phase[idx], t[idx], status[idx] = s_state, s_phase, s_t, s_status
        done[idx] += k
        simulated += k * idx.size
        n_seg += 1
        if done[idx[0]] >= n_total:  # finished: J by the trapezoidal rule, as metrics.time_mean
            last = _deviation_now(sp, state[idx], phase[idx], t[idx], ctrl[idx], lawr[idx], w_ref)
            J[idx] = (sums[idx] - 0.5 * (x0[idx] + last)) / n_total
            J[idx[status[idx] != 0]] = np.inf
            break
        if n_seg in probe_at and idx.size > 2 * n_probe:  # the most promising points to the end: a bound U
            order = idx[np.argsort(sums[idx], kind="stable")][:n_probe]
            p_state, p_phase, p_t, p_status = state[order], phase[order], t[order], status[order]
            rem = n_total - done[order[0]]
            tail = _deviation_sums(sp, p_state, p_phase, p_t, p_status, ctrl[order], lawr[order], dt, rem, w_ref)
            last = _deviation_now(sp, p_state, p_phase, p_t, ctrl[order], lawr[order], w_ref)
            J[order] = (sums[order] + tail - 0.5 * (x0[order] + last)) / n_total
            J[order[p_status != 0]] = np.inf
            simulated += rem * order.size
            best = min(best, float(np.min(J[order])))
            idx = np.setdiff1d(idx, order)
        lower = (sums[idx] - 0.5 * x0[idx]) / n_total
        alive = idx[(lower <= best) & (status[idx] == 0)]
    stats = {"n_finished": int(np.isfinite(J).sum()), "simulated_fraction": simulated / (n * n_total)}
    return J, stats


def published_candidates(wob_kn: float, rpm: float, dynamic: bool) -> np.ndarray:
    """The paper's gains for this scenario as (m, 3) candidates (none off its 100-rpm cases)."""
    from .policies import paper_gains

    if rpm != 100.0:
        return np.zeros((0, 3))
    try:
        g = paper_gains(wob_kn, "dynwob" if dynamic else "pi")
    except ValueError:
        return np.zeros((0, 3))
    return np.array([[g["kp"], g["ki"], g["kw"] if dynamic else 0.0]])


def neighbourhood(grid: Grid, index: tuple[int, ...], n: int = 9) -> np.ndarray:
    """Points within one grid cell of ``index`` on a finer lattice (n per axis for K_p, K_i; 3 for K_w),
    inside the grid's range, without the grid point itself."""
    axes = [(grid.kp, n), (grid.ki, n)] + ([(grid.kw, 3)] if grid.kw is not None else [])
    vals = []
    for (ax, m), i in zip(axes, index, strict=True):
        c = ax.values[i]
        v = np.linspace(c - ax.step, c + ax.step, m) if ax.n > 1 else np.array([c])
        vals.append(np.unique(np.clip(v, ax.start, ax.stop)))
    if grid.kw is None:
        vals.append(np.zeros(1))
    g = np.meshgrid(*vals, indexing="ij")
    pts = np.stack([a.reshape(-1) for a in g], axis=1)
    centre = np.array([grid.kp.values[index[0]], grid.ki.values[index[1]],
                       grid.kw.values[index[2]] if grid.kw is not None else 0.0])
    return pts[~np.all(np.isclose(pts, centre), axis=1)]


def tune(wob_kn: float = 120.0, rpm: float = 100.0, *, dynamic: bool = False, law: BitRockLaw = EQ6,
         grid: Grid | None = None, initial_rpm: float = 70.0, t_end: float = 100.0, torque_max_knm: float = 40.0,
         wob_offset_frac: float = 0.2, actuators: Actuators | None = None, dt: float = DEFAULT_DT,
         segment_s: float = 5.0, refine: bool = True, published: bool = True, cache: bool = True,
         cache_path: Path | str | None = None, log=None, startup: str = "on_bottom",
         string_length_m: float = STRING_LENGTH_M) -> TunedGains:
    """The best PI (``dynamic=False``) or dynamic-WOB gains for the scenario (module docstring).

    Searched: the ``grid`` (its optimum is exactly a full sweep's); with ``published``, the paper's gains for
    this WOB at 100 rpm where it gives any (a rig engineer starts from them); with ``refine``, a finer
    lattice within one grid cell of the grid's optimum (9 x 9 in K_p, K_i, 3 in K_w). The least J wins.
    ``actuators``: the top-drive / hook-load dynamics of the env (default: ideal, as ``DrillString-v0``).
    ``cache``: read and write the on-disk cache (``cache_path`` overrides :func:`cache_dir`).
    ``startup``: the episode start the gains are tuned on (:func:`branch_and_bound`; off bottom the cache key
    names it, on bottom the key is unchanged).
    ``string_length_m``: the string's length (v0-ood's shorter / longer strings; the key names it off the
    paper's 3000 m). The friction factors of a context are the ``law``'s scales (``scale_a1`` ...), in the key.
    """
    scenario = Scenario(wob_kn=float(wob_kn), rpm=float(rpm), initial_rpm=float(initial_rpm), t_end=float(t_end))
    torque_max_knm, wob_offset_frac = float(torque_max_knm), float(wob_offset_frac)
    LIMITS["torque_max_knm"].check("torque_max_knm", torque_max_knm)
    LIMITS["wob_offset_frac"].check("wob_offset_frac", wob_offset_frac)
    if not isinstance(law, BitRockLaw):
        raise ValueError(f"law must be a drill_env.params.BitRockLaw, got {law!r}")
    grid = grid or Grid.default(dynamic)
    if dynamic != (grid.kw is not None):
        raise ValueError("a dynamic-WOB tuning needs a grid with a kw axis, a PI tuning one without")
    if actuators is not None and not isinstance(actuators, Actuators):
        raise ValueError(f"actuators must be a drill_env.params.Actuators, got {actuators!r}")
    act = actuation(scenario, wob_offset_frac, dynamic, actuators)
    settings = _settings(scenario, grid, law, torque_max_knm, wob_offset_frac, dynamic, dt, segment_s, act)
    settings.update(refine=bool(refine), published=bool(published))
    if check_startup(startup) != "on_bottom":
        settings["startup"] = startup
    string_length_m = float(string_length_m)
    if string_length_m != STRING_LENGTH_M:
        settings["string_length_m"] = string_length_m
    key = cache_key(settings)
    folder = Path(cache_path) if cache_path is not None else cache_dir()
    path = folder / f"{'dynwob' if dynamic else 'pi'}-{key}.json"
    if cache and path.is_file():
        cached = _read_cached(path, settings)
        if cached is not None:
            return cached
    t0 = time.perf_counter()
    kw = {"torque_max_knm": torque_max_knm, "wob_offset_frac": wob_offset_frac, "dynamic": dynamic, "dt": dt,
          "segment_s": segment_s, "actuators": act, "startup": startup, "string_length_m": string_length_m}
    pts = grid.points()
    n_grid = len(pts)
    extra = published_candidates(wob_kn, rpm, dynamic) if published else np.zeros((0, 3))
    allp = np.concatenate([pts, extra])
    J, st = branch_and_bound(scenario, allp, law, **kw)
    if not np.isfinite(J).any():
        raise RuntimeError(f"no grid point finished the scenario (WOB {wob_kn:g} kN, {rpm:g} rpm)")
    ig = int(np.argmin(J[:n_grid]))
    index = tuple(int(v) for v in np.unravel_index(ig, grid.shape))
    sources = ["grid"] * n_grid + ["paper"] * len(extra)
    finished = st["n_finished"]
    sim = st["simulated_fraction"] * len(allp)
    if refine:
        near = neighbourhood(grid, index)
        Jn, stn = branch_and_bound(scenario, near, law, bound=float(np.min(J)), **kw)
        allp = np.concatenate([allp, near])
        J = np.concatenate([J, Jn])
        sources += ["refined"] * len(near)
        finished += stn["n_finished"]
        sim += stn["simulated_fraction"] * len(near)
    i = int(np.argmin(J))  # first of equals: the grid's point before a candidate of the same J
    res = TunedGains(kp=float(allp[i, 0]), ki=float(allp[i, 1]), kw=float(allp[i, 2]), J=float(J[i]),
                     source=sources[i], grid_kp=float(pts[ig, 0]), grid_ki=float(pts[ig, 1]),
                     grid_kw=float(pts[ig, 2]), grid_J=float(J[ig]), grid_index=index, wob_kn=float(wob_kn),
                     rpm=float(rpm), dynamic=dynamic, n_points=len(allp), n_finished=finished,
                     simulated_fraction=sim / len(allp), wall_s=time.perf_counter() - t0, key=key,
                     settings=settings)
    if log is not None:
        log(f"[tune] {'dynwob' if dynamic else 'pi'} WOB {wob_kn:g} kN, {rpm:g} rpm: kp {res.kp:g}, ki {res.ki:g}"
            f"{f', kw {res.kw:g}' if dynamic else ''} ({res.source}), J {100 * res.J:.2f} % ({res.wall_s:.1f} s, "
            f"{100 * res.simulated_fraction:.0f} % of the points' horizon simulated)")
    if cache:
        save_cached(path, res)
    return res


_CACHE_FLOATS = {"kp": "kp", "ki": "ki", "kw": "kw_kns", "grid_kp": "kp", "grid_ki": "ki", "grid_kw": "kw_kns",
                 "J": None, "grid_J": None, "wob_kn": "wob_kn", "rpm": "rpm", "simulated_fraction": None,
                 "wall_s": None}
_CACHE_INTS = ("n_points", "n_finished")
_CACHE_SOURCES = ("grid", "refined", "paper")


def _cache_entry_error(d: Any) -> str | None:
    """Why a cache entry does not fit :class:`TunedGains` (None if it does): a JSON object with every field,
    the gains and the other numbers finite and in range (``LIMITS``; J, fractions and times >= 0), the counts
    non-negative integers, ``source`` one of the tuner's."""
    if not isinstance(d, dict):
        kind = {list: "an array", type(None): "null", str: "a string", bool: "a boolean"}.get(type(d), "a number")
        return f"not a JSON object but {kind}"
    names = {f.name for f in fields(TunedGains)} - {"from_cache"}
    missing, unknown = sorted(names - set(d)), sorted(set(d) - names)
    if missing or unknown:
        return f"missing keys {missing}" if missing else f"unknown keys {unknown}"
    for name, limit in _CACHE_FLOATS.items():
        v = d[name]
        try:
            (LIMITS[limit] if limit else Limit(0.0, None)).check(name, v)
        except ValueError as exc:
            return str(exc)
    for name in _CACHE_INTS:
        if isinstance(d[name], bool) or not isinstance(d[name], int) or d[name] < 0:
            return f"{name} must be a non-negative integer, got {d[name]!r}"
    gi = d["grid_index"]
    if not isinstance(gi, list) or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in gi):
        return f"grid_index must be a list of non-negative integers, got {gi!r}"
    if d["source"] not in _CACHE_SOURCES:
        return f"source must be one of {_CACHE_SOURCES}, got {d['source']!r}"
    if not isinstance(d["dynamic"], bool) or not isinstance(d["key"], str) or not isinstance(d["settings"], dict):
        return "dynamic must be a bool, key a string and settings an object"
    return None


def _read_cached(path: Path, settings: dict[str, Any]) -> TunedGains | None:
    """The cached result at ``path`` if it is a valid entry for ``settings``; else None (then it is recomputed
    and replaced), with a one-line warning on stderr naming the file when the entry is unreadable or invalid."""
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        why = f"unreadable ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
    else:
        why = _cache_entry_error(d)
        if why is None:
            if d["settings"] != settings:
                return None  # a hash collision or an older layout: recompute silently, as for a new key
            d["grid_index"] = tuple(d["grid_index"])
            d["from_cache"] = True
            return TunedGains(**d)
    print(f"warning: tuning cache entry {path} is invalid: {why}; recomputing it", file=sys.stderr)
    return None


def load_cached(path: Path, settings: dict[str, Any], result_type: type):
    """The cached ``result_type`` at ``path`` if its ``settings`` equal these, else None (then it is recomputed
    and replaced; an unreadable entry too): the reader :func:`save_cached` pairs with for the tuners that keep no
    field checks of their own (:mod:`baselines.env_tuning`, :mod:`baselines.observer_lqr_tuning`)."""
    try:
        d = json.loads(path.read_text())
        if d.get("settings") == settings:
            d["from_cache"] = True
            return result_type(**d)
    except (OSError, ValueError, TypeError):
        pass
    return None


def save_cached(path: Path, result: Any) -> None:
    """Write a tuning result (a dataclass with a ``from_cache`` flag, which is left out) as JSON to the cache,
    atomically; the one cache writer of the tuners (this module, :mod:`baselines.env_tuning`,
    :mod:`baselines.observer_lqr_tuning`). A read-only cache only costs the next evaluation a new search."""
    from drill_env.files import atomic_write_text

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps({k: v for k, v in asdict(result).items() if k != "from_cache"},
                                           indent=1))
    except OSError:
        pass


def _nominal(env) -> dict[str, float]:
    cfg = env.unwrapped.config
    return {"wob_kn": cfg.wob_kn, "rpm": cfg.rpm, "initial_rpm": cfg.initial_rpm, "t_end": cfg.t_end,
            "torque_max_knm": cfg.torque_max_knm, "wob_offset_frac": cfg.wob_offset_frac,
            "actuators": cfg.actuators, "startup": cfg.startup, "string_length_m": cfg.string_length_m}


def env_law(env) -> BitRockLaw:
    """The bit-rock law an env scores with: its ``friction_source`` and its nominal ``friction_factors``
    (a context of the benchmark's suites; 1, 1, 1 by default), without randomization draws."""
    cfg = env.unwrapped.config
    a1, a2, beta = cfg.friction_factors
    return BitRockLaw(source=cfg.friction_source, scale_a1=a1, scale_a2=a2, scale_beta=beta)


def tuned_pi(env, *, grid: Grid | None = None, cache: bool = True, log=None, **policy_kwargs: Any) -> PIPolicy:
    """``pi-tuned``: the PI policy with the gains tuned for ``env``'s nominal scenario and law."""
    r = tune(**_nominal(env), dynamic=False, law=env_law(env), grid=grid, cache=cache, log=log)
    pol = PIPolicy.for_env(env, kp=r.kp, ki=r.ki, **policy_kwargs)
    pol.tuning = r
    return pol


def tuned_dynwob(env, *, grid: Grid | None = None, cache: bool = True, log=None,
                 **policy_kwargs: Any) -> DynamicWOBPolicy:
    """``dynwob-tuned``: the dynamic-WOB policy with K_p, K_i, K_w tuned for ``env``'s nominal scenario."""
    r = tune(**_nominal(env), dynamic=True, law=env_law(env), grid=grid, cache=cache, log=log)
    pol = DynamicWOBPolicy.for_env(env, kp=r.kp, ki=r.ki, kw=r.kw, **policy_kwargs)
    pol.tuning = r
    return pol


__all__ = ["tune", "branch_and_bound", "tuned_pi", "tuned_dynwob", "Grid", "Axis", "TunedGains", "cache_dir",
           "cache_key", "env_law", "EQ6"]
