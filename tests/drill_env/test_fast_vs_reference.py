"""The fast kernel against the slow literal reference integrator (and the paper's numbers)."""

import numpy as np
import pytest

from drill_env import kernel
from drill_env.fe import assemble
from drill_env.paper import PAPER_CASES
from drill_env.params import BitRockLaw, Controller, DrillString, Scenario
from drill_env.reference import FrictionSpec, HeldInputs, ReferenceModel, integrate
from drill_env.simulate import initial_state, simulate

# (wob_kn, kp, ki, kw_kns, J of the paper): Table 3 and section 4.3, from the one table of the paper's cases
PAPER = [(c.wob_kn, c.kp, c.ki, c.kw_kns, c.J_paper) for c in PAPER_CASES]


def _batch(cases):
    return [Scenario(wob_kn=c[0]) for c in cases], [Controller(kp=c[1], ki=c[2], kw_kns=c[3]) for c in cases]


def test_fast_J_within_12_percent_of_the_paper():
    sc, co = _batch(PAPER)
    j = simulate(sc, co).metrics()["J"]
    paper = np.array([c[4] for c in PAPER])
    rel = np.abs(j - paper) / paper
    assert np.all(rel <= 0.12), dict(zip([c[:4] for c in PAPER], np.round(100 * j, 2), strict=True))


@pytest.mark.slow
@pytest.mark.parametrize("case", PAPER, ids=lambda c: f"{c[0]}kN-kp{c[1]}-ki{c[2]}-kw{c[3]}")
def test_fast_matches_reference_on_paper_cases(case):
    sc, co = _batch([case])
    fast = simulate(sc, co).metrics()
    ref = simulate(sc, co, integrator="reference").metrics()
    assert abs(fast["J"][0] - ref["J"][0]) <= 0.003  # 0.3 percentage points
    assert abs(fast["max_bit_rpm"][0] - ref["max_bit_rpm"][0]) <= 1.0
    assert abs(fast["stick_fraction"][0] - ref["stick_fraction"][0]) <= 0.01


@pytest.mark.slow
def test_figure6_stick_slip_fast_and_reference():
    """Kp 200, Ki 100, 120 kN, 100 rpm: sustained stick-slip, bit peak above twice the target."""
    sc, co = Scenario(wob_kn=120, rpm=100), Controller(kp=200, ki=100)
    fast, ref = simulate(sc, co), simulate(sc, co, integrator="reference")
    jf, jr = fast.metrics()["J"][0], ref.metrics()["J"][0]
    assert abs(jf - jr) <= 0.02
    for tr in (fast, ref):
        wb = tr["omega_bit"][0]
        assert wb.max() > 2.0 * sc.omega_ref
        late = tr.t > 50.0
        stuck_late = tr["stuck"][0][late] > 0.5
        onsets = np.count_nonzero(np.diff(stuck_late.astype(int)) == 1)
        assert onsets >= 2, f"stick phases starting after t = 50 s: {onsets}"  # recurring, ~22 s period


def _ctrl(inp: HeldInputs) -> np.ndarray:
    """The kernel's ctrl row for held inputs, column by column."""
    row = np.zeros((1, kernel.N_CTRL))  # zeros: a column left unset (a flag) must not be stale memory
    for col, value in (
        (kernel.C_TORQUE_CMD, inp.torque_cmd), (kernel.C_KP, inp.kp), (kernel.C_KI, inp.ki),
        (kernel.C_OMEGA_REF, inp.omega_ref), (kernel.C_WOB_CMD, inp.wob_cmd), (kernel.C_KW, inp.kw),
        (kernel.C_TORQUE_MIN, inp.torque_min), (kernel.C_TORQUE_MAX, inp.torque_max),
        (kernel.C_TORQUE_TAU, inp.torque_tau), (kernel.C_TORQUE_SLEW, inp.torque_slew),
        (kernel.C_WOB_TAU, inp.wob_tau), (kernel.C_WOB_SLEW, inp.wob_slew), (kernel.C_WOB_MAX, inp.wob_max),
        (kernel.C_ANTI_REVERSE, float(inp.anti_reverse)),
    ):
        row[0, col] = value
    return kernel.set_actuator_flags(row)


@pytest.mark.parametrize("use_fit", [False, True])
def test_piecewise_constant_inputs_tick_by_tick(use_fit):
    """gymnax-style: Figure 6 PI plus random held residual torque, WOB and K_w, tick by tick.

    The kernel runs 29 s alone, then 4 s across the end of a long stick phase (release, re-sticks,
    slip) are checked tick by tick. Each tick starts the reference from the kernel's state (stick-slip is
    sensitive to initial conditions, so free-running trajectories part ways); end-of-tick states must agree.
    """
    model = assemble(DrillString())
    sp = kernel.StringPack(model)
    n = model.n_dof
    rng = np.random.default_rng(7)
    tick, n_free, n_checked = 0.1, 290, 40
    fric = FrictionSpec(0.029, 0.079, 0.097, use_fit)
    law = np.zeros((1, kernel.N_LAW))
    law[0, :7] = 0.029, 0.079, 0.097, float(use_fit), 1.0, 1.0, 1.0  # L_A1 .. L_SCALE_BETA
    ref = ReferenceModel(model, 1e-4, fric)
    state, phase, t = initial_state(n, 70.0)
    status = np.zeros(1, dtype=np.int8)
    phases = []
    for k in range(n_free + n_checked):
        inp = HeldInputs(
            torque_cmd=float(rng.uniform(-1e3, 1e3)),
            kp=200.0,
            ki=100.0,
            omega_ref=100 * np.pi / 30,
            wob_cmd=float(rng.uniform(110e3, 130e3)),
            kw=float(rng.choice([0.0, 1e3])),
            torque_min=0.0,
            torque_max=20e3,
        )
        ctrl = _ctrl(inp)
        y_start = state[0].copy()
        kernel.advance(sp, state, phase, t, status, ctrl, law, 0.01, round(tick / 0.01))
        assert t[0] == pytest.approx((k + 1) * tick)
        if k < n_free:
            continue
        phases.append(int(phase[0]))
        sol = integrate(ref, y_start, k * tick, (k + 1) * tick, inp, rtol=1e-4, atol=1e-6)
        y = sol.y[:, -1]
        assert abs(state[0, 2 * n - 1] - y[2 * n - 1]) < 0.02, f"bit speed, tick {k}"
        assert abs(state[0, n] - y[n]) < 0.01, f"table speed, tick {k}"
        assert np.allclose(state[0, :n], y[:n], atol=2e-3), f"angles, tick {k}"
    assert status[0] == 0
    changes = np.count_nonzero(np.diff(phases))
    assert phases.count(0) >= 5 and changes >= 3, f"no stick-slip in the checked ticks: {phases}"


def test_batch_results_do_not_depend_on_batch_composition():
    sc, co = _batch(PAPER)
    together = simulate(sc, co)
    for i, (s, c) in enumerate(zip(sc, co, strict=True)):
        alone = simulate(s, c)
        assert np.array_equal(together["omega_bit"][i], alone["omega_bit"][0])  # bitwise
        assert np.array_equal(together["torque_table"][i], alone["torque_table"][0])


def test_friction_law_source_follows_the_paper_rule():
    law = BitRockLaw()
    assert law.coefficients(120.0) == (0.029, 0.079, 0.097)  # constant WOB in Table 2: Table 2
    assert law.uses_fit(120.0, dynamic_wob=True)  # dynamic WOB: eq. (6)
    assert law.uses_fit(110.0, dynamic_wob=False)  # not a Table 2 column: eq. (6)
    with pytest.raises(ValueError, match="table2"):
        BitRockLaw(source="table2").coefficients(110.0)


def test_a_failed_run_does_not_corrupt_its_batch():
    """Absurd gains blow one run up; its metrics are NaN with a status, the others are untouched."""
    from drill_env.simulate import simulate_metrics

    sc = [Scenario(wob_kn=100.0, t_end=5.0)] * 3
    co = [Controller(kp=1e6, ki=0.0), Controller(kp=1e5, ki=1e6), Controller(kp=675.0, ki=125.0)]
    batch = simulate_metrics(sc, co)
    assert batch["status"][0] != 0 and np.isnan(batch["J"][0])
    for i in (1, 2):
        alone = simulate_metrics(sc[i], co[i])
        assert batch["status"][i] == 0 and batch["J"][i] == pytest.approx(alone["J"][0], rel=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("torque_tau, torque_slew", [(0.08, 50e3), (0.0, 20e3)])
def test_actuator_lags_tick_by_tick(torque_tau, torque_slew):
    """Held torque and WOB commands (an env action) through the top-drive and hook-load lags with slew
    limits: the kernel's exact lag solution against the reference's lag ODEs, tick by tick across stick-slip."""
    model = assemble(DrillString())
    sp = kernel.StringPack(model)
    n = model.n_dof
    rng = np.random.default_rng(11)
    tick, n_free, n_checked = 0.1, 80, 100
    fric = FrictionSpec(0.0, 0.0, 0.0, True)
    law = np.zeros((1, kernel.N_LAW))
    law[0, :7] = 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0  # L_A1 .. L_SCALE_BETA
    ref = ReferenceModel(model, 1e-4, fric)
    state, phase, t = initial_state(n, 70.0, wob_ref=120e3)
    status = np.zeros(1, dtype=np.int8)
    phases = []
    for k in range(n_free + n_checked):
        high = (k // 30) % 2  # 3 s blocks of low and high torque: the bit sticks, then breaks free
        inp = HeldInputs(torque_cmd=float(rng.uniform(0.0, 3e3) + high * 12e3), kp=0.0, ki=0.0,
                         omega_ref=100 * np.pi / 30, wob_cmd=float(rng.uniform(100e3, 140e3)), kw=0.0,
                         torque_min=0.0, torque_max=40e3, torque_tau=torque_tau, torque_slew=torque_slew,
                         wob_tau=0.8, wob_slew=10e3)
        y_start = state[0].copy()
        kernel.advance(sp, state, phase, t, status, _ctrl(inp), law, 0.01, round(tick / 0.01))
        if k < n_free:
            continue
        phases.append(int(phase[0]))
        sol = integrate(ref, y_start, k * tick, (k + 1) * tick, inp, rtol=1e-5, atol=1e-6)
        y = sol.y[:, -1]
        assert abs(state[0, 2 * n - 1] - y[2 * n - 1]) < 0.02, f"bit speed, tick {k}"
        assert abs(state[0, n] - y[n]) < 0.01, f"table speed, tick {k}"
        # the reference's own error at rtol 1e-5 across the slew-limit kink is a few N m (the kernel's lag
        # is exact: tests/drill_env/test_actuators.py); 1e-3 of the command range
        assert state[0, kernel.i_torque_applied(n)] == pytest.approx(y[kernel.i_torque_applied(n)], abs=15.0)
        assert state[0, kernel.i_wob_applied(n)] == pytest.approx(y[kernel.i_wob_applied(n)], abs=40.0)
    assert status[0] == 0
    assert phases.count(0) >= 3 and np.count_nonzero(np.diff(phases)) >= 2, f"no stick-slip checked: {phases}"
