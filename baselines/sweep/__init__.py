"""Gain sweeps and stability maps: the paper's Figures 7, 11 and 12 for any WOB, speed and grid.

For every WOB (and, when a dynamic-WOB gain K_w is given, for constant *and* dynamic WOB) the deviation
index J of eq. (5) and every other metric of :mod:`drill_env.metrics` is evaluated on a regular grid of
PI gains (K_p, K_i) with the one batched kernel (:func:`drill_env.simulate.simulate_metrics`), locally
or as Ray tasks. Each (WOB, K_w) pair is a *panel*.

CLI::

    python -m baselines.sweep [--baseline pi|softspeed|ztorque] [--wob-kn 80 100 120 140] [--rpm 100]
                              [--kp 0:1000:41] [--ki 0:500:41]              (--baseline pi)
                              [--impedance-factor A:B:N] [--frequency-factor A:B:N]  (softspeed)
                              [--impedance-factor A:B:N] [--highpass-factor A:B:N]   (ztorque)
                              [--kw 0 | K | K1 K2 ... | paper] [--t-end 100] [--backend local|ray]
                              [--ray-address ADDR] [--out results/sweep] [--resume]

``--baseline`` picks what the two axes are: the PI gains of eq. (3) on the kernel (default, the paper's
maps), or the two tuning parameters of an industrial baseline -- SoftSpeed's detuning factors (K_p = f_Z Z,
K_i = J_t (f_w omega_s)^2), Z-Torque's impedance and high-pass factors (Z_g = f_Z Z, omega_c = f_c omega_s).
Those are discrete-time policies on the observation, so their points run through the native vector env
(one ``gymnasium.make_vec`` per WOB and chunk, one batched ``predict`` per tick with the parameters as
arrays of shape (N,); :mod:`~baselines.sweep.policy_points`). The CSV, summary and figures are the same,
with the baseline's parameter names in place of ``kp``, ``ki``.

Files written to ``--out``:

* ``sweep.csv`` -- one row per grid point: ``wob_kn, rpm, kw, kp, ki, J`` (a fraction), the other metrics
  under their :data:`drill_env.metrics.METRIC_NAMES` names, then ``status`` and ``reason``. Rows are
  appended as chunks finish, so a killed sweep keeps every finished chunk; when the sweep ends the file is
  rewritten in grid order (panel by panel, K_p outer, K_i inner);
* ``summary.json`` -- per panel the optimal gains and J, the area fractions of J < 10 % and J < 20 %
  (the paper's stability regions, as the fraction of grid points), the grid and the wall time; ``finished``
  is false while the sweep runs and in the summary of a killed one. It never holds NaN (a non-finite
  number is null);
* ``fig7_constant_wob.png`` -- one contour map per WOB at constant WOB (Figure 7), levels J = 10..50 % (a softspeed
  or ztorque sweep: ``<baseline>_constant_wob.png`` and ``<baseline>_constant_vs_dynamic_wob.png``);
* ``fig11_12_dynamic_wob.png`` -- constant versus dynamic WOB side by side (Figures 11 and 12), when a
  non-zero K_w is given.

The files are one set: a new sweep replaces an older sweep's files in ``--out`` when its first points
finish (a figure it does not make is removed), and the final CSV, figures and summary are written to
temporary files and renamed into place together. ``--out`` is checked for writability before the sweep.

Point status: 0 ok; 1 the kernel reported a non-finite state; 2 the kernel finished but a metric is not
finite; 3 the simulation raised an exception. Failed points have NaN metrics and a ``reason``; the sweep
goes on. Ctrl-C or SIGTERM stops the sweep and writes what has finished (``"interrupted": true`` in the
summary, exit status 130); ``--resume`` with the same flags carries on with an interrupted or killed sweep,
skipping the points already in its CSV, and ends with the same files as an uninterrupted run.

Modules, one job each (imports go down the list, never up):

* :mod:`~baselines.sweep.grid` -- the grids, panels and settings (:class:`SweepConfig`);
* :mod:`~baselines.sweep.points` -- one chunk of points through the batched kernel, failures isolated;
* :mod:`~baselines.sweep.policy_points` -- a chunk of an industrial baseline's points through the vector env;
* :mod:`~baselines.sweep.ray_backend` -- chunks as Ray tasks;
* :mod:`~baselines.sweep.result` -- the in-memory result and its summary;
* :mod:`~baselines.sweep.execute` -- running the chunks, locally or on Ray (:func:`run_sweep`);
* :mod:`~baselines.sweep.plots` -- the contour maps;
* :mod:`~baselines.sweep.files` -- the files in ``--out``: streaming, the final set, ``--resume``;
* :mod:`~baselines.sweep.cli` -- the command line.
"""

from .cli import build_parser, config_from_args, format_table, main
from .execute import BACKENDS, chunks, run_sweep
from .files import (
    CSV_COLUMNS,
    CSV_METRICS,
    CSV_NAME,
    SUMMARY_NAME,
    SweepFolder,
    csv_columns,
    read_csv,
    write_csv,
    write_outputs,
    write_summary,
)
from .grid import (
    AXES,
    DEFAULT_CHUNK,
    DEFAULT_KI,
    DEFAULT_KP,
    DEFAULT_OUT,
    DEFAULT_WOB_KN,
    MAX_POINTS,
    PAPER_KW_KNS,
    SAMPLE_DT,
    SWEEP_BASELINES,
    GainRange,
    Panel,
    SweepConfig,
)
from .plots import FIG_CONSTANT, FIG_DYNAMIC, plot_maps
from .points import STATUS_BAD_J, STATUS_ERROR, STATUS_NONFINITE, STATUS_OK, evaluate_points
from .result import CONTOUR_LEVELS, SweepResult, paper_optimum

__all__ = [
    "GainRange", "Panel", "SweepConfig", "SweepResult", "SweepFolder", "evaluate_points", "run_sweep", "chunks",
    "paper_optimum", "read_csv", "write_csv", "write_summary", "write_outputs", "plot_maps", "format_table",
    "build_parser", "config_from_args", "main", "BACKENDS", "CONTOUR_LEVELS", "DEFAULT_WOB_KN", "DEFAULT_KP",
    "DEFAULT_KI", "DEFAULT_OUT", "DEFAULT_CHUNK", "SAMPLE_DT", "MAX_POINTS", "PAPER_KW_KNS", "CSV_NAME",
    "SUMMARY_NAME", "FIG_CONSTANT", "FIG_DYNAMIC", "CSV_METRICS", "CSV_COLUMNS", "STATUS_OK", "STATUS_NONFINITE",
    "STATUS_BAD_J", "STATUS_ERROR", "AXES", "SWEEP_BASELINES", "csv_columns",
]
