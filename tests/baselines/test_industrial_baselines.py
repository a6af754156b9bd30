"""SoftSpeed and Z-Torque: designs derived from the string, checked on the linear string (wave-packet
reflection at the top against |(Z - Z_top) / (Z + Z_top)|^2), batches, episode starts, bad input."""

import json

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401
from baselines import PIPolicy, SoftSpeedPolicy, ZTorquePolicy
from baselines.impedance import (
    characteristic_impedance,
    free_table_frequency,
    pi_impedance,
    reflection,
    stick_slip_frequency,
)
from baselines.reflection import default_policies, run_burst
from baselines.registry import BASELINES, make_baseline
from drill_env.params import DrillString


def test_design_quantities_from_the_string_match_the_physics_notes():
    s = DrillString()
    jp = np.pi / 2 * (0.0635**4 - 0.0543**4)
    assert characteristic_impedance() == pytest.approx(jp * np.sqrt(79.6e9 * 8010), rel=1e-12)
    assert characteristic_impedance() == pytest.approx(300.0, rel=5e-3)  # notes: 300 N m s
    assert stick_slip_frequency() == pytest.approx(0.80, rel=5e-3)  # notes: table held, 0.80 rad/s
    assert free_table_frequency() == pytest.approx(1.13, rel=5e-3)  # notes: free table, 1.13 rad/s
    fine = stick_slip_frequency(DrillString(n_elements=100))
    assert fine == pytest.approx(stick_slip_frequency(), rel=5e-3)  # 10 elements within 0.5 % of 100
    # a stiffer string raises both (the design follows the string, it is not fitted to the paper)
    stiff = DrillString(shear_modulus=2 * s.shear_modulus)
    assert characteristic_impedance(stiff) == pytest.approx(np.sqrt(2) * characteristic_impedance())
    assert stick_slip_frequency(stiff) == pytest.approx(np.sqrt(2) * stick_slip_frequency(), rel=1e-6)


def test_softspeed_gains_make_the_top_impedance_real_and_matched_at_omega_s():
    z, ws = characteristic_impedance(), stick_slip_frequency()
    p = SoftSpeedPolicy()
    assert p.kp == pytest.approx(z) and p.ki == pytest.approx(500.0 * ws**2)
    zt = p.top_impedance(ws)
    assert abs(np.angle(zt, deg=True)) < 1e-9 and abs(reflection(zt)) < 1e-9
    d = SoftSpeedPolicy(impedance_factor=2.0, frequency_factor=0.5)
    assert d.kp == pytest.approx(2 * z) and d.ki == pytest.approx(500.0 * (0.5 * ws) ** 2)
    assert abs(np.angle(d.top_impedance(0.5 * ws))) < 1e-12  # real at the detuned frequency
    assert p.top_impedance(2.0) == pytest.approx(pi_impedance(p.kp, p.ki, 2.0))


@pytest.fixture(scope="module")
def burst_at_omega_s():
    return {r.name: r for r in run_burst(default_policies(), stick_slip_frequency())}


@pytest.fixture(scope="module")
def burst_at_second_mode():
    from baselines.impedance import _modes

    return {r.name: r for r in run_burst(default_policies(), float(_modes(DrillString(), True)[1]))}


PI = "pi 675/175 (Table 3)"


def test_softspeed_table_presents_a_resistive_impedance_at_omega_s(burst_at_omega_s):
    r = burst_at_omega_s["softspeed"]
    assert r.linear
    assert abs(r.phase_deg) <= 10.0, r
    assert r.z_top_measured.real == pytest.approx(characteristic_impedance(), rel=0.05)
    # the paper's PI is not resistive there: +15 degrees by design (675 + 181i)
    pi = burst_at_omega_s[PI]
    assert np.angle(pi.z_top_design, deg=True) == pytest.approx(15.0, abs=0.5)
    assert pi.phase_deg == pytest.approx(np.angle(pi.z_top_design, deg=True), abs=1.0)


def test_packet_at_omega_s_returns_less_energy_under_softspeed_and_ztorque_than_the_paper_pi(burst_at_omega_s):
    res = burst_at_omega_s
    assert all(r.linear for r in res.values())
    r_pi, r_ss, r_zt = (res[k].energy_fraction for k in (PI, "softspeed", "ztorque"))
    assert r_ss < 0.5 * r_pi and r_zt < 0.5 * r_pi, (r_pi, r_ss, r_zt)  # measured 0.177, 0.007, 0.006
    for r in res.values():  # the measured fraction is the reflection coefficient of the design impedance
        assert r.energy_fraction == pytest.approx(r.r2_design, abs=0.01), r
        assert r.r2_measured == pytest.approx(r.r2_design, abs=0.005), r


def test_at_the_second_mode_only_ztorque_absorbs(burst_at_second_mode):
    """SoftSpeed matches the string at one frequency; torque feedback over a band (module docstrings)."""
    res = burst_at_second_mode
    assert all(r.linear for r in res.values())
    r_pi, r_ss, r_zt = (res[k].energy_fraction for k in (PI, "softspeed", "ztorque"))
    assert r_zt < 0.5 * r_pi < r_pi < r_ss, (r_pi, r_ss, r_zt)  # measured 0.80, 0.89, 0.21
    for r in res.values():
        assert r.energy_fraction == pytest.approx(r.r2_design, abs=0.03), r


def _rollout_obs(n_steps=300, seed=0, wob=120.0):
    env = gym.make("DrillString-v0", wob_kn=wob)
    obs, _ = env.reset(seed=seed)
    pol = PIPolicy.for_env(env)
    out = [obs]
    for _ in range(n_steps):
        obs, *_ = env.step(pol.predict(obs)[0])
        out.append(obs)
    return np.array(out)


def test_ztorque_batch_rows_are_independent_filters_and_episode_start_resets_one():
    a, b = _rollout_obs(wob=120.0), _rollout_obs(wob=150.0)
    batch = ZTorquePolicy(impedance_factor=np.array([1.0, 2.0]), highpass_factor=np.array([0.25, 0.5]))
    one = ZTorquePolicy(impedance_factor=1.0, highpass_factor=0.25)
    two = ZTorquePolicy(impedance_factor=2.0, highpass_factor=0.5)
    for k in range(len(a)):
        start = k == 0
        act, _ = batch.predict(np.stack([a[k], b[k]]), episode_start=np.array([start, start]))
        assert np.array_equal(act[0], one.predict(a[k], episode_start=start)[0])
        assert np.array_equal(act[1], two.predict(b[k], episode_start=start)[0])
    # a new episode in row 1 only: row 1 acts as a fresh filter, row 0 carries on
    fresh = ZTorquePolicy(impedance_factor=2.0, highpass_factor=0.5)
    act, _ = batch.predict(np.stack([a[5], b[5]]), episode_start=np.array([False, True]))
    assert np.array_equal(act[1], fresh.predict(b[5], episode_start=True)[0])
    assert np.array_equal(act[0], one.predict(a[5])[0])
    # the filter state matters: without the reset row 1 would act differently
    assert not np.array_equal(two.predict(b[5])[0], act[1])
    with pytest.raises(ValueError, match="episode_start"):
        batch.predict(np.stack([a[0], b[0]]), episode_start=np.array([True, False, True]))


def test_softspeed_per_row_parameters_equal_separate_policies():
    obs = _rollout_obs(50)[10:20]
    fz = np.linspace(0.5, 3.0, 10)
    fw = np.linspace(0.3, 1.5, 10)
    acts, _ = SoftSpeedPolicy(impedance_factor=fz, frequency_factor=fw).predict(obs)
    for i in range(10):
        one = SoftSpeedPolicy(impedance_factor=fz[i], frequency_factor=fw[i])
        assert np.array_equal(acts[i], one.predict(obs[i])[0])


def test_ztorque_string_torque_is_table_torque_minus_table_inertia_times_acceleration():
    env = gym.make("DrillString-v0", wob_kn=120.0)
    u = env.unwrapped
    obs, info = env.reset(seed=0)
    pol = ZTorquePolicy.for_env(env)
    nd = u._batch.sp.n_dof
    for _ in range(400):
        w_before = info["omega_table"]
        obs, _, _, _, info = env.step(pol.predict(obs)[0])
        s = pol.surface(obs[None].astype(np.float64), pol.torque_max)
        # tick mean of the string torque from the momentum balance of the table: T_t - J_t dw/dt
        expected = info["torque_table"] - 500.0 * (info["omega_table"] - w_before) / 0.01
        assert pol.string_torque(s)[0] == pytest.approx(expected, rel=1e-4, abs=1.0)
    assert nd == 11


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"impedance_factor": 0.0}, "impedance_factor"),
    ({"impedance_factor": -1.0}, "impedance_factor"),
    ({"frequency_factor": 0.0}, "frequency_factor"),
    ({"frequency_factor": np.array([1.0, -0.5])}, "frequency_factor"),
])
def test_softspeed_bad_detuning_is_one_line_naming_the_field(kwargs, field):
    with pytest.raises(ValueError) as e:
        SoftSpeedPolicy(**kwargs)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(field) and "allowed: (0, 100]" in msg


@pytest.mark.parametrize(("kwargs", "field", "allowed"), [
    ({"impedance_factor": 0.0}, "impedance_factor", "(0, 100]"),
    ({"highpass_factor": -0.1}, "highpass_factor", "(0, 100]"),
    ({"lowpass_rad_s": 400.0}, "lowpass_rad_s", "(0, 314.159) rad/s"),  # Nyquist pi / 0.01 s
    ({"lowpass_rad_s": 4.0, "control_dt": 1.0}, "lowpass_rad_s", "(0, 3.14159) rad/s"),
    ({"highpass_factor": 500.0}, "highpass_factor", "(0, 100]"),
    ({"highpass_factor": 50.0}, "highpass_factor x omega_s", "must be below lowpass_rad_s"),  # 40 > 8 rad/s
    ({"speed_bandwidth_rad_s": 1e3}, "speed_bandwidth_rad_s", "(0, 314.159) rad/s"),
    ({"max_correction": 0.0}, "max_correction", "(0, 10]"),
])
def test_ztorque_bad_parameters_are_one_line_naming_the_field(kwargs, field, allowed):
    with pytest.raises(ValueError) as e:
        ZTorquePolicy(**kwargs)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(field) and allowed in msg, msg


def test_ztorque_highpass_above_nyquist_at_a_coarse_tick():
    with pytest.raises(ValueError, match=r"highpass_factor x omega_s = .* allowed: \(0, 3.14159\) rad/s"):
        ZTorquePolicy(highpass_factor=5.0, control_dt=1.0)  # 4 rad/s > pi / 1 s


def test_registry_names_and_bad_names():
    env = gym.make("DrillString-v0", wob_kn=120.0)
    assert set(BASELINES) == {"pi", "dynwob", "fig6", "pi-tuned", "dynwob-tuned", "softspeed", "ztorque",
                              "observer-lqr", "observer-lqr-tuned"}
    for name in ("pi", "dynwob", "fig6", "softspeed", "ztorque"):
        pol = make_baseline(name, env)
        act, _ = pol.predict(env.reset(seed=0)[0])
        assert act.shape == (2,) and env.action_space.contains(act)
    with pytest.raises(ValueError) as e:
        make_baseline("softspeeed", env)
    msg = str(e.value)
    assert "\n" not in msg and "'softspeeed'" in msg and "allowed: pi, dynwob, fig6, pi-tuned, dynwob-tuned" in msg
    with pytest.raises(ValueError, match="softspeed: unknown parameter 'kp'; allowed: impedance_factor"):
        make_baseline("softspeed", env, kp=300.0)
    with pytest.raises(ValueError, match="frequency_factor = -1"):
        make_baseline("softspeed", env, frequency_factor=-1.0)
    with pytest.raises(ValueError, match="no PI gains for wob_kn = 110"):
        make_baseline("pi", gym.make("DrillString-v0", wob_kn=110.0))


def test_industrial_baselines_run_an_episode_through_the_vector_env():
    from drill_env.rollout import run_episodes

    m = run_episodes(None, num_envs=2, env_kwargs={"wob_kn": 100.0, "t_end": 20.0},
                     make_policy=lambda v: ZTorquePolicy.for_env(v, impedance_factor=np.array([1.0, 2.0])))
    assert m["J"].shape == (2,) and not m["failed"].any()
    assert np.all((m["J"] > 0) & (m["J"] < 1.5))


def test_table_cli_marks_the_best_and_scores_through_the_env(tmp_path, capsys):
    from drill_env.rollout import run_episodes
    from evaluation.baseline_table import main

    out = tmp_path / "t"
    assert main(["--wob-kn", "100", "--policies", "pi", "ztorque", "--no-rig", "--t-end", "5", "--out", str(out)]) == 0
    data = json.loads((out / "table.json").read_text())
    rows = data[0]["rows"]
    assert [r["policy"] for r in rows] == ["pi", "ztorque"] and "eq. (6) law" in data[0]["title"]
    m = run_episodes(None, env_kwargs={"wob_kn": 100.0, "t_end": 5.0, "friction_source": "eq6"},
                     make_policy=lambda v: PIPolicy.for_env(v, kp=675.0, ki=125.0))
    assert rows[0]["J"] == m["J"][0]
    best = min(rows, key=lambda r: r["J"])["policy"]
    assert f"| **{best}** (best) |" in (out / "table.md").read_text()
    assert main(["--policies", "pi", "lqr", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["python -m evaluation.baseline_table: error: baseline = 'lqr' is not allowed; allowed: pi, "
                   "dynwob, fig6, pi-tuned, dynwob-tuned, softspeed, ztorque, observer-lqr, observer-lqr-tuned"]
