"""Policies side by side on the same scenarios: which policies (the paper's baselines or saved agents), the
plan of scenarios and seeds every one of them meets, the episodes, and their metrics per case.

``evaluate.py`` is the command line on top of this; :mod:`agents.report` writes what it returns.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.envs import make_env
from agents.episodes import episode_metrics, run_episode
from agents.loading import LoadedAgent, check_spaces, load_agent
from baselines.registry import BASELINES as _BASELINE_FACTORIES
from baselines.registry import describe as describe_baseline
from baselines.registry import make_baseline
from drill_env import ENV_ID, RIG_ENV_ID
from drill_env.cli import CLIError

#: ``--policy`` short names of the classical baselines (:mod:`baselines.registry`).
BASELINES = tuple(_BASELINE_FACTORIES)
#: The env ids evaluate.py runs on: the paper's ideal model and the rig variant.
ENV_IDS = (ENV_ID, RIG_ENV_ID)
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
    kind: str  #: a baseline name of :data:`BASELINES`, or "agent"
    agent: LoadedAgent | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)  #: interface env kwargs (agents)
    #: one line per WOB_ref with the gains / design the baseline used (filled when it is built)
    notes: dict[float, str] = field(default_factory=dict)

    def describe(self, wob_kn: float) -> str:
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
        if self.kind == "agent":
            return self.agent
        try:
            policy = make_baseline(self.kind, env)
        except ValueError as exc:
            raise CLIError(f"--policy {self.kind}: {exc}") from None
        self.notes[float(wob_kn)] = describe_baseline(self.kind, policy)
        return policy


def resolve_policies(names: list[str], device: str) -> list[PolicySpec]:
    """One spec per ``--policy`` name (a baseline or a saved agent), with names made unique."""
    specs: list[PolicySpec] = []
    used: set[str] = set()
    for name in names:
        if name in BASELINES:
            spec = PolicySpec(name, name)
        else:
            agent = load_agent(name, device=device)
            spec = PolicySpec(agent.name, "agent", agent, dict(agent.env_kwargs))
        base, k = spec.name, 2
        while spec.name in used:
            spec.name = f"{base}_{k}"
            k += 1
        used.add(spec.name)
        specs.append(spec)
    return specs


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
        if self.env_id == RIG_ENV_ID:  # the case is the nominal scenario; episodes are drawn around it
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
        return env, spec.controller(float(env_kwargs["wob_kn"]), env)
    except BaseException:
        env.close()
        raise


def interface_changes(spec: PolicySpec, extra: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """``{kwarg: (trained value, requested value)}`` for each interface kwarg (:data:`INTERFACE_KWARGS`)
    that ``extra`` sets to something else than the agent was trained with (env defaults included)."""
    from drill_env.env import EnvConfig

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


def rollout(spec: PolicySpec, env_kwargs: dict[str, Any], seeds: list[int], deterministic: bool = True,
            env_id: str = ENV_ID):
    """Episodes of one policy on one case: (trajectories, control_dt). Each trajectory also holds the
    episode's ``omega_ref``, ``wob_ref`` and ``drawn`` scenario."""
    env, policy = open_case(spec, env_kwargs, env_id)
    try:
        u = env.unwrapped
        trajs = []
        for s in seeds:
            traj = run_episode(env, policy, seed=s, deterministic=deterministic)
            traj["drawn"] = drawn_scenario(u)
            traj["omega_ref"], traj["wob_ref"] = float(u.omega_ref), float(u.wob_ref)
            trajs.append(traj)
        dt = float(getattr(u, "control_dt", env_kwargs.get("control_dt", float("nan"))))
        return trajs, dt
    finally:
        env.close()


def drawn_scenario(u) -> dict[str, float]:
    """The episode's actual scenario (after any randomization): WOB_ref, omega_ref, friction scales."""
    sc = getattr(u, "scenario", None)
    fr = getattr(u, "friction", None)
    return {
        "drawn_wob_kn": float(sc.wob_kn) if sc is not None else float("nan"),
        "drawn_rpm": float(sc.rpm) if sc is not None else float("nan"),
        "drawn_initial_rpm": float(sc.initial_rpm) if sc is not None else float("nan"),
        "scale_a1": float(getattr(fr, "scale_a1", float("nan"))),
        "scale_a2": float(getattr(fr, "scale_a2", float("nan"))),
        "scale_beta": float(getattr(fr, "scale_beta", float("nan"))),
    }


def evaluate(specs: list[PolicySpec], plan: EvalPlan, log=print, rows: list | None = None, curves: dict | None = None):
    """Run every policy on every case; (one row per policy, case and episode, the trajectories of episode 0
    keyed by (policy, wob, rpm)). Given ``rows`` and ``curves``, fills those, so that a caller interrupted
    mid-way (KeyboardInterrupt) keeps every case that finished: the rows of a case are added when all its
    episodes are done."""
    rows = [] if rows is None else rows
    curves = {} if curves is None else curves
    seeds = plan.seeds
    for spec in specs:
        for wob, rpm in plan.cases():
            t0 = time.perf_counter()
            trajs, dt = rollout(spec, plan.env_kwargs(spec, wob, rpm), seeds, plan.deterministic, plan.env_id)
            case_rows = []
            for e, traj in enumerate(trajs):
                m = episode_metrics(traj, traj["omega_ref"], traj["wob_ref"])
                case_rows.append(
                    {
                        "policy": spec.name,
                        "wob_kn": wob,
                        "rpm": rpm,
                        "episode": e,
                        **m,
                        "control_dt": dt,
                        "seed": seeds[e],
                        "terminated": bool(traj["terminated"]),
                        **traj["drawn"],
                    }
                )
            rows.extend(case_rows)
            curves[(spec.name, wob, rpm)] = trajs[0]
            js = [r["J"] for r in rows[-len(trajs) :]]
            log(
                f"[eval] {spec.name:>12} WOB {wob:g} kN, {rpm:g} rpm: J = {100 * np.mean(js):.2f} % "
                f"({len(trajs)} ep, {time.perf_counter() - t0:.1f} s)"
            )
    return rows, curves


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Means over episodes per (policy, wob, rpm), in first-seen order."""
    from drill_env.metrics import METRIC_NAMES

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["wob_kn"], r["rpm"]), []).append(r)
    out = []
    for (pol, wob, rpm), rs in groups.items():
        s = {"policy": pol, "wob_kn": wob, "rpm": rpm, "episodes": len(rs), "control_dt": rs[0]["control_dt"]}
        for k in METRIC_NAMES:
            s[k] = float(np.mean([r[k] for r in rs]))
        s["J_std"] = float(np.std([r["J"] for r in rs]))
        out.append(s)
    return out
