"""Deprecated alias (one release) of :mod:`evaluation.baseline_table`: ``python -m baselines.table`` runs
``python -m evaluation.baseline_table``. The comparison table runs policies side by side, so it lives in the
evaluation layer above the baselines; nothing in :mod:`baselines` imports it."""

if __name__ == "__main__":
    import sys

    from evaluation.baseline_table import main

    sys.exit(main(prog="python -m baselines.table"))
