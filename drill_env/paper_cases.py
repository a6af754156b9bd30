"""The main job: reproduce the paper's cases and its Figure 6 with the fast kernel.

    python -m drill_env.paper_cases [--out results] [--reference]   (alias: python -m drill_env.demo)

Prints a table of Table 3 and section 4.3 (J ours vs the paper's) and writes under ``--out``:
``paper_cases.md`` / ``paper_cases.csv`` (the table) and ``figure6.png`` (K_p = 200 N m s, K_i = 100 N m,
120 kN, 100 rpm: sustained stick-slip). With ``--reference`` the slow scipy integrator runs every case too
(about a minute) and its J is added to the table. ``--out`` is checked before the work starts, and the three
files are written together at the end (all replaced or, on an error or Ctrl-C, none).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

from .cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, CLIError, HelpFormatter, OneLineErrorParser, print_error
from .files import atomic_outputs, check_output_dir, remove_stale_temps
from .paper import PAPER_CASES
from .params import Controller, Scenario
from .simulate import simulate, warm_up

#: Relative tolerance on J against the paper (issue 2's fidelity target).
FIDELITY_REL = 0.12
FIGURE6 = (Scenario(wob_kn=120.0, rpm=100.0), Controller(kp=200.0, ki=100.0))


def paper_table(with_reference: bool = False) -> tuple[list[dict], float]:
    """J of every paper case with the fast kernel (and the reference on request): one dict per case, and
    the kernel's wall time, s."""
    sc = [Scenario(wob_kn=c.wob_kn, rpm=c.rpm) for c in PAPER_CASES]
    co = [Controller(kp=c.kp, ki=c.ki, kw_kns=c.kw_kns) for c in PAPER_CASES]
    fast = simulate(sc, co)
    m = fast.metrics()
    rows = []
    for i, c in enumerate(PAPER_CASES):
        j = float(m["J"][i])
        row = {
            "case": c.label,
            "wob_kn": c.wob_kn,
            "kp": c.kp,
            "ki": c.ki,
            "kw_kns": c.kw_kns,
            "J_paper": c.J_paper,
            "J": j,
            "rel_diff": (j - c.J_paper) / c.J_paper,
            "stick_fraction": float(m["stick_fraction"][i]),
            "max_bit_rpm": float(m["max_bit_rpm"][i]),
            "max_torque_knm": float(m["max_torque_knm"][i]),
            "mean_wob_kn": float(m["mean_wob_kn"][i]),
        }
        if with_reference:
            ref = simulate(sc[i], co[i], integrator="reference").metrics()
            row["J_reference"] = float(ref["J"][0])
        rows.append(row)
    return rows, fast.wall_s


def format_table(rows: list[dict]) -> str:
    ref = "J_reference" in rows[0]
    head = "| case | WOB (kN) | Kp (N m s) | Ki (N m) | Kw (kN s/rad) | J paper (%) | J ours (%) | rel. diff |"
    sep = "|---|---:|---:|---:|---:|---:|---:|---:|"
    if ref:
        head += " J reference (%) |"
        sep += "---:|"
    head += " max bit rpm | max torque (kN m) | within 12 % |"
    sep += "---:|---:|:---:|"
    lines = [head, sep]
    for r in rows:
        line = (f"| {r['case']} | {r['wob_kn']:g} | {r['kp']:g} | {r['ki']:g} | {r['kw_kns']:g} | "
                f"{100 * r['J_paper']:.1f} | {100 * r['J']:.2f} | {100 * r['rel_diff']:+.1f} % |")
        if ref:
            line += f" {100 * r['J_reference']:.2f} |"
        ok = "yes" if abs(r["rel_diff"]) <= FIDELITY_REL else "**no**"
        line += f" {r['max_bit_rpm']:.0f} | {r['max_torque_knm']:.1f} | {ok} |"
        lines.append(line)
    return "\n".join(lines)


PROG = "python -m drill_env.paper_cases"
OUTPUT_NAMES = ("paper_cases.md", "paper_cases.csv", "figure6.png")


class _Formatter(HelpFormatter, argparse.RawDescriptionHelpFormatter):
    """The shared help style (defaults shown), with the module docstring kept as written."""


def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(prog=PROG, description=__doc__, formatter_class=_Formatter)
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output folder (created; its paper_cases.md, paper_cases.csv and figure6.png are replaced)")
    p.add_argument("--reference", action="store_true", help="also run the slow scipy reference on every case")
    return p


def run(argv=None) -> list[Path]:
    """Parse, check ``--out`` before any work, run every case, then write the three files as one set."""
    args = build_parser().parse_args(argv)
    out = check_output_dir(args.out, "--out", create=True)
    for name in OUTPUT_NAMES:
        if (out / name).is_dir():
            raise CLIError(f"--out {args.out}: {out / name} is a folder, where the demo writes a file")

    t0 = time.perf_counter()
    warm_up()
    print(f"kernel ready in {time.perf_counter() - t0:.1f} s (numba compiles once, then loads from its cache)")
    rows, wall = paper_table(args.reference)
    table = format_table(rows)
    print(f"\nMonteiro & Trindade (2017), Table 3 and section 4.3, omega_ref = 100 rpm, 100 s "
          f"({len(rows)} runs in {wall:.2f} s):\n")
    print(table)

    from .render import plot_response

    traj = simulate(*FIGURE6)
    m = traj.metrics()
    title = (f"Figure 6 case: 120 kN, 100 rpm, Kp 200 N m s, Ki 100 N m -- J = {100 * m['J'][0]:.1f} %, "
             f"bit peak {m['max_bit_rpm'][0]:.0f} rpm, stuck {100 * m['stick_fraction'][0]:.0f} % of the time")
    paths = [out / name for name in OUTPUT_NAMES]
    remove_stale_temps(paths)  # of a run killed while it wrote them
    with atomic_outputs(paths) as (md, csv_tmp, png):  # all three files or none
        md.write_text(table + "\n")
        with open(csv_tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        plot_response(traj, png, title=title)
    print(f"\nFigure 6 case: J = {100 * m['J'][0]:.1f} %, max bit speed {m['max_bit_rpm'][0]:.0f} rpm "
          f"({m['max_bit_rpm'][0] / 100:.2f} x target), stuck {100 * m['stick_fraction'][0]:.1f} % of the time")
    print("wrote " + ", ".join(str(p) for p in paths))
    return paths


def main(argv=None) -> int:
    """The CLI; returns the exit status (0 ok, 2 bad input, 130 interrupted: then nothing is written)."""
    try:
        run(argv)
    except (CLIError, ValueError) as exc:
        print_error(PROG, str(exc).splitlines()[0])
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print_error(PROG, "interrupted; no file was written")
        return EXIT_INTERRUPTED
    except OSError as exc:  # e.g. the disk filled up while writing: the older files are untouched
        print_error(PROG, f"cannot write the results: {exc}")
        return EXIT_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())
