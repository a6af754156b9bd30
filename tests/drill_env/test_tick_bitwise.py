"""The fast env tick (NRT-free compiled functions, the eq. (6) memo, reused actuator stages) gives bit for
bit what the commit it started from gave: sha256 digests of fixed trajectories
(:mod:`benchmarks.trajectory_digest`: every observation, reward, flag, info value and kernel state byte),
recorded at a133cd0 on the project's machine (x86-64, glibc libm). A different libm may round exp / pow
differently: then regenerate the base digests from a checkout of a133cd0 with
``python benchmarks/trajectory_digest.py --out base.json`` and compare with ``--compare``.
"""

import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "trajectory_digest.py"
_spec = importlib.util.spec_from_file_location("trajectory_digest", _PATH)
td = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(td)

#: ``python benchmarks/trajectory_digest.py`` at a133cd0.
BASE_A133CD0 = {
    "DrillString-v0/single": "0ff9d1d07bed013ec6d26102739f7d00ab322c028cea719ad34ab96aec348194",
    "DrillString-v0/single-full": "82adf2a9622a06e8a6ab4d3f66a82504ca981bd66e5a89caa768a35cd3e8e9c2",
    "DrillString-v0/single-fail": "881637034d8fe4b8a6c3a23f79bdfb65f27a9f2343e77f62d31c93162b8d3923",
    "DrillString-v0/vec64-serial": "536f8bab3feb57138abce7808832106bbaf606352faba5cef8491ce2da83cb67",
    "DrillString-v0/vec256-threads": "875bdb0e23221631ee283fe692804e337fe2338f63b53bf4e742bcfb8525278a",
    "DrillStringRig-v0/single": "cf828f0f8599b8ffbf752239717f4193c277c3ec9f252d6e0d29a8db87cb7b27",
    "DrillStringRig-v0/single-full": "1e202c2f7b216415131f7332f34c56f3dc3aebf44ae729a4c7d8ccc8c39b4f7b",
    "DrillStringRig-v0/single-fail": "30055da71e8dfd0dc1269cff55c1251f31d8ee93e4311a48ac918556cfc66f55",
    "DrillStringRig-v0/vec64-serial": "81da047374ac1d1a01e9cf23f4f5adf2efa86742246193394f69c2c39a9834b4",
    "DrillStringRig-v0/vec256-threads": "a4f2720b5bb2ebc25e58cb5d3c501c740f23524c5aca7ff28b1ffdf65da9d51e",
    "DrillStringRig-v0/single-tick50ms": "f08198aba2c426126b676a7719260a3170430d3eb23d9a54d85589f716e7ed8f",
    "DrillString-v0/table2-penalties": "b92b39c1de90c842bd49309b0bdb4667a8df86096172c31a416d865c2da6a0f0",
    "simulate/paper-cases": "77e1be1777fbc04ce223974b80a937dba86f9a0be0a9a2eed29fca1f69e205a5",
}


@pytest.mark.parametrize("env_id", ["DrillString-v0", "DrillStringRig-v0"])
def test_single_env_is_bitwise_the_base_commit(env_id):
    assert td.single(env_id, {}, 0, 1500) == BASE_A133CD0[f"{env_id}/single"]
    assert td.single(env_id, {}, 2, 200, fail_at=120) == BASE_A133CD0[f"{env_id}/single-fail"]


def test_several_kernel_steps_per_tick_are_bitwise_the_base_commit():
    """A 50-ms tick is 5 kernel steps, now taken one call each (to count the cost's steps): the same bits.

    The delay is given in ticks (a133cd0's preset: 2): since issue 21 item 9 the rig's preset is 20 ms in
    seconds, which at a 50-ms tick is 1 tick, a documented change of Rig-v0 at non-default ticks."""
    got = td.single("DrillStringRig-v0", {"control_dt": 0.05, "t_end": 20.0, "sensor_delay_ticks": 2}, 6, 500)
    assert got == BASE_A133CD0["DrillStringRig-v0/single-tick50ms"]


@pytest.mark.parametrize("env_id", ["DrillString-v0", "DrillStringRig-v0"])
def test_vector_env_is_bitwise_the_base_commit(env_id):
    assert td.vector(env_id, 64, False, 3, 400, t_end=2.0) == BASE_A133CD0[f"{env_id}/vec64-serial"]
    assert td.vector(env_id, 256, True, 4, 300, t_end=1.5) == BASE_A133CD0[f"{env_id}/vec256-threads"]


def test_simulate_is_bitwise_the_base_commit():
    """The kernel's own users (PI and dynamic-WOB paper cases, ideal and rig actuators): the eq. (6) memo
    and the reused actuator stages change no bit."""
    assert td.kernel_runs() == BASE_A133CD0["simulate/paper-cases"]


@pytest.mark.slow
def test_every_digest_is_the_base_commits():
    assert td.digests() == BASE_A133CD0


def test_kernel_refuses_rows_of_the_wrong_width():
    """The compiled kernel does not check bounds and writes its eq. (6) memo into the law rows: a law or ctrl
    array of another width is refused with one clear line, not read or written past."""
    import numpy as np

    from drill_env import kernel
    from drill_env.batch import string_pack
    from drill_env.params import BitRockLaw, Controller, Scenario
    from drill_env.simulate import ctrl_row, initial_state, law_row

    sp = string_pack()
    state, phase, t = initial_state(sp.n_dof, 70.0, 1, wob_ref=120e3)
    status = np.zeros(1, dtype=np.int8)
    ctrl = ctrl_row(Scenario(), Controller())[None, :]
    law = law_row(BitRockLaw(source="eq6"), 120.0, False)[None, :]
    with pytest.raises(ValueError, match=r"law must have shape \(1, 11\)"):
        kernel.advance(sp, state, phase, t, status, ctrl, law[:, :7].copy(), 0.01, 1)
    with pytest.raises(ValueError, match=rf"ctrl must have shape \(1, {kernel.N_CTRL}\)"):
        kernel.outputs(sp, state, phase, t, ctrl[:, :7].copy(), law)
    kernel.advance(sp, state, phase, t, status, ctrl, law, 0.01, 1)
    assert law[0, kernel.L_EQ6_WOB_KN] == 120.0  # the memo: eq. (6) at the held WOB, unscaled
    assert tuple(law[0, kernel.L_EQ6_A1:kernel.L_EQ6_BETA + 1]) == kernel.friction_eq6(120.0)
