"""The scoreboard: every shipped agent against every classical baseline, in one Markdown report with plots
(``python -m evaluation.scoreboard``, also ``python evaluate.py --scoreboard``; ``--help`` says what it runs).

- :mod:`evaluation.scoreboard.discover`: the shipped agents (trained-on env, warm start) and the training-seed
  runs ``<algo>_seed<k>`` with their ``timing.json``
- :mod:`evaluation.scoreboard.runs`: the plans (v0 at the paper's WOBs, the rig nominal and randomized) and
  their episodes through :mod:`evaluation.plan` (randomized episodes batched on the native vector env)
- :mod:`evaluation.scoreboard.stats`: mean / IQM with 95 % stratified bootstrap intervals (``rliable``)
- :mod:`evaluation.scoreboard.board`: the numbers (best classical baseline per WOB, ratios, seed spread, headline)
- :mod:`evaluation.scoreboard.render`: the report, its tables (:func:`agent_table` for the README), CSV, plots
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .render import agent_table


def load_board(path: str | Path = "results/scoreboard/scoreboard.json") -> dict[str, Any]:
    """A written ``scoreboard.json`` (for :func:`agent_table`)."""
    return json.loads(Path(path).read_text())


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """The command line (``prog``: how errors and the recorded command name it)."""
    from .cli import PROG
    from .cli import main as _main

    return _main(argv, prog or PROG)


__all__ = ["agent_table", "load_board", "main"]
