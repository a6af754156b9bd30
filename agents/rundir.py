"""Run folders: the names of their files, their checkpoints, and the command line they record.

A run folder (``runs/<algo>_<timestamp>`` by default) holds::

    config.yml            the resolved config (algo, env id, env_kwargs, hyperparameters, ...)
    command.txt           the exact command line(s) that made it (one line per start / resume)
    model.zip             final model              vecnormalize.pkl       its VecNormalize statistics
    best_model.zip        best model on eval J     best_vecnormalize.pkl  its statistics
    best.json             eval metrics of the best model
    evaluations.npz       every evaluation (SB3 EvalCallback's timesteps, results, ep_lengths; plus J)
    monitor/              <i>.monitor.csv per training env (SB3 Monitor format: r, l, t per episode)
    checkpoints/          ckpt_<N>_steps.zip, ckpt_replay_buffer_<N>_steps.pkl,
                          ckpt_vecnormalize_<N>_steps.pkl
    tb/                   TensorBoard logs (one curve, continued across resumes)

Shipped models (``agents/pretrained/<name>/``) use the same names for ``model.zip``, ``vecnormalize.pkl``
and ``config.yml``.

Every model zip that ``train.py`` writes also carries what is needed to use it without its folder
(:func:`stamp`): the run config and the observation-normalization statistics, in the attribute
:data:`META_ATTR` of the saved model (SB3 saves it in the zip's ``data``; :func:`read_meta` reads it back
without loading the networks).
"""

from __future__ import annotations

import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: ``name_prefix`` of SB3's CheckpointCallback in ``train.py``.
CKPT_PREFIX = "ckpt"
#: A checkpoint's model file; group 1 is its step count.
CKPT_RE = re.compile(rf"^{CKPT_PREFIX}_(\d+)_steps\.zip$")


@dataclass(frozen=True)
class RunPaths:
    """The files of the run folder ``root``."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.yml"

    @property
    def command(self) -> Path:
        return self.root / "command.txt"

    @property
    def model(self) -> Path:
        return self.root / "model.zip"

    @property
    def vecnormalize(self) -> Path:
        return self.root / "vecnormalize.pkl"

    @property
    def best_model(self) -> Path:
        return self.root / "best_model.zip"

    @property
    def best_vecnormalize(self) -> Path:
        return self.root / "best_vecnormalize.pkl"

    @property
    def best_json(self) -> Path:
        return self.root / "best.json"

    @property
    def evaluations(self) -> Path:
        return self.root / "evaluations.npz"

    @property
    def monitor(self) -> Path:
        return self.root / "monitor"

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def tb(self) -> Path:
        return self.root / "tb"

    @property
    def timing(self) -> Path:
        return self.root / "timing.json"


def read_csv_rows(path: Path) -> tuple[list[str], list[dict]]:
    """(header, rows) of a run's CSV record; a row cut short (a kill mid-write) or with extra fields is dropped.
    ([], []) for a missing or unreadable file."""
    import csv

    try:
        with open(path, newline="") as fh:
            rd = csv.DictReader(fh)
            rows = list(rd)
            header = list(rd.fieldnames or [])
    except (OSError, UnicodeDecodeError, csv.Error):
        return [], []
    return header, [r for r in rows if None not in r and None not in r.values()]


def write_csv_rows(path: Path, header: list[str], rows: list[dict]) -> None:
    """Write a run's CSV record whole (atomically), the fields of ``header`` (missing ones empty)."""
    import csv

    from drill_env.files import atomic_output

    with atomic_output(path) as tmp, open(tmp, "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=header, restval="", extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows)


def append_csv_row(path: Path, row: dict) -> None:
    """Append ``row`` to the CSV file ``path`` (its header first when the file is new): a run's per-generation
    or per-evaluation record. A file whose header has other columns (a run older than a new column, or a
    truncated file) is rewritten first with the union of the columns, so that every value stays under its name."""
    import csv

    header = []
    if path.is_file():
        with open(path, newline="") as fh:
            header = next(csv.reader(fh), [])
    if header and header != list(row):
        old_header, rows = read_csv_rows(path)
        write_csv_rows(path, old_header + [k for k in row if k not in old_header], rows)
        header = old_header + [k for k in row if k not in old_header]
    with open(path, "a", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=header or list(row), restval="")
        if not header:
            wr.writeheader()
        wr.writerow(row)


def read_timing(root: Path) -> dict | None:
    """The run folder's ``timing.json`` as a mapping, or None if it is missing or unreadable."""
    import json

    p = Path(root) / "timing.json"
    if not p.is_file():
        return None
    try:
        data = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_timing(run: RunPaths, algo: str, seed: int, wall_s: float, env_steps: int, add: bool = False,
                 cpu_s: float | None = None, **extra) -> None:
    """``timing.json``: the run's training wall time (s) and env steps, what the scoreboard reports, and with
    ``cpu_s`` the process CPU time (s; ``time.process_time``: the wall time of a single-threaded run on a quiet
    machine); with ``add`` the numbers are added to those already in the file (a resumed SB3 run)."""
    import json

    from drill_env.files import atomic_write_text

    old = read_timing(run.root) if add else None
    if old:
        try:
            wall_s += float(old.get("wall_s", 0.0))
            env_steps += int(old.get("env_steps", 0))
            if cpu_s is not None and "cpu_s" in old:
                cpu_s += float(old["cpu_s"])
        except (ValueError, TypeError):
            pass
    data = {"algo": algo, "seed": int(seed), "wall_s": float(wall_s), "env_steps": int(env_steps),
            **({} if cpu_s is None else {"cpu_s": float(cpu_s)}), **extra}
    atomic_write_text(run.timing, json.dumps(data, indent=1) + "\n")


@dataclass(frozen=True)
class Checkpoint:
    steps: int
    model: Path
    replay_buffer: Path | None
    vecnormalize: Path | None


def checkpoint_paths(ckpt_dir: Path, steps: int) -> Checkpoint:
    """File names used by SB3's CheckpointCallback with ``name_prefix=CKPT_PREFIX``."""
    rb = ckpt_dir / f"{CKPT_PREFIX}_replay_buffer_{steps}_steps.pkl"
    vn = ckpt_dir / f"{CKPT_PREFIX}_vecnormalize_{steps}_steps.pkl"
    return Checkpoint(steps, ckpt_dir / f"{CKPT_PREFIX}_{steps}_steps.zip", rb, vn)


def numbered_files(folder: Path, pattern: re.Pattern) -> list[tuple[int, Path]]:
    """(number, file) of each file in ``folder`` whose name ``pattern`` matches (its group 1 the number, e.g.
    steps or generations), highest number first; none when there is no such folder."""
    if not folder.is_dir():
        return []
    return sorted(((int(m.group(1)), p) for p in folder.iterdir() if (m := pattern.match(p.name))), reverse=True)


def checkpoints(ckpt_dir: Path) -> list[Checkpoint]:
    """The checkpoints in ``ckpt_dir``, newest (most steps) first."""
    steps = sorted({n for n, _ in numbered_files(ckpt_dir, CKPT_RE)}, reverse=True)
    out = []
    for n in steps:
        c = checkpoint_paths(ckpt_dir, n)
        out.append(
            Checkpoint(
                c.steps,
                c.model,
                c.replay_buffer if c.replay_buffer.is_file() else None,
                c.vecnormalize if c.vecnormalize.is_file() else None,
            )
        )
    return out


def latest_checkpoint(ckpt_dir: Path) -> Checkpoint | None:
    """The checkpoint with the most steps in ``ckpt_dir`` (None if there is none)."""
    found = checkpoints(ckpt_dir)
    return found[0] if found else None


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name when it has none): a one-line reason."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def set_aside(files) -> Path | None:
    """Move the existing ``files`` (one checkpoint's) into ``unusable/`` beside them; that folder (None if
    there was nothing to move)."""
    files = [Path(p) for p in files if p is not None and Path(p).exists()]
    if not files:
        return None
    dest = files[0].parent / "unusable"
    dest.mkdir(exist_ok=True)
    for p in files:
        p.replace(dest / p.name)
    return dest


def newest_usable(candidates, load, files=lambda c: [c], label=str, warn=None):
    """The one checkpoint reader of a resume: ``(candidate, load(candidate))`` for the first (newest) of
    ``candidates`` that ``load`` reads without raising; the newer ones it could not read are then moved to
    ``unusable/`` (:func:`set_aside` of ``files(candidate)``) with one ``warn`` line each. None when there are no
    candidates; CLIError naming the newest failure (nothing moved) when none loads."""
    from drill_env.cli import CLIError

    problems = []
    for c in candidates:
        try:
            loaded = load(c)
        except Exception as exc:  # noqa: BLE001 -- a truncated file, a foreign pickle...: unusable
            problems.append((c, first_line(exc)))
            continue
        for bad, why in problems:
            moved = set_aside(files(bad))
            if warn is not None:
                warn(f"warning: checkpoint {label(bad)} is unusable ({why}); moved to {moved}; continuing from "
                     f"{label(c)}")
        return c, loaded
    if problems:
        raise CLIError(f"--resume: no usable checkpoint in {str(Path(files(problems[0][0])[0]).parent)!r} "
                       f"(newest: {problems[0][1]})")
    return None


#: Attribute of a model that ``train.py`` saves, holding what is needed to use the model alone:
#: ``{"format": 1, "config": <the run config>, "obs_rms": None | {mean, var, count, clip_obs, epsilon}}``.
META_ATTR = "drill_env_meta"


def stamp(model, config: dict | None = None) -> None:
    """Put the run ``config`` (when given; kept from an earlier stamp otherwise) and the current observation
    normalization of ``model`` in its :data:`META_ATTR`, so that the next ``model.save`` carries them."""
    from agents.config import _plain

    meta = dict(getattr(model, META_ATTR, None) or {})
    meta["format"] = 1
    if config is not None:
        meta["config"] = _plain(config)
    vn = model.get_vec_normalize_env()
    if vn is not None and getattr(vn, "norm_obs", False):
        rms = vn.obs_rms
        meta["obs_rms"] = {
            "mean": np.asarray(rms.mean, dtype=float).tolist(),
            "var": np.asarray(rms.var, dtype=float).tolist(),
            "count": float(rms.count),
            "clip_obs": float(vn.clip_obs),
            "epsilon": float(vn.epsilon),
        }
    else:
        meta["obs_rms"] = None
    setattr(model, META_ATTR, meta)


def read_meta(model_path: Path) -> dict | None:
    """The :data:`META_ATTR` that a model zip carries (None for a model saved by something else)."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(model_path) as zf:
            data = json.loads(zf.read("data"))
    except Exception:  # noqa: BLE001 -- not ours to diagnose here; the loader says what is wrong
        return None
    meta = data.get(META_ATTR)
    return meta if isinstance(meta, dict) and isinstance(meta.get("config"), dict) else None


def save_model(model, model_path: Path, vecnormalize_path: Path) -> Path | None:
    """Save ``model`` (stamped with its current normalization, :func:`stamp`) and, when it trains behind
    VecNormalize, its statistics; the statistics' path or None. Each file is written under a temporary
    name and renamed, so that a kill mid-save never leaves a truncated model or statistics file."""
    from drill_env.files import atomic_output

    stamp(model)
    with atomic_output(model_path) as tmp:
        model.save(tmp)
    vn = model.get_vec_normalize_env()
    if vn is None:
        return None
    with atomic_output(vecnormalize_path) as tmp:
        vn.save(str(tmp))
    return vecnormalize_path


def save_checkpoint(model, ckpt_dir: Path) -> Checkpoint:
    """Save model, replay buffer (off-policy) and VecNormalize stats under CheckpointCallback's names."""
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    from drill_env.files import atomic_output

    c = checkpoint_paths(ckpt_dir, int(model.num_timesteps))
    rb = None
    if getattr(model, "replay_buffer", None) is not None:  # first: the model zip is what marks a checkpoint
        with atomic_output(c.replay_buffer) as tmp:
            model.save_replay_buffer(tmp)
        rb = c.replay_buffer
    vn = save_model(model, c.model, c.vecnormalize)
    return Checkpoint(c.steps, c.model, rb, vn)


def command_line(script: str | None = None, argv: list[str] | None = None) -> str:
    """The exact command as a shell line: ``python SCRIPT ARGV...`` when called through ``main(argv)``
    (e.g. from a test), else this process's own command line."""
    if argv is None:
        return shlex.join(["python", *sys.argv])
    return shlex.join(["python", script or sys.argv[0], *argv])
