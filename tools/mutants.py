"""Planted-bug mutation testing: does the suite notice a wrong edit to the physics, metrics or baselines?

Each mutant is one textual edit to one file (a sign, a factor, an off-by-one, an inverted condition). For
each, the repository is copied to a scratch folder, the edit applied there, and the fast physics tests run
against the copy with a fresh numba cache (so the mutant really is the code that runs). A mutant is
*killed* if a test fails, *survives* if all pass, *stale* if its text is no longer in the file (the list
needs updating). Run ``make mutants`` (outside ``make test``: it takes minutes).

    python tools/mutants.py [--only NAME ...] [--repo DIR] [--tests "pytest args"] [--json OUT]

``--repo`` points at another checkout (e.g. an old commit in a ``git worktree``) to score it with the same
mutants. Exit status 0 always; the score is printed and, with ``--json``, written.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The tests a mutant must get past: every fast physics, metrics, env and baseline check.
DEFAULT_TESTS = (
    "tests/drill_env/test_fe.py tests/drill_env/test_energy.py tests/drill_env/test_metrics.py "
    "tests/drill_env/test_params.py tests/drill_env/test_actuators.py tests/drill_env/test_fast_vs_reference.py "
    "tests/drill_env/test_env.py tests/drill_env/test_env_fuzz.py tests/baselines/test_baselines.py "
    "tests/drill_env/test_independent_physics.py tests/drill_env/test_vector_env.py tests/drill_env/test_obs_spec.py "
    "tests/drill_env/test_rig_env.py tests/drill_env/test_anti_reverse.py tests/drill_env/test_tick_bitwise.py "
    "-m 'not slow' -x -q -p no:cacheprovider "
    "-p no:xdist"
)


@dataclass(frozen=True)
class Mutant:
    """Replace ``old`` by ``new`` in ``path``; ``legacy``: (old, new) pairs for the same bug in older code
    (to score an older commit with the same planted bugs)."""

    name: str
    path: str
    old: str
    new: str
    legacy: tuple[tuple[str, str], ...] = ()

    def edit(self, src: str) -> str | None:
        for old, new in ((self.old, self.new), *self.legacy):
            if src.count(old) == 1:
                return src.replace(old, new)
        return None


MUTANTS = (
    # kernel: equations of motion, friction, events
    Mutant("slip friction sign in _slip_torque", "drill_env/kernel.py",
           "return direction * (a1 + (a2 - a1) * np.exp(-beta * abs(omega_bit))) * wob",
           "return -direction * (a1 + (a2 - a1) * np.exp(-beta * abs(omega_bit))) * wob",
           (("tb = phase * (a1 + (a2 - a1) * np.exp(-beta * abs(vb))) * wob",
             "tb = -phase * (a1 + (a2 - a1) * np.exp(-beta * abs(vb))) * wob"),)),
    Mutant("a1 and a2 swapped in _slip_torque", "drill_env/kernel.py",
           "(a1 + (a2 - a1) * np.exp(-beta * abs(omega_bit)))", "(a2 + (a1 - a2) * np.exp(-beta * abs(omega_bit)))",
           (("(a1 + (a2 - a1) * np.exp(-beta * abs(vb)))", "(a2 + (a1 - a2) * np.exp(-beta * abs(vb)))"),)),
    Mutant("damping doubled in the kernel", "drill_env/kernel.py",
           "s = k_el[e] * ((y[e + 1] - y[e]) + alpha * dv)", "s = k_el[e] * ((y[e + 1] - y[e]) + 2.0 * alpha * dv)"),
    Mutant("damping / 10 in the kernel", "drill_env/kernel.py",
           "s = k_el[e] * ((y[e + 1] - y[e]) + alpha * dv)", "s = k_el[e] * ((y[e + 1] - y[e]) + 0.1 * alpha * dv)"),
    Mutant("damping work not counted", "drill_env/kernel.py",
           "wdamp += alpha * k_el[e] * dv * dv", "wdamp += 0.0 * alpha * k_el[e] * dv * dv"),
    Mutant("input work uses the bit speed", "drill_env/kernel.py",
           "dy[2 * nd] = tq * y[nd]", "dy[2 * nd] = tq * y[2 * nd - 1]"),
    Mutant("proportional gain sign", "drill_env/kernel.py",
           "c[C_KP] * (wref - wt)", "c[C_KP] * (wt - wref)"),
    Mutant("integral term dropped", "drill_env/kernel.py",
           " + c[C_KI] * (wref * t - y[0])", ""),
    Mutant("dynamic WOB sign (eq. 4)", "drill_env/kernel.py",
           "c[C_WOB_CMD] + c[C_KW] * (wt - wref)", "c[C_WOB_CMD] - c[C_KW] * (wt - wref)"),
    Mutant("torque rating not applied", "drill_env/kernel.py",
           "tq = min(max(tq, c[C_TORQUE_MIN]), c[C_TORQUE_MAX])", "tq = max(tq, c[C_TORQUE_MIN])"),
    Mutant("string torque from the wrong element", "drill_env/kernel.py",
           "return k_el[ne - 1] * (y[ne - 1] - y[ne])", "return k_el[ne - 1] * (y[ne - 2] - y[ne - 1])"),
    Mutant("stick margin without a2", "drill_env/kernel.py",
           "return abs(string_torque) - a2 * wob", "return abs(string_torque) - a1 * wob",
           (("return abs(_string_torque(y, k_el)) - a2 * wob", "return abs(_string_torque(y, k_el)) - a1 * wob"),)),
    Mutant("release detection inverted", "drill_env/kernel.py",
           "crossed = (g1 < 0.0) if phase != 0 else (g0 <= 0.0 and g1 > 0.0)",
           "crossed = (g1 < 0.0) if phase != 0 else (g0 > 0.0 and g1 <= 0.0)"),
    Mutant("stuck bit keeps its speed", "drill_env/kernel.py",
           "y[2 * nd - 1] = 0.0  # the bit has come to rest", "pass  # the bit has come to rest"),
    Mutant("held-bit reaction unclipped", "drill_env/kernel.py",
           "tb = min(max(_string_torque(y, k_el), -lim), lim)", "tb = _string_torque(y, k_el)"),
    Mutant("reported torque on bit sign", "drill_env/kernel.py",
           "        tb = _slip_torque(phase, y[2 * nd - 1], wob, a1, a2, beta)\n    out[O_TIME] = t",
           "        tb = -_slip_torque(phase, y[2 * nd - 1], wob, a1, a2, beta)\n    out[O_TIME] = t",
           (("tb = phase * (a1 + (a2 - a1) * np.exp(-beta * abs(y[2 * nd - 1]))) * wob",
             "tb = -phase * (a1 + (a2 - a1) * np.exp(-beta * abs(y[2 * nd - 1]))) * wob"),)),
    Mutant("RK4 weights", "drill_env/kernel.py",
           "h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])",
           "h / 6.0 * (k1[i] + 2.0 * k2[i] + k3[i] + 2.0 * k4[i])"),
    Mutant("eq. (6) WOB not clamped", "drill_env/kernel.py",
           "x = min(max(wob * 1e-3, _WOB_FIT_LO_KN), _WOB_FIT_HI_KN)", "x = wob * 1e-3"),
    Mutant("eq. (6) memo never refreshed", "drill_env/kernel.py",
           "if x != lw[L_EQ6_WOB_KN]:", "if lw[L_EQ6_WOB_KN] == 0.0:"),
    Mutant("anti-reverse holding torque sign", "drill_env/kernel.py",
           "lam = -dy[nd] / r[0]", "lam = dy[nd] / r[0]"),
    Mutant("anti-reverse holds beyond the rating", "drill_env/kernel.py",
           "return min(t_hold - t_own, c[C_TORQUE_MAX] - t_hold)", "return t_hold - t_own"),
    Mutant("torque lag exponent sign", "drill_env/kernel.py",
           "return command - d * np.exp(-s / tau)", "return command - d * np.exp(-s / (2.0 * tau))"),
    Mutant("slew limit ignored after the switch", "drill_env/kernel.py",
           "t_switch = (abs(d) - slew * tau) / slew", "t_switch = (abs(d) - slew * tau) / (2.0 * slew)"),
    # parameters and FE
    Mutant("eq. (6) a2 coefficient", "drill_env/params.py", "a2 = 0.1222 - 5.254 / wob_kn",
           "a2 = 0.1222 - 5.354 / wob_kn"),
    Mutant("Table 2 row typo", "drill_env/params.py", "120.0: (0.029, 0.079, 0.097)", "120.0: (0.029, 0.078, 0.097)"),
    Mutant("consistent mass off-diagonal", "drill_env/fe.py", "m_off = np.full(n_el, m_el / 6.0)",
           "m_off = np.full(n_el, m_el / 3.0)"),
    Mutant("BHA inertia at the table", "drill_env/fe.py", "m_diag[-1] += string.inertia_bha",
           "m_diag[0] += string.inertia_bha"),
    Mutant("damping alpha doubled in the FE model", "drill_env/fe.py",
           "        return self.string.damping_alpha\n", "        return 2.0 * self.string.damping_alpha\n"),
    Mutant("polar moment", "drill_env/params.py",
           "return 0.5 * math.pi * (self.radius_outer**4 - self.radius_inner**4)",
           "return 0.5 * math.pi * (self.radius_outer**4 - self.radius_inner**3)"),
    # metrics
    Mutant("J without the absolute value", "drill_env/metrics.py",
           "np.abs(omega_bit[..., sel] - w_ref) / w_ref", "(omega_bit[..., sel] - w_ref) / w_ref"),
    Mutant("trapezoid end weights", "drill_env/metrics.py",
           "(x.sum(axis=-1) - 0.5 * (x[..., 0] + x[..., -1])) / (t.size - 1)",
           "(x.sum(axis=-1) - 0.5 * (x[..., 0] + x[..., -1])) / t.size"),
    Mutant("ROP ratio without the WOB", "drill_env/metrics.py",
           "return time_mean(t, wob * omega_bit) / (np.asarray(wob_ref, float) * np.asarray(omega_ref, float))",
           "return time_mean(t, omega_bit) / np.asarray(omega_ref, float)"),
    # the env tick: action map, reward, observation, truncation
    Mutant("reward sign", "drill_env/_envstep.py", "r_dev = -abs(out[O_OMEGA_BIT] - wr) / wr",
           "r_dev = abs(out[O_OMEGA_BIT] - wr) / wr"),
    Mutant("reward on the table speed", "drill_env/_envstep.py", "r_dev = -abs(out[O_OMEGA_BIT] - wr) / wr",
           "r_dev = -abs(out[O_OMEGA_TABLE] - wr) / wr"),
    Mutant("torque action map offset", "drill_env/_envstep.py", "0.5 * (a0 + 1.0) * ep[EP_TORQUE_MAX]",
           "0.5 * (a0 + 0.9) * ep[EP_TORQUE_MAX]",
           (("0.5 * (a0 + 1.0) * p[P_TORQUE_MAX]", "0.5 * (a0 + 0.9) * p[P_TORQUE_MAX]"),)),
    Mutant("WOB action sign", "drill_env/_envstep.py", "ep[EP_WOB_REF] * (1.0 + ep[EP_WOB_FRAC] * a1)",
           "ep[EP_WOB_REF] * (1.0 - ep[EP_WOB_FRAC] * a1)",
           (("p[P_WOB_REF] * (1.0 + p[P_WOB_FRAC] * a1)", "p[P_WOB_REF] * (1.0 - p[P_WOB_FRAC] * a1)"),)),
    Mutant("truncation one tick late", "drill_env/_envstep.py", "1 if ticks >= n_trunc else 0",
           "1 if ticks > n_trunc else 0", (("1 if steps >= n_trunc else 0", "1 if steps > n_trunc else 0"),)),
    Mutant("time channel scale", "drill_env/_envstep.py", "t / settings[SET_T_END]",
           "t / (2.0 * settings[SET_T_END])", (("t / G[G_T_END]", "t / (2.0 * G[G_T_END])"),)),
    Mutant("failure penalty off by one", "drill_env/_envstep.py", "r_dev = -max(1.0, n_ticks - ticks + 1.0)",
           "r_dev = -max(1.0, n_ticks - ticks)",
           (("r_dev = -max(1.0, n_ticks - steps + 1.0)", "r_dev = -max(1.0, n_ticks - steps)"),)),
    # baselines
    Mutant("PI integral term dropped in the policy", "baselines/policies.py",
           "return self.kp * e_w + self.ki * e_th, self.wob_offset(s, e_w)",
           "return self.kp * e_w, self.wob_offset(s, e_w)",
           (("return self.kp * e_w + self.ki * e_th", "return self.kp * e_w"),)),
    Mutant("dynamic-WOB sign in the policy", "baselines/policies.py",
           "return self.kw_kns * 1e3 * (-e_w)", "return self.kw_kns * 1e3 * e_w",
           (("a = self.kw_kns * 1e3 * (-e_w) / span", "a = self.kw_kns * 1e3 * e_w / span"),)),
)


def _run_one(m: Mutant, repo: Path, tests: str, python: str) -> tuple[str, float, str]:
    src = (repo / m.path).read_text()
    mutated = m.edit(src)
    if mutated is None:
        return "stale", 0.0, "text not found once"
    with tempfile.TemporaryDirectory(prefix="mutant_") as tmp:
        work = Path(tmp) / "repo"
        shutil.copytree(repo, work, ignore=shutil.ignore_patterns(".git", ".venv", "__pycache__", "results", "runs",
                                                                   ".pytest_cache", ".hypothesis", "*.egg-info"))
        (work / m.path).write_text(mutated)
        env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
        env["NUMBA_CACHE_DIR"] = str(Path(tmp) / "numba_cache")
        env["PYTHONPATH"] = str(work)
        t0 = time.perf_counter()
        res = subprocess.run(f"{python} -m pytest {tests}", shell=True, cwd=work, env=env, capture_output=True,
                             text=True)
        wall = time.perf_counter() - t0
    last = (res.stdout.strip().splitlines() or [""])[-1]
    failed = [ln.split(" ")[1] for ln in res.stdout.splitlines() if ln.startswith("FAILED ")]
    if res.returncode == 0:
        return "survived", wall, last
    return "killed", wall, (failed[0] if failed else last)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tools/mutants.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--only", nargs="+", metavar="TEXT", help="run only mutants whose name contains TEXT")
    p.add_argument("--repo", default=str(ROOT), help="checkout to mutate (default: this one)")
    p.add_argument("--tests", default=DEFAULT_TESTS, help="pytest arguments run against each mutant")
    p.add_argument("--json", metavar="OUT", help="also write the results as JSON")
    args = p.parse_args(argv)
    repo = Path(args.repo).resolve()
    chosen = [m for m in MUTANTS if not args.only or any(s in m.name for s in args.only)]
    # the tests that exist in the scored checkout (an old commit may lack newer test files)
    tests = " ".join(a for a in args.tests.split() if not a.startswith("tests/") or (repo / a).exists())
    rows = []
    for i, m in enumerate(chosen, 1):
        status, wall, detail = _run_one(m, repo, tests, sys.executable)
        rows.append({"mutant": m.name, "file": m.path, "status": status, "wall_s": round(wall, 1), "detail": detail})
        print(f"[{i:2d}/{len(chosen)}] {status:8s} {m.path:24s} {m.name}  ({wall:.0f} s) {detail}", flush=True)
    scored = [r for r in rows if r["status"] != "stale"]
    killed = sum(r["status"] == "killed" for r in scored)
    print(f"mutation score: {killed}/{len(scored)} killed"
          + (f", {len(rows) - len(scored)} stale" if len(rows) != len(scored) else ""))
    if args.json:
        Path(args.json).write_text(json.dumps({"killed": killed, "scored": len(scored), "mutants": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
