"""Deprecated alias (one release) of :mod:`evaluation.scoreboard`: ``python -m agents.scoreboard`` runs
``python -m evaluation.scoreboard``. The scoreboard compares agents with baselines, so it lives in the
evaluation layer above both; nothing here is imported by the library."""
