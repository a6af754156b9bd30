"""``python -m drill_env.simulate ... --json | head -c 300``: a reader that closes the pipe early stops the CLI
quietly (exit 141, as a tool killed by SIGPIPE), with no BrokenPipeError traceback (issue 21, item 10)."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_closed_stdout_pipe_is_quiet_exit_141():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "drill_env.simulate", "--t-end", "0.5", "--json"], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the CLI writes (what `| head -c 0` does at once)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=300) == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err and err == "", err
