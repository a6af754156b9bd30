"""J*'s problems (:class:`Problem`: one scenario, env id, WOB_ref, omega_ref, horizon and reset seed; or one case
of a benchmark suite of :mod:`drill_env.protocol`) and the search's constants; the method is in the package
docstring (:mod:`evaluation.optimal`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from drill_env import ENV_ID, RIG_ENV_ID, RIG_V1_ENV_ID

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
    RIG_V1_ENV_ID: CLASSICAL + ("agents/pretrained/cmaes_rig",),  # rig-test's id (the drive's anti-reverse)
}
#: The baselines with the paper's gains (Table 3), defined at its four WOBs only: no start of a suite case at
#: another WOB (:meth:`Problem.starts`).
PAPER_GAINS = ("pi", "dynwob")
#: The fields a suite case adds to a problem (left out of :meth:`Problem.as_dict` for the paper-WOB problems, so
#: their cache keys stay what they were).
CASE_FIELDS = ("suite", "case")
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
    """A paper-WOB problem (env id, WOB_ref, omega_ref, horizon, reset seed, start), or with ``suite`` the case
    ``case`` (its index) of that benchmark suite (:data:`drill_env.protocol.SUITES`): the case's env kwargs and
    reset seed on ``env_id`` (:func:`suite_problems`), nothing pinned by the reset options."""

    env_id: str
    wob_kn: float
    rpm: float = 100.0
    t_end: float = 100.0
    seed: int = 0  #: the reset seed of the episode (the rig's sensor noise)
    startup: str = "on_bottom"  #: the env's start (:mod:`drill_env.startup`): the paper's or ``"off_bottom"``
    suite: str = ""  #: a suite's name ('' for a paper-WOB problem)
    case: int = -1  #: the index of the suite's case

    @property
    def tag(self) -> str:
        """Short name of the problem in file names and tables: ``v0_100kN``, ``rig_120kN_off``, ``v0-test_003``."""
        if self.suite:
            return f"{self.suite}_{self.case:03d}"
        env = "v0" if self.env_id == ENV_ID else "rig"
        return f"{env}_{self.wob_kn:g}kN_{self.rpm:g}rpm" + ("_off" if self.startup == "off_bottom" else "")

    def as_dict(self) -> dict[str, Any]:
        """The fields as a dict (the cache's and the results' ``problem``); a paper-WOB problem without
        :data:`CASE_FIELDS`."""
        d = asdict(self)
        return d if self.suite else {k: v for k, v in d.items() if k not in CASE_FIELDS}

    def protocol_case(self):
        """The suite's :class:`drill_env.protocol.Case` (None for a paper-WOB problem)."""
        if not self.suite:
            return None
        from drill_env.protocol import suite

        return suite(self.suite).cases[self.case]

    def starts(self) -> tuple[str, ...]:
        """The default starts (:data:`STARTS` of the env id); a suite case whose WOB_ref is not one of Table 3's
        without :data:`PAPER_GAINS` (a randomized rig episode keeps them: their design is the env's nominal
        120 kN one, as ``evaluate.py`` builds it)."""
        s = STARTS[self.env_id]
        if self.suite and self.protocol_case().context is not None and not any(
                abs(self.wob_kn - w) < 1e-9 for w in PAPER_WOBS):
            s = tuple(n for n in s if n not in PAPER_GAINS)
        return s

    def scenario(self) -> tuple[float, float] | dict[str, Any]:
        """The batched evaluator's scenario: WOB_ref and omega_ref pinned by the reset options, or for a suite case
        no options (its env kwargs and reset seed, as ``evaluate.py --suite`` runs it)."""
        return {} if self.suite else (self.wob_kn, self.rpm)

    def env_kwargs(self) -> dict[str, Any]:
        if self.suite:
            kw: dict[str, Any] = {**dict(self.protocol_case().env_kwargs), "t_end": self.t_end}
        else:
            kw = {"wob_kn": self.wob_kn, "rpm": self.rpm, "t_end": self.t_end}
            if self.startup != "on_bottom":  # the on-bottom kwargs stay the paper's (and the cache keys theirs)
                kw["startup"] = self.startup
        if self.env_id == RIG_ENV_ID and not self.suite:  # the nominal rig, its 20 ms sensor delay
            kw["randomize"] = None
        if self.env_id in (RIG_ENV_ID, RIG_V1_ENV_ID):  # the 20 ms sensor delay in ticks (as evaluate.py runs it)
            from drill_env.env_config import EnvConfig
            from drill_env.presets import rig_sensor_delay_ticks

            kw["sensor_delay_ticks"] = rig_sensor_delay_ticks(EnvConfig.control_dt)
        return kw


def suite_problems(name: str, env_id: str | None = None, limit: int | None = None) -> list[Problem]:
    """The problems of suite ``name``'s cases as ``evaluate.py --suite name [--env ID] [--limit N]`` runs them
    (:func:`evaluation.suites.suite_plan`: the env id, the first N cases); WOB_ref / omega_ref are the case's
    context, 0 for a randomized rig episode (drawn from its seed)."""
    from drill_env.protocol import suite
    from evaluation.suites import suite_plan

    plan = suite_plan(name, env_id, limit)
    index = {c.seed: i for i, c in enumerate(suite(name).cases)}
    return [Problem(plan.env_id, c.context.wob_kn if c.context else 0.0, c.context.rpm if c.context else 0.0,
                    float(c.env_kwargs.get("t_end", 100.0)), int(c.seed), suite=name, case=index[c.seed])
            for c in plan.cases]


def _is_agent(name: str) -> bool:
    from baselines.registry import BASELINES

    return name not in BASELINES
