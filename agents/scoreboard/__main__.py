import sys

from agents.scoreboard.cli import main

sys.exit(main())
