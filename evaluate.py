"""Evaluate policies side by side on DrillString-v0 or DrillStringRig-v0: classical baselines and agents.

    python evaluate.py --policy pi dynwob agents/pretrained/sac --out results/eval_demo
    python evaluate.py --env DrillStringRig-v0 --policy pi dynwob softspeed --episodes 25 --randomize
    python evaluate.py --suite rig-test --policy dynwob-tuned my_package.module:MyPolicy   (drill_env.protocol)
    python evaluate.py --scoreboard [...]        (python -m evaluation.scoreboard)

The thin entry point of :mod:`evaluation.cli` (``--help`` lists the options; the module docstring says what is
written and the exit codes): policy resolution, the plan and the batched episodes live in :mod:`evaluation`.
"""

import sys

from evaluation.cli import main

if __name__ == "__main__":
    sys.exit(main())
