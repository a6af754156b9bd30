"""J*'s problems (:class:`Problem`: one scenario, env id, WOB_ref, omega_ref, horizon and reset seed) and the
search's constants; the method is in the package docstring (:mod:`evaluation.optimal`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drill_env import ENV_ID, RIG_ENV_ID

PAPER_WOBS = (100.0, 120.0, 140.0, 160.0)
REPO = Path(__file__).resolve().parents[2]
#: Every classical baseline of :data:`baselines.registry.BASELINES` (a test checks none is missing): the best of
#: them on the problem sets the ROP floor, and each is a start.
CLASSICAL = ("observer-lqr-tuned", "dynwob-tuned", "pi-tuned", "observer-lqr", "dynwob", "pi", "ztorque", "softspeed",
             "fig6")
#: The known policies each search starts from: classical baselines by name, the env's direct agent by folder.
STARTS: dict[str, tuple[str, ...]] = {
    ENV_ID: CLASSICAL + ("agents/pretrained/cmaes_v0_rop",),
    RIG_ENV_ID: CLASSICAL + ("agents/pretrained/cmaes_rig",),
}
#: Knot times (s) of the open-loop offsets; the offset is zero at the last knot and after it.
KNOTS_S = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0)
#: Weight of the ROP shortfall in the fitness (a candidate below the floor is never taken as J*).
ROP_WEIGHT = 10.0
#: Fraction of the budget for the specialist (the rest for the open-loop refinement).
SPECIALIST_SHARE = 0.2
SIGMA_SPECIALIST = 0.02
SIGMA_KNOTS = 0.05
#: The refinement's search horizon (s): its knots end at 5 s and the feedback has settled by then; the
#: :data:`VERIFY` best are then run on the full episode (J* counts full-episode evaluations only).
REFINE_HORIZON_S = 20.0
VERIFY = 12


@dataclass(frozen=True)
class Problem:
    env_id: str
    wob_kn: float
    rpm: float = 100.0
    t_end: float = 100.0
    seed: int = 0  #: the reset seed of the episode (the rig's sensor noise)
    startup: str = "on_bottom"  #: the env's start (:mod:`drill_env.startup`): the paper's or ``"off_bottom"``

    @property
    def tag(self) -> str:
        """Short name of the problem in file names and tables: ``v0_100kN``, ``rig_120kN_off``."""
        env = "v0" if self.env_id == ENV_ID else "rig"
        return f"{env}_{self.wob_kn:g}kN_{self.rpm:g}rpm" + ("_off" if self.startup == "off_bottom" else "")

    def env_kwargs(self) -> dict[str, Any]:
        kw: dict[str, Any] = {"wob_kn": self.wob_kn, "rpm": self.rpm, "t_end": self.t_end}
        if self.startup != "on_bottom":  # the on-bottom kwargs stay the paper's (and the cache keys theirs)
            kw["startup"] = self.startup
        if self.env_id == RIG_ENV_ID:  # the nominal rig, its 20 ms sensor delay (as evaluate.py runs it)
            from drill_env.env_config import EnvConfig
            from drill_env.presets import rig_sensor_delay_ticks

            kw["randomize"] = None
            kw["sensor_delay_ticks"] = rig_sensor_delay_ticks(EnvConfig.control_dt)
        return kw


def _is_agent(name: str) -> bool:
    from baselines.registry import BASELINES

    return name not in BASELINES
