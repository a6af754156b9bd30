"""``python -m drill_env.simulate``: the command line of :mod:`drill_env.simulate_cli`."""

import sys

from drill_env.simulate_cli import main

sys.exit(main())
