"""drill_env: torsional stick-slip of oil-well drillstrings (Monteiro & Trindade 2017) as a Gymnasium env.

Importing the package registers ``DrillString-v0`` (single env ``drill_env.env:DrillStringEnv`` and native
vector env ``drill_env.vector_env:DrillStringVectorEnv``), so that ``gymnasium.make("DrillString-v0")`` and
``gymnasium.make_vec("DrillString-v0", num_envs=N)`` work; ``gymnasium.make("drill_env:DrillString-v0")``
imports it on the fly. The import is light: the env modules (numba kernel) load on first use.
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "DrillString-v0"
#: 100 s at the default 10 ms control tick.
MAX_EPISODE_STEPS = 10_000

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="drill_env.env:DrillStringEnv",
        vector_entry_point="drill_env.vector_env:DrillStringVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = ["ENV_ID", "MAX_EPISODE_STEPS"]
