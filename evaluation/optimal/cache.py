"""J*'s cache: one JSON per problem, keyed by the settings, the budget, the seed and a fingerprint of the code."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from drill_env.files import atomic_write_text

from .problem import KNOTS_S, REFINE_HORIZON_S, REPO, ROP_WEIGHT, VERIFY, Problem, _is_agent
from .replay import startup_split
from .search import solve

#: The sources whose change invalidates the cache (beside the kernel's, :mod:`baselines` and
#: :data:`RESULT_MODULES`).
CODE_FILES = ("agents/direct/evaluator.py", "agents/direct/features.py", "agents/direct/policy.py")
#: The modules of this package that make the numbers (not the cache's bookkeeping or the command line).
RESULT_MODULES = ("problem.py", "actors.py", "search.py", "replay.py")


def default_cache_dir() -> Path:
    """The J* cache beside the tuned baselines' (:func:`baselines.tuning.cache_dir`): ``<cache>/jstar``, so
    every checkout of the project reads the same results."""
    from baselines.tuning import cache_dir

    return cache_dir().parent / "jstar"


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    from drill_env._jit import source_fingerprint

    h = hashlib.sha256(source_fingerprint().encode())
    for rel in CODE_FILES:
        h.update((REPO / rel).read_bytes())
    for f in sorted((REPO / "baselines").glob("*.py")) + [Path(__file__).with_name(n) for n in RESULT_MODULES]:
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _plain(x: Any) -> Any:
    """``x`` as JSON gives it back (tuples as lists)."""
    return json.loads(json.dumps(x))


def cache_path(out: Path, problem: Problem, minutes: float, popsize: int | None,
               starts: tuple[str, ...] | None, search_seed: int | None = None) -> tuple[Path, dict[str, Any]]:
    """The cache file of a problem's search (named by :attr:`Problem.tag` and a key over ``settings``) and the
    settings its entry must hold."""
    starts = problem.starts() if starts is None else starts
    files = {s: hashlib.sha256((REPO / s / "policy.json").read_bytes()).hexdigest()[:12]
             for s in starts if _is_agent(s)}
    settings = {"problem": problem.as_dict(), "env_kwargs": problem.env_kwargs(), "minutes": float(minutes),
                "popsize": popsize, "starts": list(starts), "start_files": files, "code": code_fingerprint(),
                "knots_s": list(KNOTS_S), "rop_weight": ROP_WEIGHT,
                "refine_horizon_s": REFINE_HORIZON_S, "verify": VERIFY,
                "search_seed": problem.seed if search_seed is None else int(search_seed)}
    settings = _plain(settings)  # as the JSON reads back (a suite case's friction factors: a list)
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]
    return out / f"jstar_{problem.tag}_{key}.json", settings


def run(problem: Problem, minutes: float, out: Path, popsize: int | None = None,
        starts: tuple[str, ...] | None = None, log=None, search_seed: int | None = None) -> dict[str, Any]:
    """:func:`solve` through the cache: the stored result if the key matches, else solved and stored."""
    path, settings = cache_path(out, problem, minutes, popsize, starts, search_seed)
    if path.is_file():
        try:
            d = json.loads(path.read_text())
            if d.get("settings") == settings:
                return {**d, "from_cache": True}
        except ValueError:
            pass
    res = solve(problem, minutes, starts, popsize, log, search_seed)
    res["split"] = startup_split(res)
    res["settings"] = settings
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(res, indent=1) + "\n")
    return {**res, "from_cache": False}


@dataclass(frozen=True)
class Cached:
    """The best J* the cache holds for one problem (read only: nothing is searched)."""

    J_star: float
    rop_ratio: float
    rop_floor: float  #: the best classical baseline's ROP ratio, the search's floor
    best_classical: str | None
    best_classical_J: float
    search_seeds: tuple[int, ...]  #: the seeds of every search of the problem in the cache
    minutes: float  #: the budget of the best one
    stale: bool  #: True: every entry was made by other code (:func:`code_fingerprint`) than this checkout's
    path: Path


def lookup(out: Path | str, problem: Problem) -> Cached | None:
    """The lowest J* over the cache's entries for ``problem`` (its env settings; any budget, starts or search
    seed: each is an upper bound on the optimum, so the lowest is the best one known); entries of the current code
    are preferred, stale ones used (and flagged) only when there is none. None if the cache has no entry."""
    out = Path(out)
    entries = []
    for f in sorted(out.glob(f"jstar_{problem.tag}_*.json")):
        try:
            d = json.loads(f.read_text())
            st = d["settings"]
            if st["problem"] != problem.as_dict() or st["env_kwargs"] != _plain(problem.env_kwargs()):
                continue
            entries.append((d, f, st["code"] != code_fingerprint()))
        except (ValueError, KeyError, TypeError):
            continue
    if not entries:
        return None
    fresh = [e for e in entries if not e[2]]
    pool = fresh or entries
    d, f, stale = min(pool, key=lambda e: e[0]["J_star"])
    bc = d.get("best_classical")
    return Cached(float(d["J_star"]), float(d["rop_ratio"]), float(d.get("rop_floor", math.nan)), bc,
                  float(d["starts"][bc]["J"]) if bc else math.nan,
                  tuple(sorted({int(e[0]["settings"]["search_seed"]) for e in pool})), float(d["settings"]["minutes"]),
                  stale, f)


def missing_message(problems: list[Problem], out: Path | str) -> str:
    """One line saying which problems the J* cache in ``out`` lacks and the command that fills it."""
    envs = sorted({p.env_id for p in problems})
    wobs = sorted({p.wob_kn for p in problems})
    starts = sorted({p.startup for p in problems})
    extra = " --startup " + " ".join(starts) if starts != ["on_bottom"] else ""
    rpms = sorted({p.rpm for p in problems})
    extra += " --rpm " + " ".join(f"{r:g}" for r in rpms) if rpms != [100.0] else ""
    t_ends = sorted({p.t_end for p in problems})
    extra += " --t-end " + " ".join(f"{t:g}" for t in t_ends) if t_ends != [100.0] else ""
    return (f"J* cache {out} lacks {', '.join(p.tag for p in problems)}: run python -m evaluation.optimal --env "
            f"{' '.join(envs)} --wob-kn {' '.join(f'{w:g}' for w in wobs)}{extra} --out {out}")
