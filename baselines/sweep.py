"""Gain sweeps and stability maps: the paper's Figures 7, 11 and 12 for any WOB, speed and grid.

For every WOB (and, when a dynamic-WOB gain K_w is given, for constant *and* dynamic WOB) the deviation
index J of eq. (5) and every other metric of :mod:`drill_env.metrics` is evaluated on a regular grid of
PI gains (K_p, K_i) with the one batched kernel (:func:`drill_env.simulate.simulate_metrics`), locally
or as Ray tasks (:mod:`baselines.sweep_ray`). Each (WOB, K_w) pair is a *panel*.

CLI::

    python -m baselines.sweep [--wob-kn 80 100 120 140] [--rpm 100] [--kp 0:1000:41] [--ki 0:500:41]
                              [--kw 0 | K | K1 K2 ... | paper] [--t-end 100] [--backend local|ray]
                              [--ray-address ADDR] [--out results/sweep]

Files written to ``--out``:

* ``sweep.csv`` -- one row per grid point: ``wob_kn, rpm, kw, kp, ki, J`` (a fraction), the other metrics
  under their :data:`drill_env.metrics.METRIC_NAMES` names, then ``status`` and ``reason``;
* ``summary.json`` -- per panel the optimal gains and J, the area fractions of J < 10 % and J < 20 %
  (the paper's stability regions, as the fraction of grid points), the grid and the wall time;
* ``fig7_constant_wob.png`` -- one contour map per WOB at constant WOB (Figure 7), levels J = 10..50 %;
* ``fig11_12_dynamic_wob.png`` -- constant versus dynamic WOB side by side (Figures 11 and 12), when a
  non-zero K_w is given.

Point status: 0 ok; 1 the kernel reported a non-finite state; 2 the kernel finished but J is not finite;
3 the simulation raised an exception. Failed points have NaN metrics and a ``reason``; the sweep goes on.
Ctrl-C stops the sweep and writes what has finished (``"interrupted": true`` in the summary).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drill_env.metrics import METRIC_NAMES
from drill_env.params import EQ6_WOB_RANGE_KN, BitRockLaw, Controller, DrillString, Scenario, as_dict

try:  #: K_w chosen by the paper for each target WOB (section 4.3), kN s/rad; ``--kw paper`` uses these.
    from drill_env.paper import PAPER_KW_KNS
except ImportError:  # pragma: no cover -- the same numbers, section 4.3
    PAPER_KW_KNS = {80.0: 1.0, 100.0: 1.2, 120.0: 1.4, 140.0: 1.7, 160.0: 2.0}

#: The paper's contour levels of J (Figures 7, 11, 12), as fractions.
CONTOUR_LEVELS = (0.10, 0.20, 0.30, 0.40, 0.50)

DEFAULT_WOB_KN = (80.0, 100.0, 120.0, 140.0)
#: Default grids: K_p step 25 N m s and K_i step 12.5 N m, which hold the paper's Table 3 gains.
DEFAULT_KP = "0:1000:41"
DEFAULT_KI = "0:500:41"
DEFAULT_OUT = "results/sweep"
#: Grid points per batch call (the unit of progress, of Ctrl-C latency and of a Ray task).
DEFAULT_CHUNK = 256
#: Recorded-sample interval used for the metrics, s (the simulate default; t_end must be a multiple).
SAMPLE_DT = 0.01
#: Largest grid this CLI accepts (points over all panels).
MAX_POINTS = 5_000_000

CSV_NAME = "sweep.csv"
SUMMARY_NAME = "summary.json"
FIG_CONSTANT = "fig7_constant_wob.png"
FIG_DYNAMIC = "fig11_12_dynamic_wob.png"

STATUS_OK, STATUS_NONFINITE, STATUS_BAD_J, STATUS_ERROR = 0, 1, 2, 3
#: The metrics in CSV order: J first, then every other metric of drill_env.metrics under its own name.
CSV_METRICS = ("J", *(m for m in METRIC_NAMES if m != "J"))
CSV_COLUMNS = ("wob_kn", "rpm", "kw", "kp", "ki", *CSV_METRICS, "status", "reason")


# --------------------------------------------------------------------------------------------------
# grid description


@dataclass(frozen=True)
class GainRange:
    """``n`` evenly spaced gains from ``start`` to ``stop`` inclusive (``np.linspace``)."""

    start: float
    stop: float
    n: int

    def validate(self, name: str, unit: str = "") -> None:
        u = f" {unit}" if unit else ""
        spec = f"{name} {self.start:g}:{self.stop:g}:{self.n}"
        for v in (self.start, self.stop):
            if not math.isfinite(v):
                raise ValueError(f"{spec}: START and STOP must be finite numbers")
            if v < 0:
                raise ValueError(f"{spec}: gains must be >= 0{u}, got {v:g}")
            if v > 1e6:
                raise ValueError(f"{spec}: gains must be <= 1e+06{u}, got {v:g}")
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 2:
            raise ValueError(f"{spec}: N must be an integer >= 2 (points per axis), got {self.n!r}")
        if not self.start < self.stop:
            raise ValueError(f"{spec}: START must be less than STOP, got {self.start:g} >= {self.stop:g}")

    @classmethod
    def parse(cls, text: str, name: str = "gain", unit: str = "") -> GainRange:
        """Parse ``START:STOP:N``; raise ``ValueError`` with one clear line on bad input."""
        parts = text.split(":")
        if len(parts) != 3:
            raise ValueError(f"{name} {text!r}: expected START:STOP:N, e.g. 0:1000:41")
        try:
            start, stop = float(parts[0]), float(parts[1])
        except ValueError:
            raise ValueError(f"{name} {text!r}: START and STOP must be numbers") from None
        try:
            n = int(parts[2])
        except ValueError:
            raise ValueError(f"{name} {text!r}: N must be an integer >= 2, got {parts[2]!r}") from None
        rng = cls(start, stop, n)
        rng.validate(name, unit)
        return rng

    def values(self) -> np.ndarray:
        return np.linspace(self.start, self.stop, self.n)

    def as_dict(self) -> dict:
        step = (self.stop - self.start) / (self.n - 1)
        return {"start": self.start, "stop": self.stop, "n": self.n, "step": step}

    def __str__(self) -> str:
        return f"{self.start:g}:{self.stop:g}:{self.n}"


@dataclass(frozen=True)
class Panel:
    """One contour map: a target WOB with constant (K_w = 0) or dynamic WOB."""

    wob_kn: float
    kw_kns: float

    @property
    def mode(self) -> str:
        return "constant" if self.kw_kns == 0 else "dynamic"

    @property
    def label(self) -> str:
        if self.kw_kns == 0:
            return f"WOB {self.wob_kn:g} kN, constant WOB"
        return f"WOB {self.wob_kn:g} kN, dynamic WOB (K_w = {self.kw_kns:g} kN s/rad)"


@dataclass(frozen=True)
class SweepConfig:
    """What to sweep. ``kw_kns`` has one entry per WOB (0 = constant WOB only)."""

    wob_kn: tuple[float, ...] = DEFAULT_WOB_KN
    rpm: float = 100.0
    kp: GainRange = field(default_factory=lambda: GainRange.parse(DEFAULT_KP))
    ki: GainRange = field(default_factory=lambda: GainRange.parse(DEFAULT_KI))
    kw_kns: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    t_end: float = 100.0
    initial_rpm: float = 70.0
    dt: float | None = None  #: fast-kernel step, s; None = the kernel's default
    chunk: int = DEFAULT_CHUNK
    string: DrillString | None = None
    law: BitRockLaw | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "wob_kn", tuple(float(w) for w in self.wob_kn))
        kw = tuple(float(k) for k in self.kw_kns)
        if len(kw) == 1:
            kw = kw * len(self.wob_kn)
        object.__setattr__(self, "kw_kns", kw)
        if not self.wob_kn:
            raise ValueError("--wob-kn: give at least one WOB")
        lo, hi = EQ6_WOB_RANGE_KN
        for w in self.wob_kn:
            if not (math.isfinite(w) and lo <= w <= hi):
                raise ValueError(f"--wob-kn {w:g} is out of range; allowed: [{lo:g}, {hi:g}] kN")
        if len(set(self.wob_kn)) != len(self.wob_kn):
            raise ValueError(f"--wob-kn: duplicate values in {list(self.wob_kn)}")
        if len(kw) != len(self.wob_kn):
            raise ValueError(f"--kw: give one value for all WOB or one per WOB ({len(self.wob_kn)}), "
                             f"got {len(kw)}")
        for k in kw:
            if not (math.isfinite(k) and 0.0 <= k <= 1e3):
                raise ValueError(f"--kw {k:g} is out of range; allowed: [0, 1000] kN s/rad")
        if not (math.isfinite(self.rpm) and 0.0 < self.rpm <= 1000.0):
            raise ValueError(f"--rpm {self.rpm:g} is out of range; allowed: (0, 1000] rpm")
        if not (math.isfinite(self.initial_rpm) and 0.0 <= self.initial_rpm <= 1000.0):
            raise ValueError(f"--initial-rpm {self.initial_rpm:g} is out of range; allowed: [0, 1000] rpm")
        if not (math.isfinite(self.t_end) and SAMPLE_DT < self.t_end <= 1e5):
            raise ValueError(f"--t-end {self.t_end:g} is out of range; allowed: ({SAMPLE_DT:g}, 1e+05] s")
        n_rec = round(self.t_end / SAMPLE_DT)
        if not math.isclose(n_rec * SAMPLE_DT, self.t_end, rel_tol=1e-9):
            raise ValueError(f"--t-end {self.t_end:g} must be a whole multiple of the {SAMPLE_DT:g} s "
                             "sample interval")
        if self.dt is not None:
            if not (math.isfinite(self.dt) and 0.0 < self.dt <= SAMPLE_DT):
                raise ValueError(f"--dt {self.dt:g} is out of range; allowed: (0, {SAMPLE_DT:g}] s")
            every = round(SAMPLE_DT / self.dt)
            if not math.isclose(every * self.dt, SAMPLE_DT, rel_tol=1e-9):
                raise ValueError(f"--dt {self.dt:g} must divide the {SAMPLE_DT:g} s sample interval")
        self.kp.validate("--kp", "N m s")
        self.ki.validate("--ki", "N m")
        if isinstance(self.chunk, bool) or not isinstance(self.chunk, int) or self.chunk < 1:
            raise ValueError(f"--chunk {self.chunk!r} is out of range; allowed: integer >= 1")
        if self.n_points > MAX_POINTS:
            raise ValueError(f"the sweep has {self.n_points} points; allowed: at most {MAX_POINTS}")
        # one representative of each object the simulation will build, so bad values fail here, not later
        for w, k in zip(self.wob_kn, kw, strict=True):
            Scenario(wob_kn=w, rpm=self.rpm, initial_rpm=self.initial_rpm, t_end=self.t_end)
            Controller(kp=self.kp.stop, ki=self.ki.stop, kw_kns=k)

    @property
    def panels(self) -> list[Panel]:
        out = []
        for w, k in zip(self.wob_kn, self.kw_kns, strict=True):
            out.append(Panel(w, 0.0))
            if k > 0:
                out.append(Panel(w, k))
        return out

    @property
    def panel_size(self) -> int:
        return self.kp.n * self.ki.n

    @property
    def n_points(self) -> int:
        return len(self.panels) * self.panel_size

    @property
    def has_dynamic(self) -> bool:
        return any(k > 0 for k in self.kw_kns)

    def points(self) -> dict[str, np.ndarray]:
        """The grid in CSV order: panel by panel, K_p outer, K_i inner (so J reshapes to (n_kp, n_ki))."""
        kp, ki = np.meshgrid(self.kp.values(), self.ki.values(), indexing="ij")
        m = self.panel_size
        panels = self.panels
        return {
            "panel": np.repeat(np.arange(len(panels)), m),
            "wob_kn": np.repeat([p.wob_kn for p in panels], m),
            "kw": np.repeat([p.kw_kns for p in panels], m),
            "kp": np.tile(kp.ravel(), len(panels)),
            "ki": np.tile(ki.ravel(), len(panels)),
        }

    def sim_kwargs(self) -> dict:
        """The fixed arguments of :func:`evaluate_points` (picklable, for Ray tasks)."""
        return {
            "rpm": self.rpm,
            "t_end": self.t_end,
            "initial_rpm": self.initial_rpm,
            "dt": self.dt,
            "string": self.string,
            "law": self.law,
        }

    def as_dict(self) -> dict:
        return {
            "wob_kn": list(self.wob_kn),
            "rpm": self.rpm,
            "kp": self.kp.as_dict(),
            "ki": self.ki.as_dict(),
            "kw_kns": list(self.kw_kns),
            "t_end": self.t_end,
            "initial_rpm": self.initial_rpm,
            "dt": self.dt if self.dt is not None else _default_dt(),
            "sample_dt": SAMPLE_DT,
            "chunk": self.chunk,
            "string": as_dict(self.string or DrillString()),
            "law": as_dict(self.law or BitRockLaw()),
        }


def _default_dt() -> float:
    import inspect

    from drill_env.simulate import simulate_metrics

    return inspect.signature(simulate_metrics).parameters["dt"].default


# --------------------------------------------------------------------------------------------------
# evaluation: the one function both backends call on a chunk of points


def _simulate(wob, kp, ki, kw, *, rpm, t_end, initial_rpm, dt, string, law) -> dict[str, np.ndarray]:
    from drill_env.simulate import simulate_metrics

    scenarios = [Scenario(wob_kn=float(w), rpm=rpm, initial_rpm=initial_rpm, t_end=t_end) for w in wob]
    controllers = [Controller(kp=float(a), ki=float(b), kw_kns=float(c))
                   for a, b, c in zip(kp, ki, kw, strict=True)]
    kwargs = {"string": string, "law": law, "t_end": t_end, "sample_dt": SAMPLE_DT,
              "chunk": _kernel_batch(t_end, len(wob))}
    if dt is not None:
        kwargs["dt"] = dt
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        return simulate_metrics(scenarios, controllers, **kwargs)


#: Memory budget for the samples that simulate_metrics records per kernel call, bytes.
RECORD_BUDGET_BYTES = 256e6


def _kernel_batch(t_end: float, n: int) -> int:
    """Systems per kernel call: as many as asked, at most METRICS_CHUNK, fewer for long horizons."""
    from drill_env import kernel
    from drill_env.simulate import METRICS_CHUNK

    per_system = (round(t_end / SAMPLE_DT) + 1) * kernel.N_OUT * 8
    return max(1, min(n, METRICS_CHUNK, int(RECORD_BUDGET_BYTES // per_system)))


def evaluate_points(wob_kn, kp, ki, kw, **sim) -> dict:
    """Metrics of a batch of grid points: every ``METRIC_NAMES`` array, ``status`` (int8) and ``reason``.

    One batched kernel call. Points that fail are isolated: their metrics are NaN and ``reason`` says why.
    When any point of the batch went non-finite, the others are simulated again without it, so that no
    failure can leak into the metrics of its batch-mates (the batch shares one recorded time axis).
    """
    wob_kn, kp, ki, kw = (np.asarray(a, dtype=float) for a in (wob_kn, kp, ki, kw))
    n = wob_kn.size
    out = {name: np.full(n, np.nan) for name in METRIC_NAMES}
    status = np.zeros(n, dtype=np.int8)
    reason = [""] * n

    def run(idx: np.ndarray) -> None:
        if idx.size == 0:
            return
        try:
            m = _simulate(wob_kn[idx], kp[idx], ki[idx], kw[idx], **sim)
        except Exception as exc:  # noqa: BLE001 -- a failing point must not stop the sweep
            if idx.size == 1:
                status[idx[0]] = STATUS_ERROR
                reason[idx[0]] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
                return
            half = idx.size // 2
            run(idx[:half])
            run(idx[half:])
            return
        st = np.asarray(m["status"])
        bad = st != 0
        if bad.any():
            for i, s in zip(idx[bad], st[bad], strict=True):
                status[i] = STATUS_NONFINITE
                reason[i] = f"non-finite state (kernel status {int(s)})"
            run(idx[~bad])  # again without the failed points
            return
        for name in METRIC_NAMES:
            out[name][idx] = m[name]
        for j, i in enumerate(idx):
            if not np.isfinite(m["J"][j]):
                status[i] = STATUS_BAD_J
                reason[i] = f"J is {m['J'][j]} although the kernel state stayed finite"
                for name in METRIC_NAMES:
                    out[name][i] = np.nan

    run(np.arange(n))
    out["status"] = status
    out["reason"] = reason
    return out


# --------------------------------------------------------------------------------------------------
# running a sweep


@dataclass
class SweepResult:
    """Everything a sweep produced; points not run (Ctrl-C) have ``done`` False and NaN metrics."""

    config: SweepConfig
    points: dict[str, np.ndarray]
    metrics: dict[str, np.ndarray]
    status: np.ndarray
    reason: list[str]
    done: np.ndarray
    panel_wall_s: np.ndarray
    wall_s: float = 0.0
    backend: str = "local"
    interrupted: bool = False
    error: str | None = None  #: why the run stopped early (a backend failure), if it did

    @classmethod
    def empty(cls, config: SweepConfig, backend: str = "local") -> SweepResult:
        pts = config.points()
        n = pts["kp"].size
        return cls(
            config=config,
            points=pts,
            metrics={name: np.full(n, np.nan) for name in METRIC_NAMES},
            status=np.zeros(n, dtype=np.int8),
            reason=[""] * n,
            done=np.zeros(n, dtype=bool),
            panel_wall_s=np.zeros(len(config.panels)),
            backend=backend,
        )

    def store(self, idx: np.ndarray, res: dict, wall: float) -> None:
        """Record the results of the points ``idx`` (wall time attributed to panels by point count)."""
        for name in METRIC_NAMES:
            self.metrics[name][idx] = res[name]
        self.status[idx] = res["status"]
        for i, r in zip(idx, res["reason"], strict=True):
            self.reason[int(i)] = r
        self.done[idx] = True
        counts = np.bincount(self.points["panel"][idx], minlength=self.panel_wall_s.size)
        self.panel_wall_s += wall * counts / max(1, idx.size)

    @property
    def n_done(self) -> int:
        return int(self.done.sum())

    @property
    def n_failed(self) -> int:
        return int((self.done & (self.status != 0)).sum())

    def grid(self, panel: int, name: str = "J") -> np.ndarray:
        """Metric ``name`` of one panel as an (n_kp, n_ki) array (NaN where not run or failed)."""
        cfg = self.config
        sel = self.points["panel"] == panel
        return self.metrics[name][sel].reshape(cfg.kp.n, cfg.ki.n).copy()

    def panel_summary(self, panel: int) -> dict:
        cfg = self.config
        p = cfg.panels[panel]
        sel = self.points["panel"] == panel
        J = self.metrics["J"][sel]
        done = self.done[sel]
        ok = done & (self.status[sel] == 0) & np.isfinite(J)
        n = int(sel.sum())
        row = {
            "wob_kn": p.wob_kn,
            "kw_kns": p.kw_kns,
            "mode": p.mode,
            "rpm": cfg.rpm,
            "n_points": n,
            "n_done": int(done.sum()),
            "n_failed": int((done & ~ok).sum()),
            "complete": bool(done.all()),
            "optimum": None,
            "area_J_lt_10": float(np.sum(ok & (J < 0.10)) / n),
            "area_J_lt_20": float(np.sum(ok & (J < 0.20)) / n),
            "grid": {"kp": cfg.kp.as_dict(), "ki": cfg.ki.as_dict()},
            "wall_s": float(self.panel_wall_s[panel]),
        }
        if ok.any():
            j = int(np.flatnonzero(ok)[np.argmin(J[ok])])
            row["optimum"] = {
                "kp": float(self.points["kp"][sel][j]),
                "ki": float(self.points["ki"][sel][j]),
                "J": float(J[j]),
                **{name: float(self.metrics[name][sel][j]) for name in METRIC_NAMES if name != "J"},
            }
        paper = paper_optimum(p, cfg)
        if paper is not None:
            row["paper"] = paper
            if row["optimum"] is not None:
                row["paper"]["J_rel_diff"] = (row["optimum"]["J"] - paper["J"]) / paper["J"]
        return row

    def summary(self) -> dict:
        cfg = self.config
        n_sim = self.n_done
        return {
            "backend": self.backend,
            "interrupted": self.interrupted,
            "error": self.error,
            "complete": bool(self.done.all()),
            "n_points": int(self.done.size),
            "n_done": n_sim,
            "n_failed": self.n_failed,
            "wall_s": self.wall_s,
            "per_sim_ms": 1e3 * self.wall_s / n_sim if n_sim else None,
            "config": cfg.as_dict(),
            "contour_levels_J": list(CONTOUR_LEVELS),
            "area_note": "area_J_lt_X = fraction of the panel's grid points with J < X "
                         "(failed or unrun points count as not)",
            "wall_note": "panel wall_s = compute time of the panel's points (summed over tasks for Ray)",
            "panels": [self.panel_summary(i) for i in range(len(cfg.panels))],
        }


def paper_optimum(panel: Panel, config: SweepConfig) -> dict | None:
    """The paper's optimum for this panel, from ``drill_env.paper.PAPER_CASES`` (None if it has none).

    Only for the paper's condition (100 rpm, 100 s, free rotation at 70 rpm, default string and law): the
    row of lowest ``J_paper`` at this WOB and K_w -- Table 3 for constant WOB, section 4.3 for dynamic WOB.
    """
    if config.rpm != 100.0 or config.t_end != 100.0 or config.initial_rpm != 70.0:
        return None
    if config.string not in (None, DrillString()) or config.law not in (None, BitRockLaw()):
        return None
    try:
        from drill_env.paper import PAPER_CASES
    except Exception:  # noqa: BLE001 -- the table is optional here
        return None
    best = None
    for case in PAPER_CASES:
        def get(key, c=case):
            return c.get(key) if isinstance(c, dict) else getattr(c, key, None)

        try:
            if float(get("wob_kn")) != panel.wob_kn or abs(float(get("kw_kns") or 0.0) - panel.kw_kns) > 1e-9:
                continue
            if get("J_paper") is None or float(get("rpm") or 100.0) != 100.0:
                continue
            row = {"kp": float(get("kp")), "ki": float(get("ki")), "J": float(get("J_paper")),
                   "label": str(get("label") or "")}
        except (TypeError, ValueError):
            continue
        if best is None or row["J"] < best["J"]:
            best = row
    return best


def chunks(n: int, size: int) -> list[np.ndarray]:
    return [np.arange(lo, min(lo + size, n)) for lo in range(0, n, size)]


def run_sweep(
    config: SweepConfig,
    *,
    backend: str = "local",
    ray_address: str | None = None,
    ray_num_cpus: int | None = None,
    progress: bool = True,
    on_chunk: Callable[[SweepResult], None] | None = None,
) -> SweepResult:
    """Run the whole grid. Ctrl-C returns what finished, with ``interrupted`` set (it does not raise)."""
    from tqdm.auto import tqdm

    result = SweepResult.empty(config, backend)
    pts = result.points
    parts = chunks(pts["kp"].size, config.chunk)
    sim = config.sim_kwargs()
    bar = tqdm(total=pts["kp"].size, unit="sim", desc=f"sweep ({backend})", disable=not progress,
               dynamic_ncols=True, smoothing=0.1)
    t0 = time.perf_counter()

    def done(idx: np.ndarray, res: dict, wall: float) -> None:
        result.store(idx, res, wall)
        bar.update(idx.size)
        failed = result.n_failed
        if failed:
            bar.set_postfix(failed=failed)
        if on_chunk is not None:
            on_chunk(result)

    try:
        if backend == "local":
            from drill_env.simulate import warm_up

            warm_up()
            for idx in parts:
                tc = time.perf_counter()
                res = evaluate_points(pts["wob_kn"][idx], pts["kp"][idx], pts["ki"][idx], pts["kw"][idx],
                                      **sim)
                done(idx, res, time.perf_counter() - tc)
        elif backend == "ray":
            from .sweep_ray import run_chunks

            run_chunks(pts, parts, sim, done, address=ray_address, num_cpus=ray_num_cpus)
        else:
            raise ValueError(f"--backend {backend!r} is not allowed; allowed: local, ray")
    except KeyboardInterrupt:
        result.interrupted = True
    except Exception as exc:  # noqa: BLE001 -- a backend failure (e.g. a lost Ray cluster) keeps what finished
        if not result.n_done:
            raise
        result.error = f"{type(exc).__name__}: {exc}".splitlines()[0]
    finally:
        result.wall_s = time.perf_counter() - t0
        bar.close()
    return result


# --------------------------------------------------------------------------------------------------
# output


def _fmt(x) -> str:
    if isinstance(x, str):
        return x
    x = float(x)
    return repr(x) if math.isfinite(x) else ("nan" if math.isnan(x) else ("inf" if x > 0 else "-inf"))


def write_csv(result: SweepResult, path: Path) -> None:
    pts = result.points
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        rpm = result.config.rpm
        for i in np.flatnonzero(result.done):
            row = [pts["wob_kn"][i], rpm, pts["kw"][i], pts["kp"][i], pts["ki"][i]]
            row += [result.metrics[name][i] for name in CSV_METRICS]
            w.writerow([_fmt(v) for v in row] + [int(result.status[i]), result.reason[i]])
    os.replace(tmp, path)


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a sweep CSV back into columns (numbers as float arrays, ``reason`` as a list)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out: dict = {}
    for col in CSV_COLUMNS:
        vals = [r[col] for r in rows]
        out[col] = vals if col == "reason" else np.array([float(v) for v in vals])
    return out


def write_summary(result: SweepResult, path: Path, extra: dict | None = None) -> dict:
    s = result.summary()
    if extra:
        s.update(extra)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(s, indent=2, allow_nan=False, default=_json_default) + "\n")
    os.replace(tmp, path)
    return s


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def format_table(summary: dict) -> str:
    """The per-panel summary table (J in percent)."""
    head = (f"{'WOB[kN]':>7} {'Kw[kNs/rad]':>11} {'mode':<8} {'Kp*[Nms]':>9} {'Ki*[Nm]':>8} {'J*[%]':>7} "
            f"{'A(J<10%)':>8} {'A(J<20%)':>8} {'failed':>6} {'wall[s]':>7}  paper (Kp, Ki, J%)")
    lines = [head, "-" * len(head)]
    for p in summary["panels"]:
        o = p["optimum"]
        opt = f"{o['kp']:>9.1f} {o['ki']:>8.1f} {100 * o['J']:>7.2f}" if o else f"{'-':>9} {'-':>8} {'-':>7}"
        paper = p.get("paper")
        ref = f"  {paper['kp']:g}, {paper['ki']:g}, {100 * paper['J']:.1f}" if paper else "  -"
        if paper and "J_rel_diff" in paper:
            ref += f"  (J {100 * paper['J_rel_diff']:+.1f} % rel.)"
        done = "" if p["complete"] else f"  [{p['n_done']}/{p['n_points']} done]"
        lines.append(f"{p['wob_kn']:>7g} {p['kw_kns']:>11g} {p['mode']:<8} {opt} {p['area_J_lt_10']:>8.3f} "
                     f"{p['area_J_lt_20']:>8.3f} {p['n_failed']:>6d} {p['wall_s']:>7.1f}{ref}{done}")
    return "\n".join(lines)


def _draw_panel(ax, result: SweepResult, panel: int, vmax: float):
    """One contour map on ``ax``; returns the filled-contour mappable (None if too few points)."""
    cfg = result.config
    kp, ki = cfg.kp.values(), cfg.ki.values()
    J = np.ma.masked_invalid(100.0 * result.grid(panel, "J").T)  # rows = K_i, columns = K_p
    levels = [100 * v for v in CONTOUR_LEVELS]
    fill_levels = [0.0, *levels, max(vmax, levels[-1] + 1.0)]
    filled = None
    if J.count() >= 4:
        import matplotlib.colors as mcolors

        norm = mcolors.BoundaryNorm(fill_levels, 256)
        filled = ax.contourf(kp, ki, J, levels=fill_levels, cmap="viridis_r", norm=norm, alpha=0.55)
        cs = ax.contour(kp, ki, J, levels=levels, colors="k", linewidths=1.0)
        if cs.levels.size:
            ax.clabel(cs, fmt=lambda v: f"{v:g} %", fontsize=8, inline=True)
    s = result.panel_summary(panel)
    failed = result.done & (result.status != 0) & (result.points["panel"] == panel)
    if failed.any():
        ax.plot(result.points["kp"][failed], result.points["ki"][failed], "x", color="0.3", ms=4,
                label="failed")
    if s["optimum"]:
        o = s["optimum"]
        ax.plot(o["kp"], o["ki"], marker="*", color="red", ms=13, mec="k", mew=0.6, ls="none",
                label=f"optimum J = {100 * o['J']:.1f} % (K_p {o['kp']:g}, K_i {o['ki']:g})")
    if s.get("paper"):
        pp = s["paper"]
        ax.plot(pp["kp"], pp["ki"], marker="P", color="white", ms=8, mec="k", ls="none",
                label=f"paper: J = {100 * pp['J']:.1f} % (K_p {pp['kp']:g}, K_i {pp['ki']:g})")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    title = cfg.panels[panel].label
    if not s["complete"]:
        title += f"  [{s['n_done']}/{s['n_points']} done]"
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("$K_p$ [N·m·s]")
    ax.set_ylabel("$K_i$ [N·m]")
    ax.set_xlim(kp[0], kp[-1])
    ax.set_ylim(ki[0], ki[-1])
    return filled


def _colorbar(fig, mappables, axes) -> None:
    m = next((x for x in mappables if x is not None), None)
    if m is not None:
        fig.colorbar(m, ax=axes, label="J [%]", shrink=0.6, ticks=[0, 10, 20, 30, 40, 50])


def plot_maps(result: SweepResult, out: Path) -> list[str]:
    """Write the contour figures; return their file names."""
    from matplotlib.figure import Figure

    cfg = result.config
    panels = cfg.panels
    written = []
    Jall = result.metrics["J"][np.isfinite(result.metrics["J"])]
    vmax = 100.0 * float(Jall.max()) if Jall.size else 60.0
    const = [i for i, p in enumerate(panels) if p.kw_kns == 0]
    ncols = 1 if len(const) == 1 else 2
    nrows = math.ceil(len(const) / ncols)
    fig = Figure(figsize=(6.0 * ncols, 4.8 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    drawn = [_draw_panel(ax, result, i, vmax) for ax, i in zip(axes, const, strict=False)]
    for ax in axes[len(const):]:
        ax.set_visible(False)
    _colorbar(fig, drawn, axes[: len(const)])
    fig.suptitle(f"Deviation index J [%] over the PI gains, {cfg.rpm:g} rpm, constant WOB "
                 f"(cf. paper Figure 7); contours J = 10, 20, 30, 40, 50 %")
    fig.savefig(out / FIG_CONSTANT, dpi=110)
    written.append(FIG_CONSTANT)
    if cfg.has_dynamic:
        pairs = [(i, i + 1) for i, p in enumerate(panels) if p.kw_kns == 0 and i + 1 < len(panels)
                 and panels[i + 1].kw_kns > 0 and panels[i + 1].wob_kn == p.wob_kn]
        fig = Figure(figsize=(12.0, 4.8 * len(pairs)), layout="constrained")
        axes = fig.subplots(len(pairs), 2, squeeze=False)
        drawn = []
        for row, (a, b) in enumerate(pairs):
            drawn.append(_draw_panel(axes[row, 0], result, a, vmax))
            drawn.append(_draw_panel(axes[row, 1], result, b, vmax))
        _colorbar(fig, drawn, axes.ravel())
        fig.suptitle(f"Constant versus dynamic WOB, J [%], {cfg.rpm:g} rpm (cf. paper Figures 11 and 12)")
        fig.savefig(out / FIG_DYNAMIC, dpi=110)
        written.append(FIG_DYNAMIC)
    return written


def write_outputs(result: SweepResult, out: str | Path, *, plots: bool = True,
                  extra: dict | None = None) -> dict:
    """Write the CSV, the figures (unless ``plots`` is False) and the JSON summary; return the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(result, out / CSV_NAME)
    figures = []
    if plots and result.n_done:
        figures = plot_maps(result, out)
    files = {"csv": CSV_NAME, "summary": SUMMARY_NAME, "figures": figures}
    return write_summary(result, out / SUMMARY_NAME, {**(extra or {}), "files": files})


# --------------------------------------------------------------------------------------------------
# CLI


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show defaults, except the empty ones (None, False)."""

    def _get_help_string(self, action):
        if action.default in (None, False) or isinstance(action.default, list) and not action.default:
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m baselines.sweep",
        description=(
            "Sweep the PI gains (K_p, K_i) of Monteiro & Trindade (2017) on a grid and map the deviation "
            "index J of eq. (5) -- the paper's Figures 7 (constant WOB) and 11/12 (constant vs dynamic "
            "WOB). Writes sweep.csv, summary.json and contour PNGs to --out and prints a per-panel table."
        ),
        formatter_class=_Formatter,
    )
    p.add_argument("--wob-kn", type=float, nargs="+", default=list(DEFAULT_WOB_KN), metavar="W",
                   help="target weights on bit WOB_ref, kN, one panel each (allowed 60-200 kN, "
                        "the range of the eq. 6 fit)")
    p.add_argument("--rpm", type=float, default=100.0, metavar="RPM",
                   help="target rotary speed omega_ref, rpm")
    p.add_argument("--kp", default=DEFAULT_KP, metavar="START:STOP:N",
                   help="proportional gain grid K_p, N m s: N >= 2 evenly spaced values from START to STOP")
    p.add_argument("--ki", default=DEFAULT_KI, metavar="START:STOP:N",
                   help="integral gain grid K_i, N m: N >= 2 evenly spaced values from START to STOP")
    p.add_argument("--kw", nargs="+", default=None, metavar="K",
                   help="dynamic-WOB gain K_w of eq. (4), kN s/rad: one value for all WOB or one per WOB; "
                        "0 = constant WOB only, > 0 = constant and dynamic panels side by side; "
                        "'paper' = the paper's choice per WOB (section 4.3), "
                        + ", ".join(f"{k:g} kN: {v:g}" for k, v in PAPER_KW_KNS.items()) + " (default: 0)")
    p.add_argument("--t-end", type=float, default=100.0, metavar="S",
                   help="simulated time per grid point, s (J is averaged over [0, t_end]: eq. 5, tau = 0)")
    p.add_argument("--initial-rpm", type=float, default=70.0, metavar="RPM",
                   help="speed of the free-rotating string when the bit touches the rock, rpm")
    p.add_argument("--dt", type=float, default=None, metavar="S",
                   help=f"fixed step of the fast kernel, s (default: the kernel's, now {_default_dt():g} s)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: this machine (the kernel uses every core); ray: chunks as Ray tasks")
    p.add_argument("--ray-address", metavar="ADDR", default=None,
                   help="address of an existing Ray cluster (e.g. 'auto' or 'ray://head:10001'); "
                        "default: start a local Ray instance")
    p.add_argument("--ray-num-cpus", type=int, default=None, metavar="N",
                   help="CPUs of the local Ray instance (default: this machine's CPU count)")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, metavar="N",
                   help="grid points per batch call / Ray task (progress and Ctrl-C granularity)")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help="output folder (created)")
    p.add_argument("--no-plots", action="store_true", help="skip the contour PNGs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _parse_kw(values: Sequence[str], wob: Sequence[float]) -> tuple[float, ...]:
    if len(values) == 1 and values[0].lower() == "paper":
        missing = [w for w in wob if float(w) not in PAPER_KW_KNS]
        if missing:
            raise ValueError(f"--kw paper: the paper gives K_w only for WOB {sorted(PAPER_KW_KNS)} kN, "
                             f"not for {missing}")
        return tuple(PAPER_KW_KNS[float(w)] for w in wob)
    out = []
    for v in values:
        try:
            out.append(float(v))
        except ValueError:
            raise ValueError(f"--kw {v!r}: must be a number (kN s/rad) or 'paper'") from None
    return tuple(out)


def config_from_args(args: argparse.Namespace) -> SweepConfig:
    return SweepConfig(
        wob_kn=tuple(args.wob_kn),
        rpm=args.rpm,
        kp=GainRange.parse(args.kp, "--kp", "N m s"),
        ki=GainRange.parse(args.ki, "--ki", "N m"),
        kw_kns=_parse_kw(args.kw or ["0"], args.wob_kn),
        t_end=args.t_end,
        initial_rpm=args.initial_rpm,
        dt=args.dt,
        chunk=args.chunk,
    )


def _join_negative_ranges(argv: list[str]) -> list[str]:
    """``--kp -5:10:3`` -> ``--kp=-5:10:3``: argparse would take ``-5:10:3`` for an option and say
    "expected one argument"; joined, a negative gain gets the range error."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if a in ("--kp", "--ki") and nxt[:1] == "-" and (nxt[1:2].isdigit() or nxt[1:2] == "."):
            out.append(f"{a}={nxt}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI; returns the exit code (0 ok, 1 run failed, 2 bad arguments, 130 interrupted)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(_join_negative_ranges(argv))
    prog = "python -m baselines.sweep"
    extra = {"command": " ".join([prog, *argv])}
    try:
        config = config_from_args(args)
        if args.backend != "ray" and (args.ray_address or args.ray_num_cpus is not None):
            raise ValueError("--ray-address and --ray-num-cpus need --backend ray")
        if args.ray_num_cpus is not None and args.ray_num_cpus < 1:
            raise ValueError(f"--ray-num-cpus {args.ray_num_cpus} is out of range; allowed: integer >= 1")
        if args.backend == "ray":
            from .sweep_ray import require_ray

            require_ray()
    except (ValueError, ImportError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"{prog}: error: --out {args.out}: {exc}", file=sys.stderr)
        return 2
    print(f"sweep: {len(config.panels)} panels x {config.kp.n} x {config.ki.n} = {config.n_points} "
          f"simulations of {config.t_end:g} s, backend {args.backend} -> {out}", file=sys.stderr)
    try:
        result = run_sweep(config, backend=args.backend, ray_address=args.ray_address,
                           ray_num_cpus=args.ray_num_cpus, progress=not args.no_progress)
    except (ValueError, ImportError) as exc:
        print(f"{prog}: error: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 -- e.g. the Ray cluster cannot be reached or reached no task
        if args.backend != "ray" and not isinstance(exc, (OSError, RuntimeError)):
            raise
        print(f"{prog}: error: {type(exc).__name__}: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    try:
        summary = write_outputs(result, out, plots=not args.no_plots, extra=extra)
    except KeyboardInterrupt:  # a second Ctrl-C while plotting: keep the data, skip the figures
        result.interrupted = True
        summary = write_outputs(result, out, plots=False, extra=extra)
    print(format_table(summary))
    print(f"{result.n_done}/{result.done.size} simulations in {result.wall_s:.1f} s "
          f"({summary['per_sim_ms'] or float('nan'):.2f} ms each), {result.n_failed} failed; "
          f"files in {out}: {', '.join([CSV_NAME, SUMMARY_NAME, *summary['files']['figures']])}")
    if result.error:
        print(f"{prog}: error: {result.error} (kept {result.n_done} of {result.done.size} points in {out})",
              file=sys.stderr)
        return 1
    if result.interrupted:
        print(f"interrupted: kept {result.n_done} of {result.done.size} points in {out}", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    # Run as the importable module (not as __main__) so Ray tasks and pickles see one set of classes.
    from baselines.sweep import main as _main

    sys.exit(_main())
