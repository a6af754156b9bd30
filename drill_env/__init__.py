"""drill_env: torsional stick-slip of oil-well drillstrings (Monteiro & Trindade 2017) as a Gymnasium env.

Importing the package registers two ids, each with the single env ``drill_env.env:DrillStringEnv`` and the
native vector env ``drill_env.vector_env:DrillStringVectorEnv``:

* ``DrillString-v0`` -- the paper's ideal model (:data:`drill_env.presets.IDEAL`);
* ``DrillStringRig-v0`` -- the same with rig actuation, sensor noise and delay, and domain randomization
  (:data:`drill_env.presets.RIG`, documented value by value in :mod:`drill_env.presets`);
* ``DrillStringRig-v1`` -- Rig-v0 with the drive's anti-reverse: the table never turns backwards
  (:data:`drill_env.presets.RIG_V1`; see CHANGELOG.md). Rig-v0 stays for the agents trained on it.

``gymnasium.make(id)`` and ``gymnasium.make_vec(id, num_envs=N)`` then work;
``gymnasium.make("drill_env:DrillString-v0")`` imports the package on the fly. Neither id has a registered
``TimeLimit``: the env truncates at its own horizon ``t_end`` (``spec.max_episode_steps`` is None). The
import is light: the env modules (numba kernel) load on first use.
"""

from gymnasium.envs.registration import register, registry

from .presets import IDEAL, RIG, RIG_V1, env_kwargs

ENV_ID = "DrillString-v0"
RIG_ENV_ID = "DrillStringRig-v0"
RIG_V1_ENV_ID = "DrillStringRig-v1"
#: Ticks of a default episode (100 s at the 10 ms control tick); the env truncates there by itself.
MAX_EPISODE_STEPS = 10_000

for _id, _preset in ((ENV_ID, IDEAL), (RIG_ENV_ID, RIG), (RIG_V1_ENV_ID, RIG_V1)):
    if _id not in registry:
        register(
            id=_id,
            entry_point="drill_env.env:DrillStringEnv",
            vector_entry_point="drill_env.vector_env:DrillStringVectorEnv",
            kwargs=env_kwargs(_preset) if _preset is not IDEAL else {},
        )

__all__ = ["ENV_ID", "RIG_ENV_ID", "RIG_V1_ENV_ID", "MAX_EPISODE_STEPS"]
