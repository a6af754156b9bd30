"""The sweep's contour maps: Figure 7 (constant WOB) and Figures 11/12 (constant versus dynamic WOB).

matplotlib is imported inside the functions (Agg, no display).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .grid import AXES, SweepConfig
from .result import CONTOUR_LEVELS, SweepResult

FIG_CONSTANT = "fig7_constant_wob.png"
FIG_DYNAMIC = "fig11_12_dynamic_wob.png"
#: Every figure name a sweep can write (the stale ones of an older run are removed from ``--out``).
#: The other baselines' maps are named by the baseline (they are not the paper's Figures 7, 11 and 12).
SWEPT_BASELINES = ("pi", "softspeed", "ztorque")


def _names(baseline: str) -> tuple[str, str]:
    """(constant-WOB figure, constant-versus-dynamic figure) of a sweep of ``baseline``."""
    if baseline == "pi":
        return FIG_CONSTANT, FIG_DYNAMIC
    return f"{baseline}_constant_wob.png", f"{baseline}_constant_vs_dynamic_wob.png"


#: every figure name a sweep may write (a later run of another baseline removes the older ones)
FIGURE_NAMES = tuple(n for b in SWEPT_BASELINES for n in _names(b))

__all__ = ["plot_maps", "figure_names", "FIG_CONSTANT", "FIG_DYNAMIC", "FIGURE_NAMES"]


def figure_names(config: SweepConfig) -> list[str]:
    """The figures :func:`plot_maps` writes for this configuration."""
    const, dyn = _names(config.baseline)
    return [const, dyn] if config.has_dynamic else [const]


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
    (xn, xl, xu), (yn, yl, yu) = AXES[cfg.baseline]
    if s["optimum"]:
        o = s["optimum"]
        short = ("K_p", "K_i") if cfg.baseline == "pi" else (xn, yn)
        ax.plot(o[xn], o[yn], marker="*", color="red", ms=13, mec="k", mew=0.6, ls="none",
                label=f"optimum J = {100 * o['J']:.1f} % ({short[0]} {o[xn]:g}, {short[1]} {o[yn]:g})")
    if s.get("paper"):
        pp = s["paper"]
        ax.plot(pp["kp"], pp["ki"], marker="P", color="white", ms=8, mec="k", ls="none",
                label=f"paper: J = {100 * pp['J']:.1f} % (K_p {pp['kp']:g}, K_i {pp['ki']:g})")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    title = f"{cfg.panels[panel].label}, law {cfg.panel_law(cfg.panels[panel])}"
    if not s["complete"]:
        title += f"  [{s['n_done']}/{s['n_points']} done]"
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(f"{xl} [{xu}]" if xu else xl)
    ax.set_ylabel(f"{yl} [{yu}]" if yu else yl)
    ax.set_xlim(kp[0], kp[-1])
    ax.set_ylim(ki[0], ki[-1])
    return filled


def _colorbar(fig, mappables, axes) -> None:
    m = next((x for x in mappables if x is not None), None)
    if m is not None:
        fig.colorbar(m, ax=axes, label="J [%]", shrink=0.6, ticks=[0, 10, 20, 30, 40, 50])


def plot_maps(result: SweepResult, out: Path, paths: Mapping[str, Path] | None = None) -> list[str]:
    """Write the contour figures into the folder ``out``; return their file names.

    ``paths`` maps a figure name (:data:`FIG_CONSTANT`, :data:`FIG_DYNAMIC`) to the file really written
    (e.g. a temporary file renamed into ``out`` later); by default the figures go to ``out / name``.
    """
    from matplotlib.figure import Figure

    def target(name: str) -> Path:
        return Path(paths[name]) if paths is not None else Path(out) / name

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
    what = {"pi": "the PI gains", "softspeed": "the SoftSpeed detuning factors",
            "ztorque": "the Z-Torque impedance and high-pass factors"}[cfg.baseline]
    const_name, dyn_name = _names(cfg.baseline)
    paper = " (cf. paper Figure 7)" if cfg.baseline == "pi" else ""
    title = (f"Deviation index J [%] over {what}, {cfg.rpm:g} rpm, constant WOB{paper}; "
             "contours J = 10, 20, 30, 40, 50 %")
    fig.suptitle(textwrap.fill(title, width=int(10 * 6.0 * ncols)))  # ~10 characters per inch: never clipped
    fig.savefig(target(const_name), dpi=110, format="png")
    written.append(const_name)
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
        paper = " (cf. paper Figures 11 and 12)" if cfg.baseline == "pi" else f", {cfg.baseline}"
        fig.suptitle(f"Constant versus dynamic WOB, J [%], {cfg.rpm:g} rpm{paper}")
        fig.savefig(target(dyn_name), dpi=110, format="png")
        written.append(dyn_name)
    return written
