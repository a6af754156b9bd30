"""FE verification against the analytic shaft-with-end-inertias frequencies (paper section 2)."""

import numpy as np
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


def test_matrices_are_consistent():
    m = assemble(DrillString())
    M, K = m.mass.dense(), m.stiffness.dense()
    s = m.string
    # total inertia = string + table + BHA; stiffness annihilates rigid rotation
    assert M.sum() == pytest.approx(s.density * s.polar_moment * s.length + s.inertia_table + s.inertia_bha)
    assert np.allclose(K @ np.ones(m.n_dof), 0.0)
    assert np.allclose(M, M.T) and np.allclose(K, K.T)
    v = np.random.default_rng(0).normal(size=m.n_dof)
    assert m.kinetic_energy(v) == pytest.approx(0.5 * v @ M @ v)
    assert m.strain_energy(v) == pytest.approx(0.5 * v @ K @ v)
