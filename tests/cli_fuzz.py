"""Fuzzing a CLI's parsing and validation (issue 21): ``main(argv)`` in-process with hypothesis-drawn flags and
values (numbers in and out of :data:`drill_env.params.LIMITS`, NaN, inf, strings, missing values, hostile
files), the work function replaced by one that stops at once. Every outcome must be acceptance (the work
reached) or one ``error:`` line with exit status 2 -- never a traceback."""

from __future__ import annotations

import argparse
import contextlib
import os
import zipfile
from pathlib import Path

from conftest import run_main
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drill_env.params import LIMITS

#: flags never fuzzed: they would reach outside the test (a Ray cluster, a GPU, imported modules, --help, the
#: scoreboard's real work behind evaluate.py --scoreboard)
SKIP = {"help", "backend", "ray_address", "ray_cpus", "ray_num_cpus", "device", "gym_packages", "torch_threads",
        "scoreboard"}


class Reached(BaseException):
    """Raised by the stubbed work function: the CLI accepted its input."""


def reached(*args, **kwargs):
    raise Reached


def hostile_files(root: Path) -> list[str]:
    """Paths a user may give by mistake: corrupt JSON / YAML / zip, a folder with a corrupt config.yml or a
    policy.json of the wrong shape or with NaN, a plain file, a missing path."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "bad.json").write_text("{not json")
    (root / "list.json").write_text("[]")
    (root / "bad.yml").write_text("a: [1, 2\n")
    (root / "bad.zip").write_bytes(b"PK\x03\x04 not a zip")
    with zipfile.ZipFile(root / "empty.zip", "w"):
        pass
    (root / "file").write_text("x")
    run = root / "run"
    run.mkdir(exist_ok=True)
    (run / "config.yml").write_text("algo: [\n")
    pol = root / "pol"
    pol.mkdir(exist_ok=True)
    (pol / "policy.json").write_text('{"class": "linear", "params": [NaN, 1.0]}')
    (pol / "config.yml").write_text("- just\n- a list\n")
    return [str(p) for p in (root / "bad.json", root / "list.json", root / "bad.yml", root / "bad.zip",
                             root / "empty.zip", root / "file", run, pol, root / "missing", root / "file" / "sub")]


def _numbers(key: str | None):
    """Strings of numbers for a flag: inside LIMITS[key] (when the flag has one), outside it, and odd ones."""
    odd = st.sampled_from(["nan", "NaN", "inf", "-inf", "1e400", "-1", "0", "1", "3", "0.005", "1e-9", "100",
                           "2.5", "-0", "abc", "", " ", "1,2", "0x10", "None", "True", "[1, 2]", "{a: 1}"])
    if key is None or key not in LIMITS:
        return odd
    lim = LIMITS[key]
    lo = -1e6 if lim.lo is None else lim.lo
    hi = 1e6 if lim.hi is None else min(lim.hi, lo + 1e6)
    inside = st.floats(lo, hi, allow_nan=False).map(lambda v: f"{v:g}")
    outside = st.sampled_from([f"{lo - 1:g}", f"{hi * 2 + 1:g}", f"{lo:g}", f"{hi:g}"])
    return st.one_of(inside, outside, odd)


KV = st.sampled_from(["wob_kn=nan", "t_end=abc", "t_end=0.005", "control_dt=0", "rpm=1e9", "randomize=[1,2]",
                      "friction_source=bogus", "obs_mode=full", "no_equals", "=1", "a=", "initial_rpm=-5",
                      "train_scenarios={wob_kn: [500], rpm: [100]}", "popsize=nan", "sigma0=abc", "{", "t_end=2",
                      "sensor_delay_ticks=-1", "wob_kn=[100,100]", "learning_rate=-1", "policy_kwargs={"])


def _flag_values(action: argparse.Action, files: list[str]):
    key = action.dest
    if action.choices is not None:
        single = st.one_of(st.sampled_from([str(c) for c in action.choices]), st.sampled_from(["bogus", ""]))
    elif any(w in key for w in ("out", "dir", "resume", "report", "plot", "render", "init", "agents", "seed_runs",
                                "from_sweeps", "policy")):
        single = st.one_of(st.sampled_from(files), _numbers(None))
    elif key in ("env_kwargs", "params", "randomize"):
        single = st.one_of(KV, _numbers(None))
    else:
        single = st.one_of(_numbers(key), st.sampled_from(files[:2]))
    if action.nargs == 0:
        return st.just([])
    if action.nargs in ("+", "*"):
        return st.lists(single, min_size=0 if action.nargs == "*" else 1, max_size=3)
    if isinstance(action.nargs, int):
        return st.lists(single, min_size=action.nargs, max_size=action.nargs)
    return st.one_of(single.map(lambda v: [v]), st.just([]))  # [] : the value is missing


def argv_strategy(parser: argparse.ArgumentParser, files: list[str]):
    actions = [a for a in parser._actions if a.option_strings and a.dest not in SKIP
               and not isinstance(a, argparse._HelpAction)]
    one = st.sampled_from(actions).flatmap(
        lambda a: _flag_values(a, files).map(lambda vs, a=a: [a.option_strings[-1], *vs]))
    return st.lists(one, max_size=5).map(lambda parts: [x for p in parts for x in p])


class FuzzReport:
    """What a fuzz run saw: examples, accepted, refused (one line, exit 2)."""

    def __init__(self):
        self.examples = self.accepted = self.refused = 0


def check_outcome(main, argv: list[str], report: FuzzReport, codes=(2,)) -> None:
    report.examples += 1
    try:
        p = run_main(main, *argv)
    except Reached:
        report.accepted += 1
        return
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip() and "warning:" not in ln
             and "Warning" not in ln and "logger." not in ln]
    if p.returncode == 0:
        report.accepted += 1
        return
    assert "Traceback" not in p.stderr, (argv, p.stderr)
    assert p.returncode in codes, (argv, p.returncode, p.stderr)
    assert len(lines) == 1 and "error:" in lines[0], (argv, p.stderr)
    report.refused += 1


def fuzz(main, parser, base_argv: list[str], tmp_path: Path, max_examples: int = 150, codes=(2,)) -> FuzzReport:
    """Run ``max_examples`` hypothesis examples of ``main(base_argv + fuzzed flags)``; the report."""
    max_examples = int(os.environ.get("FUZZ_EXAMPLES", max_examples))  # a longer hunt: FUZZ_EXAMPLES=2000
    files = hostile_files(tmp_path / "hostile")
    report = FuzzReport()

    @settings(max_examples=max_examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(argv_strategy(parser, files))
    def run(extra):
        check_outcome(main, [*base_argv, *extra], report, codes)

    # a fuzzed relative --out such as "nan" is a valid folder name: create it in the test's folder, not the repo's
    cwd = tmp_path / "cwd"
    cwd.mkdir(exist_ok=True)
    with contextlib.chdir(cwd):
        run()
    print(f"fuzz: {report.examples} examples, {report.accepted} accepted, {report.refused} refused")
    return report
