"""evaluate.py against issue 11: one-tick horizons, bad output paths, Ctrl-C / SIGTERM, seeds, agents run
off their training interface, bare models, animations, report links with spaces and non-ASCII names."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import pytest
from conftest import one_line, run_main

import evaluation.cli as evaluate

ROOT = Path(__file__).resolve().parents[2]


def cli(*args, timeout=240):
    """``python evaluate.py ARGS`` run from the repository root: its main in this process (exit code, stdout,
    stderr)."""
    import contextlib

    from evaluation.cli import main

    with contextlib.chdir(ROOT):
        return run_main(main, *args)




def rows(path: Path) -> list[dict[str, str]]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def agent_run(tmp_path_factory):
    """A tiny SAC run (0.1 s tick, 16 kN m torque range, VecNormalize) to evaluate."""
    from agents import cli as train

    run = tmp_path_factory.mktemp("agent") / "sac"
    args = ["--algo", "sac", "--run-dir", str(run), "--timesteps", "100", "--n-envs", "2", "--env-kwargs",
            "control_dt=0.1", "t_end=2", "torque_max_knm=16", "--params", "learning_starts=50", "batch_size=16",
            "buffer_size=500", "policy_kwargs={net_arch: [8]}", "--eval-freq", "-1", "--no-progress"]  # fmt: skip
    assert train.main(args) == 0
    return run


# ---------------------------------------------------------------------------------------------------
# A2, A6


def test_one_tick_horizon(tmp_path):
    """Issue 11 A2: ``--t-end 0.01`` is one tick of the PI (two metric samples): a row, not an IndexError."""
    p = cli("--policy", "pi", "--wob-kn", 120, "--t-end", 0.01, "--no-plots", "--out", tmp_path / "o")
    assert p.returncode == 0, p.stderr
    (row,) = rows(tmp_path / "o" / "results.csv")
    assert np.isfinite(float(row["J"])) and float(row["control_dt"]) == pytest.approx(0.01)


@pytest.mark.parametrize("seed, episodes", [(-1, 1), (2**31, 1), (2**31 - 1, 2)])
def test_bad_seed_is_one_line_and_writes_nothing(seed, episodes, tmp_path):
    p = cli("--policy", "pi", "--wob-kn", 120, "--seed", seed, "--episodes", episodes, "--out", tmp_path / "o")
    assert p.returncode == 2
    assert "--seed" in one_line(p.stderr)
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------------------------------
# A3: output paths, before any episode


@pytest.mark.parametrize(
    "flag, case",
    [
        ("--out", "is_a_file"),
        ("--out", "parent_is_file"),
        ("--out", "read_only"),
        ("--report", "is_a_dir"),
        ("--report", "parent_is_file"),
        ("--report", "read_only"),
        ("--report", "bad_suffix"),
        ("--render", "is_a_dir"),
        ("--render", "bad_suffix"),
        ("--render", "parent_is_file"),
    ],
)
def test_bad_output_path_is_one_line_before_any_episode(flag, case, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    d = tmp_path / "dir"
    d.mkdir()
    target = {
        "is_a_file": f,
        "parent_is_file": f / "x.md" if flag == "--report" else f / "x.gif" if flag == "--render" else f / "o",
        "read_only": Path("/proc/drill_env_out") / ("r.md" if flag == "--report" else "o"),
        "is_a_dir": d,
        "bad_suffix": tmp_path / ("r.html" if flag == "--report" else "x.jpgz"),
    }[case]
    args = ["--policy", "pi", "--wob-kn", 120, "--t-end", 1, "--out", tmp_path / "out", flag, target]
    if flag == "--out":
        args = ["--policy", "pi", "--wob-kn", 120, "--t-end", 1, "--out", target]
    p = cli(*args)
    assert p.returncode == 2
    line = one_line(p.stderr)
    assert line.startswith(f"evaluate.py: error: {flag}")
    assert "[eval]" not in p.stdout  # nothing ran
    assert not (tmp_path / "out").exists()
    assert f.read_text() == "x"


# ---------------------------------------------------------------------------------------------------
# A4: Ctrl-C and SIGTERM keep what finished


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_keeps_finished_cases(sig, tmp_path):
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "evaluate.py", "--policy", "pi", "--wob-kn", "100", "120", "140", "160", "--rpm", "60",
         "80", "100", "120", "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        deadline = time.time() + 120
        for line in proc.stdout:
            if line.startswith("[eval]") or time.time() > deadline:
                break
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    line = one_line(err)
    assert "interrupted after" in line and "of 16" in line
    done = int(line.split("interrupted after ")[1].split()[0])
    assert 1 <= done < 16
    assert len(rows(out / "results.csv")) == done
    assert "Incomplete" in (out / "report.md").read_text()
    assert (out / "J_bar.png").is_file() and not list(out.glob(".*tmp*"))


# ---------------------------------------------------------------------------------------------------
# B10: an agent keeps its interface; a bare model is refused or warned


@pytest.mark.parametrize("override", ["control_dt=0.01", "torque_max_knm=40", "wob_offset_frac=0.1", "obs_mode=full"])
def test_interface_override_is_refused(agent_run, override, tmp_path):
    p = cli("--policy", agent_run, "--wob-kn", 120, "--t-end", 2, "--env-kwargs", override, "--out", tmp_path / "o")
    assert p.returncode == 2
    line = one_line(p.stderr)
    assert override.split("=")[0] in line and "--allow-interface-change" in line
    assert not (tmp_path / "o").exists()


def test_interface_override_allowed_is_warned_in_the_report(agent_run, tmp_path):
    out = tmp_path / "o"
    p = cli("--policy", agent_run, "pi", "--wob-kn", 120, "--t-end", 2, "--env-kwargs", "torque_max_knm=40",
            "--allow-interface-change", "--no-plots", "--out", out)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "warning" in p.stderr and "torque_max_knm=40 (trained with 16)" in p.stderr
    report = (out / "report.md").read_text()
    assert "## Warnings" in report and "torque_max_knm=40 (trained with 16)" in report


def test_scenario_and_sensor_overrides_stay_allowed(agent_run, tmp_path):
    p = cli("--policy", agent_run, "--wob-kn", 120, "--t-end", 2, "--env-kwargs", "initial_rpm=80", "sensor_noise=0.01",
            "--no-plots", "--out", tmp_path / "o")  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "Warnings" not in (tmp_path / "o" / "report.md").read_text()


def test_model_zip_alone_carries_its_settings(agent_run, tmp_path):
    """The model file of a train.py run, copied away from its folder, is run at its training tick, torque
    range and normalization: the same J as its run folder."""
    alone = tmp_path / "elsewhere"
    alone.mkdir()
    shutil.copyfile(agent_run / "model.zip", alone / "model.zip")
    js = []
    for policy in (agent_run / "model.zip", alone / "model.zip"):
        out = tmp_path / f"o{len(js)}"
        p = cli("--policy", policy, "--wob-kn", 120, "--t-end", 2, "--no-plots", "--out", out)
        assert p.returncode == 0, p.stderr
        (row,) = rows(out / "results.csv")
        assert float(row["control_dt"]) == pytest.approx(0.1)
        js.append(float(row["J"]))
    assert js[0] == js[1]
    assert "carried by the model zip" in (tmp_path / "o1" / "report.md").read_text()


@pytest.fixture(scope="module")
def bare_zip(tmp_path_factory):
    import gymnasium as gym
    from stable_baselines3 import SAC

    import drill_env  # noqa: F401

    d = tmp_path_factory.mktemp("bare")
    SAC("MlpPolicy", gym.make("DrillString-v0"), buffer_size=10, policy_kwargs={"net_arch": [4]}).save(d / "m.zip")
    return d / "m.zip"


def test_bare_model_is_refused(bare_zip, tmp_path):
    p = cli("--policy", bare_zip, "--wob-kn", 120, "--t-end", 1, "--out", tmp_path / "o")
    assert p.returncode == 2
    line = one_line(p.stderr)
    assert "bare model" in line and "--allow-bare-model" in line
    assert not (tmp_path / "o").exists()


def test_bare_model_allowed_is_warned(bare_zip, tmp_path):
    out = tmp_path / "o"
    p = cli("--policy", bare_zip, "--wob-kn", 120, "--t-end", 1, "--allow-bare-model", "--no-plots", "--out", out)
    assert p.returncode == 0, p.stderr
    assert "bare model" in p.stderr
    assert "bare model" in (out / "report.md").read_text()


# ---------------------------------------------------------------------------------------------------
# C18: animations


def test_render_writes_an_animated_gif(tmp_path):
    from PIL import Image

    gif = tmp_path / "ep.gif"
    out = tmp_path / "o"
    p = cli("--policy", "pi", "--wob-kn", 120, "--t-end", 2, "--no-plots", "--out", out, "--render", gif)
    assert p.returncode == 0, p.stderr
    with Image.open(gif) as im:
        assert im.n_frames == 101  # 200 ticks, every 2nd (at most 150 frames) and t = 0
        w, h = im.size
        assert w >= 600 and h > 400  # the env frame above the torque / WOB panel
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    with Image.open(gif) as im:
        first = np.asarray(im.convert("RGB"))
    assert not np.array_equal(first, last)
    assert "ep.gif" in (out / "report.md").read_text()
    assert str(gif) in p.stdout


def test_render_several_policies_one_file_each(tmp_path):
    p = cli("--policy", "pi", "fig6", "--wob-kn", 120, "--t-end", 0.1, "--no-plots", "--out", tmp_path / "o",
            "--render", tmp_path / "ep.gif")  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "ep_pi.gif").is_file() and (tmp_path / "ep_fig6.gif").is_file()


def test_render_mp4_without_encoder_is_one_line(tmp_path):
    from matplotlib import animation

    if animation.writers.is_available("ffmpeg"):
        pytest.skip("ffmpeg is installed here")
    p = cli("--policy", "pi", "--wob-kn", 120, "--t-end", 1, "--out", tmp_path / "o", "--render", tmp_path / "a.mp4")
    assert p.returncode == 2
    assert "ffmpeg" in one_line(p.stderr)
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------------------------------
# C20: report links with spaces and non-ASCII characters


def test_report_links_are_url_encoded_and_resolve(tmp_path):
    out = tmp_path / "results dir" / "évaluation (1)"
    report = tmp_path / "rapports été" / "report.md"
    p = cli("--policy", "pi", "--wob-kn", 120, "--t-end", 1, "--out", out, "--report", report)
    assert p.returncode == 0, p.stderr
    import re

    for md in (out / "report.md", report):
        links = re.findall(r"\]\(([^)]+)\)", md.read_text(encoding="utf-8"))
        assert len(links) == 3
        for link in links:
            assert " " not in link and link.isascii() and "(" not in link
            assert (md.parent / unquote(link)).resolve().is_file(), link


# ---------------------------------------------------------------------------------------------------
# the same kind, found next


def test_reused_out_folder_holds_no_older_files(tmp_path):
    """An --out written with plots, then reused with --no-plots: the old plots are gone (they would be
    mistaken for this run's)."""
    out = tmp_path / "o"
    assert evaluate.main(["--policy", "pi", "--wob-kn", "120", "--t-end", "1", "--out", str(out)]) == 0
    assert (out / "bit_rpm.png").is_file()
    assert evaluate.main(["--policy", "fig6", "--wob-kn", "120", "--t-end", "1", "--no-plots", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["report.md", "results.csv", "table.md"]
    assert [r["policy"] for r in rows(out / "results.csv")] == ["fig6"]


def test_repeated_policy_flag_adds_policies(tmp_path):
    """``--policy pi --policy fig6`` evaluates both (argparse kept only the last one)."""
    out = tmp_path / "o"
    assert evaluate.main(["--policy", "pi", "--policy", "fig6", "--wob-kn", "120", "--t-end", "1", "--no-plots",
                          "--out", str(out)]) == 0  # fmt: skip
    assert [r["policy"] for r in rows(out / "results.csv")] == ["pi", "fig6"]


@pytest.mark.parametrize("flag", ["--wob-kn", "--rpm"])
def test_a_case_given_twice_is_one_line(flag, tmp_path, capsys):
    value = "120" if flag == "--wob-kn" else "100"
    assert evaluate.main(["--policy", "pi", flag, value, value, "--out", str(tmp_path / "o")]) == 2
    assert "given twice" in one_line(capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


def test_every_baseline_and_the_rig_env_through_evaluate(tmp_path):
    """evaluate.py runs every registry baseline by its short name, on DrillStringRig-v0 too; the rig case is
    the nominal scenario, --randomize draws episodes around it; the report names env and law."""
    import csv

    import evaluation.cli as evaluate

    out = tmp_path / "rig"
    assert evaluate.main(["--env", "DrillStringRig-v0", "--policy", "pi", "softspeed", "ztorque", "--wob-kn", "120",
                          "--t-end", "5", "--episodes", "2", "--randomize", "--no-plots", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert {r["policy"] for r in rows} == {"pi", "softspeed", "ztorque"}
    assert {float(r["drawn_wob_kn"]) for r in rows} == {120.0}  # WOB_ref stays the case's
    assert len({r["scale_a1"] for r in rows}) == 2  # two seeds, two friction draws, the same for every policy
    report = (out / "report.md").read_text()
    assert report.startswith("# DrillStringRig-v0") and "eq. (6) of the instantaneous WOB" in report
    assert "SoftSpeed: K_p = 300.1 N m s" in report


def test_unknown_policy_name_is_one_line(capsys):
    import evaluation.cli as evaluate

    assert evaluate.main(["--policy", "softsped", "--wob-kn", "120", "--t-end", "1", "--no-plots"]) == 2
    assert "softsped" in capsys.readouterr().err
