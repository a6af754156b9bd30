"""What a sweep produced, in memory: per-point metrics, status and timing, and the per-panel summary."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drill_env.metrics import METRIC_NAMES
from drill_env.paper import PAPER_CASES
from drill_env.params import BitRockLaw, DrillString

from .grid import Panel, SweepConfig

#: The paper's contour levels of J (Figures 7, 11, 12), as fractions.
CONTOUR_LEVELS = (0.10, 0.20, 0.30, 0.40, 0.50)

__all__ = ["SweepResult", "paper_optimum", "CONTOUR_LEVELS"]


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
    finished: bool = False  #: False while the sweep runs (and in the summary of a killed one)
    n_resumed: int = 0  #: points taken from an earlier, interrupted run (--resume)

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
            "law": cfg.panel_law(p),
            "rpm": cfg.rpm,
            "n_points": n,
            "n_done": int(done.sum()),
            "n_failed": int((done & ~ok).sum()),
            "complete": bool(done.all()),
            "optimum": None,
            "area_J_lt_10": float(np.sum(ok & (J < 0.10)) / n),
            "area_J_lt_20": float(np.sum(ok & (J < 0.20)) / n),
            "grid": {cfg.axes[0]: cfg.kp.as_dict(), cfg.axes[1]: cfg.ki.as_dict()},
            "wall_s": float(self.panel_wall_s[panel]),
        }
        if ok.any():
            j = int(np.flatnonzero(ok)[np.argmin(J[ok])])
            row["optimum"] = {
                cfg.axes[0]: float(self.points["kp"][sel][j]),
                cfg.axes[1]: float(self.points["ki"][sel][j]),
                "J": float(J[j]),
                **{name: _finite_or_none(self.metrics[name][sel][j]) for name in METRIC_NAMES if name != "J"},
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
            "baseline": cfg.baseline,
            "axes": list(cfg.axes),
            "backend": self.backend,
            "finished": self.finished,
            "interrupted": self.interrupted,
            "error": self.error,
            "complete": bool(self.done.all()),
            "n_points": int(self.done.size),
            "n_done": n_sim,
            "n_failed": self.n_failed,
            "n_resumed": self.n_resumed,
            "wall_s": self.wall_s,
            "per_sim_ms": 1e3 * self.wall_s / n_sim if n_sim else None,
            "config": cfg.as_dict(),
            "contour_levels_J": list(CONTOUR_LEVELS),
            "area_note": "area_J_lt_X = fraction of the panel's grid points with J < X "
                         "(failed or unrun points count as not)",
            "wall_note": "panel wall_s = compute time of the panel's points (summed over tasks for Ray, "
                         "and over the runs of a resumed sweep)",
            "panels": [self.panel_summary(i) for i in range(len(cfg.panels))],
        }


def _finite_or_none(x) -> float | None:
    """A metric for the summary: None where it is undefined (the J split of a short horizon is NaN)."""
    x = float(x)
    return x if math.isfinite(x) else None


def paper_optimum(panel: Panel, config: SweepConfig) -> dict | None:
    """The paper's optimum for this panel, from ``drill_env.paper.PAPER_CASES`` (None if it has none).

    Only for the paper's condition (100 rpm, 100 s, free rotation at 70 rpm, default string and law): the
    row of lowest ``J_paper`` at this WOB and K_w -- Table 3 for constant WOB, section 4.3 for dynamic WOB.
    """
    if config.baseline != "pi" or config.rpm != 100.0 or config.t_end != 100.0 or config.initial_rpm != 70.0:
        return None
    if config.string not in (None, DrillString()) or config.law not in (None, BitRockLaw()):
        return None
    best = None
    for case in PAPER_CASES:
        if case.wob_kn != panel.wob_kn or abs(case.kw_kns - panel.kw_kns) > 1e-9:
            continue
        row = {"kp": float(case.kp), "ki": float(case.ki), "J": float(case.J_paper), "label": case.label}
        if best is None or row["J"] < best["J"]:
            best = row
    return best
