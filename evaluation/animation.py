"""An episode as an animation (``evaluate.py --render out.gif``): the env's own ``rgb_array`` frame (twist
along the depth, bit and table rpm) above a panel of the applied table torque and WOB, frame by frame.

GIFs are written with Pillow (matplotlib's own dependency: no system encoder needed); ``.mp4`` goes
through matplotlib's ``FFMpegWriter`` and needs an ``ffmpeg`` on the PATH, which
:func:`check_animation_path` looks for before any episode runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from drill_env.cli import CLIError
from drill_env.files import check_output_file
from drill_env.rollout import run_episode

#: File types ``--render`` writes.
ANIMATION_SUFFIXES = ("gif", "mp4")
#: At most this many frames per animation (long episodes are sampled evenly; the last tick is kept).
MAX_FRAMES = 150


def check_animation_path(path, flag: str = "--render") -> Path:
    """The animation file that will be written (``.gif`` appended when there is no suffix); CLIError for a
    folder, an unwritable place, an unknown suffix, or ``.mp4`` without an ffmpeg encoder."""
    p = check_output_file(path, flag, suffixes=ANIMATION_SUFFIXES, default_suffix=".gif")
    if p.suffix.lower() == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise CLIError(f"{flag} {path}: no mp4 encoder here (ffmpeg is not on the PATH); use a .gif")
    return p


def animation_paths(path: Path, names: list[str]) -> list[Path]:
    """One file per policy: ``path`` itself for one policy, else ``<stem>_<name><suffix>``."""
    if len(names) == 1:
        return [path]
    return [path.with_name(f"{path.stem}_{name}{path.suffix}") for name in names]


class _TorqueWOBPanel:
    """Applied table torque (kN m) and WOB (kN) against time, drawn once per frame at the env frame's width."""

    def __init__(self, width_px: int, t_end: float, torque_max_knm: float, wob_top_kn: float, dpi: int = 80):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.fig = Figure(figsize=(width_px / dpi, 2.2), dpi=dpi)
        FigureCanvasAgg(self.fig)
        self.ax_t, self.ax_w = self.fig.subplots(1, 2)
        (self.l_t,) = self.ax_t.plot([], [], color="C1", lw=1.0)
        (self.l_w,) = self.ax_w.plot([], [], color="C3", lw=1.0)
        for ax, label, top in ((self.ax_t, "table torque (kN m)", torque_max_knm), (self.ax_w, "WOB (kN)", wob_top_kn)):
            ax.set_xlim(0.0, t_end)
            ax.set_ylim(0.0, 1.05 * top)
            ax.set_xlabel("time (s)", fontsize=8)
            ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        self.fig.tight_layout()

    def draw(self, t, torque_knm, wob_kn) -> np.ndarray:
        self.l_t.set_data(t, torque_knm)
        self.l_w.set_data(t, wob_kn)
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()


def record_frames(env, policy, seed: int, deterministic: bool = True, max_frames: int = MAX_FRAMES) -> list[np.ndarray]:
    """Run one episode of ``policy`` on ``env`` (made with ``render_mode="rgb_array"``) and return its
    frames: the env's frame stacked over the torque/WOB panel, at most ``max_frames`` of them."""
    u = env.unwrapped
    cfg = getattr(u, "config", None)
    t_end = float(getattr(cfg, "t_end", u.scenario.t_end))
    dt = float(getattr(cfg, "control_dt", u.control_dt))
    n_ticks = max(1, round(t_end / dt))
    every = max(1, -(-n_ticks // max_frames))
    torque_max = float(getattr(cfg, "torque_max_knm", 40.0))
    hist: dict[str, list[float]] = {"t": [], "torque": [], "wob": []}
    frames: list[np.ndarray] = []
    panel: _TorqueWOBPanel | None = None

    def snap() -> None:
        nonlocal panel
        top = np.asarray(env.render())
        if panel is None:
            wob_top = float(u.wob_ref) / 1e3 * (1.0 + float(getattr(cfg, "wob_offset_frac", 0.5))) * 1.2
            panel = _TorqueWOBPanel(top.shape[1], t_end, torque_max, max(wob_top, 1.0))
        bottom = panel.draw(hist["t"], hist["torque"], hist["wob"])
        if bottom.shape[1] != top.shape[1]:  # rounding of the panel's size in pixels
            w = min(bottom.shape[1], top.shape[1])
            top, bottom = top[:, :w], bottom[:, :w]
        frames.append(np.vstack([top, bottom]))

    def on_step(k: int, info: dict, done: bool) -> None:
        hist["t"].append(info["t"])
        hist["torque"].append(info["torque_table"] / 1e3)
        hist["wob"].append(info["wob"] / 1e3)
        if k % every == 0 or done:
            snap()

    run_episode(env, policy, seed=seed, deterministic=deterministic, on_step=on_step)
    return frames


def write_animation(frames: list[np.ndarray], path: Path, fps: float = 10.0) -> Path:
    """Write ``frames`` (H, W, 3 uint8) as a GIF (Pillow) or an MP4 (matplotlib's FFMpegWriter) at ``path``,
    under a temporary name first (an interrupted write leaves no partial file). Returns ``path``."""
    from drill_env.files import atomic_output

    if not frames:
        raise ValueError("no frames to write")
    with atomic_output(path) as tmp:
        if path.suffix.lower() == ".gif":
            from PIL import Image

            images = [Image.fromarray(f) for f in frames]
            images[0].save(
                tmp, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0
            )
        else:
            _write_mp4(frames, tmp, fps)
    return path


def _write_mp4(frames: list[np.ndarray], path: Path, fps: float) -> None:
    from matplotlib import animation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = frames[0].shape[:2]
    dpi = 100
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.axis("off")
    im = ax.imshow(frames[0])
    writer = animation.FFMpegWriter(fps=fps)
    with writer.saving(fig, str(path), dpi):
        for f in frames:
            im.set_data(f)
            writer.grab_frame()


def render_policies(specs, plan, paths: list[Path], log=print) -> list[Path]:
    """One animation per policy spec: episode 0 (reset seed ``plan.seed``) of the plan's first case."""
    from evaluation.plan import open_case

    wob, rpm = plan.cases()[0]
    written = []
    for spec, path in zip(specs, paths, strict=True):
        path.parent.mkdir(parents=True, exist_ok=True)
        kwargs: dict[str, Any] = {**plan.env_kwargs(spec, wob, rpm), "render_mode": "rgb_array"}
        env, policy = open_case(spec, kwargs, plan.env_id)
        try:
            frames = record_frames(env, policy, plan.seed, plan.deterministic)
        finally:
            env.close()
        written.append(write_animation(frames, path))
        log(f"[render] {spec.name} at WOB {wob:g} kN, {rpm:g} rpm: {len(frames)} frames -> {path}")
    return written
