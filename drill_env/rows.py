"""The kernel's per-run rows from the parameter dataclasses: ``ctrl`` (columns ``kernel.C_*``) and ``law``
(columns ``kernel.L_*``), SI units. Shared by :mod:`drill_env.simulate` and :mod:`drill_env.startup`
(re-exported as ``drill_env.simulate.ctrl_row`` / ``law_row``)."""

from __future__ import annotations

import numpy as np

from . import kernel
from .params import Actuators, BitRockLaw, Controller, Scenario


def ctrl_row(scenario: Scenario, controller: Controller, actuators: Actuators = Actuators()) -> np.ndarray:
    """The kernel's ``ctrl`` row (columns ``kernel.C_*``) of one run, SI units."""
    row = np.zeros(kernel.N_CTRL)
    row[kernel.C_TORQUE_CMD] = controller.torque_cmd
    row[kernel.C_KP] = controller.kp
    row[kernel.C_KI] = controller.ki
    row[kernel.C_OMEGA_REF] = scenario.omega_ref
    row[kernel.C_WOB_CMD] = scenario.wob_ref
    row[kernel.C_KW] = controller.kw
    row[kernel.C_TORQUE_MIN] = controller.torque_min
    row[kernel.C_TORQUE_MAX] = controller.torque_max
    row[kernel.C_TORQUE_TAU] = actuators.torque_lag_s
    row[kernel.C_TORQUE_SLEW] = actuators.torque_slew_knm_s * 1e3
    row[kernel.C_WOB_TAU] = actuators.wob_lag_s
    row[kernel.C_WOB_SLEW] = actuators.wob_slew_kn_s * 1e3
    row[kernel.C_WOB_MAX] = actuators.wob_max_kn * 1e3
    row[kernel.C_ANTI_REVERSE] = 1.0 if actuators.anti_reverse else 0.0
    return kernel.set_actuator_flags(row)


def law_row(law: BitRockLaw, wob_kn: float, dynamic_wob: bool) -> np.ndarray:
    row = np.zeros(kernel.N_LAW)  # the eq. (6) memo starts empty (a WOB key of 0 never hits)
    a1, a2, beta = law.coefficients(wob_kn, dynamic_wob)
    row[kernel.L_A1], row[kernel.L_A2], row[kernel.L_BETA] = a1, a2, beta
    row[kernel.L_USE_FIT] = 1.0 if law.uses_fit(wob_kn, dynamic_wob) else 0.0
    row[kernel.L_SCALE_A1], row[kernel.L_SCALE_A2], row[kernel.L_SCALE_BETA] = (
        law.scale_a1,
        law.scale_a2,
        law.scale_beta,
    )
    return row
