"""Simulation: scenarios + controllers (one or a batch) -> trajectories -> metrics.

Single runs, the CLI and the demo go through :func:`simulate`, sweeps and tuning through
:func:`simulate_metrics` (the same kernel call, chunked, metrics only). Two integrators behind one API:
``"fast"`` (the compiled batched kernel, :mod:`drill_env.kernel`) and ``"reference"`` (scipy, literal,
:mod:`drill_env.reference`).

CLI::

    python -m drill_env.simulate --wob-kn 120 --rpm 100 --kp 675 --ki 175 [--kw 1.4] [--t-end 100]
                                 [--integrator fast|reference] [--json] [--plot out.png]
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import kernel
from ..fe import FEModel, assemble
from ..metrics import METRIC_NAMES, compute
from ..params import RAD_S_TO_RPM, Actuators, BitRockLaw, Controller, DrillString, Scenario
from ..rows import ctrl_row, law_row  # noqa: F401  (re-exported: drill_env.simulate.ctrl_row / law_row)

#: Default fixed step of the fast kernel, s, and the default sampling interval of trajectories, s.
DEFAULT_DT = 0.01
DEFAULT_SAMPLE_DT = 0.01
#: Systems per kernel call when only metrics are kept, at most (bounds the memory of recorded samples) ...
METRICS_CHUNK = 256
#: ... and the memory budget of one chunk's recorded samples, bytes (long horizons get smaller chunks).
METRICS_CHUNK_BYTES = 256 * 2**20


@dataclass
class Trajectories:
    """Sampled outputs of a batch of runs: ``t`` (n,), every channel (B, n) (see kernel.OUTPUT_NAMES)."""

    t: np.ndarray
    channels: dict[str, np.ndarray]
    omega_ref: np.ndarray  #: (B,) rad/s
    wob_ref: np.ndarray  #: (B,) N
    status: np.ndarray  #: (B,) 0 = ok
    energy: dict[str, np.ndarray] = field(default_factory=dict)  #: W_in, W_damp, W_fric, E_kin, E_strain at end
    wall_s: float = 0.0

    def __getitem__(self, key: str) -> np.ndarray:
        return self.t if key == "t" else self.channels[key]

    def metrics(self, tau: float = 0.0, dt_window: float | None = 100.0) -> dict[str, np.ndarray]:
        """Metrics of every run (:func:`drill_env.metrics.compute`); NaN for runs whose status is not 0."""
        with np.errstate(invalid="ignore"):
            m = compute(self, self.omega_ref, self.wob_ref, tau=tau, dt_window=dt_window)
        failed = self.status != 0
        if failed.any():
            for v in m.values():
                v[failed] = np.nan
        return m


@dataclass
class Problem:
    """A batch of runs resolved into the kernel's arrays (one string shared by the batch)."""

    string: DrillString
    model: FEModel
    law: BitRockLaw
    scenarios: list[Scenario]
    controllers: list[Controller]
    ctrl: np.ndarray
    law_rows: np.ndarray
    actuators: Actuators = Actuators()

    @property
    def size(self) -> int:
        return len(self.scenarios)


def _broadcast(scenarios, controllers) -> tuple[list[Scenario], list[Controller]]:
    sc = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    co = [controllers] if isinstance(controllers, Controller) else list(controllers)
    if len(sc) == 1 and len(co) > 1:
        sc = sc * len(co)
    if len(co) == 1 and len(sc) > 1:
        co = co * len(sc)
    if len(sc) != len(co):
        raise ValueError(f"got {len(sc)} scenarios and {len(co)} controllers; give one of each or equal counts")
    if not sc:
        raise ValueError("nothing to simulate: the batch is empty")
    return sc, co


def make_problem(scenarios, controllers, string: DrillString | None = None, law: BitRockLaw | None = None,
                 actuators: Actuators | None = None):
    string = string or DrillString()
    law = law or BitRockLaw()
    actuators = actuators or Actuators()
    sc, co = _broadcast(scenarios, controllers)
    ctrl = np.array([ctrl_row(s, c, actuators) for s, c in zip(sc, co, strict=True)])
    laws = np.array([law_row(law, s.wob_kn, c.dynamic_wob) for s, c in zip(sc, co, strict=True)])
    return Problem(string, assemble(string), law, sc, co, ctrl, laws, actuators)


def initial_state(n_dof: int, initial_rpm: np.ndarray | float, batch: int | None = None,
                  wob_ref: np.ndarray | float = 0.0):
    """Untwisted string rotating freely at ``initial_rpm`` (section 4.1): (state, phase, t).

    The actuators start at zero table torque and at the WOB ``wob_ref`` (N) of the bit touching the rock.
    """
    w0 = np.atleast_1d(np.asarray(initial_rpm, dtype=float)) / RAD_S_TO_RPM
    if batch is not None and w0.size == 1:
        w0 = np.full(batch, w0[0])
    nb = w0.size
    state = np.zeros((nb, kernel.n_state(n_dof)))
    state[:, n_dof : 2 * n_dof] = w0[:, None]
    state[:, kernel.i_wob_applied(n_dof)] = wob_ref
    phase = np.where(w0 > 0.0, 1, 0).astype(np.int8)
    return state, phase, np.zeros(nb)


def _steps(t_end: float, dt: float, sample_dt: float) -> tuple[int, int]:
    rec_every = round(sample_dt / dt)
    if rec_every < 1 or not math.isclose(rec_every * dt, sample_dt, rel_tol=1e-9):
        raise ValueError(f"sample_dt = {sample_dt} s must be a whole multiple of dt = {dt} s")
    n_rec = round(t_end / sample_dt)
    if not math.isclose(n_rec * sample_dt, t_end, rel_tol=1e-9):
        raise ValueError(f"t_end = {t_end} s must be a whole multiple of sample_dt = {sample_dt} s")
    return n_rec * rec_every, rec_every


def start_states(prob: Problem, lo: int, hi: int, startup: str = "on_bottom", dt: float = DEFAULT_DT):
    """(state, phase, t) of runs lo..hi at t = 0: the paper's on-bottom start (:func:`initial_state`), or
    the end of the off-bottom procedure of :mod:`drill_env.startup` (run with each run's law row,
    actuators, torque limit and the kernel step ``dt``)."""
    from ..startup import check_startup, off_bottom_cached

    state, phase, t = initial_state(prob.model.n_dof, [s.initial_rpm for s in prob.scenarios[lo:hi]],
                                    wob_ref=np.array([s.wob_ref for s in prob.scenarios[lo:hi]]))
    if check_startup(startup) == "off_bottom":
        for b in range(lo, hi):
            res = off_bottom_cached(prob.string, prob.scenarios[b], tuple(prob.law_rows[b]), prob.actuators,
                                    prob.controllers[b].torque_max, dt)
            state[b - lo], phase[b - lo] = res.state, res.phase
    return state, phase, t


def _run_fast(prob: Problem, lo: int, hi: int, t_end: float, dt: float, sample_dt: float,
              startup: str = "on_bottom"):
    sp = kernel.StringPack(prob.model)
    nb = hi - lo
    state, phase, t = start_states(prob, lo, hi, startup, dt)
    status = np.zeros(nb, dtype=np.int8)
    ctrl = np.ascontiguousarray(prob.ctrl[lo:hi])
    law = np.ascontiguousarray(prob.law_rows[lo:hi])
    n_steps, rec_every = _steps(t_end, dt, sample_dt)
    # NaN-filled: a system that fails stops writing, and its unwritten samples must not look like data
    rec = np.full((nb, n_steps // rec_every + 1, kernel.N_OUT), np.nan)
    kernel.outputs(sp, state, phase, t, ctrl, law, out=rec[:, 0, :])
    t0 = time.perf_counter()
    kernel.advance(sp, state, phase, t, status, ctrl, law, dt, n_steps, rec[:, 1:, :], rec_every)
    wall = time.perf_counter() - t0
    return state, status, rec, wall


def _pack(prob: Problem, lo: int, hi: int, rec: np.ndarray, status, state, wall, sample_dt: float) -> Trajectories:
    n = prob.model.n_dof
    ch = {name: rec[:, :, i] for i, name in enumerate(kernel.OUTPUT_NAMES) if name != "t"}
    u, v = state[:, :n], state[:, n : 2 * n]
    energy = {
        "W_in": state[:, 2 * n],
        "W_damp": state[:, 2 * n + 1],
        "W_fric": state[:, 2 * n + 2],
        "E_kin": prob.model.kinetic_energy(v),
        "E_strain": prob.model.strain_energy(u),
    }
    return Trajectories(
        t=np.arange(rec.shape[1]) * sample_dt,  # the sampling grid, whatever happened to any one system
        channels=ch,
        omega_ref=np.array([s.omega_ref for s in prob.scenarios[lo:hi]]),
        wob_ref=np.array([s.wob_ref for s in prob.scenarios[lo:hi]]),
        status=status,
        energy=energy,
        wall_s=wall,
    )


def simulate(
    scenarios: Scenario | Sequence[Scenario] = Scenario(),
    controllers: Controller | Sequence[Controller] = Controller(),
    *,
    string: DrillString | None = None,
    law: BitRockLaw | None = None,
    actuators: Actuators | None = None,
    t_end: float | None = None,
    integrator: str = "fast",
    dt: float = DEFAULT_DT,
    sample_dt: float = DEFAULT_SAMPLE_DT,
    rtol: float = 1e-3,
    startup: str = "on_bottom",
) -> Trajectories:
    """Simulate one run or a batch (scenarios and controllers broadcast against each other).

    ``t_end`` defaults to the scenarios' horizon (they must share it). ``integrator`` is ``"fast"``
    (kernel, fixed step ``dt``) or ``"reference"`` (scipy RK45 at ``rtol``). Outputs are sampled every
    ``sample_dt`` seconds from t = 0. ``actuators``: top-drive / hook-load dynamics (default: ideal).
    ``startup``: ``"on_bottom"`` (the paper's start) or ``"off_bottom"`` (t = 0 is the end of the scripted
    off-bottom procedure of :mod:`drill_env.startup`, run by the fast kernel for either integrator).
    """
    prob = make_problem(scenarios, controllers, string, law, actuators)
    t_end = _horizon(prob, t_end)
    if integrator == "fast":
        state, status, rec, wall = _run_fast(prob, 0, prob.size, t_end, dt, sample_dt, startup)
        return _pack(prob, 0, prob.size, rec, status, state, wall, sample_dt)
    if integrator == "reference":
        return _run_reference(prob, t_end, sample_dt, rtol, startup, dt)
    raise ValueError(f"integrator = {integrator!r} is not allowed; allowed: 'fast', 'reference'")


def simulate_metrics(
    scenarios: Scenario | Sequence[Scenario],
    controllers: Controller | Sequence[Controller],
    *,
    string: DrillString | None = None,
    law: BitRockLaw | None = None,
    actuators: Actuators | None = None,
    t_end: float | None = None,
    dt: float = DEFAULT_DT,
    sample_dt: float = DEFAULT_SAMPLE_DT,
    chunk: int = METRICS_CHUNK,
    progress=None,
    startup: str = "on_bottom",
) -> dict[str, np.ndarray]:
    """Metrics (``METRIC_NAMES``, plus ``status``) of a large batch with the fast kernel, in chunks.

    ``startup`` as for :func:`simulate`.

    ``progress``, if given, is called with the number of runs finished after each chunk.
    """
    prob = make_problem(scenarios, controllers, string, law, actuators)
    t_end = _horizon(prob, t_end)
    out = {name: np.empty(prob.size) for name in METRIC_NAMES}
    out["status"] = np.zeros(prob.size, dtype=np.int8)
    per_run = (round(t_end / sample_dt) + 1) * kernel.N_OUT * 8
    chunk = max(1, min(chunk, METRICS_CHUNK_BYTES // per_run))
    for lo in range(0, prob.size, chunk):
        hi = min(lo + chunk, prob.size)
        state, status, rec, wall = _run_fast(prob, lo, hi, t_end, dt, sample_dt, startup)
        m = _pack(prob, lo, hi, rec, status, state, wall, sample_dt).metrics(dt_window=t_end)
        for name in METRIC_NAMES:
            out[name][lo:hi] = m[name]
        out["status"][lo:hi] = status
        if progress is not None:
            progress(hi - lo)
    return out


def _horizon(prob: Problem, t_end: float | None) -> float:
    if t_end is None:
        horizons = {s.t_end for s in prob.scenarios}
        if len(horizons) != 1:
            raise ValueError(f"scenarios have different horizons {sorted(horizons)}; pass t_end")
        t_end = horizons.pop()
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end = {t_end!r} s is out of range; allowed: (0, inf) s")
    return float(t_end)


def _run_reference(prob: Problem, t_end: float, sample_dt: float, rtol: float, startup: str = "on_bottom",
                   dt: float = DEFAULT_DT) -> Trajectories:
    from ..reference import FrictionSpec, ReferenceModel, held_inputs, integrate

    n = prob.model.n_dof
    n_rec = round(t_end / sample_dt)
    t_eval = np.linspace(0.0, n_rec * sample_dt, n_rec + 1)
    rec = np.empty((prob.size, n_rec + 1, kernel.N_OUT))
    finals = np.empty((prob.size, kernel.n_state(n)))
    status = np.zeros(prob.size, dtype=np.int8)
    starts, _, _ = start_states(prob, 0, prob.size, startup, dt)
    t0 = time.perf_counter()
    for b, (sc, co) in enumerate(zip(prob.scenarios, prob.controllers, strict=True)):
        fric = FrictionSpec.from_law(prob.law, sc.wob_kn, co.dynamic_wob)
        ref = ReferenceModel(prob.model, prob.law.stick_threshold, fric)
        inp = held_inputs(sc, co, prob.actuators)
        sol = integrate(ref, starts[b], 0.0, t_eval[-1], inp, t_eval=t_eval, rtol=rtol)
        for k in range(sol.t.size):
            o = ref.outputs(sol.t[k], sol.y[:, k], inp)
            rec[b, k] = [o[name] for name in kernel.OUTPUT_NAMES]
        finals[b] = sol.y[:, -1]
    wall = time.perf_counter() - t0
    return _pack(prob, 0, prob.size, rec, status, finals, wall, sample_dt)


def warm_up() -> None:
    """Compile (or load from cache) the kernel so that timings exclude compilation."""
    simulate(Scenario(t_end=0.02), Controller(), t_end=0.02)
