"""Energy balance: input work - dissipation (damping, friction) = change of kinetic + strain energy."""

import numpy as np
import pytest

from drill_env.fe import assemble
from drill_env.params import Controller, DrillString, Scenario
from drill_env.simulate import simulate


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
