"""An optimal-control reference J* per scenario (issue 18 item 1): ``python -m evaluation.optimal``.

Given one known scenario (env id, WOB_ref, omega_ref, the reset seed, 100 s, the paper's on-bottom start or the
off-bottom one of :mod:`drill_env.startup`; or a case of a benchmark suite, ``--suite``: its env kwargs and reset
seed as ``evaluate.py --suite`` runs it) the search looks for the action sequence with the lowest J (eq. 5)
whose ROP ratio is at least the best classical baseline's there. Every action goes through the env's own action map
and actuators (``DrillString-v0``; the nominal ``DrillStringRig-v0``, whose slew limits and sensor delay make it
another problem).

**Three stages**, all evaluated by the direct search's batched evaluator (:class:`agents.direct.evaluator.
BatchEvaluator`: candidates as rows of one native vector env):

1. *Starts*: the known policies of :data:`STARTS` (every classical baseline of the registry, the tuned ones
   tuned on this scenario and start, and the shipped direct agent of the env) on the scenario. The best
   classical one (the lowest J) sets the ROP floor.
2. *Specialist*: CMA-ES (the ``cma`` package) on the direct agent's policy parameters, on this scenario alone,
   warm-started from the shipped agent (``agents/pretrained/cmaes_v0_rop`` / ``cmaes_rig``), fitness J +
   :data:`ROP_WEIGHT` x max(0, floor - ROP ratio) (the direct search's ``rop_shortfall`` rule).
3. *Open-loop refinement*: on top of the best feasible feedback policy so far (a start or the specialist),
   piecewise-linear offsets of the two actions on the knots :data:`KNOTS_S` (zero at the last, 5 s, and
   after), a = clip(a_policy + offset, -1, 1) -- then the env's map (torque 0..T_max, WOB_ref (1 + frac a))
   and actuators -- optimised by CMA-ES with the feedback part fixed. All-zero knots are the feedback policy
   itself, bit for bit. The search's fitness is the first :data:`REFINE_HORIZON_S` (J there, and no less ROP
   there than the feedback policy's own); its :data:`VERIFY` best candidates are then run on the full episode.

The best feasible candidate ever evaluated is J*: the search never returns worse than its best start. **J* is
an upper bound on the true optimum** (the best J found by a finite search, not a proof of optimality).

**Modules.** :mod:`.problem` (the problem and the constants), :mod:`.actors` (policies plus knots in the batched
episode), :mod:`.search` (:func:`solve`), :mod:`.replay` (the candidate on a single env, the start-up split),
:mod:`.cache` (:func:`run`), :mod:`.cli` (``main``).

**Cache.** One JSON per problem in ``--out`` (default :func:`default_cache_dir`, beside the tuned baselines'),
named by the env, WOB and a key over the env settings, the budget, the seed and a fingerprint of the code (this
package, the direct search, the baselines' and kernel's sources and the start policies' files); a second run with
the same key reads it. Problems are written one by one (atomically), so an interrupted run resumes at the first
missing problem.
"""

from .actors import PolicyActor, SpecialistActor, StartsActor
from .cache import CODE_FILES, Cached, cache_path, code_fingerprint, default_cache_dir, lookup, missing_message, run
from .cli import PROG, build_parser, main, main_args, table
from .problem import (
    CLASSICAL,
    KNOTS_S,
    PAPER_WOBS,
    REFINE_HORIZON_S,
    REPO,
    ROP_WEIGHT,
    SIGMA_KNOTS,
    SIGMA_SPECIALIST,
    SPECIALIST_SHARE,
    STARTS,
    VERIFY,
    Problem,
    suite_problems,
)
from .replay import actor_of, startup_split
from .search import Best, load_policy_file, solve

__all__ = ["Problem", "suite_problems", "CLASSICAL", "Cached", "lookup", "default_cache_dir", "missing_message",
           "PolicyActor",
           "StartsActor", "SpecialistActor", "Best", "solve", "run", "cache_path", "code_fingerprint", "actor_of",
           "startup_split", "table", "build_parser", "main", "main_args", "load_policy_file", "CODE_FILES", "PROG",
           "KNOTS_S", "PAPER_WOBS", "REFINE_HORIZON_S", "REPO", "ROP_WEIGHT", "SIGMA_KNOTS", "SIGMA_SPECIALIST",
           "SPECIALIST_SHARE", "STARTS", "VERIFY"]
