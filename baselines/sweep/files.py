"""The sweep's files in ``--out``: ``sweep.csv`` streamed as chunks finish, ``summary.json`` and the
figures, replaced together when the sweep ends; and reading them back for ``--resume``.

The life of the folder (:class:`SweepFolder`):

* **start** (when the first chunk has finished): the older run's files are replaced at once -- the CSV by
  this run's (the points done so far), then the older figures are removed, then the summary is replaced by
  this run's (``"finished": false``) -- so that old and new files never sit side by side. A run stopped
  before any point finished leaves the folder as it was. Other files in the folder are never touched.
* **while running**: each finished chunk's rows are appended to ``sweep.csv`` (one write, flushed), in the
  order the chunks finish; the summary is refreshed every few seconds.
* **finish** (complete, Ctrl-C or a backend error): the CSV rewritten in grid order, the figures and the
  summary (``"finished": true``) are written to temporary files and then renamed into place, and figures
  that this run does not make are removed.
* **killed** (SIGKILL, power loss): ``sweep.csv`` holds every chunk that finished (a half-written last line
  is ignored on reading) and ``summary.json`` says ``"finished": false``; ``--resume`` carries on.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from drill_env.cli import CLIError
from drill_env.files import atomic_outputs, json_safe, remove_stale_temps
from drill_env.metrics import METRIC_NAMES

from .grid import SweepConfig
from .plots import FIGURE_NAMES, figure_names, plot_maps
from .result import SweepResult

CSV_NAME = "sweep.csv"
SUMMARY_NAME = "summary.json"
#: The metrics in CSV order: J first, then every other metric of drill_env.metrics under its own name.
CSV_METRICS = ("J", *(m for m in METRIC_NAMES if m != "J"))
CSV_COLUMNS = ("wob_kn", "rpm", "kw", "kp", "ki", *CSV_METRICS, "status", "reason")
#: Least interval between two refreshes of the in-progress summary, s.
SUMMARY_EVERY_S = 2.0

__all__ = ["SweepFolder", "write_csv", "read_csv", "write_summary", "write_outputs", "csv_text", "CSV_NAME",
           "SUMMARY_NAME", "CSV_METRICS", "CSV_COLUMNS", "csv_columns"]


def csv_columns(config: SweepConfig) -> tuple[str, ...]:
    """The CSV columns of a sweep: :data:`CSV_COLUMNS`, with an industrial baseline's two parameter names in
    place of ``kp``, ``ki``."""
    return (*CSV_COLUMNS[:3], *config.axes, *CSV_COLUMNS[5:])


def _fmt(x) -> str:
    if isinstance(x, str):
        return x
    x = float(x)
    return repr(x) if math.isfinite(x) else ("nan" if math.isnan(x) else ("inf" if x > 0 else "-inf"))


def csv_text(result: SweepResult, idx, header: bool = False) -> str:
    """The CSV rows of the points ``idx`` (grid indices), as one string (with the header line if asked)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    if header:
        w.writerow(csv_columns(result.config))
    pts = result.points
    rpm = result.config.rpm
    for i in idx:
        row = [pts["wob_kn"][i], rpm, pts["kw"][i], pts["kp"][i], pts["ki"][i]]
        row += [result.metrics[name][i] for name in CSV_METRICS]
        w.writerow([_fmt(v) for v in row] + [int(result.status[i]), result.reason[i]])
    return buf.getvalue()


def write_csv(result: SweepResult, path: Path) -> None:
    """Every finished point, in grid order (written to ``path`` directly: pass a temporary file)."""
    idx = np.flatnonzero(result.done)
    with open(path, "w", newline="") as f:
        f.write(csv_text(result, idx[:0], header=True))
        for lo in range(0, idx.size, 10_000):  # in blocks: a grid of millions of points is never one string
            f.write(csv_text(result, idx[lo:lo + 10_000]))


def _complete_lines(path: Path) -> str:
    """The text of ``path`` without a half-written last line (a sweep killed while appending leaves one)."""
    text = Path(path).read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return text


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a sweep CSV back into columns (numbers as float arrays, ``reason`` as a list), keyed by its
    header (:func:`csv_columns`: ``kp``, ``ki`` for a PI sweep, the parameter names of another baseline).

    Also the CSV of a running or killed sweep: a half-written last line is left out.
    """
    reader = csv.DictReader(io.StringIO(_complete_lines(Path(path)), newline=""))
    rows = list(reader)
    out: dict = {}
    for col in reader.fieldnames or CSV_COLUMNS:
        vals = [r[col] for r in rows]
        out[col] = vals if col == "reason" else np.array([float(v) for v in vals])
    return out


def _summary_text(result: SweepResult, extra: dict | None) -> tuple[dict, str]:
    s = result.summary()
    if extra:
        s.update(extra)
    s = json_safe(s)  # never NaN in JSON: a non-finite number is null
    return s, json.dumps(s, indent=2, allow_nan=False) + "\n"


def write_summary(result: SweepResult, path: Path, extra: dict | None = None) -> dict:
    """Write the summary (plus ``extra``) to ``path`` directly (pass a temporary file); return it."""
    s, text = _summary_text(result, extra)
    Path(path).write_text(text)
    return s


def write_outputs(result: SweepResult, out: str | Path, *, plots: bool = True, extra: dict | None = None) -> dict:
    """Write the CSV, the figures (unless ``plots`` is False) and the summary into ``out`` as one set.

    For a sweep run outside the CLI; the CLI streams through :class:`SweepFolder`, which ends the same way.
    """
    folder = SweepFolder(out, extra)
    Path(out).mkdir(parents=True, exist_ok=True)
    return folder.finish(result, plots=plots)


class SweepFolder:
    """The files of one sweep in the folder ``out`` (see the module docstring); ``extra`` goes into the summary."""

    def __init__(self, out: str | Path, extra: dict | None = None):
        self.out = Path(out)
        self.extra = dict(extra or {})
        self.csv_path = self.out / CSV_NAME
        self.summary_path = self.out / SUMMARY_NAME
        self._stream = None
        self._last_summary = 0.0
        self.started = False

    @property
    def set_paths(self) -> list[Path]:
        """Every file of a sweep's set in ``out`` (whether this run makes it or not)."""
        return [self.csv_path, self.summary_path, *(self.out / n for n in FIGURE_NAMES)]

    def check(self) -> None:
        """Before the sweep: :class:`~drill_env.cli.CLIError` when a folder sits where one of its files goes."""
        for p in self.set_paths:
            if p.is_dir():
                raise CLIError(f"--out {self.out}: {p} is a folder, where the sweep writes a file")

    # -- starting -------------------------------------------------------------------------------------

    def start(self, result: SweepResult) -> None:
        """Take the folder over: replace the older set by a CSV of the points done so far and this run's
        in-progress summary. :meth:`append` does it when the first chunk finishes, so that a run stopped
        before any point finished leaves the folder as it was."""
        self.started = True
        remove_stale_temps(self.set_paths)  # of a run killed while it wrote its final files
        self._commit_csv(result)
        for name in FIGURE_NAMES:
            try:
                os.unlink(self.out / name)
            except FileNotFoundError:
                pass
        self.write_progress(result, force=True)

    def _commit_csv(self, result: SweepResult) -> None:
        with atomic_outputs([self.csv_path]) as (tmp,):
            write_csv(result, tmp)
        self._stream = open(self.csv_path, "a", newline="")  # noqa: SIM115 -- closed by finish/close

    # -- while running --------------------------------------------------------------------------------

    def append(self, result: SweepResult, idx: np.ndarray) -> None:
        """The rows of a finished chunk (already stored in ``result``), appended to the CSV in one write;
        then the summary, now and then. The first call starts the folder instead (:meth:`start`)."""
        if not self.started:
            self.start(result)
            return
        self._stream.write(csv_text(result, idx))
        self._stream.flush()
        self.write_progress(result)

    def write_progress(self, result: SweepResult, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._last_summary >= SUMMARY_EVERY_S:
            files = {"csv": CSV_NAME, "summary": SUMMARY_NAME, "figures": []}
            _, text = _summary_text(result, {**self.extra, "files": files})
            with atomic_outputs([self.summary_path]) as (tmp,):
                tmp.write_text(text)
            self._last_summary = now

    def close(self) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None

    # -- finishing ------------------------------------------------------------------------------------

    def finish(self, result: SweepResult, plots: bool = True) -> dict:
        """Write the final set -- CSV in grid order, figures, summary -- through temporary files; return
        the summary. Figures not made this time (``plots`` False, nothing done, no dynamic WOB) are removed."""
        self.close()
        result.finished = True
        names = figure_names(result.config) if plots and result.n_done else []
        files = {"csv": CSV_NAME, "summary": SUMMARY_NAME, "figures": names}
        paths = [self.csv_path, *(self.out / n for n in names), self.summary_path]
        stale = [self.out / n for n in FIGURE_NAMES if n not in names]
        try:
            with atomic_outputs(paths, remove=stale) as temps:
                write_csv(result, temps[0])
                if names:
                    plot_maps(result, self.out, paths=dict(zip(names, temps[1:-1], strict=True)))
                summary = write_summary(result, temps[-1], {**self.extra, "files": files})
        except BaseException:
            result.finished = False
            raise
        return summary

    # -- resuming -------------------------------------------------------------------------------------

    def load(self, config: SweepConfig, backend: str = "local") -> SweepResult | None:
        """The points of an earlier run of this very sweep in ``out``, for ``--resume``.

        None when ``out`` holds no sweep. :class:`~drill_env.cli.CLIError` when its files belong to another
        sweep (different settings, points off this grid) or cannot be read. A half-written last CSV line
        (the run was killed while appending) is dropped: that point runs again.
        """
        have_csv, have_summary = self.csv_path.is_file(), self.summary_path.is_file()
        if not have_csv and not have_summary:
            return None
        if not have_summary:
            raise CLIError(f"--resume: {self.out} has {CSV_NAME} but no {SUMMARY_NAME}, so its settings are "
                           "unknown; run without --resume to start afresh")
        try:
            prior = json.loads(self.summary_path.read_text())
            prior_config = prior["config"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CLIError(f"--resume: cannot read {self.summary_path}: {exc}") from None
        mine = json.loads(json.dumps(config.as_dict()))
        differ = sorted(k for k in set(mine) | set(prior_config)
                        if k != "chunk" and mine.get(k) != prior_config.get(k))
        if differ:
            raise CLIError(f"--resume: the sweep in {self.out} has other settings (differing: {', '.join(differ)}); "
                           "give the same flags, or run without --resume to replace it")
        result = SweepResult.empty(config, backend)
        if have_csv:
            self._load_rows(result)
        result.n_resumed = result.n_done
        result.wall_s = float(prior.get("wall_s") or 0.0)
        for i, p in enumerate(prior.get("panels") or []):
            if i < result.panel_wall_s.size:
                result.panel_wall_s[i] = float(p.get("wall_s") or 0.0)
        return result

    def _load_rows(self, result: SweepResult) -> None:
        try:
            text = _complete_lines(self.csv_path)  # killed in the middle of a line: the fragment is dropped
        except (OSError, UnicodeDecodeError) as exc:
            raise CLIError(f"--resume: cannot read {self.csv_path}: {exc}") from None
        rows = list(csv.reader(io.StringIO(text, newline="")))
        if not rows:
            return
        columns = csv_columns(result.config)
        if tuple(rows[0]) != columns:
            raise CLIError(f"--resume: {self.csv_path} does not have the columns of this sweep's CSV "
                           f"({','.join(columns[:5])},...)")
        body = rows[1:]
        n_col = len(columns)
        try:
            for line, r in enumerate(body, start=2):
                if len(r) != n_col:
                    raise ValueError(f"line {line} has {len(r)} fields, not {n_col}")
            num = np.array([[float(v) for v in r[: n_col - 2]] for r in body], dtype=float).reshape(-1, n_col - 2)
            status = np.array([int(r[n_col - 2]) for r in body], dtype=np.int8)
        except ValueError as exc:
            raise CLIError(f"--resume: {self.csv_path} is damaged: {exc}") from None
        col = {name: num[:, i] for i, name in enumerate(columns[: n_col - 2])}
        cfg = result.config
        x, y = cfg.axes
        idx = cfg.index_of(col["wob_kn"], col["kw"], col[x], col[y])
        off = np.flatnonzero((idx < 0) | (col["rpm"] != cfg.rpm))
        if off.size:
            r = body[off[0]]
            xl, yl = ("K_p", "K_i") if cfg.baseline == "pi" else (x, y)
            raise CLIError(f"--resume: {self.csv_path} line {off[0] + 2} (WOB {r[0]}, K_w {r[2]}, {xl} {r[3]}, "
                           f"{yl} {r[4]}) is not a point of this sweep's grid")
        res = {name: col[name] for name in METRIC_NAMES}
        res["status"] = status
        res["reason"] = [r[n_col - 1] for r in body]
        result.store(idx, res, 0.0)
