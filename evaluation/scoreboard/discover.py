"""Which policies the scoreboard puts side by side: the shipped agents (what env each was trained on,
whether it was warm-started) and the training-seed runs ``<algo>_seed<k>`` with their ``timing.json``."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.rundir import read_timing
from drill_env import ENV_ID, RIG_ENV_ID, RIG_V1_ENV_ID

#: The rig ids an agent may be trained on (v1: the drive's anti-reverse); both are rig agents.
RIG_IDS = (RIG_ENV_ID, RIG_V1_ENV_ID)

#: Where the shipped agents live (one loadable folder each).
PRETRAINED = Path(__file__).resolve().parents[2] / "agents" / "pretrained"
#: Folder names of the training-seed runs: ``<algo>_seed<k>``.
SEED_RUN_RE = re.compile(r"^(?P<algo>[A-Za-z0-9][A-Za-z0-9_-]*?)_seed(?P<seed>\d+)$")
#: A README that says the agent was warm-started: in its title, or as a bold statement.
_WARM_RE = re.compile(r"warm[- ]?start(ed)?", re.IGNORECASE)


@dataclass
class AgentInfo:
    """A saved agent as the scoreboard labels it."""

    path: Path
    trained_on: str  #: env id it was trained on (DrillString-v0 unless its config / folder name says a rig id)
    warm_started: bool
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def is_rig(self) -> bool:
        return self.trained_on in RIG_IDS

    def label(self, env_id: str) -> str:
        """What the tables add after the agent's name on ``env_id``: warm start, and the env it was trained
        on when that is not ``env_id``."""
        tags = []
        if self.warm_started:
            tags.append("warm-started")
        if self.trained_on != env_id:
            other_rig = self.is_rig and env_id in RIG_IDS  # Rig-v1 agent on a Rig-v0 table: name the id
            tags.append("trained on " + (self.trained_on if other_rig else "rig" if self.is_rig else "v0"))
        return f" ({', '.join(tags)})" if tags else ""


def _read_config(folder: Path) -> dict[str, Any]:
    import yaml

    for name in ("config.yml",):
        p = folder / name
        if p.is_file():
            try:
                data = yaml.safe_load(p.read_text())
            except (yaml.YAMLError, OSError, UnicodeDecodeError):
                return {}
            return data if isinstance(data, dict) else {}
    return {}


def readme_says_warm_started(folder: Path) -> bool:
    """True when the folder's README says warm-started in its title (first heading) or in bold."""
    p = folder / "README.md"
    if not p.is_file():
        return False
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    title = next((ln for ln in text.splitlines() if ln.startswith("#")), "")
    return any(_says_warm(s) for s in [title, *re.findall(r"\*\*([^*]{0,60})\*\*", text)])


def _says_warm(text: str) -> bool:
    return bool(_WARM_RE.search(text)) and not re.search(r"\bnot\b|\bno\b|from scratch", text, re.IGNORECASE)


def agent_info(path: str | Path) -> AgentInfo:
    """The trained-on env and warm start of a saved agent: its ``config.yml`` (``env_id``, ``warm_started``),
    else the folder name (``..._rig``) and its README."""
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    cfg = _read_config(folder)
    env_id = str(cfg.get("env_id") or (RIG_ENV_ID if folder.name.endswith("_rig") else ENV_ID))
    if env_id not in (ENV_ID, *RIG_IDS):
        env_id = ENV_ID
    if folder.name.endswith("_rig") and env_id not in RIG_IDS:
        env_id = RIG_ENV_ID
    warm = cfg.get("warm_started")
    if not isinstance(warm, bool):
        warm = readme_says_warm_started(folder)
    return AgentInfo(p, env_id, bool(warm), cfg)


def shipped_agents(root: Path = PRETRAINED) -> list[Path]:
    """Every folder of ``root`` (sorted), each a loadable agent."""
    if not root.is_dir():
        return []
    return sorted(d for d in root.iterdir() if d.is_dir() and not d.name.startswith((".", "_")))


@dataclass
class SeedRun:
    algo: str
    seed: int | None  #: the training seed of the run's config.yml (None if it gives none; not the folder name)
    path: Path
    timing: dict[str, Any] | None  #: timing.json (wall_s, env_steps), None if absent or unreadable


def config_seed(folder: Path) -> int | None:
    """The training seed in ``folder/config.yml`` (an integer >= 0), or None."""
    seed = _read_config(folder).get("seed")
    return seed if isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0 else None


def seed_runs(root: Path) -> tuple[list[SeedRun], str]:
    """The ``<algo>_seed<k>`` folders of ``root`` (sorted by algo, then seed) and, when there are none, the
    one line the report says instead ("" otherwise)."""
    if not root.exists():
        return [], f"no training-seed runs: {root} does not exist"
    if not root.is_dir():
        return [], f"no training-seed runs: {root} is not a folder"
    runs = []
    for d in root.iterdir():
        m = SEED_RUN_RE.match(d.name)
        if d.is_dir() and m:
            runs.append(SeedRun(m.group("algo").lower(), config_seed(d), d, read_timing(d)))
    runs.sort(key=lambda r: (r.algo, r.seed is None, r.seed or 0, r.path.name))
    if not runs:
        return [], f"no training-seed runs: {root} holds no <algo>_seed<k> folder"
    return runs, ""
