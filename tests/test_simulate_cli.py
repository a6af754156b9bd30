"""The `python -m drill_env.simulate` command line."""

import json
import subprocess
import sys

import pytest

REQUIRED = {"J", "stick_fraction", "max_bit_rpm", "severity", "max_torque_knm", "mean_wob_kn", "rop_ratio",
            "wall_s"}


def _run(*args):
    return subprocess.run([sys.executable, "-m", "drill_env.simulate", *args], capture_output=True, text=True,
                          timeout=300)


def test_json_output_has_the_interface_fields(tmp_path):
    png = tmp_path / "fig6.png"
    p = _run("--wob-kn", "120", "--rpm", "100", "--kp", "675", "--ki", "175", "--t-end", "20", "--json",
             "--plot", str(png))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert REQUIRED <= set(out)
    assert 0.0 < out["J"] < 1.0 and out["wall_s"] > 0.0 and out["mean_wob_kn"] == pytest.approx(120.0)
    assert png.stat().st_size > 10_000


def test_dynamic_wob_changes_the_mean_wob():
    p = _run("--wob-kn", "120", "--kp", "675", "--ki", "175", "--kw", "1.4", "--t-end", "20", "--json")
    out = json.loads(p.stdout)
    assert p.returncode == 0 and out["mean_wob_kn"] != pytest.approx(120.0, abs=1e-6)


@pytest.mark.parametrize(
    "args, field",
    [
        (["--wob-kn", "250"], "--wob-kn"),
        (["--kp", "-5"], "--kp"),
        (["--ki", "nan"], "--ki"),
        (["--t-end", "0"], "--t-end"),
        (["--rpm", "abc"], "--rpm"),
        (["--integrator", "euler"], "--integrator"),
    ],
)
def test_bad_flags_exit_nonzero_with_one_clear_line(args, field):
    p = _run(*args)
    assert p.returncode != 0
    assert "Traceback" not in p.stderr
    last = p.stderr.strip().splitlines()[-1]
    assert field in last
