import sys

from evaluation.scoreboard import main

sys.exit(main(prog="python -m agents.scoreboard"))
