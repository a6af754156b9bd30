"""The direct policy inside the compiled env tick: a population's episodes as compiled calls of env + policy.

:func:`run_ticks` advances every live row of a native vector env's packed arrays (:class:`drill_env.batch.
SystemBatch`) over ticks ``k0 .. k1 - 1``: at each tick the direct policy of :mod:`agents.direct.features`
(feature map, history rings, linear and MLP forward pass, squash) on the row's observation, then the env's
own compiled tick of that row (:func:`drill_env._envstep.tick_range`, the hook drill_env exposes for such
loops), then the row's J / ROP / action-rate sums of :meth:`agents.direct.evaluator.BatchEvaluator.evaluate`.
One call covers many ticks of all rows (serial, or ``prange`` over chunks of rows); rows are independent,
so the order rows x ticks changes no number.

Bitwise :func:`agents.direct.features.act`: every operation in the same order on the same float64 values:
the elementwise products, then numpy's pairwise summation of ``sum(axis=-1)`` (:func:`_pairwise`: blocks of
eight accumulators, halves above 128 terms, after the reduction's initial 0.0), ``clip`` as max-then-min,
the float32 action, and the C library's ``tanh`` (``act`` takes :func:`agents.features.libm_tanh` for the
same reason). ``tests/agents/test_compiled_policy.py`` holds the two to equal bits over whole episodes.

Policy settings travel as arrays (:func:`policy_arrays`): ``iconf`` (int64, entries ``I_*``), ``fconf``
(float64, ``F_*``), the lags in ticks, the start-up tables (one row per tau, zero-padded; the lengths
apart), the hat knots. Per-row sums in ``acc`` (columns ``A_*``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from drill_env import _envstep as es
from drill_env._jit import jit
from drill_env.observation import ANGLE_SCALE, OMEGA_SCALE

# the observation indices and schedule constants of the numpy reference, one source (numba reads globals)
from .features import _I_ACC, _I_DW, _I_ERR, _I_TQ, _I_WOBREF, _I_WREF
from .features import RPM_CENTER as _RPM_CENTER
from .features import RPM_HALF as _RPM_HALF
from .features import WOB_CENTER_KN as _WOB_CENTER_KN
from .features import WOB_HALF_KN as _WOB_HALF_KN

(I_LINEAR, I_MLP, I_TANH, I_DELAY_COMP, I_STRING_TORQUE, I_SCHED_WOB, I_SCHED_RPM, I_NA, I_HIDDEN, I_NIN,
 I_NBASE, I_NBASIS, I_NSPEED, I_NTORQUE, I_NSTARTUP) = range(15)
N_ICONF = 15
SCHED_WOB_CODES = {"none": 0, "linear": 1, "hat": 2}
F_HALF_DT, F_TMAX, F_INERTIA = range(3)
#: Per-row sums: J's e sum, its last e, sum of WOB w_b, the two action-rate sums, the previous action.
A_SUM_E, A_E_LAST, A_SUM_POWER, A_RATE_TQ, A_RATE_WOB, A_PREV_TQ, A_PREV_WOB = range(7)
N_ACC = 7



def policy_arrays(cfg) -> tuple[np.ndarray, ...]:
    """(iconf, fconf, lags, tables, table_lengths, knots) of a :class:`~agents.direct.features.PolicyConfig`."""
    from agents.direct.features import _startup_table
    from drill_env.params import DrillString

    ic = np.zeros(N_ICONF, dtype=np.int64)
    ic[I_LINEAR] = cfg.has_linear
    ic[I_MLP] = cfg.policy_class == "mlp"
    ic[I_TANH] = cfg.squash == "tanh"
    ic[I_DELAY_COMP] = cfg.delay_compensation
    ic[I_STRING_TORQUE] = cfg.string_torque
    ic[I_SCHED_WOB] = SCHED_WOB_CODES[cfg.schedule_wob]
    ic[I_SCHED_RPM] = cfg.schedule_rpm == "linear"
    ic[I_NA] = cfg.n_actions
    ic[I_HIDDEN] = cfg.hidden
    ic[I_NIN] = cfg.n_inputs
    ic[I_NBASE] = len(cfg.base_features)
    ic[I_NBASIS] = len(cfg.schedule_basis)
    ic[I_NSPEED] = len(cfg.speed_lags_s)
    ic[I_NTORQUE] = len(cfg.torque_lags_s)
    ic[I_NSTARTUP] = len(cfg.startup_tau_s)
    fc = np.array([0.5 * cfg.control_dt, cfg.torque_max_knm * 1e3, DrillString().inertia_table])
    lags = np.array(cfg.lag_ticks(cfg.speed_lags_s) + cfg.lag_ticks(cfg.torque_lags_s), dtype=np.int64)
    tabs = [_startup_table(tau, cfg.control_dt) for tau in cfg.startup_tau_s]
    lengths = np.array([t.size for t in tabs], dtype=np.int64)
    tables = np.zeros((len(tabs), max([t.size for t in tabs], default=1)))
    for i, t in enumerate(tabs):
        tables[i, : t.size] = t
    knots = np.array(cfg.wob_knots_kn if cfg.schedule_wob == "hat" else (0.0,), dtype=np.float64)
    return ic, fc, lags, tables, lengths, knots


@jit
def _pairwise(a, lo, n):
    """numpy's pairwise sum of a[lo : lo + n] (``DOUBLE_pairwise_sum``: what ``sum(axis=-1)`` adds to 0.0)."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[lo + i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        m = n - n % 8
        while i < m:
            j = lo + i
            r0 += a[j]
            r1 += a[j + 1]
            r2 += a[j + 2]
            r3 += a[j + 3]
            r4 += a[j + 4]
            r5 += a[j + 5]
            r6 += a[j + 6]
            r7 += a[j + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise(a, lo, n2) + _pairwise(a, lo + n2, n - n2)


def scratch_size(ic: np.ndarray) -> int:
    nbase, nbasis = int(ic[I_NBASE]), int(ic[I_NBASIS])
    nf = nbase * nbasis
    return nbase + nbasis + 2 * nf + 2 * int(ic[I_NIN]) + 2 * int(ic[I_HIDDEN]) + 8


@jit(inline="always")
def _hat(knots, i, w):
    """Hat function i of ``knots`` at w (already clamped), as :func:`agents.direct.features.hat_functions`."""
    h = 0.0
    k = knots[i]
    if i > 0:
        lo = knots[i - 1]
        if w >= lo and w <= k:
            h = (w - lo) / (k - lo)
    if i < knots.shape[0] - 1:
        hi = knots[i + 1]
        if w >= k and w <= hi:
            h = (hi - w) / (hi - k)
    return h


@jit
def _policy_row(b, pos, obs, prm, ic, fc, lags, tables, lengths, knots, h_ticks, h_speed, h_torque, h_fresh, scr):
    """The squashed outputs (u0, u1) of row b at the shared history position ``pos``: ``features.forward``."""
    nbase, nbasis = ic[I_NBASE], ic[I_NBASIS]
    nf = nbase * nbasis
    phi, basis, full, prod = 0, nbase, nbase + nbasis, nbase + nbasis + nf
    x_dw = np.float64(obs[b, _I_DW])
    x_acc = np.float64(obs[b, _I_ACC])
    x_err = np.float64(obs[b, _I_ERR])
    x_tq = np.float64(obs[b, _I_TQ])
    x_wref = np.float64(obs[b, _I_WREF])
    x_wobref = np.float64(obs[b, _I_WOBREF])
    # features
    w_ref = x_wref * OMEGA_SCALE
    e_w = -x_dw * w_ref
    acc = x_acc * w_ref
    e_th = x_err * ANGLE_SCALE
    if ic[I_DELAY_COMP] != 0:
        half = fc[F_HALF_DT]
        e_th = e_th + e_w * half
        e_wc = e_w - acc * half
    else:
        e_wc = e_w
    t_s = x_tq - fc[F_INERTIA] * acc / fc[F_TMAX]
    speed_now = e_w / OMEGA_SCALE
    rs, rt = h_speed.shape[1], h_torque.shape[1]
    if h_fresh[b]:
        h_ticks[b] = 0
        for i in range(rs):
            h_speed[b, i] = speed_now
        for i in range(rt):
            h_torque[b, i] = t_s
        h_fresh[b] = False
    scr[phi] = 1.0
    scr[phi + 1] = e_wc / OMEGA_SCALE
    scr[phi + 2] = e_th / ANGLE_SCALE
    j = 3
    if ic[I_STRING_TORQUE] != 0:
        scr[phi + j] = t_s
        j += 1
    h_speed[b, pos % rs] = speed_now
    h_torque[b, pos % rt] = t_s
    ns, nt = ic[I_NSPEED], ic[I_NTORQUE]
    for i in range(ns):
        scr[phi + j] = h_speed[b, (pos - lags[i]) % rs]
        j += 1
    for i in range(nt):
        scr[phi + j] = h_torque[b, (pos - lags[ns + i]) % rt]
        j += 1
    tk = h_ticks[b]
    for i in range(ic[I_NSTARTUP]):
        scr[phi + j] = tables[i, min(tk, lengths[i] - 1)]
        j += 1
    h_ticks[b] = tk + 1
    # schedule
    s_wob = (x_wobref * 100.0 - _WOB_CENTER_KN) / _WOB_HALF_KN
    s_rpm = (x_wref * 100.0 - _RPM_CENTER) / _RPM_HALF
    sw = ic[I_SCHED_WOB]
    m = 0
    if sw == 0:
        scr[basis] = 1.0
        m = 1
    elif sw == 1:
        scr[basis] = 1.0
        scr[basis + 1] = s_wob
        m = 2
    else:
        w = min(max(x_wobref * 100.0, knots[0]), knots[knots.shape[0] - 1])
        for i in range(knots.shape[0]):
            scr[basis + i] = _hat(knots, i, w)
        m = knots.shape[0]
    if ic[I_SCHED_RPM] != 0:
        scr[basis + m] = s_rpm
    # forward pass
    na = ic[I_NA]
    u0, u1 = 0.0, 0.0
    jp = 0
    if ic[I_LINEAR] != 0:
        for f in range(nbase):
            for mm in range(nbasis):
                scr[full + f * nbasis + mm] = scr[phi + f] * scr[basis + mm]
        for i in range(nf):
            scr[prod + i] = prm[b, i] * scr[full + i]
        u0 = 0.0 + (0.0 + _pairwise(scr, prod, nf))
        if na > 1:
            for i in range(nf):
                scr[prod + i] = prm[b, nf + i] * scr[full + i]
            u1 = 0.0 + (0.0 + _pairwise(scr, prod, nf))
        jp = na * nf
    if ic[I_MLP] != 0:
        h, d = ic[I_HIDDEN], ic[I_NIN]
        xin = prod + max(nf, d, h)
        hz = xin + d
        for i in range(nbase - 1):
            scr[xin + i] = scr[phi + 1 + i]
        q = nbase - 1
        if sw != 0:
            scr[xin + q] = s_wob
            q += 1
        if ic[I_SCHED_RPM] != 0:
            scr[xin + q] = s_rpm
        for hh in range(h):
            for dd in range(d):
                scr[prod + dd] = prm[b, jp + hh * d + dd] * scr[xin + dd]
            z = (0.0 + _pairwise(scr, prod, d)) + prm[b, jp + h * d + hh]
            scr[hz + hh] = math.tanh(z)
        j2 = jp + h * d + h
        for hh in range(h):
            scr[prod + hh] = prm[b, j2 + hh] * scr[hz + hh]
        u0 = u0 + (0.0 + _pairwise(scr, prod, h))
        if na > 1:
            for hh in range(h):
                scr[prod + hh] = prm[b, j2 + h + hh] * scr[hz + hh]
            u1 = u1 + (0.0 + _pairwise(scr, prod, h))
    if ic[I_TANH] != 0:
        u0 = math.tanh(u0)
        u1 = math.tanh(u1)
    else:
        u0 = min(max(u0, -1.0), 1.0)
        u1 = min(max(u1, -1.0), 1.0)
    return u0, u1


@jit
def _run_rows(lo, hi, k0, k1, systems, flags, string, settings, sensor_log, obs, prm, ic, fc, lags, tables,
              lengths, knots, h_ticks, h_speed, h_torque, h_fresh, pos0, acc, live, steps, with_rate, work, rec,
              scr):
    for b in range(lo, hi):
        if not live[b]:
            continue
        for k in range(k0, k1):
            u0, u1 = _policy_row(b, pos0 + (k - k0), obs, prm, ic, fc, lags, tables, lengths, knots, h_ticks,
                                 h_speed, h_torque, h_fresh, scr)
            a0 = np.float64(np.float32(u0))  # the float32 action of act(), as the env takes it
            a1 = np.float64(np.float32(u1)) if ic[I_NA] > 1 else 0.0
            if not (math.isfinite(a0) and math.isfinite(a1)):
                return b
            systems[b, es.COL_ACTION] = a0
            systems[b, es.COL_ACTION + 1] = a1
            if with_rate:
                if k > 0:
                    acc[b, A_RATE_TQ] += abs(a0 - acc[b, A_PREV_TQ])
                    acc[b, A_RATE_WOB] += abs(a1 - acc[b, A_PREV_WOB])
                acc[b, A_PREV_TQ] = a0
                acc[b, A_PREV_WOB] = a1
            es.tick_range(b, b + 1, systems, flags, string, settings, sensor_log, obs, work, rec)
            steps[b] += 1
            e = -systems[b, es.COL_INFO + es.INFO_REWARD_DEVIATION]
            acc[b, A_SUM_E] = acc[b, A_SUM_E] + e
            acc[b, A_E_LAST] = e
            acc[b, A_SUM_POWER] = acc[b, A_SUM_POWER] + (systems[b, es.COL_INFO + es.O_WOB]
                                                         * systems[b, es.COL_INFO + es.O_OMEGA_BIT])
            if flags[b, es.FLAG_TERMINATED] != 0 or flags[b, es.FLAG_TRUNCATED] != 0:
                live[b] = False
                break
    return -1


@jit
def run_ticks_serial(k0, k1, systems, flags, string, settings, sensor_log, obs, prm, ic, fc, lags, tables, lengths,
                     knots, h_ticks, h_speed, h_torque, h_fresh, pos0, acc, live, steps, with_rate, n_scratch):
    """Ticks k0 .. k1 - 1 of every live row (see the module docstring); -1, or a row whose action is not finite."""
    work, rec = es.tick_scratch(systems)
    scr = np.zeros(n_scratch)
    return _run_rows(0, systems.shape[0], k0, k1, systems, flags, string, settings, sensor_log, obs, prm, ic, fc,
                     lags, tables, lengths, knots, h_ticks, h_speed, h_torque, h_fresh, pos0, acc, live, steps,
                     with_rate, work, rec, scr)


@jit(parallel=True)
def run_ticks_parallel(k0, k1, systems, flags, string, settings, sensor_log, obs, prm, ic, fc, lags, tables,
                       lengths, knots, h_ticks, h_speed, h_torque, h_fresh, pos0, acc, live, steps, with_rate,
                       n_scratch, n_chunks):
    """:func:`run_ticks_serial` with the rows in ``n_chunks`` chunks run by numba's threads."""
    nb = systems.shape[0]
    bad = np.full(n_chunks, -1, dtype=np.int64)
    for ch in prange(n_chunks):
        lo = ch * nb // n_chunks
        hi = (ch + 1) * nb // n_chunks
        work, rec = es.tick_scratch(systems)
        scr = np.zeros(n_scratch)
        bad[ch] = _run_rows(lo, hi, k0, k1, systems, flags, string, settings, sensor_log, obs, prm, ic, fc, lags,
                            tables, lengths, knots, h_ticks, h_speed, h_torque, h_fresh, pos0, acc, live, steps,
                            with_rate, work, rec, scr)
    for ch in range(n_chunks):
        if bad[ch] >= 0:
            return bad[ch]
    return -1


@jit
def forward_rows(obs, prm, ic, fc, lags, tables, lengths, knots, h_ticks, h_speed, h_torque, h_fresh, pos, n_scratch):
    """The policy alone on a batch (B, n_obs) of observations: outputs (B, 2) of :func:`_policy_row` (0 for a
    missing WOB action), the history advanced as ``features.forward`` advances it (the test's entry point)."""
    scr = np.zeros(n_scratch)
    out = np.zeros((obs.shape[0], 2))
    for b in range(obs.shape[0]):
        out[b, 0], out[b, 1] = _policy_row(b, pos, obs, prm, ic, fc, lags, tables, lengths, knots, h_ticks, h_speed,
                                           h_torque, h_fresh, scr)
    return out


def forward(cfg, params: np.ndarray, obs: np.ndarray, hist) -> np.ndarray:
    """:func:`agents.direct.features.forward` compiled: outputs (B, n_actions); ``params`` (B, P) or (P,)."""
    obs = np.ascontiguousarray(obs, dtype=np.float32)
    p = np.asarray(params, dtype=np.float64)
    prm = np.ascontiguousarray(np.broadcast_to(p.reshape(1, -1) if p.ndim == 1 else p, (obs.shape[0], p.shape[-1])))
    arrays = policy_arrays(cfg)
    out = forward_rows(obs, prm, *arrays, hist.ticks, hist.speed, hist.torque, hist.fresh, hist.pos,
                       scratch_size(arrays[0]))
    hist.pos += 1
    return out[:, : cfg.n_actions]


class CompiledPolicyLoop:
    """A population's rows on a native vector env's packed arrays, stepped with the compiled policy.

    ``rows`` (n, P) the parameters of each row; ``hist`` a :class:`~agents.direct.features.History` of n rows
    (its rings and clock are advanced in place; rows that have ended are left as they were). :meth:`run`
    steps ticks k0 .. k1 - 1 and returns the rows' sums (``acc``), their live flags and their step counts.
    """

    def __init__(self, cfg, batch, rows: np.ndarray, hist, with_rate: bool):
        self.batch = batch
        self.prm = np.ascontiguousarray(rows, dtype=np.float64)
        self.arrays = policy_arrays(cfg)
        self.n_scratch = scratch_size(self.arrays[0])
        self.hist = hist
        n = batch.n
        self.acc = np.zeros((n, N_ACC))
        self.live = np.ones(n, dtype=np.bool_)
        self.steps = np.zeros(n, dtype=np.int64)
        self.with_rate = bool(with_rate)

    def run(self, k0: int, k1: int) -> None:
        b, h = self.batch, self.hist
        args = (k0, k1, *b.arrays, self.prm, *self.arrays, h.ticks, h.speed, h.torque, h.fresh, h.pos, self.acc,
                self.live, self.steps, self.with_rate, self.n_scratch)
        bad = run_ticks_parallel(*args, b.n_chunks()) if b.parallel else run_ticks_serial(*args)
        h.pos += k1 - k0
        if bad >= 0:
            raise ValueError(f"row {bad}'s action is not finite (its parameters give NaN / inf)")
