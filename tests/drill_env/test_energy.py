"""Energy balance: input work - dissipation (damping, friction) = change of kinetic + strain energy."""

import numpy as np
import paper_values as P
import pytest

from drill_env import kernel
from drill_env.fe import assemble
from drill_env.params import Controller, DrillString, Scenario
from drill_env.simulate import ctrl_row, simulate


@pytest.mark.parametrize("integrator", ["fast", "reference"])
def test_energy_balance_on_the_figure6_stick_slip_case(integrator):
    sc, co = Scenario(wob_kn=120, rpm=100, t_end=30.0), Controller(kp=200, ki=100)
    tr = simulate(sc, co, integrator=integrator)
    assert tr.metrics(dt_window=30.0)["stick_fraction"][0] > 0.1  # a genuine stick-slip run
    model = assemble(DrillString())
    e_start = model.kinetic_energy(np.full(model.n_dof, sc.omega_ref * sc.initial_rpm / sc.rpm))
    e = {k: v[0] for k, v in tr.energy.items()}
    work_net = e["W_in"] - e["W_damp"] - e["W_fric"]
    stored = e["E_kin"] + e["E_strain"] - e_start
    assert e["W_in"] > 1e6 and e["W_fric"] > 1e6 and e["W_damp"] > 0
    assert abs(work_net - stored) <= 1e-3 * e["W_in"], (work_net, stored)


def test_energy_balance_recomputed_by_quadrature_outside_the_kernel():
    """The work terms of the Figure 6 case from a recorded trajectory, with the test's own M, K and eq. (3).

    11 s at 1 ms steps from the paper's start (70 rpm, untwisted) cover the first slip, the first stick
    (from ~0.44 s) and the release (~9.5 s). From the recorded states: W_in = int T_t w_t dt (T_t from
    eq. 3 typed here), W_damp = int v^T (alpha K) v dt, W_fric = int T_b w_b dt (T_b as reported by the
    kernel's outputs), and E = v^T M v / 2 + u^T K u / 2, by the trapezoidal rule.
    """
    n = P.N_ELEMENTS + 1
    M, K = P.assembled()
    w_ref, kp, ki, wob = 100 * P.RPM, 200.0, 100.0, 120e3
    sp = kernel.StringPack(assemble(DrillString()))
    c = ctrl_row(Scenario(), Controller())[None, :].copy()  # actuator columns at their default (off)
    c[0, kernel.C_TORQUE_CMD], c[0, kernel.C_KW] = 0.0, 0.0
    c[0, [kernel.C_KP, kernel.C_KI, kernel.C_OMEGA_REF, kernel.C_WOB_CMD]] = kp, ki, w_ref, wob
    c[0, kernel.C_TORQUE_MIN], c[0, kernel.C_TORQUE_MAX] = -np.inf, np.inf
    lw = np.zeros((1, kernel.N_LAW))
    lw[0, [kernel.L_A1, kernel.L_A2, kernel.L_BETA]] = P.TABLE2[120.0]
    lw[0, [kernel.L_SCALE_A1, kernel.L_SCALE_A2, kernel.L_SCALE_BETA]] = 1.0
    y = np.zeros((1, kernel.n_state(n)))
    y[0, n : 2 * n] = 70 * P.RPM
    phase, t, status = np.ones(1, dtype=np.int8), np.zeros(1), np.zeros(1, dtype=np.int8)
    dt, steps = 1e-3, 11_000
    X = np.empty((steps + 1, y.shape[1]))
    tb = np.empty(steps + 1)
    ph = np.empty(steps + 1, dtype=np.int8)
    tt = np.empty(steps + 1)
    out = np.empty((1, kernel.N_OUT))
    for j in range(steps + 1):
        if j:
            kernel.advance(sp, y, phase, t, status, c, lw, dt, 1)
        kernel.outputs(sp, y, phase, t, c, lw, out=out)
        X[j], tb[j], ph[j], tt[j] = y[0], out[0, kernel.O_TORQUE_BIT], phase[0], t[0]
    assert status[0] == 0
    np.testing.assert_allclose(tt, np.arange(steps + 1) * dt, rtol=0, atol=1e-9)
    stuck = ph == 0
    assert stuck.any() and not stuck[0] and not stuck[-1]  # slip, stick, slip again
    assert np.all(X[stuck, 2 * n - 1] == 0.0)
    assert np.all(X[ph == 1, 2 * n - 1] >= 0.0)  # slipping forward never turns the bit backwards (eq. 2)
    u, v = X[:, :n], X[:, n : 2 * n]
    tq = kp * (w_ref - v[:, 0]) + ki * (w_ref * tt - u[:, 0])  # eq. (3), no limits
    w_in = np.trapezoid(tq * v[:, 0], tt)
    w_damp = np.trapezoid(P.ALPHA * np.einsum("ji,ik,jk->j", v, K, v), tt)
    w_fric = np.trapezoid(tb * v[:, -1], tt)
    energy = 0.5 * np.einsum("ji,ik,jk->j", v, M, v) + 0.5 * np.einsum("ji,ik,jk->j", u, K, u)
    assert energy[0] == pytest.approx(0.5 * (M.sum()) * (70 * P.RPM) ** 2, rel=1e-12)
    assert w_in > 1e5 and w_fric > 1e4 and w_damp > 1e3
    tol = 1e-5 * w_in  # quadrature error of the 1 ms grid is ~1e-7 W_in
    assert abs((w_in - w_damp - w_fric) - (energy[-1] - energy[0])) < tol
    acc = X[-1, 2 * n : 2 * n + 3]  # the kernel's accumulators W_in, W_damp, W_fric
    assert abs(acc[0] - w_in) < tol and abs(acc[1] - w_damp) < tol and abs(acc[2] - w_fric) < tol
