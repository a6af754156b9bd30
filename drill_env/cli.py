"""What every command-line tool of the project shares: one error style, one help style, the exit codes,
a clean stop on signals. The file side (output checks before the work, atomic writes) is
:mod:`drill_env.files`.

Every CLI (``python -m drill_env.simulate``, ``python -m drill_env.paper_cases``, ``python -m baselines.sweep``,
``train.py``, ``evaluate.py``) builds its parser with :class:`OneLineErrorParser` and reports bad input
by raising :class:`CLIError` (or ``ValueError`` from the parameter validators) caught in its ``main``,
which prints exactly one line ``<prog>: error: <message>`` on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

#: Exit status of a CLI given bad input (argparse's convention).
EXIT_BAD_INPUT = 2
#: Exit status of a CLI whose run failed (e.g. a simulation went non-finite) after valid input.
EXIT_FAILED = 1
#: Exit status of a CLI interrupted by Ctrl-C / SIGTERM (128 + SIGINT).
EXIT_INTERRUPTED = 130


class CLIError(Exception):
    """Bad input to a command-line tool: printed as one line, non-zero exit, no traceback."""


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show each flag's default, except empty ones (None, False, []) and ones the help text already gives."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        empty = d is None or d is False or (isinstance(d, list) and not d)  # (0 == False: test identity)
        if empty or action.default is argparse.SUPPRESS or "default" in text:
            return text
        return super()._get_help_string(action)


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse that reports a bad flag as one ``prog: error: ... (see --help)`` line, no usage block, exit 2.

    Abbreviated long options are off (``--time`` is not taken for ``--timesteps``) and defaults are shown
    by :class:`HelpFormatter` unless another ``formatter_class`` is given.
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, error_line(self.prog, f"{message} (see --help)") + "\n")


def error_line(prog: str, message: str) -> str:
    """The one error line every CLI prints: ``prog: error: message``."""
    return f"{prog}: error: {message}"


def print_error(prog: str, message: str) -> None:
    print(error_line(prog, message), file=sys.stderr)


# --------------------------------------------------------------------------------------------------
# flag values checked against the one table of ranges (drill_env.params.LIMITS)


def limited(key: str):
    """An argparse ``type`` parsing a float inside ``LIMITS[key]``; argparse names the flag in its error.

    ``--rpm 0.01`` -> ``prog: error: argument --rpm: 0.01 is out of range; allowed: [10, 300] rpm``.
    """
    from .params import LIMITS

    limit = LIMITS[key]

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if value not in limit:
            raise argparse.ArgumentTypeError(f"{text} is out of range; allowed: {limit}")
        return value

    parse.__name__ = key  # argparse says "invalid <name> value" if parse raised something else
    return parse


class StopFlag:
    """While installed, the first SIGINT (Ctrl-C) or SIGTERM (``kill``) sets :attr:`requested` (and
    :attr:`signal_name`) so that a long job can stop cleanly at its next safe point; a second one raises
    KeyboardInterrupt at once. Used by the trainers (SB3 and CMA-ES)."""

    def __init__(self, signals: tuple[int, ...] | None = None):
        import signal

        self.requested = False
        self.signal_name = ""
        self._signals = (signal.SIGINT, signal.SIGTERM) if signals is None else tuple(signals)
        self._previous: dict = {}

    def install(self) -> StopFlag:
        import signal

        for s in self._signals:
            self._previous[s] = signal.signal(s, self._handler)
        return self

    def uninstall(self) -> None:
        import signal

        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous.clear()

    def _handler(self, signum, frame) -> None:
        import signal

        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        self.signal_name = signal.Signals(signum).name

    def __call__(self) -> bool:
        return self.requested


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within the block SIGTERM (``kill``, a batch scheduler's stop) raises KeyboardInterrupt like Ctrl-C, so
    that a tool keeps what finished (outside the main thread, where no handler can be set: nothing)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def guarded_main(prog: str, fn, *args, interrupted: str = "interrupted; nothing saved") -> int:
    """``fn(*args)`` as a CLI's main: a CLIError is one error line (exit 2), a KeyboardInterrupt -- Ctrl-C or
    SIGTERM (:func:`sigterm_as_interrupt`), the project's one interrupt path -- one line (exit 130); anything
    else propagates."""
    try:
        with sigterm_as_interrupt():
            return fn(*args)
    except CLIError as exc:
        print_error(prog, str(exc))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{prog}: {interrupted}", file=sys.stderr)
        return EXIT_INTERRUPTED


def law_choices() -> dict:
    """``--law`` of the CLIs: "paper" -> None (the paper's rule, ``BitRockLaw(source="auto")``: Table 2 at a
    constant WOB_ref in Table 2, eq. 6 otherwise), "eq6" and "table2" -> that law for every run."""
    from .params import BitRockLaw

    return {"paper": None, "eq6": BitRockLaw(source="eq6"), "table2": BitRockLaw(source="table2")}

__all__ = [
    "CLIError", "HelpFormatter", "OneLineErrorParser", "error_line", "print_error", "EXIT_BAD_INPUT",
    "EXIT_INTERRUPTED", "EXIT_FAILED", "limited", "StopFlag", "sigterm_as_interrupt", "guarded_main", "law_choices",
]
