"""The declared benchmark protocol (issue 16): the suites of scenarios, the training grid and the reserved seed
ranges, as plain data that trainers and the evaluation both read. No numba, no gymnasium: a light import.

**Suites** (:data:`SUITES`; each a tuple of :class:`Case` = env id, env kwargs, reset seed):

* `paper` (`DrillString-v0`): the four paper WOBs (Table 3) at 100 rpm from 70 rpm. Kept for the paper
  comparison; in-sample for anything trained on them.
* `v0-test` (`DrillString-v0`): 18 held-out contexts off the training grid, inside its box (interpolation).
* `v0-ood` (`DrillString-v0`): WOB 90 / 170 kN, omega_ref 50 / 130 rpm, the string 20 % shorter / longer
  (2400 / 3600 m, ``string_length_m``); a reported table with no target.
* `rig-test` (`DrillStringRig-v0`): 400 episodes of the rig's own randomization from the reserved test seeds,
  plus the nominal rig at each paper WOB, labelled inside the training box.

**Training grid** (:data:`TRAINING_GRID`): WOB_ref {100, 120, 140, 160} kN x omega_ref {60, 80, 100, 120} rpm x
initial speed {50, 70, 90} rpm, with continuous friction factors of a1, a2, beta each in [0.85, 1.15] (the
rig's ``friction_scale``), on the paper's 3000 m string. Its box is [100, 160] kN x [60, 120] rpm x [50, 90] rpm
x [0.85, 1.15]^3. ``v0-test`` takes every coordinate off the grid (WOB 110 / 130 / 150 kN, omega_ref 70 / 90 /
110 rpm, initial speed 60 / 80 rpm) and a friction factor triple != 1 inside the box: interpolation.

**Reserved seed ranges** (reset seeds; half-open [start, stop)):

* training: [0, 1e9) -- today's trainers: SB3 seeds its n_envs envs ``seed + i``, CMA-ES resets scenario s of
  generation g with ``seed + 1000 g + s`` (``resample_seeds``) or ``seed + s``;
* selection: [1e9, 1.5e9) -- for best-model selection and early stopping. Today's SB3 callback and CMA-ES
  select on ``seed, seed + 1, ...``, inside the training range, which is allowed (never the test range);
* test: [2e9, 2.1e9) -- only the suites here draw from it (below the trainers' largest seed 2**31 - 1).

**What the shipped agents trained on** (``agents/pretrained/*/config.yml``; ``tests/test_protocol.py`` reads
them): none of them has a v0-test context in its training or selection set, so v0-test is out of sample for all.

* `cmaes_v0`, `cmaes_v0_rop` (v0): WOB {100, 120, 140, 160} x omega_ref {80, 100, 120} from 70 rpm, nominal
  friction (reset seeds 0-11); selected on the same rows.
* `sac`, `sac_rop`, `ppo` (v0): WOB U[100, 160] x omega_ref U[80, 120] from 70 rpm, nominal friction (envs
  seeded 0-7); selected on the paper WOBs at 100 rpm (seed 0).
* `sac_split` (v0): the train split -- ``randomize="train"``, grid nodes with friction in [0.85, 1.15] (envs seeded
  1-8); selected on ``train-grid`` (16 grid episodes from selection seeds).
* `cmaes_rig` (rig): WOB {100, ..., 160} x omega_ref {60, 90, 120}, the rest drawn by the rig's randomization
  (seeds 0-299011, new ones every generation); selected on the same rows.
* `sac_rig` (rig): the rig's randomization (envs seeded 0-7); selected on the nominal rig at the paper WOBs.
* `sac_rig_split` (``DrillStringRig-v1``): the rig's randomization (envs seeded 0-7); selected on ``env-random``
  (16 episodes of the rig's randomization from selection seeds).

So `paper` is in-sample for every v0 agent (its WOBs and 100 rpm are training or selection points), and the
nominal rig is `sac_rig`'s selection scenario. v0-test differs from every v0 agent's training in its initial
speed (60 / 80 rpm, never 70 -- or, for `sac_split`, never a grid node's 50 / 70 / 90) and in its WOB and
omega_ref off the grid; on v0 the rig agents run off their training env. Today's
scoreboard draws its randomized rig episodes from seeds 0, 1, ..., the very reset seeds the rig trainers used
(the first 8 are `sac_rig`'s first training episodes); rig-test's seeds are reserved instead.

**Leaks** (:func:`context_leaks`, :func:`seed_leaks`): a training source (a trainer's config, as
:class:`TrainingSource`) leaks into a suite when a case on the same env id lies in the source's training set
(every dimension matches: a discrete one by value, a continuous one by lying in its range), or when any of the
source's training or selection seeds lies in the test range. ``tests/test_protocol.py`` reads the shipped
configs and fails on either.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .paper import TABLE3_WOBS_KN
from .params import BitRockLaw, DrillString, Scenario

#: Name and version of the protocol, printed with every result on its suites.
PROTOCOL_NAME = "drill_env-benchmark"
PROTOCOL_VERSION = "1"

V0_ID = "DrillString-v0"  # drill_env.ENV_ID (not imported: that would register the envs)
RIG_ID = "DrillStringRig-v0"  # drill_env.RIG_ENV_ID
#: The paper's string length, m (Table 1).
STRING_LENGTH_M = DrillString.length
#: Horizon of every case, s (the paper's 100 s).
T_END = 100.0


@dataclass(frozen=True)
class SeedRange:
    """Reset seeds [start, stop)."""

    start: int
    stop: int

    def __contains__(self, seed) -> bool:
        return self.start <= seed < self.stop

    def overlaps(self, lo: int, hi: int) -> bool:
        """True when [lo, hi) meets this range."""
        return lo < self.stop and self.start < hi

    def seeds(self, n: int, offset: int = 0) -> tuple[int, ...]:
        if not 0 <= offset and offset + n <= self.stop - self.start:
            raise ValueError(f"{n} seeds from offset {offset} do not fit in [{self.start}, {self.stop})")
        return tuple(range(self.start + offset, self.start + offset + n))


TRAINING_SEEDS = SeedRange(0, 1_000_000_000)
SELECTION_SEEDS = SeedRange(1_000_000_000, 1_500_000_000)
TEST_SEEDS = SeedRange(2_000_000_000, 2_100_000_000)
#: Offsets of the suites inside :data:`TEST_SEEDS` (each block holds one suite's seeds).
_RIG_RANDOM_OFFSET, _RIG_NOMINAL_OFFSET, _V0_TEST_OFFSET, _V0_OOD_OFFSET = 0, 100_000, 200_000, 300_000


@dataclass(frozen=True)
class Interval:
    """A continuous range [lo, hi] of a training dimension (a randomized quantity)."""

    lo: float
    hi: float

    def __contains__(self, x) -> bool:
        return self.lo - 1e-9 <= x <= self.hi + 1e-9


@dataclass(frozen=True)
class Grid:
    """A training grid: discrete WOB_ref, omega_ref and initial speeds, continuous friction factors in
    [1 - friction_scale, 1 + friction_scale], on one string length."""

    wob_kn: tuple[float, ...]
    rpm: tuple[float, ...]
    initial_rpm: tuple[float, ...]
    friction_scale: float
    string_length_m: float = STRING_LENGTH_M

    def is_node(self, c: Context) -> bool:
        """True when (WOB_ref, omega_ref, initial speed) of ``c`` is a grid point."""
        return (_member(c.wob_kn, self.wob_kn) and _member(c.rpm, self.rpm)
                and _member(c.initial_rpm, self.initial_rpm))

    def in_box(self, c: Context) -> bool:
        """True when ``c`` lies inside the grid's box (every coordinate within the grid's range)."""
        f = Interval(1.0 - self.friction_scale, 1.0 + self.friction_scale)
        return (c.wob_kn in Interval(min(self.wob_kn), max(self.wob_kn))
                and c.rpm in Interval(min(self.rpm), max(self.rpm))
                and c.initial_rpm in Interval(min(self.initial_rpm), max(self.initial_rpm))
                and all(x in f for x in c.friction_factors)
                and math.isclose(c.string_length_m, self.string_length_m))


#: The documented training grid (module docstring).
TRAINING_GRID = Grid(wob_kn=(100.0, 120.0, 140.0, 160.0), rpm=(60.0, 80.0, 100.0, 120.0),
                     initial_rpm=(50.0, 70.0, 90.0), friction_scale=0.15)


#: The env ``randomize`` value that means the training grid (env kwarg and reset option, on both ids).
TRAIN_RANDOMIZE = "train"


def grid_randomize(grid: Grid = TRAINING_GRID) -> dict[str, Any]:
    """The env ``randomize`` dict that draws ``grid``: a uniform choice of WOB_ref, omega_ref and initial speed
    among its nodes (one ``rng.integers`` each) and friction factors in [1 - x, 1 + x] (``friction_scale``).
    ``randomize="train"`` is this dict of :data:`TRAINING_GRID` (no ``actuator_scale``: on the rig, give the
    dict with it added to keep the lags randomized)."""
    return {"wob_kn": {"choice": list(grid.wob_kn)}, "rpm": {"choice": list(grid.rpm)},
            "initial_rpm": {"choice": list(grid.initial_rpm)}, "friction_scale": grid.friction_scale}


@dataclass(frozen=True)
class Context:
    """A drilling context: WOB_ref, omega_ref, initial free rotation, the friction factors of a1, a2, beta
    (eq. 2 / 6) and the string length."""

    wob_kn: float
    rpm: float
    initial_rpm: float = 70.0
    friction_factors: tuple[float, float, float] = (1.0, 1.0, 1.0)
    string_length_m: float = STRING_LENGTH_M

    def env_kwargs(self) -> dict[str, Any]:
        """The env kwargs of this context (``DrillString-v0`` / ``DrillStringRig-v0``)."""
        return {"wob_kn": self.wob_kn, "rpm": self.rpm, "initial_rpm": self.initial_rpm,
                "friction_factors": self.friction_factors, "string_length_m": self.string_length_m}

    def scenario(self, t_end: float = T_END) -> Scenario:
        return Scenario(wob_kn=self.wob_kn, rpm=self.rpm, initial_rpm=self.initial_rpm, t_end=t_end)

    def law(self, source: str = "eq6") -> BitRockLaw:
        """The bit-rock law of this context (eq. 6 by default, the env's law for every policy)."""
        a1, a2, beta = self.friction_factors
        return BitRockLaw(source=source, scale_a1=a1, scale_a2=a2, scale_beta=beta)

    def string(self) -> DrillString:
        return DrillString(length=self.string_length_m)

    def dims(self) -> dict[str, float]:
        """The context as the dimensions of :class:`TrainingSource`."""
        a1, a2, beta = self.friction_factors
        return {"wob_kn": self.wob_kn, "rpm": self.rpm, "initial_rpm": self.initial_rpm, "friction_a1": a1,
                "friction_a2": a2, "friction_beta": beta, "string_length_m": self.string_length_m}

    @property
    def label(self) -> str:
        s = f"{self.wob_kn:g} kN, {self.rpm:g} rpm, from {self.initial_rpm:g} rpm"
        if self.friction_factors != (1.0, 1.0, 1.0):
            s += ", friction x(" + ", ".join(f"{f:g}" for f in self.friction_factors) + ")"
        if self.string_length_m != STRING_LENGTH_M:
            s += f", string {self.string_length_m:g} m"
        return s


@dataclass(frozen=True)
class Case:
    """One episode of a suite: ``gymnasium.make(env_id, **env_kwargs)``, then ``reset(seed=seed)``.

    ``context`` is the nominal context (None for a randomized rig episode, whose context is drawn from the
    seed); ``in_training_box`` labels a case inside the training grid's box that may be a training context
    of some agent (the paper cases, the nominal rig)."""

    label: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    seed: int
    context: Context | None = None
    in_training_box: bool = False


@dataclass(frozen=True)
class Suite:
    name: str
    env_id: str
    description: str
    cases: tuple[Case, ...]
    target: bool = True  #: False: a reported table with no target (v0-ood)


def _context_case(suite: str, c: Context, env_id: str, seed: int, in_box: bool = False) -> Case:
    return Case(label=c.label, env_id=env_id, env_kwargs={**c.env_kwargs(), "t_end": T_END}, seed=seed, context=c,
                in_training_box=in_box)


#: Friction factors (a1, a2, beta) of the v0-test contexts, used in turn: inside [0.85, 1.15], none nominal.
V0_TEST_FRICTION = ((0.90, 1.10, 1.00), (1.10, 0.90, 0.95), (0.95, 1.05, 1.10),
                    (1.05, 0.95, 0.90), (0.90, 0.90, 1.05), (1.10, 1.10, 0.95))
#: The held-out contexts: WOB {110, 130, 150} x omega_ref {70, 90, 110} x initial {60, 80}; the friction triples
#: of :data:`V0_TEST_FRICTION` in a Latin-square order (each triple at each WOB and at each omega_ref).
V0_TEST_CONTEXTS = tuple(
    Context(wob_kn=w, rpm=r, initial_rpm=i, friction_factors=V0_TEST_FRICTION[(2 * iw + 2 * ir + ii) % 6])
    for iw, w in enumerate((110.0, 130.0, 150.0)) for ir, r in enumerate((70.0, 90.0, 110.0))
    for ii, i in enumerate((60.0, 80.0)))
#: Out of distribution: each context changes one quantity of the paper's 120 kN / 100 rpm case (WOB at 100 rpm).
V0_OOD_CONTEXTS = (
    Context(wob_kn=90.0, rpm=100.0), Context(wob_kn=170.0, rpm=100.0),
    Context(wob_kn=120.0, rpm=50.0), Context(wob_kn=120.0, rpm=130.0),
    Context(wob_kn=120.0, rpm=100.0, string_length_m=0.8 * STRING_LENGTH_M),
    Context(wob_kn=120.0, rpm=100.0, string_length_m=1.2 * STRING_LENGTH_M),
)
PAPER_CONTEXTS = tuple(Context(wob_kn=w, rpm=100.0) for w in TABLE3_WOBS_KN)
#: Randomized rig episodes of rig-test.
RIG_TEST_EPISODES = 400


def _build() -> dict[str, Suite]:
    paper = Suite("paper", V0_ID, "the paper's four WOBs at 100 rpm from 70 rpm (Table 3); in-sample for "
                  "anything trained on them", tuple(_context_case("paper", c, V0_ID, 0, True) for c in PAPER_CONTEXTS))
    v0_test = Suite("v0-test", V0_ID, "held-out contexts off the training grid, inside its box (interpolation)",
                    tuple(_context_case("v0-test", c, V0_ID, s) for c, s in
                          zip(V0_TEST_CONTEXTS, TEST_SEEDS.seeds(len(V0_TEST_CONTEXTS), _V0_TEST_OFFSET), strict=True)))
    v0_ood = Suite("v0-ood", V0_ID, "out of the training box: WOB 90 / 170 kN, omega_ref 50 / 130 rpm, the string "
                   "20 % shorter / longer (a reported table, no target)",
                   tuple(_context_case("v0-ood", c, V0_ID, s) for c, s in
                         zip(V0_OOD_CONTEXTS, TEST_SEEDS.seeds(len(V0_OOD_CONTEXTS), _V0_OOD_OFFSET), strict=True)),
                   target=False)
    nominal = tuple(
        Case(label=f"nominal rig, {w:g} kN (inside the training box)", env_id=RIG_ID,
             env_kwargs={"wob_kn": w, "rpm": 100.0, "initial_rpm": 70.0, "t_end": T_END, "randomize": None},
             seed=s, context=Context(wob_kn=w, rpm=100.0), in_training_box=True)
        for w, s in zip(TABLE3_WOBS_KN, TEST_SEEDS.seeds(len(TABLE3_WOBS_KN), _RIG_NOMINAL_OFFSET), strict=True))
    randomized = tuple(Case(label=f"randomized rig, seed {s}", env_id=RIG_ID, env_kwargs={"t_end": T_END}, seed=s)
                       for s in TEST_SEEDS.seeds(RIG_TEST_EPISODES, _RIG_RANDOM_OFFSET))
    rig_test = Suite("rig-test", RIG_ID, f"{RIG_TEST_EPISODES} episodes of the rig's own randomization from the "
                     "reserved test seeds, and the nominal rig at each paper WOB (inside the training box)",
                     randomized + nominal)
    return {s.name: s for s in (paper, v0_test, v0_ood, rig_test)}


#: The suites by name.
SUITES: Mapping[str, Suite] = _build()


def suite(name: str) -> Suite:
    """The suite called ``name``; ValueError listing the names otherwise."""
    try:
        return SUITES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown suite {name!r}; allowed: {', '.join(SUITES)}") from None


# --------------------------------------------------------------------------------------------------
# selection: best-model choice and early stopping, on reserved selection seeds

#: Episodes of a selection set (:func:`selection_cases`) unless a trainer asks for another number.
SELECTION_EPISODES = 16
#: The selection sets a trainer may name (its config's ``selection``): ``train-grid`` -- contexts of the
#: training grid drawn by ``randomize="train"`` (node and friction factors from each reset seed) on the env of
#: the trainer; ``env-random`` -- the trainer's env with its own (registered or configured) randomization
#: (the rig's, for a rig agent). Both reset with seeds from :data:`SELECTION_SEEDS`, never a test seed.
SELECTIONS = ("train-grid", "env-random")


def selection_cases(name: str, env_id: str = V0_ID, n: int = SELECTION_EPISODES) -> tuple[Case, ...]:
    """The ``n`` selection episodes of the selection set ``name`` (:data:`SELECTIONS`) on ``env_id``: reset
    seeds ``SELECTION_SEEDS.start + k``; the env kwargs the set adds to the trainer's interface
    (``randomize`` for ``train-grid``, nothing for ``env-random``). ValueError for an unknown name."""
    if name not in SELECTIONS:
        raise ValueError(f"unknown selection {name!r}; allowed: {', '.join(SELECTIONS)}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"selection episodes = {n!r} is out of range; allowed: integer >= 1")
    kw = {"randomize": TRAIN_RANDOMIZE} if name == "train-grid" else {}
    return tuple(Case(label=f"{name} selection, seed {s}", env_id=env_id, env_kwargs={**kw, "t_end": T_END}, seed=s)
                 for s in SELECTION_SEEDS.seeds(n))


# --------------------------------------------------------------------------------------------------
# leaks


Dim = tuple[float, ...] | Interval  # a discrete set of values, or a continuous range
DIM_NAMES = ("wob_kn", "rpm", "initial_rpm", "friction_a1", "friction_a2", "friction_beta", "string_length_m")


@dataclass(frozen=True)
class TrainingSource:
    """What one trainer (or its selection) runs on: per dimension of :data:`DIM_NAMES` a discrete set of
    values or an :class:`Interval`, on ``env_id``; and the spans [lo, hi) of the reset seeds it uses."""

    name: str
    env_id: str
    dims: Mapping[str, Dim]
    seed_spans: tuple[tuple[int, int], ...] = ()
    role: str = "training"  #: "training" or "selection"

    def __post_init__(self) -> None:
        missing = [d for d in DIM_NAMES if d not in self.dims]
        if missing:
            raise ValueError(f"training source {self.name!r} lacks dimensions {missing}")

    def covers(self, c: Context) -> bool:
        """True when ``c`` lies in this source's training set (every dimension matches)."""
        for name, x in c.dims().items():
            d = self.dims[name]
            if not (x in d if isinstance(d, Interval) else _member(x, d)):
                return False
        return True


def _member(x: float, values: Iterable[float]) -> bool:
    return any(math.isclose(x, v, rel_tol=1e-9, abs_tol=1e-9) for v in values)


def context_leaks(sources: Iterable[TrainingSource], suites: Sequence[Suite] | None = None) -> list[str]:
    """One line per (source, case) where a target suite's case (v0-test, rig-test; or ``suites``) lies in the
    training set of a source on the same env id; empty when nothing leaks."""
    suites = [s for s in SUITES.values() if s.target and s.name != "paper"] if suites is None else suites
    out = []
    for src in sources:
        for s in suites:
            for case in s.cases:
                if case.context is not None and not case.in_training_box and case.env_id == src.env_id \
                        and src.covers(case.context):
                    out.append(f"{src.role} source {src.name!r} ({src.env_id}) covers {s.name} case "
                               f"{case.label!r}")
    return out


def seed_leaks(sources: Iterable[TrainingSource], reserved: SeedRange = TEST_SEEDS) -> list[str]:
    """One line per source whose training or selection seeds meet the reserved test range."""
    return [f"{src.role} source {src.name!r} uses reset seeds [{lo}, {hi}), which meet the reserved test range "
            f"[{reserved.start}, {reserved.stop})"
            for src in sources for lo, hi in src.seed_spans if reserved.overlaps(lo, hi)]


__all__ = ["PROTOCOL_NAME", "PROTOCOL_VERSION", "SeedRange", "TRAINING_SEEDS", "SELECTION_SEEDS", "TEST_SEEDS",
           "Interval", "Grid", "TRAINING_GRID", "TRAIN_RANDOMIZE", "grid_randomize", "SELECTIONS",
           "SELECTION_EPISODES", "selection_cases", "Context", "Case", "Suite", "SUITES", "suite", "V0_TEST_CONTEXTS",
           "V0_OOD_CONTEXTS", "PAPER_CONTEXTS", "RIG_TEST_EPISODES", "TrainingSource", "DIM_NAMES",
           "context_leaks", "seed_leaks"]
