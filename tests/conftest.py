import os
import tempfile
from pathlib import Path

import pytest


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
