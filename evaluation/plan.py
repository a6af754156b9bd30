"""Policies side by side on the same scenarios: which policies (the paper's baselines or saved agents) and the
plan of scenarios and seeds every one of them meets, checked before any episode runs.

:mod:`evaluation.run` runs a plan, :mod:`evaluation.report` writes what it returns, ``evaluate.py``
(:mod:`evaluation.cli`) is the command line on top.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.envs import make_env
from agents.loading import LoadedAgent, check_spaces, load_agent
from baselines.registry import BASELINES as _BASELINE_FACTORIES
from baselines.registry import describe as describe_baseline
from baselines.registry import make_baseline
from drill_env import ENV_ID, RIG_ENV_ID, RIG_V1_ENV_ID
from drill_env.cli import CLIError

#: ``--policy`` short names of the classical baselines (:mod:`baselines.registry`).
BASELINES = tuple(_BASELINE_FACTORIES)
#: The env ids evaluate.py runs on: the paper's ideal model and the rig variants (v1: the drive's anti-reverse).
ENV_IDS = (ENV_ID, RIG_ENV_ID, RIG_V1_ENV_ID)
#: The rig ids (nominal scenario per case, randomization around it, the 20 ms sensor delay).
RIG_IDS = (RIG_ENV_ID, RIG_V1_ENV_ID)
#: Keys of the rig's domain randomization that ``--wob-kn`` / ``--rpm`` fix (episodes drawn around the case).
CASE_KEYS = ("wob_kn", "rpm")
#: Env kwargs that give an agent's actions and observations their meaning: the control tick (and the
#: scaling of the acceleration channel), the observation layout, and the torque / WOB scaling of both.
#: ``evaluate.py --env-kwargs`` may not change them for an agent (unless ``allow_interface_change``).
INTERFACE_KWARGS = ("control_dt", "obs_mode", "torque_max_knm", "wob_offset_frac")
#: Columns of the episode's actual scenario (after any randomization), see :func:`drawn_scenario`.
DRAWN_COLUMNS = ("drawn_wob_kn", "drawn_rpm", "drawn_initial_rpm", "scale_a1", "scale_a2", "scale_beta")


# --------------------------------------------------------------------------------------------------
# policies


@dataclass
class PolicySpec:
    name: str
    kind: str  #: a baseline name of :data:`BASELINES`, "agent", or "custom" (an importable object, ``agent``)
    agent: LoadedAgent | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)  #: interface env kwargs (agents)
    #: one line per WOB_ref with the gains / design the baseline used (filled when it is built)
    notes: dict[float, str] = field(default_factory=dict)

    @property
    def is_baseline(self) -> bool:
        return self.kind in BASELINES

    def describe(self, wob_kn: float) -> str:
        if self.kind == "custom":
            return f"user policy `{self.agent.spec}` ({type(self.agent.obj).__name__}.predict)"
        if self.kind == "agent":
            a = self.agent
            where = {
                "model": "carried by the model zip",
                "config.yml": "from its config.yml",
                "rl-zoo config": "from its rl-zoo config.yml and args.yml",
            }.get(a.settings_from, a.settings_from or "unknown: a bare model")
            return f"{a.algo.upper()} agent `{a.path}`, trained with env kwargs {a.env_kwargs or '{}'} ({where})"
        return self.notes.get(float(wob_kn), "")

    def controller(self, wob_kn: float, env):
        """The policy object for one scenario: the agent, or the baseline built for ``env`` (its nominal
        scenario, law and action mapping; :func:`baselines.registry.make_baseline`)."""
        if self.kind in ("agent", "custom"):
            return self.agent
        try:
            policy = make_baseline(self.kind, env)
        except ValueError as exc:
            raise CLIError(f"--policy {self.kind}: {exc}") from None
        self.notes[float(wob_kn)] = describe_baseline(self.kind, policy)
        return policy


def unknown_policy(name: str) -> str:
    """The message for a ``--policy`` that is neither a baseline nor a file or folder: what there is, and the
    likely meant one (a baseline in other case, a shipped agent's folder, a close spelling)."""
    import difflib

    from drill_env.files import display_path
    from evaluation.scoreboard.discover import PRETRAINED, shipped_agents

    shipped = [d.name for d in shipped_agents()]
    meant = [b for b in BASELINES if b.lower() == name.lower()]
    meant += [display_path(PRETRAINED / d) for d in shipped if d.lower() == Path(name).name.lower()]
    meant = meant or difflib.get_close_matches(name, [*BASELINES, *shipped], n=1)
    meant = [display_path(PRETRAINED / m) if m in shipped else m for m in meant]
    hint = f"did you mean {meant[0]}? " if meant else ""
    agents = f"shipped agents: {', '.join(display_path(PRETRAINED / d) for d in shipped) or 'none'}"
    if "/" in name or Path(name).suffix:  # a path: not a baseline name
        return f"no such model file or run folder {name!r}; {hint}{agents}"
    return f"no such baseline, model file or run folder {name!r}; {hint}baselines: {', '.join(BASELINES)}; {agents}"


def resolve_policies(names: list[str], device: str) -> list[PolicySpec]:
    """One spec per ``--policy`` name (a baseline or a saved agent), with names made unique."""
    specs: list[PolicySpec] = []
    used: set[str] = set()
    for name in names:
        if name in BASELINES:
            spec = PolicySpec(name, name)
        elif is_object_spec(name):
            obj = import_policy(name)
            spec = PolicySpec(obj.name, "custom", obj)
        else:
            if not Path(name).exists():
                raise CLIError(unknown_policy(name))
            agent = load_agent(name, device=device)
            spec = PolicySpec(agent.name, "agent", agent, dict(agent.env_kwargs))
        base, k = spec.name, 2
        while spec.name in used:
            spec.name = f"{base}_{k}"
            k += 1
        used.add(spec.name)
        specs.append(spec)
    return specs


@dataclass
class ImportedPolicy:
    """A user's policy given as ``package.module:Name``: the object's SB3-style ``predict``."""

    spec: str
    obj: Any

    @property
    def name(self) -> str:
        return self.spec.rpartition(":")[2]

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.obj.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def is_object_spec(name: str) -> bool:
    """True for ``module.path:Name`` (a colon, no path separator before it, no existing file of that name)."""
    from pathlib import Path

    mod, sep, attr = name.partition(":")
    return bool(sep) and "/" not in mod and "\\" not in mod and not Path(name).exists()


def import_policy(spec: str) -> ImportedPolicy:
    """``--policy my_package.module:MyPolicy``: import the module, take the attribute (dots walk into it); a
    class is instantiated with no arguments, anything else is used as it is; it must have ``predict``.
    CLIError with one line otherwise."""
    import importlib

    mod_name, _, attr = spec.partition(":")
    if not mod_name or not attr or not all(p.isidentifier() for p in mod_name.split(".") + attr.split(".")):
        raise CLIError(f"--policy {spec}: expected module.path:Name (an importable module, a colon, an object)")
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as exc:
        raise CLIError(f"--policy {spec}: cannot import module {mod_name!r} ({exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise CLIError(f"--policy {spec}: module {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if isinstance(obj, type):
        try:
            obj = obj()
        except Exception as exc:  # a user's constructor: any failure is one line
            raise CLIError(f"--policy {spec}: {attr}() failed: {type(exc).__name__}: {exc}") from None
    if not callable(getattr(obj, "predict", None)):
        raise CLIError(f"--policy {spec}: {type(obj).__name__} has no predict(obs, state=None, episode_start=None, "
                       "deterministic=True) method (stable-baselines3's policy interface)")
    return ImportedPolicy(spec, obj)


# --------------------------------------------------------------------------------------------------
# scenarios and episodes


@dataclass(frozen=True)
class EvalPlan:
    """What every policy meets: each (WOB_ref, omega_ref) case for ``episodes`` episodes with the same reset
    seeds, the horizon, the domain randomization and extra env kwargs."""

    wobs: list[float]
    rpms: list[float]
    episodes: int = 1
    seed: int = 0
    t_end: float = 100.0
    randomize: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    deterministic: bool = True
    #: the env id every policy runs on (:data:`ENV_IDS`)
    env_id: str = ENV_ID
    #: run agents with ``extra`` kwargs that change their interface (warned), instead of refusing
    allow_interface_change: bool = False
    #: run a model that has no training settings (no config.yml, none in the zip) on the env defaults
    allow_bare_model: bool = False

    @property
    def seeds(self) -> list[int]:
        return [self.seed + e for e in range(self.episodes)]

    def cases(self) -> list[tuple[float, float]]:
        """The (WOB_ref kN, omega_ref rpm) cases: each WOB, and for each WOB every rpm."""
        return [(wob, rpm) for wob in self.wobs for rpm in self.rpms]

    def env_kwargs(self, spec: PolicySpec, wob: float, rpm: float) -> dict[str, Any]:
        """The env kwargs of one policy on one case: its interface, the extra kwargs, then the scenario."""
        kw = {**spec.env_kwargs, **self.extra, "wob_kn": wob, "rpm": rpm, "t_end": self.t_end}
        if self.env_id in RIG_IDS:  # the case is the nominal scenario; episodes are drawn around it
            kw["randomize"] = self.randomize
            if "sensor_delay_ticks" not in kw:  # the rig's 20 ms in this policy's ticks (0.1 s agents: 1 tick)
                from drill_env.env_config import EnvConfig
                from drill_env.presets import rig_sensor_delay_ticks

                kw["sensor_delay_ticks"] = rig_sensor_delay_ticks(kw.get("control_dt", EnvConfig.control_dt))
        elif self.randomize:
            kw["randomize"] = self.randomize
        return kw


def open_case(spec: PolicySpec, env_kwargs: dict[str, Any], env_id: str = ENV_ID):
    """(env, policy) of one policy on one case; CLIError if the env cannot be made or the agent does not fit it."""
    env = make_env(env_kwargs, env_id)
    try:
        if spec.kind == "agent":
            check_spaces(spec.agent, env)
        return env, spec.controller(float(env_kwargs.get("wob_kn", env.unwrapped.config.wob_kn)), env)
    except BaseException:
        env.close()
        raise


def interface_changes(spec: PolicySpec, extra: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """``{kwarg: (trained value, requested value)}`` for each interface kwarg (:data:`INTERFACE_KWARGS`)
    that ``extra`` sets to something else than the agent was trained with (env defaults included)."""
    from drill_env.env_config import EnvConfig

    if spec.kind != "agent":
        return {}
    defaults = EnvConfig()
    out = {}
    for key in INTERFACE_KWARGS:
        if key in extra:
            trained = spec.env_kwargs.get(key, getattr(defaults, key))
            if extra[key] != trained:
                out[key] = (trained, extra[key])
    return out


def _interface_departures(spec: PolicySpec, plan: EvalPlan) -> list[str]:
    """CLIError for an interface change the plan does not allow; else its warnings."""
    warnings = []
    changed = interface_changes(spec, plan.extra)
    if changed:
        what = ", ".join(f"{k}={new!r} (trained with {old!r})" for k, (old, new) in changed.items())
        if not plan.allow_interface_change:
            raise CLIError(
                f"--env-kwargs {what} changes what the actions and observations of agent {spec.name!r} mean; "
                f"drop it, or pass --allow-interface-change to run it anyway (warned in the report)"
            )
        warnings.append(f"agent `{spec.name}` runs with an interface it was not trained with: {what}")
    return warnings


def _bare_departures(spec: PolicySpec, plan: EvalPlan) -> list[str]:
    """CLIError for a bare model the plan does not allow; else its warning."""
    warnings = []
    if getattr(spec.agent, "bare", False):
        if not plan.allow_bare_model:
            raise CLIError(
                f"{spec.agent.path}: a bare model (no config.yml beside it, no settings in the zip): its control "
                f"tick, action scaling and observation normalization are unknown; give its run folder, or pass "
                f"--allow-bare-model to run it on the env defaults (warned in the report)"
            )
        warnings.append(
            f"agent `{spec.name}` is a bare model ({spec.agent.path}): run on the env defaults with no observation "
            f"normalization; its training settings are unknown"
        )
    return warnings


def check_plan(specs: list[PolicySpec], plan: EvalPlan) -> list[str]:
    """Fail fast: every (policy, case) env builds and every agent fits it, before any episode runs; an agent
    whose interface ``--env-kwargs`` would change, or a bare model, is refused unless the plan allows it.
    The warnings to print and to put in the report (the allowed departures)."""
    warnings: list[str] = []
    for spec in specs:
        if spec.kind == "agent":
            warnings += _interface_departures(spec, plan)
        for wob, rpm in plan.cases():  # builds every env, checks the agent's spaces against it
            env, _ = open_case(spec, plan.env_kwargs(spec, wob, rpm), plan.env_id)
            env.close()
        if spec.kind == "agent":
            warnings += _bare_departures(spec, plan)
    return warnings
