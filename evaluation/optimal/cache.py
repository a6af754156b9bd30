"""J*'s cache: one JSON per problem, keyed by the settings, the budget, the seed and a fingerprint of the code."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from functools import lru_cache
from pathlib import Path
from typing import Any

from drill_env import ENV_ID
from drill_env.files import atomic_write_text

from .problem import KNOTS_S, REFINE_HORIZON_S, REPO, ROP_WEIGHT, STARTS, VERIFY, Problem, _is_agent
from .replay import startup_split
from .search import solve

#: The sources whose change invalidates the cache (beside the kernel's, :mod:`baselines` and this package).
CODE_FILES = ("agents/direct/evaluator.py", "agents/direct/features.py", "agents/direct/policy.py")


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    from drill_env._jit import source_fingerprint

    h = hashlib.sha256(source_fingerprint().encode())
    for rel in CODE_FILES:
        h.update((REPO / rel).read_bytes())
    for f in sorted((REPO / "baselines").glob("*.py")) + sorted(Path(__file__).parent.glob("*.py")):
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_path(out: Path, problem: Problem, minutes: float, popsize: int | None,
               starts: tuple[str, ...] | None) -> tuple[Path, dict[str, Any]]:
    starts = STARTS[problem.env_id] if starts is None else starts
    files = {s: hashlib.sha256((REPO / s / "policy.json").read_bytes()).hexdigest()[:12]
             for s in starts if _is_agent(s)}
    settings = {"problem": asdict(problem), "env_kwargs": problem.env_kwargs(), "minutes": float(minutes),
                "popsize": popsize, "starts": list(starts), "start_files": files, "code": code_fingerprint(),
                "knots_s": list(KNOTS_S), "rop_weight": ROP_WEIGHT,
                "refine_horizon_s": REFINE_HORIZON_S, "verify": VERIFY}
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]
    tag = "v0" if problem.env_id == ENV_ID else "rig"
    return out / f"jstar_{tag}_{problem.wob_kn:g}kN_{problem.rpm:g}rpm_{key}.json", settings


def run(problem: Problem, minutes: float, out: Path, popsize: int | None = None,
        starts: tuple[str, ...] | None = None, log=None) -> dict[str, Any]:
    """:func:`solve` through the cache: the stored result if the key matches, else solved and stored."""
    path, settings = cache_path(out, problem, minutes, popsize, starts)
    if path.is_file():
        try:
            d = json.loads(path.read_text())
            if d.get("settings") == settings:
                return {**d, "from_cache": True}
        except ValueError:
            pass
    res = solve(problem, minutes, starts, popsize, log)
    res["split"] = startup_split(res)
    res["settings"] = settings
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(res, indent=1) + "\n")
    return {**res, "from_cache": False}
