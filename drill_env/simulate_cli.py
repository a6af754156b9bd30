"""``python -m drill_env.simulate``: one simulation from the command line, its metrics as a table or JSON.

    python -m drill_env.simulate --wob-kn 120 --rpm 100 --kp 675 --ki 175 [--kw 1.4] [--t-end 100]
                                 [--law paper|eq6|table2] [--torque-max-knm 40] [--integrator fast|reference]
                                 [--json] [--plot out.png]

The simulation itself is :func:`drill_env.simulate.simulate` (called through the module, so that tests can
wrap it).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence

import numpy as np

from . import simulate as _sim
from .cli import law_choices
from .metrics import METRIC_NAMES, undefined_metrics
from .params import LIMITS, Actuators, BitRockLaw, Controller, Scenario
from .simulate import DEFAULT_DT, DEFAULT_SAMPLE_DT, Trajectories, warm_up

PROG = "python -m drill_env.simulate"
#: Exit status when stdout's reader closed the pipe early: 128 + SIGPIPE, the shell's status of such a tool.
EXIT_BROKEN_PIPE = 141


def build_parser() -> argparse.ArgumentParser:
    """The CLI's flags; every range is the shared one of :data:`drill_env.params.LIMITS`."""
    from .cli import OneLineErrorParser, limited

    p = OneLineErrorParser(
        prog=PROG,
        description=(
            "Simulate the PI-controlled drillstring of Monteiro & Trindade (2017) and print its metrics. "
            "Defaults are the paper's Figure 6 case (120 kN, 100 rpm, Kp 200 N m s, Ki 100 N m, 100 s, "
            "starting from free rotation at 70 rpm). Exit status: 0 ok, 1 the run went non-finite, "
            "2 bad input, 130 interrupted, 141 the output pipe closed early."
        ),
    )
    p.add_argument("--wob-kn", type=limited("wob_kn"), default=120.0, metavar="KN",
                   help=f"target weight on bit WOB_ref, kN, in {LIMITS['wob_kn']} (the range of the eq. 6 fit)")
    p.add_argument("--rpm", type=limited("rpm"), default=100.0, metavar="RPM",
                   help=f"target rotary speed omega_ref, in {LIMITS['rpm']}")
    p.add_argument("--kp", type=limited("kp"), default=200.0, metavar="KP",
                   help=f"proportional gain K_p, in {LIMITS['kp']}")
    p.add_argument("--ki", type=limited("ki"), default=100.0, metavar="KI",
                   help=f"integral gain K_i, in {LIMITS['ki']}")
    p.add_argument("--kw", type=limited("kw_kns"), default=0.0, metavar="KW",
                   help=f"dynamic-WOB gain K_w of eq. (4), in {LIMITS['kw_kns']} (0 = constant WOB)")
    p.add_argument("--t-end", type=limited("t_end"), default=100.0, metavar="S",
                   help=f"horizon, in {LIMITS['t_end']}; a whole multiple of the {DEFAULT_SAMPLE_DT:g} s sample "
                        "interval, or shorter than it (then one step: t_0 and t_end are the two samples)")
    p.add_argument("--initial-rpm", type=limited("initial_rpm"), default=70.0, metavar="RPM",
                   help=f"speed of the free-rotating string when the bit touches the rock, in "
                        f"{LIMITS['initial_rpm']}")
    p.add_argument("--law", choices=tuple(CLI_LAWS), default="paper",
                   help="bit-rock law: 'paper' = the paper's rule (Table 2 at a constant WOB_ref in Table 2, "
                        "eq. 6 for dynamic WOB or another WOB_ref), 'eq6' = eq. (6) of the instantaneous WOB "
                        "(the env's law, the same for every policy), 'table2' = Table 2 (constant WOB only)")
    p.add_argument("--torque-max-knm", type=limited("torque_max_knm"), default=DEFAULT_TORQUE_MAX_KNM,
                   metavar="KNM", help=f"top-drive rating: the PI torque is clipped to [0, this], in "
                                       f"{LIMITS['torque_max_knm']} (the env's default action range)")
    p.add_argument("--wob-max-kn", type=float, default=math.inf, metavar="KN",
                   help="ceiling of the dynamic WOB of eq. (4), kN (default: none, as in the paper)")
    p.add_argument("--integrator", choices=("fast", "reference"), default="fast",
                   help="compiled kernel, or the slow literal scipy solve_ivp (RK45, rtol 1e-3)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--plot", metavar="FILE",
                   help="write a Figure 6-style plot (speeds and torques vs time); its suffix picks the "
                        "format (.png, .pdf, .svg, ...; .png when it has none)")
    return p


CLI_LAWS = law_choices()  #: ``--law`` choices (drill_env.cli.law_choices)
#: The env's default top-drive rating (action +1), kN m: the CLI clips the PI torque the same way.
DEFAULT_TORQUE_MAX_KNM = 40.0


def _sampling(t_end: float) -> tuple[float, float]:
    """(sample_dt, dt) for a CLI horizon, or CLIError when t_end is not on the sampling grid."""
    from .cli import CLIError

    if t_end < DEFAULT_SAMPLE_DT:
        return t_end, min(DEFAULT_DT, t_end)
    n = round(t_end / DEFAULT_SAMPLE_DT)
    if not math.isclose(n * DEFAULT_SAMPLE_DT, t_end, rel_tol=1e-9):
        raise CLIError(f"--t-end {t_end:g}: must be a whole multiple of the {DEFAULT_SAMPLE_DT:g} s sample "
                       "interval (or shorter than it)")
    return DEFAULT_SAMPLE_DT, DEFAULT_DT


def _failure_time(traj: Trajectories) -> float | None:
    """Time of the first sample of system 0 that is not finite (None if every sample is)."""
    bad = ~np.isfinite(np.asarray(traj["omega_bit"])[0])
    return float(traj.t[np.argmax(bad)]) if bad.any() else None


def run_cli(argv: Sequence[str] | None = None) -> dict:
    """Parse ``argv``, simulate, write the plot, print the metrics; return the result mapping.

    Bad input raises :class:`drill_env.cli.CLIError` or ``ValueError`` (argparse errors exit by
    themselves), before any work. A run whose state went non-finite returns ``status`` "non-finite state"
    and an ``error`` line, prints its JSON (metrics null) with ``--json`` and writes no plot.
    """
    from .files import check_image_path, json_safe

    args = build_parser().parse_args(argv)
    scenario = Scenario(wob_kn=args.wob_kn, rpm=args.rpm, initial_rpm=args.initial_rpm, t_end=args.t_end)
    controller = Controller(kp=args.kp, ki=args.ki, kw_kns=args.kw, torque_min=0.0,
                            torque_max=args.torque_max_knm * 1e3)
    law = CLI_LAWS[args.law] or BitRockLaw()
    actuators = Actuators(wob_max_kn=args.wob_max_kn)
    law_used = "eq6" if law.uses_fit(args.wob_kn, controller.dynamic_wob) else "table2"
    sample_dt, dt = _sampling(args.t_end)
    plot = check_image_path(args.plot, "--plot") if args.plot else None
    if args.integrator == "fast":
        warm_up()
    traj = _sim.simulate(scenario, controller, law=law, actuators=actuators, t_end=args.t_end,
                    integrator=args.integrator, sample_dt=sample_dt, dt=dt)
    m = {k: float(v[0]) for k, v in traj.metrics(dt_window=args.t_end).items()}
    undefined = undefined_metrics(args.t_end)  # the J split of a short run: NaN (JSON null) by definition
    ok = traj.status[0] == 0 and all(math.isfinite(v) for k, v in m.items() if k not in undefined)
    result = {
        **m,
        "status": "ok" if ok else "non-finite state",
        "wob_kn": args.wob_kn,
        "rpm": args.rpm,
        "kp": args.kp,
        "ki": args.ki,
        "kw_kns": args.kw,
        "t_end": args.t_end,
        "integrator": args.integrator,
        "law": law_used,
        "torque_max_knm": args.torque_max_knm,
        "wob_max_kn": args.wob_max_kn if math.isfinite(args.wob_max_kn) else None,
        "wall_s": traj.wall_s,
    }
    if not ok:
        t_fail = _failure_time(traj)
        when = f" at t = {t_fail:g} s" if t_fail is not None else ""
        result["error"] = (f"the simulation went non-finite{when}, so it has no metrics"
                           f"{' and no plot was written' if plot is not None else ''} (the fast kernel's fixed "
                           "step is unstable for such gains); try smaller --kp/--ki or --integrator reference")
        if args.json:
            print(json.dumps(json_safe(result), allow_nan=False))
        return result
    if plot is not None:
        from .files import atomic_output
        from .render import plot_response

        with atomic_output(plot) as tmp:
            plot_response(traj, tmp, title=(
                f"WOB {args.wob_kn:g} kN, {args.rpm:g} rpm, Kp {args.kp:g}, Ki {args.ki:g}, Kw {args.kw:g}"
                f" -- J = {100 * m['J']:.1f} %"))
        result["plot"] = str(plot)
    if args.json:
        print(json.dumps(json_safe(result), allow_nan=False))
    else:
        print(f"{'metric':<18} value")
        print(f"{'J (%)':<18} {100 * m['J']:.2f}")
        for k in METRIC_NAMES[1:]:
            print(f"{k:<18} {'n/a (run too short)' if k in undefined else f'{m[k]:.4g}'}")
        print(f"{'wall_s':<18} {traj.wall_s:.4f}")
        if plot is not None:
            print(f"plot written to {plot}")
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI; returns the exit status (0 ok, 1 the run went non-finite, 2 bad input, 130 interrupted, 141 the
    output's reader closed the pipe, e.g. ``| head -c 300``: no message, no traceback).

    Every error is one line ``python -m drill_env.simulate: error: ...`` on stderr, with no traceback.
    """
    from .cli import sigterm_as_interrupt

    try:
        with sigterm_as_interrupt():  # SIGTERM stops as Ctrl-C does (the project's one interrupt path)
            code = _main(argv)
            sys.stdout.flush()  # a reader that closed early (``| head``) shows here, not at the interpreter's exit
        return code
    except KeyboardInterrupt:  # anywhere, the first imports of the CLI helpers included
        print(f"{PROG}: error: interrupted; nothing was written", file=sys.stderr)
        return 130  # drill_env.cli.EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader took what it wanted: stop quietly, as a tool killed by SIGPIPE does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
        return EXIT_BROKEN_PIPE


def _main(argv: Sequence[str] | None) -> int:
    from .cli import EXIT_BAD_INPUT, EXIT_FAILED, CLIError, print_error

    try:
        result = run_cli(argv)
    except (CLIError, ValueError) as exc:
        print_error(PROG, str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        return EXIT_BAD_INPUT
    except RuntimeError as exc:  # e.g. the reference integrator gave up
        print_error(PROG, f"the simulation failed: {exc}".splitlines()[0])
        return EXIT_FAILED
    if result["status"] != "ok":
        print_error(PROG, result["error"])
        return EXIT_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())
