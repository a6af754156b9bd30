import os
import tempfile
from pathlib import Path

import pytest

#: The longest tests, longest first (``--durations`` of a full run; 30-120 s each on a loaded 2-core machine):
#: name fragments of node ids. The scoreboard module comes as a whole (its module fixture costs ~1 min).
FIRST = (
    "test_an_edit_to_the_kernel_or_eq6_reaches_the_env_on_a_warm_cache", "test_render_writes_an_animated_gif",
    "test_actuator_lags_tick_by_tick", "test_scoreboard.py::", "test_figure6_stick_slip_fast_and_reference",
    "test_procedure_fast_kernel_matches_reference_rig_120kn_with_stick",
    "test_simulate_fast_and_reference_agree_with_the_anti_reverse_on", "test_vector_env_is_bitwise_the_base_commit",
    "test_energy_balance_on_the_figure6_stick_slip_case", "test_fast_matches_reference_on_paper_cases",
    "test_fast_kernel_matches_the_reference_on_the_ood_strings", "test_baselines_match_continuous_simulation",
    "test_pi_tuned_never_worse_than_the_paper_gains", "test_interrupt_keeps_finished_cases",
    "test_shipped_sac_reproduces_its_selection_J", "test_piecewise_constant_inputs_tick_by_tick",
    "test_render_several_policies_one_file_each",
)

#: Tests that share an expensive module fixture run on one xdist worker (the fixture is built once, not on
#: both): the scoreboard's quick board (~1 min) and the sweep's paper grids (~1 min).
GROUPS = {"test_scoreboard.py::": "scoreboard", "test_sweep.py::test_paper_": "paper_grids"}


def pytest_collection_modifyitems(config, items):
    """Longest first (FIRST in its order, then the other slow-marked tests, then the rest, each group in
    collection order: a stable sort). ``-n 2 --dist loadgroup`` hands tests out one by one in this order, so the
    two workers finish together instead of one running a 2-minute check alone at the end (longest-processing-
    time-first scheduling). Nothing is skipped or deselected."""
    def rank(item) -> int:
        for i, frag in enumerate(FIRST):
            if frag in item.nodeid:
                return i
        return len(FIRST) + (item.get_closest_marker("slow") is None)

    items.sort(key=rank)
    for item in items:
        for frag, group in GROUPS.items():
            if frag in item.nodeid and item.get_closest_marker("xdist_group") is None:
                item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernel():
    """Compile (or load from numba's cache) the kernel once per test process."""
    from drill_env.simulate import warm_up

    warm_up()


@pytest.fixture
def unwritable_dir(tmp_path):
    """A folder this process cannot write in: chmod 555, or (as root, who ignores that) /sys."""
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    try:
        for cand in (d, Path("/sys")):
            try:
                fd, name = tempfile.mkstemp(dir=cand)
            except OSError:
                yield cand
                return
            os.close(fd)
            os.unlink(name)
        pytest.skip("no folder that this process cannot write")
    finally:
        d.chmod(0o755)


@pytest.fixture
def bad_out(tmp_path, unwritable_dir):
    """``bad_out(kind)``: an output folder a CLI must refuse before any work -- kind "file" (a file),
    "parent_is_file", "unwritable" (inside an unwritable folder) or "unwritable_existing"."""
    (tmp_path / "f").write_text("x")
    paths = {"file": tmp_path / "f", "parent_is_file": tmp_path / "f" / "sub", "unwritable": unwritable_dir / "o",
             "unwritable_existing": unwritable_dir}
    return paths.__getitem__


def one_line(err: str) -> str:
    """The single non-empty line of a CLI's stderr (asserting there is one and no traceback)."""
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def run_main(main, *args):
    """``main(list(args))`` in this process, as a subprocess run would report it: (returncode, stdout, stderr)
    of the command line (argparse's SystemExit becomes the return code). For CLI contract checks that do not
    need a process of their own (signals, exit on a fresh import)."""
    import contextlib
    import io
    from types import SimpleNamespace

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return SimpleNamespace(returncode=rc, stdout=out.getvalue(), stderr=err.getvalue())
