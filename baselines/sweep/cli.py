"""``python -m baselines.sweep``: flags, the run with its files, the printed table, exit status."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from drill_env.cli import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    CLIError,
    OneLineErrorParser,
    law_choices,
    print_error,
    sigterm_as_interrupt,
)
from drill_env.files import check_output_dir
from drill_env.params import LIMITS

from .execute import BACKENDS, run_sweep
from .files import CSV_NAME, SUMMARY_NAME, SweepFolder
from .grid import (
    AXES,
    DEFAULT_CHUNK,
    DEFAULT_FACTORS,
    DEFAULT_KI,
    DEFAULT_KP,
    DEFAULT_OUT,
    DEFAULT_WOB_KN,
    PAPER_KW_KNS,
    SWEEP_BASELINES,
    GainRange,
    SweepConfig,
    default_dt,
)
from .result import SweepResult

PROG = "python -m baselines.sweep"

__all__ = ["main", "build_parser", "config_from_args", "format_table", "PROG"]


def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(
        prog=PROG,
        description=(
            "Sweep the PI gains (K_p, K_i) of Monteiro & Trindade (2017) on a grid and map the deviation "
            "index J of eq. (5) -- the paper's Figures 7 (constant WOB) and 11/12 (constant vs dynamic "
            "WOB). Writes sweep.csv (rows appended as chunks finish), summary.json and contour PNGs to --out "
            "and prints a per-panel table. Exit status: 0 done, 1 failed, 2 bad input, 130 interrupted "
            "(Ctrl-C or SIGTERM: what finished is kept; --resume carries on)."
        ),
    )
    p.add_argument("--wob-kn", type=float, nargs="+", default=list(DEFAULT_WOB_KN), metavar="W",
                   help=f"target weights on bit WOB_ref, kN, one panel each (allowed {LIMITS['wob_kn']}, "
                        "the range of the eq. 6 fit)")
    p.add_argument("--rpm", type=float, default=100.0, metavar="RPM",
                   help=f"target rotary speed omega_ref, rpm (allowed {LIMITS['rpm']})")
    p.add_argument("--baseline", choices=SWEEP_BASELINES, default="pi",
                   help="what is swept: pi = the PI gains --kp, --ki on the fast kernel (the paper's maps); "
                        "softspeed = its detuning factors --impedance-factor (K_p = f Z) and --frequency-factor "
                        "(K_i = J_t (f omega_s)^2); ztorque = --impedance-factor (Z_g = f Z) and --highpass-factor "
                        "(omega_c = f omega_s). The industrial baselines are discrete-time policies, run through "
                        "the native vector env (one batched predict per tick, one parameter pair per sub-env)")
    p.add_argument("--kp", default=None, metavar="START:STOP:N",
                   help="proportional gain grid K_p, N m s: N >= 2 evenly spaced values from START to STOP, "
                        f"inside {LIMITS['kp']} (--baseline pi; default {DEFAULT_KP})")
    p.add_argument("--ki", default=None, metavar="START:STOP:N",
                   help="integral gain grid K_i, N m: N >= 2 evenly spaced values from START to STOP, "
                        f"inside {LIMITS['ki']} (--baseline pi; default {DEFAULT_KI})")
    p.add_argument("--impedance-factor", default=None, metavar="START:STOP:N",
                   help="--baseline softspeed / ztorque: grid of the factor on the string impedance Z, "
                        f"inside {LIMITS['detuning_factor']} (default {DEFAULT_FACTORS['softspeed'][0]})")
    p.add_argument("--frequency-factor", default=None, metavar="START:STOP:N",
                   help="--baseline softspeed: grid of the factor on omega_s where Z_top is real, inside "
                        f"{LIMITS['detuning_factor']} (default {DEFAULT_FACTORS['softspeed'][1]})")
    p.add_argument("--highpass-factor", default=None, metavar="START:STOP:N",
                   help="--baseline ztorque: grid of the high-pass cut-off over omega_s, inside "
                        f"{LIMITS['detuning_factor']} and below the low-pass cut-off "
                        f"(default {DEFAULT_FACTORS['ztorque'][1]})")
    p.add_argument("--kw", nargs="+", default=None, metavar="K",
                   help="dynamic-WOB gain K_w of eq. (4), kN s/rad: one value for all WOB or one per WOB; "
                        "0 = constant WOB only, > 0 = constant and dynamic panels side by side; "
                        "'paper' = the paper's choice per WOB (section 4.3), "
                        + ", ".join(f"{k:g} kN: {v:g}" for k, v in PAPER_KW_KNS.items())
                        + f" (allowed {LIMITS['kw_kns']}; default: 0)")
    p.add_argument("--t-end", type=float, default=100.0, metavar="S",
                   help=f"simulated time per grid point, s (allowed {LIMITS['t_end']}, a multiple of 0.01 s; "
                        "J is averaged over [0, t_end]: eq. 5, tau = 0)")
    p.add_argument("--initial-rpm", type=float, default=70.0, metavar="RPM",
                   help="speed of the free-rotating string when the bit touches the rock, rpm "
                        f"(allowed {LIMITS['initial_rpm']})")
    p.add_argument("--dt", type=float, default=None, metavar="S",
                   help=f"fixed step of the fast kernel, s (default: the kernel's, now {default_dt():g} s)")
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local: this machine (the kernel uses every core); ray: chunks as Ray tasks")
    p.add_argument("--ray-address", metavar="ADDR", default=None,
                   help="address of an existing Ray cluster (e.g. 'auto' or 'ray://head:10001'); "
                        "default: start a local Ray instance")
    p.add_argument("--ray-num-cpus", type=int, default=None, metavar="N",
                   help="CPUs of the local Ray instance (default: this machine's CPU count)")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, metavar="N",
                   help="grid points per batch call / Ray task / CSV append (progress and Ctrl-C granularity)")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help="output folder (created; an older sweep's files in it are replaced when the first "
                        "points finish)")
    p.add_argument("--resume", action="store_true",
                   help="carry on with the sweep in --out (interrupted or killed): the points already in its "
                        "sweep.csv are kept and skipped; the flags must give the same sweep (--chunk and "
                        "--backend may differ)")
    p.add_argument("--law", choices=tuple(LAWS), default="paper",
                   help="bit-rock law of every panel: 'paper' = the paper's protocol (Table 2 at constant WOB, "
                        "eq. 6 for dynamic WOB: constant and dynamic panels then differ in law as well), 'eq6' = "
                        "eq. (6) of the instantaneous WOB in every panel (one law: the fair constant-vs-dynamic "
                        "comparison, and the env's law), 'table2' = Table 2 (constant-WOB panels only)")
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


LAWS = law_choices()  #: ``--law`` choices (drill_env.cli.law_choices; None = the paper's protocol)


def _axes(args: argparse.Namespace) -> tuple[GainRange, GainRange]:
    """The two grid axes of the baseline swept (``ValueError`` for a flag of another baseline)."""
    baseline = getattr(args, "baseline", "pi")
    names = [a[0] for a in AXES[baseline]]
    flags = {"kp": args.kp, "ki": args.ki, "impedance_factor": getattr(args, "impedance_factor", None),
             "frequency_factor": getattr(args, "frequency_factor", None),
             "highpass_factor": getattr(args, "highpass_factor", None)}
    for name, value in flags.items():
        if value is not None and name not in names:
            owners = [b for b, ax in AXES.items() if name in (ax[0][0], ax[1][0])]
            raise ValueError(f"--{name.replace('_', '-')} is swept with --baseline {' or '.join(owners)}, not "
                             f"{baseline} (its axes: --{names[0].replace('_', '-')}, --{names[1].replace('_', '-')})")
    defaults = (DEFAULT_KP, DEFAULT_KI) if baseline == "pi" else DEFAULT_FACTORS[baseline]
    units = ("N m s", "N m") if baseline == "pi" else ("", "")
    return tuple(GainRange.parse(flags[n] or d, f"--{n.replace('_', '-')}", u)
                 for n, d, u in zip(names, defaults, units, strict=True))


def config_from_args(args: argparse.Namespace) -> SweepConfig:
    kp, ki = _axes(args)
    return SweepConfig(
        wob_kn=tuple(args.wob_kn),
        rpm=args.rpm,
        kp=kp,
        ki=ki,
        kw_kns=_parse_kw(args.kw or ["0"], args.wob_kn),
        t_end=args.t_end,
        initial_rpm=args.initial_rpm,
        dt=args.dt,
        chunk=args.chunk,
        law=LAWS[args.law],
        baseline=getattr(args, "baseline", "pi"),
    )


_RANGE_FLAGS = ("--kp", "--ki", "--impedance-factor", "--frequency-factor", "--highpass-factor")


def _join_negative_ranges(argv: list[str]) -> list[str]:
    """``--kp -5:10:3`` -> ``--kp=-5:10:3``: argparse would take ``-5:10:3`` for an option and say
    "expected one argument"; joined, a negative gain gets the range error."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if a in _RANGE_FLAGS and nxt[:1] == "-" and (nxt[1:2].isdigit() or nxt[1:2] == "."):
            out.append(f"{a}={nxt}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def _pct(v, w: int) -> str:
    """A fraction as percent in ``w`` characters ("-" for None: a split undefined on a short horizon)."""
    return f"{100 * v:>{w}.2f}" if v is not None else f"{'-':>{w}}"


def _num(v, w: int) -> str:
    return f"{v:>{w}.2f}" if v is not None else f"{'-':>{w}}"


def format_table(summary: dict) -> str:
    """The per-panel summary table (J in percent; the optimum's J split: J_start over the first 5 s, J_steady
    over t >= 20 s, the share of J from the first 5 s; :func:`drill_env.metrics.j_split`)."""
    x, y = summary.get("axes") or ("kp", "ki")
    hx, hy = ("Kp*[Nms]", "Ki*[Nm]") if (x, y) == ("kp", "ki") else (f"{x}*", f"{y}*")
    wx, wy = max(9, len(hx)), max(8, len(hy))
    head = (f"{'WOB[kN]':>7} {'Kw[kNs/rad]':>11} {'mode':<8} {'law':<6} {hx:>{wx}} {hy:>{wy}} {'J*[%]':>7} "
            f"{'Jstart[%]':>9} {'Jsteady[%]':>10} {'share':>5} "
            f"{'A(J<10%)':>8} {'A(J<20%)':>8} {'failed':>6} {'wall[s]':>7}  paper (Kp, Ki, J%)")
    lines = [head, "-" * len(head)]
    fx = ".1f" if x == "kp" else ".3g"
    for p in summary["panels"]:
        o = p["optimum"]
        opt = (f"{o[x]:>{wx}{fx}} {o[y]:>{wy}{fx}} {100 * o['J']:>7.2f} {_pct(o.get('J_start'), 9)} "
               f"{_pct(o.get('J_steady'), 10)} {_num(o.get('J_start_share'), 5)}" if o
               else f"{'-':>{wx}} {'-':>{wy}} {'-':>7} {'-':>9} {'-':>10} {'-':>5}")
        paper = p.get("paper")
        ref = f"  {paper['kp']:g}, {paper['ki']:g}, {100 * paper['J']:.1f}" if paper else "  -"
        if paper and paper.get("J_rel_diff") is not None:
            ref += f"  (J {100 * paper['J_rel_diff']:+.1f} % rel.)"
        done = "" if p["complete"] else f"  [{p['n_done']}/{p['n_points']} done]"
        lines.append(f"{p['wob_kn']:>7g} {p['kw_kns']:>11g} {p['mode']:<8} {p.get('law', '-'):<6} {opt} "
                     f"{p['area_J_lt_10']:>8.3f} {p['area_J_lt_20']:>8.3f} {p['n_failed']:>6d} "
                     f"{p['wall_s']:>7.1f}{ref}{done}")
    return "\n".join(lines)


def _prepare(args: argparse.Namespace, extra: dict) -> tuple[SweepConfig, SweepFolder, SweepResult]:
    """Everything that can be wrong with the input, checked before any simulation (CLIError/ValueError)."""
    config = config_from_args(args)
    if args.backend != "ray" and (args.ray_address or args.ray_num_cpus is not None):
        raise ValueError("--ray-address and --ray-num-cpus need --backend ray")
    if args.ray_num_cpus is not None and args.ray_num_cpus < 1:
        raise ValueError(f"--ray-num-cpus {args.ray_num_cpus} is out of range; allowed: integer >= 1")
    if args.backend == "ray":
        from .ray_backend import require_ray

        require_ray()
    out = check_output_dir(args.out, "--out", create=True)
    folder = SweepFolder(out, extra)
    folder.check()
    result = folder.load(config, args.backend) if args.resume else None
    if args.resume:
        if result is None:
            print(f"--resume: no sweep in {out} yet; starting it", file=sys.stderr)
        else:
            print(f"--resume: {result.n_done} of {config.n_points} points already in {out / CSV_NAME}",
                  file=sys.stderr)
    return config, folder, result or SweepResult.empty(config, args.backend)


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI; returns the exit code (0 ok, 1 run failed, 2 bad arguments, 130 interrupted)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(_join_negative_ranges(argv))
    with sigterm_as_interrupt():  # SIGTERM stops as Ctrl-C does, from the start (the one interrupt path)
        return _run(args, argv)


def _run(args, argv: list[str]) -> int:
    extra = {"command": " ".join([PROG, *argv])}
    try:
        config, folder, result = _prepare(args, extra)
    except (CLIError, ValueError, ImportError) as exc:
        print_error(PROG, str(exc).splitlines()[0])
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print_error(PROG, f"interrupted before the sweep started; {args.out} is unchanged")
        return EXIT_INTERRUPTED
    out = folder.out
    what = "" if config.baseline == "pi" else f" of {config.baseline} ({config.axes[0]} x {config.axes[1]}, vector env)"
    print(f"sweep{what}: {len(config.panels)} panels x {config.kp.n} x {config.ki.n} = {config.n_points} "
          f"simulations of {config.t_end:g} s, backend {args.backend} -> {out}", file=sys.stderr)
    try:
        result = run_sweep(config, backend=args.backend, ray_address=args.ray_address,
                           ray_num_cpus=args.ray_num_cpus, progress=not args.no_progress,
                           on_chunk=folder.append, resume=result)
    except (ValueError, ImportError) as exc:
        print_error(PROG, str(exc).splitlines()[0])
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 -- e.g. the Ray cluster cannot be reached or reached no task
        if args.backend != "ray" and not isinstance(exc, (OSError, RuntimeError)):
            raise
        print_error(PROG, f"{type(exc).__name__}: {exc}".splitlines()[0])
        return EXIT_FAILED
    finally:
        folder.close()
    if result.n_done == result.n_resumed and (result.interrupted or result.error):
        print_error(PROG, f"{result.error or 'interrupted'} before any point finished; {out} is unchanged")
        return EXIT_FAILED if result.error else EXIT_INTERRUPTED
    try:
        try:
            summary = folder.finish(result, plots=not args.no_plots)
        except KeyboardInterrupt:  # a second Ctrl-C while plotting: keep the data, skip the figures
            result.interrupted = True
            summary = folder.finish(result, plots=False)
    except OSError as exc:
        print_error(PROG, f"cannot write the results in {out}: {exc} (the points that finished are in "
                          f"{out / CSV_NAME}; --resume carries on)")
        return EXIT_FAILED
    print(format_table(summary))
    print(f"{result.n_done}/{result.done.size} simulations in {result.wall_s:.1f} s "
          f"({summary['per_sim_ms'] or float('nan'):.2f} ms each), {result.n_failed} failed; "
          f"files in {out}: {', '.join([CSV_NAME, SUMMARY_NAME, *summary['files']['figures']])}")
    if result.error:
        print_error(PROG, f"{result.error} (kept {result.n_done} of {result.done.size} points in {out}; "
                          "--resume carries on)")
        return EXIT_FAILED
    if result.interrupted:
        print(f"interrupted: kept {result.n_done} of {result.done.size} points in {out} (--resume carries on)",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0
