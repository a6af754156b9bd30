import sys

from evaluation.scoreboard.cli import main

sys.exit(main())
