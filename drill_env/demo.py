"""Deprecated alias (one release) of :mod:`drill_env.paper_cases`, which reproduces the paper's cases and its
Figure 6: ``python -m drill_env.demo`` runs ``python -m drill_env.paper_cases``, and ``import drill_env.demo``
gives that module."""

import sys

from drill_env import paper_cases

if __name__ == "__main__":
    sys.exit(paper_cases.main())
else:
    sys.modules[__name__] = paper_cases
