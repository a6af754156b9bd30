"""Train a learner on DrillString-v0 (or DrillStringRig-v0) in a run folder that can be resumed.

    python train.py --algo sac                          # agents/hyperparams/sac.yml, runs/sac_<time>
    python train.py --algo ppo -n 200000 --n-envs 8 --env-kwargs control_dt=0.1 wob_kn=140
    python train.py --algo cmaes --generations 50 --params popsize=12
    python train.py --resume runs/sac_20250101-120000   # continue from the latest checkpoint

The thin entry point of :mod:`agents.cli` (one parser for every learner; ``--help`` lists the options): SAC /
PPO are :mod:`agents.sb3.trainer` (its docstring says what a run folder holds and the exit codes), CMA-ES is
:mod:`agents.direct`.
"""

import sys

from agents.cli import main

if __name__ == "__main__":
    sys.exit(main())
