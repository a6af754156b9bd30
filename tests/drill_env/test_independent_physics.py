"""The fast kernel against physics written out independently in the tests (paper values typed by hand).

Each test builds its expectation from :mod:`paper_values` -- Table 1, Table 2, eq. (2), (3), (4), (6) and
the closed-form FE matrices -- or from an exact solution of the linear equations (modal decay, matrix
exponential), never from the library's helpers. The library is used only through the kernel's public
calls (``StringPack``, ``advance``, ``outputs``) and its row layouts.
"""

from __future__ import annotations

import math

import numpy as np
import paper_values as P
import pytest
from scipy.linalg import eigh, expm
from scipy.optimize import brentq

from drill_env import kernel
from drill_env.fe import assemble
from drill_env.params import BitRockLaw, Controller, DrillString, Scenario
from drill_env.simulate import ctrl_row, law_row

N_DOF = P.N_ELEMENTS + 1
M, K = P.assembled()


@pytest.fixture(scope="module")
def sp():
    return kernel.StringPack(assemble(DrillString()))


def ctrl(torque_cmd=0.0, kp=0.0, ki=0.0, omega_ref=1.0, wob=0.0, kw=0.0, tmin=-math.inf, tmax=math.inf):
    """A ctrl row: the given eq. (3)/(4) inputs; any other column (actuators) at the library's default."""
    c = ctrl_row(Scenario(), Controller())[None, :].copy()
    c[0, kernel.C_TORQUE_CMD] = torque_cmd
    c[0, kernel.C_KP] = kp
    c[0, kernel.C_KI] = ki
    c[0, kernel.C_OMEGA_REF] = omega_ref
    c[0, kernel.C_WOB_CMD] = wob
    c[0, kernel.C_KW] = kw
    c[0, kernel.C_TORQUE_MIN] = tmin
    c[0, kernel.C_TORQUE_MAX] = tmax
    return c


def constant_law(a1, a2, beta):
    lw = np.zeros((1, kernel.N_LAW))
    lw[0, kernel.L_A1], lw[0, kernel.L_A2], lw[0, kernel.L_BETA] = a1, a2, beta
    lw[0, kernel.L_USE_FIT] = 0.0
    lw[0, kernel.L_SCALE_A1] = lw[0, kernel.L_SCALE_A2] = lw[0, kernel.L_SCALE_BETA] = 1.0
    return lw


def eq6_law():
    lw = constant_law(0.0, 0.0, 0.0)
    lw[0, kernel.L_USE_FIT] = 1.0
    return lw


def system(u, v, phase, t=0.0):
    y = np.zeros((1, kernel.n_state(N_DOF)))
    y[0, :N_DOF] = u
    y[0, N_DOF : 2 * N_DOF] = v
    return y, np.array([phase], dtype=np.int8), np.array([float(t)]), np.zeros(1, dtype=np.int8)


# --------------------------------------------------------------------------------------------------
# free decay: modal damping of D = alpha K


def test_free_decay_of_the_two_lowest_modes_has_damping_alpha_omega_over_2(sp):
    """With D = alpha K each mode decays as exp(-zeta w t) cos(w_d t), zeta_k = alpha w_k / 2.

    The string is released from the shape of its two lowest elastic modes (of the closed-form M, K), with
    no table torque and no WOB (so no friction), on top of a rigid rotation of 5 rad/s that keeps the bit
    turning forward (rigid rotation is orthogonal to the elastic modes in M). The modal coordinate
    q_k = phi_k^T M u of a linear 2nd-order mode obeys q_{j+1} = c1 q_j + c2 q_{j-1} exactly on a uniform
    grid, with c2 = -exp(-2 zeta w h) and c1 = 2 exp(-zeta w h) cos(w_d h): a least-squares fit of (c1, c2)
    gives the decay rate and the damped frequency.
    """
    w2, phi = eigh(K, M)  # M-orthonormal mode shapes
    w = np.sqrt(np.clip(w2, 0.0, None))
    assert w[0] < 1e-6 and w[1] > 1.0  # free-free: one rigid mode, then the elastic ones
    amp = [1.0 / (w[k] * abs(phi[-1, k])) for k in (1, 2)]  # about 1 rad/s of elastic bit speed each
    u0 = amp[0] * phi[:, 1] + 0.5 * amp[1] * phi[:, 2]
    y, ph, t, st = system(u0, np.full(N_DOF, 5.0), +1)
    c, lw = ctrl(), constant_law(*P.TABLE2[120.0])
    h, n = 0.01, 1200
    U = np.empty((n + 1, N_DOF))
    U[0] = u0
    bit_speed = np.empty(n)
    for j in range(n):
        kernel.advance(sp, y, ph, t, st, c, lw, h, 1)
        U[j + 1] = y[0, :N_DOF]
        bit_speed[j] = y[0, 2 * N_DOF - 1]
    assert st[0] == 0 and ph[0] == 1 and bit_speed.min() > 1.0  # slipped forward throughout
    for k in (1, 2):
        q = U @ M @ phi[:, k]
        (c1, c2), *_ = np.linalg.lstsq(np.column_stack([q[1:-1], q[:-2]]), q[2:], rcond=None)
        decay = -math.log(-c2) / (2.0 * h)
        omega_d = math.acos(c1 / (2.0 * math.sqrt(-c2))) / h
        zeta = P.ALPHA * w[k] / 2.0
        assert decay == pytest.approx(zeta * w[k], rel=1e-4), k
        assert omega_d == pytest.approx(w[k] * math.sqrt(1.0 - zeta**2), rel=1e-6), k
    # the run is long enough to see the decay: mode 2 (w = 3.70 rad/s) has lost more than half its amplitude
    assert math.exp(-P.ALPHA * w[2] ** 2 / 2 * n * h) < 0.5


# --------------------------------------------------------------------------------------------------
# the equations of motion, eq. (1)-(4), at arbitrary states


def _expected_rhs(y, t, phase, c, use_eq6):
    """dy/dt of eq. (1) with eq. (2) (slip branch, or held bit), (3), (4), from the closed-form M and K."""
    n = N_DOF
    u, v = y[:n], y[n : 2 * n]
    g = c[0]
    tq = g[kernel.C_TORQUE_CMD] + g[kernel.C_KP] * (g[kernel.C_OMEGA_REF] - v[0]) + g[kernel.C_KI] * (
        g[kernel.C_OMEGA_REF] * t - u[0])
    tq = min(max(tq, g[kernel.C_TORQUE_MIN]), g[kernel.C_TORQUE_MAX])  # eq. (3) within the drive's limits
    wob = max(0.0, g[kernel.C_WOB_CMD] + g[kernel.C_KW] * (v[0] - g[kernel.C_OMEGA_REF]))  # eq. (4)
    a1, a2, beta = P.eq6(wob * 1e-3) if use_eq6 else P.TABLE2[120.0]
    f = -P.ALPHA * K @ v - K @ u
    f[0] += tq
    dy = np.zeros_like(y)
    dy[:n] = v
    if phase != 0:
        tb = P.slip_torque(a1, a2, beta, wob, v[-1])
        f[-1] -= tb
        dy[n : 2 * n] = np.linalg.solve(M, f)
    else:  # held bit: u_n fixed, the bit row removed
        tb = 0.0
        dy[n : 2 * n - 1] = np.linalg.solve(M[:-1, :-1], f[:-1])
        dy[n - 1] = 0.0
    dy[2 * n] = tq * v[0]
    dy[2 * n + 1] = P.ALPHA * v @ K @ v
    dy[2 * n + 2] = tb * v[-1]
    return dy


@pytest.mark.parametrize(
    "case",
    [
        dict(phase=1, use_eq6=True, seed=0),
        dict(phase=1, use_eq6=False, seed=1),
        dict(phase=-1, use_eq6=True, seed=2),
        dict(phase=0, use_eq6=False, seed=3),
        dict(phase=1, use_eq6=False, seed=4, tmax=2000.0),  # table torque at its upper limit
    ],
)
def test_kernel_derivative_is_eq1_with_closed_form_matrices(sp, case):
    """The kernel's dy/dt (Richardson extrapolation of one RK4 step of 1 us and 2 us) = eq. (1)-(4)."""
    rng = np.random.default_rng(case["seed"])
    phase = case["phase"]
    u = np.cumsum(rng.normal(0.0, 0.3, N_DOF))
    v = (6.0 if phase >= 0 else -6.0) + rng.normal(0.0, 1.0, N_DOF)
    if phase == 0:
        v[-1] = 0.0
        u[-1] = u[-2]  # untwisted last element: held well inside the static-friction limit
    t0 = 2.0
    c = ctrl(torque_cmd=3000.0, kp=400.0, ki=150.0, omega_ref=10.0, wob=110e3, kw=1400.0,
             tmax=case.get("tmax", math.inf))
    if case["use_eq6"]:
        lw = eq6_law()
    else:
        lw = constant_law(*P.TABLE2[120.0])
    y0, _, _, _ = system(u, v, phase, t0)
    expected = _expected_rhs(y0[0], t0, phase, c, case["use_eq6"])
    est = []
    for h in (1e-6, 2e-6):
        y, ph, t, st = system(u, v, phase, t0)
        kernel.advance(sp, y, ph, t, st, c, lw, h, 1)
        assert ph[0] == phase and st[0] == 0
        est.append((y[0] - y0[0]) / h)
    dydt = 2.0 * est[0] - est[1]
    n = N_DOF
    for name, sl in (("dv/dt", slice(n, 2 * n)), ("du/dt", slice(0, n)), ("energy", slice(2 * n, 2 * n + 3))):
        scale = np.abs(expected[sl]).max()
        np.testing.assert_allclose(dydt[sl], expected[sl], rtol=1e-6, atol=1e-7 * scale, err_msg=name)


# --------------------------------------------------------------------------------------------------
# torque on bit, eq. (2), as reported by the kernel's outputs


@pytest.mark.parametrize("wob_kn, dynamic", [(120.0, False), (80.0, False), (100.0, True), (137.5, False)])
@pytest.mark.parametrize("omega_bit", [0.05, 3.0, 25.0])
def test_reported_slip_torque_is_eq2_with_the_papers_parameters(sp, wob_kn, dynamic, omega_bit):
    """outputs()["torque_bit"] of a slipping bit = [a1 + (a2 - a1) e^(-beta |w|)] WOB sgn(w), Table 2 or eq. (6).

    The law row comes from the library's own resolution (BitRockLaw "auto": Table 2 at a constant WOB of
    one of its columns, eq. (6) otherwise); the expected value from the typed Table 2 / eq. (6).
    """
    lw = law_row(BitRockLaw(), wob_kn, dynamic)[None, :]
    coeffs = P.eq6(wob_kn) if (dynamic or wob_kn not in P.TABLE2) else P.TABLE2[wob_kn]
    c = ctrl(omega_ref=10.0, wob=wob_kn * 1e3)
    for p in (+1, -1):
        y, ph, t, _ = system(np.zeros(N_DOF), np.full(N_DOF, p * omega_bit), p)
        out = kernel.outputs(sp, y, ph, t, c, lw)[0]
        expected = P.slip_torque(*coeffs, wob_kn * 1e3, p * omega_bit)
        assert out[kernel.O_TORQUE_BIT] == pytest.approx(expected, rel=1e-12), p
        assert out[kernel.O_OMEGA_BIT] == p * omega_bit and out[kernel.O_STUCK] == 0.0


def test_reported_slip_torque_hand_values(sp):
    """Two values worked out by hand, so that a typo shared by the library and paper_values still fails.

    120 kN, Table 2 (a1 0.029, a2 0.079, beta 0.097), w_b = 10 rad/s: e^-0.97 = 0.379083;
    T_b = (0.029 + 0.050 * 0.379083) * 120e3 = (0.029 + 0.0189542) * 120e3 = 5754.50 N m.
    100 kN dynamic (eq. 6: a1 0.03224, a2 0.06966, beta 0.093), w_b = 10: e^-0.93 = 0.394554;
    T_b = (0.03224 + 0.03742 * 0.394554) * 100e3 = (0.03224 + 0.0147642) * 100e3 = 4700.42 N m.
    """
    c120, c100 = ctrl(omega_ref=10.0, wob=120e3), ctrl(omega_ref=10.0, wob=100e3)
    y, ph, t, _ = system(np.zeros(N_DOF), np.full(N_DOF, 10.0), +1)
    tb120 = kernel.outputs(sp, y, ph, t, c120, law_row(BitRockLaw(), 120.0, False)[None, :])[0]
    tb100 = kernel.outputs(sp, y, ph, t, c100, law_row(BitRockLaw(), 100.0, True)[None, :])[0]
    assert tb120[kernel.O_TORQUE_BIT] == pytest.approx(5754.50, abs=0.01)
    assert tb100[kernel.O_TORQUE_BIT] == pytest.approx(4700.42, abs=0.01)


def test_eq6_coefficients_are_clamped_to_the_fitted_range(sp):
    """A WOB beyond 200 kN (dynamic WOB can reach it) uses eq. (6) at 200 kN times the actual WOB."""
    c = ctrl(omega_ref=10.0, wob=250e3)
    y, ph, t, _ = system(np.zeros(N_DOF), np.full(N_DOF, 4.0), +1)
    out = kernel.outputs(sp, y, ph, t, c, eq6_law())[0]
    assert out[kernel.O_TORQUE_BIT] == pytest.approx(P.slip_torque(*P.eq6(200.0), 250e3, 4.0), rel=1e-12)


@pytest.mark.parametrize("twist", [1e-3, 10.0, 40.0, -40.0])
def test_reported_held_torque_is_the_string_torque_up_to_a2_wob(sp, twist):
    """Held bit: T_b = (GJ/L_e)(u_{n-1} - u_n), clipped to +-a2 WOB (eq. 2, stick branch)."""
    a1, a2, beta = P.TABLE2[120.0]
    u = twist * np.linspace(1.0, 0.0, N_DOF)  # uniformly twisted string, bit at u_n = 0
    y, ph, t, _ = system(u, np.zeros(N_DOF), 0)
    out = kernel.outputs(sp, y, ph, t, ctrl(omega_ref=10.0, wob=120e3), constant_law(a1, a2, beta))[0]
    string_torque = P.K_EL * (u[-2] - u[-1])
    lim = a2 * 120e3
    assert out[kernel.O_TORQUE_BIT] == pytest.approx(min(max(string_torque, -lim), lim), rel=1e-12)
    assert out[kernel.O_STUCK] == 1.0
    assert out[kernel.O_TWIST] == pytest.approx(u[0] - u[-1], rel=1e-12)
    if abs(twist) > 30:
        assert abs(string_torque) > lim  # the clipped branch is exercised


# --------------------------------------------------------------------------------------------------
# release event: stick -> slip when |T| first exceeds a2 WOB


def _held_string_torque(torque_cmd: float):
    """T(t) of a string whose bit is held, driven from rest by a constant table torque: exact solution.

    With u_n = 0 the free dofs obey M_r u'' + alpha K_r u' + K_r u = f (M_r, K_r: the closed-form
    matrices without the bit row/column), solved by the matrix exponential of the augmented system.
    """
    m = N_DOF - 1
    mr_inv = np.linalg.inv(M[:m, :m])
    kr = K[:m, :m]
    A = np.zeros((2 * m + 1, 2 * m + 1))
    A[:m, m : 2 * m] = np.eye(m)
    A[m : 2 * m, :m] = -mr_inv @ kr
    A[m : 2 * m, m : 2 * m] = -P.ALPHA * mr_inv @ kr
    A[m : 2 * m, 2 * m] = mr_inv[:, 0] * torque_cmd
    x0 = np.zeros(2 * m + 1)
    x0[-1] = 1.0

    step = expm(A * 0.01)  # exact propagator over 10 ms

    def torque(t: float) -> float:
        k = int(t // 0.01)
        x = x0
        for _ in range(k):
            x = step @ x
        return P.K_EL * (expm(A * (t - 0.01 * k)) @ x)[m - 1]

    def on_grid(n: int) -> np.ndarray:
        """T at t = 0, 0.01, ..., 0.01 (n - 1)."""
        out, x = np.empty(n), x0
        for k in range(n):
            out[k] = P.K_EL * x[m - 1]
            x = step @ x
        return out

    return torque, on_grid


def test_release_happens_when_the_string_torque_first_exceeds_a2_wob(sp):
    """Bit held at rest, table driven by 10 kN m: the kernel lets go at the exact eq. (2) threshold.

    The test finds t* with T(t*) = a2 WOB from the exact held-bit solution, then advances the kernel in its
    usual 10 ms steps to the last step boundary before t* and, from there, by one step ending 0.2 ms
    before t* (the bit must still be held) or 0.2 ms after it (the bit must be slipping forward). The
    string torque rises by ~6.3 kN m/s, so 0.2 ms is ~1.3 N m of the 9480 N m threshold.
    """
    tq, wob = 10_000.0, 120e3
    a1, a2, beta = P.TABLE2[120.0]
    torque, on_grid = _held_string_torque(tq)
    grid = 0.01 * np.arange(500)
    vals = on_grid(grid.size)
    k = int(np.argmax(vals > a2 * wob))
    assert k > 0
    t_star = brentq(lambda s: torque(s) - a2 * wob, grid[k - 1], grid[k], xtol=1e-12)
    c, lw = ctrl(torque_cmd=tq, omega_ref=1.0, wob=wob), constant_law(a1, a2, beta)
    n_before = int(math.floor(t_star / 0.01))
    y, ph, t, st = system(np.zeros(N_DOF), np.zeros(N_DOF), 0)
    for _ in range(n_before):
        kernel.advance(sp, y, ph, t, st, c, lw, 0.01, 1)
        assert ph[0] == 0, f"released at t = {t[0]:.4f} s, before the threshold time {t_star:.4f} s"
    # the kernel's held trajectory is the exact one
    assert P.K_EL * (y[0, N_DOF - 2] - y[0, N_DOF - 1]) == pytest.approx(torque(t[0]), rel=1e-6)
    assert y[0, N_DOF - 1] == 0.0 and y[0, 2 * N_DOF - 1] == 0.0
    gap = t_star - t[0]
    assert 2e-4 < gap < 0.01 - 2e-4  # t* is inside the step, not on a boundary
    for offset, held in ((-2e-4, True), (2e-4, False)):
        y2, ph2, t2, st2 = y.copy(), ph.copy(), t.copy(), st.copy()
        kernel.advance(sp, y2, ph2, t2, st2, c, lw, gap + offset, 1)
        if held:
            assert ph2[0] == 0 and y2[0, 2 * N_DOF - 1] == 0.0, "released before |T| = a2 WOB"
        else:
            assert ph2[0] == 1, f"still held {offset * 1e3:.1f} ms after |T| = a2 WOB"
            assert y2[0, 2 * N_DOF - 1] > 0.0
    # and with the usual 10 ms step, the bit is slipping at the end of the step that holds t*
    kernel.advance(sp, y, ph, t, st, c, lw, 0.01, 1)
    assert ph[0] == 1 and y[0, 2 * N_DOF - 1] > 0.0
