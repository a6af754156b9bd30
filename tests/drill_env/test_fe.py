"""FE verification against the analytic shaft-with-end-inertias frequencies (paper section 2)."""

import numpy as np
import paper_values as P
import pytest

from drill_env.fe import analytic_frequencies, assemble, natural_frequencies
from drill_env.params import DrillString


def test_first_three_frequencies_converge_to_the_analytic_ones():
    exact = analytic_frequencies(DrillString(), 3)
    errors = []
    for n_el in (5, 10, 20, 40, 80):
        w = natural_frequencies(assemble(DrillString(n_elements=n_el)))
        assert w[0] < 1e-5  # free-free string: one rigid-body mode
        errors.append(np.abs(w[1:4] - exact) / exact)
    errors = np.array(errors)
    # monotone, second-order convergence of linear elements with consistent mass (error / 4 per halving)
    assert np.all(np.diff(errors, axis=0) < 0)
    ratios = errors[:-1] / errors[1:]
    assert np.all((ratios > 3.5) & (ratios < 4.5))
    # at the paper's 10 elements: the first mode within 0.01 %, the third within 2 %
    e10 = errors[1]
    assert e10[0] < 1e-4 and e10[1] < 5e-3 and e10[2] < 2e-2


def test_analytic_frequency_reduces_to_two_inertia_limit():
    """A massless-shaft limit: w^2 = k (1/J_t + 1/J_b) with k = GJ/L."""
    s = DrillString(density=1e-3)
    k = s.shear_modulus * s.polar_moment / s.length
    w_two_inertia = np.sqrt(k * (1 / s.inertia_table + 1 / s.inertia_bha))
    assert analytic_frequencies(s, 1)[0] == pytest.approx(w_two_inertia, rel=1e-6)


def test_matrices_equal_the_closed_form_element_assembly():
    """M, K and D against two-node linear elements assembled in the test from Table 1 typed by hand."""
    m = assemble(DrillString())
    M, K = P.assembled()
    assert m.n_dof == P.N_ELEMENTS + 1 == 11
    np.testing.assert_allclose(m.mass.dense(), M, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(m.stiffness.dense(), K, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(m.damping_dense(), P.ALPHA * K, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(m.element_stiffness, np.full(P.N_ELEMENTS, P.K_EL), rtol=1e-12)
    assert m.damping_alpha == P.ALPHA
    # hand values: Ro^4 = 0.00403225^2 = 1.625904e-5, Ri^4 = 0.00294849^2 = 8.693593e-6, so
    # J = (pi/2) 7.565447e-6 = 1.188378e-5 m^4; GJ/L_e = 79.6e9 J / 300 = 3153.16 N m/rad;
    # rho J L_e / 6 = 4.75945 kg m^2 (off-diagonal of M); M[0, 0] = J_t + rho J L_e / 3 = 509.519 kg m^2
    assert P.J_POLAR == pytest.approx(1.188378e-5, rel=1e-6)
    assert K[0, 0] == pytest.approx(3153.16, rel=1e-5) and M[0, 1] == pytest.approx(4.75945, rel=1e-5)
    assert M[0, 0] == pytest.approx(509.519, rel=1e-6) and M[-1, -1] == pytest.approx(403.519, rel=1e-6)


def test_energy_helpers_are_quadratic_forms_of_the_closed_form_matrices():
    m = assemble(DrillString())
    M, K = P.assembled()
    v = np.random.default_rng(0).normal(size=(3, m.n_dof))
    np.testing.assert_allclose(m.kinetic_energy(v), 0.5 * np.einsum("bi,ij,bj->b", v, M, v), rtol=1e-12)
    np.testing.assert_allclose(m.strain_energy(v), 0.5 * np.einsum("bi,ij,bj->b", v, K, v), rtol=1e-12)
