"""No stale compiled physics: an edit to the kernel (or to eq. 6) is what the env runs next time.

numba caches each compiled function on its own source file; the env tick compiles the kernel into
itself, so on a warm cache an edit to ``kernel.py`` used to leave the env on the old kernel.
"""

import importlib
import inspect
import json
import os
import pkgutil
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from numba.core.registry import CPUDispatcher

import drill_env
from drill_env import _jit

PKG = Path(drill_env.__file__).resolve().parent

# Bit speed at 5 s of a held open-loop torque, through the env and through simulate (same physics,
# same steps): on the Table 2 law at 120 kN and on the eq. (6) law at 130 kN.
SCRIPT = r"""
import json, numpy as np
from drill_env.env import DrillStringEnv
from drill_env.params import Controller, Scenario, BitRockLaw
from drill_env.simulate import simulate
out = {}
for name, wob, source in (("table2", 120.0, "table2"), ("eq6", 130.0, "eq6")):
    env = DrillStringEnv(wob_kn=wob, friction_source=source)
    env.reset(seed=0)
    for _ in range(500):
        _, _, _, _, info = env.step(np.array([-0.5, 0.0], dtype=np.float32))  # 10 kN m held
    tr = simulate(Scenario(wob_kn=wob, t_end=5.0), Controller(kp=0.0, ki=0.0, torque_cmd=10e3, torque_min=0.0,
                  torque_max=40e3), law=BitRockLaw(source=source), t_end=5.0)
    out[name] = {"env": info["omega_bit"], "simulate": float(tr["omega_bit"][0, -1])}
print(json.dumps(out))
"""


def _run(root: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    env["PYTHONPATH"] = str(root)
    res = subprocess.run([sys.executable, "-c", SCRIPT], cwd=root, env=env, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} not found once in {path.name}: the test needs updating"
    path.write_text(text.replace(old, new))


@pytest.mark.slow
def test_an_edit_to_the_kernel_or_eq6_reaches_the_env_on_a_warm_cache(tmp_path):
    shutil.copytree(PKG, tmp_path / "drill_env")  # with the warm __pycache__ (keyed on content, not path)
    before = _run(tmp_path)
    for case in before.values():
        assert case["env"] == case["simulate"]
    # warm again after the copy's own compilation, then edit: slip friction sign, and eq. (6)'s a2
    _edit(tmp_path / "drill_env" / "kernel.py", "return direction * (a1 + (a2 - a1)",
          "return -direction * (a1 + (a2 - a1)")
    _edit(tmp_path / "drill_env" / "params.py", "a2 = 0.1222 - 5.254 / wob_kn", "a2 = 0.1422 - 5.254 / wob_kn")
    after = _run(tmp_path)
    for name, case in after.items():
        assert case["simulate"] != pytest.approx(before[name]["simulate"], abs=0.1), name  # the edit matters
        assert case["env"] == case["simulate"], (name, before, after)  # ... and the env runs it


def _package_dispatchers():
    for info in pkgutil.iter_modules([str(PKG)]):
        mod = importlib.import_module(f"drill_env.{info.name}")
        for name, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.__module__.startswith("drill_env"):
                yield f"{info.name}.{name}", obj


def test_every_compiled_function_is_keyed_on_all_compiled_sources():
    found = dict(_package_dispatchers())
    assert {"kernel._advance_one", "_envstep.tick_serial", "kernel._friction_eq6"} <= set(found)
    for name, d in found.items():
        assert Path(inspect.getfile(d.py_func)).name in _jit.COMPILED_SOURCES, name
        assert isinstance(d._cache, _jit._PackageFunctionCache), f"{name} is not compiled with drill_env._jit.jit"
        assert d._cache._impl.locator.get_source_stamp()[1] == _jit.source_fingerprint()
