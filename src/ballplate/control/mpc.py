"""The constrained MPC: the LQR with its Kalman filter, plus the least perturbation that keeps the
predicted motor angle, tilt rate, ball and voltage inside their limits; the law ``mpc`` (:data:`LAW`).

The design and why its cost is the identity: ``design.mpc``. Per axis and per sample:

1. correct the Kalman prediction with the measured ball and motor angle (as ``control.lqr``);
2. every ``mpc_every`` samples (default every sample) build the QP (:func:`build_qp`) from the
   estimate, the integral, the reference and the feedforward voltage, solve it (:func:`solve_qp`),
   and hold the first block's perturbation c (V) until the next solve;
3. u = −K_ξ ξ + k_r r + v_ff + c, the supply's clamp and the integral's anti-windup as the LQR; predict.

**The solver.** A primal-dual interior-point method (Mehrotra's predictor-corrector) on the condensed
QP, dense: N_c ≤ 16 unknowns and 2·(1 + 3 N_f + 4 N_p) ≤ 436 one-sided rows, each with its own slack, the
slacks eliminated so that every iteration factors one N_c × N_c matrix (I + Gᵀ Ω⁻¹ G, L D Lᵀ: no square root). Why
this one: its cost is bounded by ``mpc_iters`` iterations of fixed size (no active-set combinatorics,
no warm start needed), it reaches 1e-10 in 10-25 iterations where a first-order method (ADMM,
projected fast gradient) needs hundreds to reach the 1e-6 V that OSQP's solution is checked to, and it
is a few dozen lines that numba and C run alike, without a heap (the C sizes its arrays from the
design). Every row is soft, so there is always a solution; a solve that does not converge within its
iterations keeps its last iterate, and a non-finite one falls back to c = 0 (the LQR).

Memory (:data:`STATE`): per axis the prediction ``est`` and the integral ``zint`` (as the LQR), the held
perturbation ``hold`` (V), the last solve's iteration count ``iters`` (negative: it fell back); the
samples since the last solve ``count``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..jit import FAST
from ..params import MPC_MAX_CONSTRAINT_HORIZON, MPC_MAX_HORIZON
from .lawspec import FF_VOLTX, FF_VOLTY, CCode, Law

NX = 5                    # the plant's states per axis
NE = NX + 1               # the estimator's: and the shaft torque d
NXI = NE + 1              # the prediction's: and the integral z
NQ = 4                    # limited quantities: θ, θ̇, ball x, voltage
Q_THETA, Q_RATE, Q_BALL, Q_VOLT = range(NQ)
_STATE_OF = np.array([2, 3, 0, -1])   # each quantity's entry of ξ (the voltage has none)
MAX_FINE = 19             # samples of the first block checked one by one, at most
MAX_N = MPC_MAX_HORIZON
MAX_ROWS = 2 * (1 + 3 * MAX_FINE + NQ * MPC_MAX_CONSTRAINT_HORIZON)
RES_TOL = 1e-9            # the solver's stop: residuals relative to the problem's scale (rounding: ~1e-12 of it)
MU_TOL = 1e-12            # ... and the complementarity gap (what sets the answer's accuracy: ~1e-12 V here)
STATE = np.dtype([("est", np.float64, (2, NE)), ("zint", np.float64, (2,)), ("hold", np.float64, (2,)),
                  ("iters", np.float64, (2,)), ("count", np.float64)])
FIELDS = (
    ("mpc_ad", (2, NE, NE), "-", "the estimator's discrete state matrix per axis (as lqr_ad)"),
    ("mpc_bd", (2, NE), "1/V", "its discrete input vector"),
    ("mpc_cm", (2, 2, NE), "-", "measured outputs (ball position, motor angle)"),
    ("mpc_m", (2, NE, 2), "-", "Kalman filter gain, filter form"),
    ("mpc_kxi", (2, NXI), "V/state", "the LQR's feedback on [x̂ (x, ẋ, θ, θ̇, i, d), z]"),
    ("mpc_xss", (2, NX), "1/m", "equilibrium state per metre of reference"),
    ("mpc_uss", (2,), "V/m", "equilibrium voltage per metre of reference"),
    ("mpc_phi", (2, NXI, NXI), "-", "the closed loop over one block"),
    ("mpc_sc", (2, NXI), "1/V", "one block's response to a held voltage"),
    ("mpc_sr", (2, NXI), "1/m", "one block's response to a held reference (the integral's)"),
    ("mpc_phi1", (2, NXI, NXI), "-", "the closed loop over one sample"),
    ("mpc_sc1", (2, NXI), "1/V", "one sample's response to a held voltage"),
    ("mpc_sr1", (2, NXI), "1/m", "one sample's response to a held reference"),
    ("mpc_lim", (NQ,), "rad, rad/s, m, V", "limits of |θ|, |θ̇|, |x| and |V|"),
    ("mpc_w1", (NQ,), "-", "L1 penalty of a limit's normalised violation, per quantity"),
    ("mpc_w2", (NQ,), "-", "quadratic penalty of a limit's normalised violation, per quantity"),
    ("mpc_block", (), "samples", "samples per decision block"),
    ("mpc_every", (), "samples", "samples from one solve to the next (the first block's move held between)"),
    ("mpc_nc", (), "blocks", "blocks of free decisions"),
    ("mpc_np", (), "blocks", "blocks over which the limits are checked"),
    ("mpc_iters", (), "-", "most solver iterations per QP"),
)


@nb.njit(cache=True)
def fine_samples(c):
    """The samples of the first block after now whose limits are checked one by one."""
    return min(int(c.mpc_block), MAX_FINE + 1) - 1


@nb.njit(cache=True)
def qp_size(c):
    """(unknowns, one-sided rows) of the QP of record ``c``."""
    return int(c.mpc_nc), 2 * (1 + 3 * fine_samples(c) + NQ * int(c.mpc_np))


@nb.njit(cache=True)
def mpc_reset(st, x, y, thx, thy):
    """The estimate starts at the measured ball and motor angle, at rest; no perturbation held; the
    first sample solves."""
    for a in range(2):
        for i in range(NE):
            st.est[a, i] = 0.0
        st.zint[a] = 0.0
        st.hold[a] = 0.0
        st.iters[a] = 0.0
    st.est[0, 0], st.est[0, 2] = x, thx
    st.est[1, 0], st.est[1, 2] = y, thy
    st.count = 0.0


@nb.njit(cache=True, fastmath=FAST)
def _limit_rows(c, q, f, coef, nc, row, g, bnd, w1, w2):
    """Rows ``row``, ``row + 1``: the quantity ``q`` of value ``f`` at c = 0 and ``coef`` (V⁻¹ per block's
    volt) within ±its limit, normalised. Returns the next row."""
    lim = c.mpc_lim[q]
    for b in range(nc):
        v = coef[b] * c.max_voltage / lim
        g[row >> 1, b] = v
    bnd[row] = 1.0 - f / lim
    bnd[row + 1] = 1.0 + f / lim
    w1[row] = w1[row + 1] = c.mpc_w1[q]
    w2[row] = w2[row + 1] = c.mpc_w2[q]
    return row + 2


@nb.njit(cache=True, fastmath=FAST)
def _volt(c, a, xi, ev):
    """−K_ξ ξ + ev: the voltage at ξ (``ev``: the held terms)."""
    v = ev
    for i in range(NXI):
        v -= c.mpc_kxi[a, i] * xi[i]
    return v


@nb.njit(cache=True, fastmath=FAST)
def _advance(phi, sc, sr, a, xi, u, r, tmp):
    """ξ ← Φ ξ + s_c u + s_r r (one sample or one block)."""
    for i in range(NXI):
        acc = sc[a, i] * u + sr[a, i] * r
        for k in range(NXI):
            acc += phi[a, i, k] * xi[k]
        tmp[i] = acc
    for i in range(NXI):
        xi[i] = tmp[i]


@nb.njit(cache=True, fastmath=FAST)
def build_qp(c, a, xi, r, fv, g, bnd, w1, w2):
    """The QP of axis ``a`` at the state ``xi`` (7: x̂ and z), reference ``r`` (m) and feedforward
    voltage ``fv`` (V): fills ``g`` (rows/2 × N_c: one per limit, its two sides), ``bnd``, ``w1``,
    ``w2`` (one per one-sided row) so that the QP is

        min ½ yᵀy + Σ_i (w1_i s_i + ½ w2_i s_i²)   s.t.  G_i·y − s_i ≤ bnd_i,  s ≥ 0,

    G = [g[0]; −g[0]; g[1]; −g[1]; ...], y the blocks' perturbations over the supply voltage, every
    limit normalised by its value (|q| ≤ 1 as two rows). The rows: the voltage now; θ, θ̇ and the voltage at every sample of the first block
    (the block that is applied: a limit checked only at its ends let the fast LQR inside it swing the
    voltage into the supply's clamp, and the clamp the plate into a chatter that made the ball hop);
    then θ, θ̇, the ball and the voltage at every block's end. Returns (unknowns, rows)."""
    nc, npt, nf = int(c.mpc_nc), int(c.mpc_np), fine_samples(c)
    kr = c.mpc_uss[a]
    for i in range(NX):
        kr += c.outer_setpoint_weight * c.mpc_kxi[a, i] * c.mpc_xss[a, i]
    ev = kr * r + fv                     # the held voltage besides the feedback
    free = np.empty(NXI)                 # the free response (c = 0)
    unit = np.zeros(NXI)                 # the response to 1 V held from now
    tmp = np.empty(NXI)
    coef = np.zeros(nc)
    for i in range(NXI):
        free[i] = xi[i]
    coef[0] = 1.0
    row = _limit_rows(c, Q_VOLT, _volt(c, a, free, ev), coef, nc, 0, g, bnd, w1, w2)
    for k in range(nf):                  # the samples of the first block, one by one
        _advance(c.mpc_phi1, c.mpc_sc1, c.mpc_sr1, a, free, ev, r, tmp)
        _advance(c.mpc_phi1, c.mpc_sc1, c.mpc_sr1, a, unit, 1.0, 0.0, tmp)
        coef[0] = unit[2]
        row = _limit_rows(c, Q_THETA, free[2], coef, nc, row, g, bnd, w1, w2)
        coef[0] = unit[3]
        row = _limit_rows(c, Q_RATE, free[3], coef, nc, row, g, bnd, w1, w2)
        coef[0] = 1.0 + _volt(c, a, unit, 0.0)
        row = _limit_rows(c, Q_VOLT, _volt(c, a, free, ev), coef, nc, row, g, bnd, w1, w2)
    # block by block: the response at block j's end to 1 V held through block b is unit_blk[j - b]
    unit_blk = np.zeros((npt + 1, NXI))
    for i in range(NXI):
        free[i] = xi[i]
        unit_blk[1, i] = c.mpc_sc[a, i] if npt >= 1 else 0.0
    for j in range(1, npt):
        for i in range(NXI):
            acc = 0.0
            for k in range(NXI):
                acc += c.mpc_phi[a, i, k] * unit_blk[j, k]
            unit_blk[j + 1, i] = acc
    for j in range(1, npt + 1):
        _advance(c.mpc_phi, c.mpc_sc, c.mpc_sr, a, free, ev, r, tmp)
        for q in range(NQ):
            for b in range(nc):
                v = 0.0
                if j > b:
                    if q == Q_VOLT:
                        v = _volt(c, a, unit_blk[j - b], 0.0)
                    else:
                        v = unit_blk[j - b, _STATE_OF[q]]
                if q == Q_VOLT and b == j:
                    v += 1.0
                coef[b] = v
            f = _volt(c, a, free, ev) if q == Q_VOLT else free[_STATE_OF[q]]
            row = _limit_rows(c, q, f, coef, nc, row, g, bnd, w1, w2)
    return nc, row


@nb.njit(cache=True, fastmath=FAST)
def _direction(g, m, n, chol, rd, rs, rp, rl, rn, t, nu, i_s, i_lam, i_delta, iw, dy, dl, ds, dt, dn, tmp, gd):
    """The Newton direction for the residuals (see :func:`solve_qp`), the L D Lᵀ factors given
    (``i_*``: the reciprocals of s, λ, δ; divisions cost most here)."""
    for j in range(n):
        tmp[j] = -rd[j]
    for i in range(m):
        ai = rs[i] + rn[i] * i_s[i]
        dl[i] = (rp[i] + ai * i_delta[i] - rl[i] * i_lam[i]) * iw[i]   # the row's constant part over ω
        ds[i] = ai
    for p in range(m // 2):
        v = dl[2 * p] - dl[2 * p + 1]
        for j in range(n):
            tmp[j] -= g[p, j] * v
    for j in range(n):        # L z = tmp (L unit lower), then D Lᵀ dy = z
        acc = tmp[j]
        for k in range(j):
            acc -= chol[j, k] * dy[k]
        dy[j] = acc
    for j in range(n - 1, -1, -1):
        acc = dy[j] / chol[j, j]
        for k in range(j + 1, n):
            acc -= chol[k, j] * dy[k]
        dy[j] = acc
    for p in range(m // 2):
        acc = 0.0
        for j in range(n):
            acc += g[p, j] * dy[j]
        gd[p] = acc
    for i in range(m):
        gdi = gd[i >> 1] if (i & 1) == 0 else -gd[i >> 1]
        dl[i] += gdi * iw[i]
        ds[i] = (dl[i] - ds[i]) * i_delta[i]
        dt[i] = (-rl[i] - t[i] * dl[i]) * i_lam[i]
        dn[i] = (-rn[i] - nu[i] * ds[i]) * i_s[i]


@nb.njit(cache=True, fastmath=FAST)
def _max_step(v, dv, m, alpha):
    for i in range(m):
        if dv[i] < 0.0:
            a = -v[i] / dv[i]
            if a < alpha:
                alpha = a
    return alpha


@nb.njit(cache=True, fastmath=FAST)
def solve_qp(g, bnd, w1, w2, m, n, max_iter, y):
    """The QP of :func:`build_qp` by Mehrotra's predictor-corrector; ``y`` (n) gets the solution.

    ``g`` holds one row per pair of one-sided rows (row 2p is g[p]·y ≤ ..., row 2p + 1 is −g[p]·y ≤ ...:
    a limit's two sides), ``bnd``, ``w1``, ``w2`` one entry per one-sided row (``m`` of them).
    With t = bnd − G y + s ≥ 0 and the multipliers λ (rows) and ν (s ≥ 0), the conditions are
    y + Gᵀλ = 0, w1 + w2 s − λ − ν = 0, G y − s + t = bnd, λ t = ν s = 0. Eliminating dν, ds, dt, dλ
    leaves (I + Gᵀ Ω⁻¹ G) dy = ..., Ω = diag(1/δ + t/λ), δ = w2 + ν/s; a pair's two rows add their
    1/ω on one g gᵀ. Returns the iterations used (0: no limit binds, y = 0); −1 if the iterate went
    non-finite (y is then 0: the LQR)."""
    mp = m // 2
    s, t, lam, nu = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    rs, rp, rl, rn = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    i_s, i_lam, i_delta, iw = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    dl, ds, dt, dn = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    al, as_, at, an = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    rd, dy, ady, tmp = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    gy, wp = np.empty(mp), np.empty(mp)
    chol = np.empty((n, n))
    for j in range(n):
        y[j] = 0.0
    inside = True    # every limit met with no perturbation: y = 0 is feasible and the unconstrained optimum
    for i in range(m):
        inside = inside and bnd[i] >= 0.0
    if inside:
        return 0
    scale = 1.0      # the stop is relative to the problem's largest number (rows' bounds, penalties)
    for i in range(m):
        scale = max(scale, abs(bnd[i]), w1[i], w2[i])
    for i in range(m):
        s[i] = max(0.0, -bnd[i]) + 1.0
        t[i] = bnd[i] + s[i]
        lam[i] = 1.0
        nu[i] = 1.0
    for it in range(max_iter):
        for j in range(n):
            rd[j] = y[j]
        for p in range(mp):
            acc = 0.0
            v = lam[2 * p] - lam[2 * p + 1]
            for j in range(n):
                acc += g[p, j] * y[j]
                rd[j] += g[p, j] * v
            gy[p] = acc
        res, mu = 0.0, 0.0
        for i in range(m):
            gyi = gy[i >> 1] if (i & 1) == 0 else -gy[i >> 1]
            rp[i] = gyi - s[i] + t[i] - bnd[i]
            rs[i] = w1[i] + w2[i] * s[i] - lam[i] - nu[i]
            res = max(res, abs(rp[i]), abs(rs[i]))
            mu += lam[i] * t[i] + nu[i] * s[i]
        mu /= 2.0 * m
        for j in range(n):
            res = max(res, abs(rd[j]))
        if not (res == res and mu == mu) or res > 1e300:
            for j in range(n):
                y[j] = 0.0
            return -1
        if res < RES_TOL * scale and mu < MU_TOL:
            return it
        # the reduced matrix I + Gᵀ Ω⁻¹ G and its factors
        for i in range(m):
            i_s[i] = 1.0 / s[i]
            i_lam[i] = 1.0 / lam[i]
            i_delta[i] = 1.0 / (w2[i] + nu[i] * i_s[i])
            iw[i] = 1.0 / (i_delta[i] + t[i] * i_lam[i])
        for p in range(mp):
            wp[p] = iw[2 * p] + iw[2 * p + 1]
        for j in range(n):
            for k in range(j + 1):
                chol[j, k] = 1.0 if j == k else 0.0
        for p in range(mp):
            for j in range(n):
                a = g[p, j] * wp[p]
                for k in range(j + 1):
                    chol[j, k] += a * g[p, k]
        for j in range(n):       # L D Lᵀ in place (no square root: the C has no libm)
            for k in range(j + 1):
                acc = chol[j, k]
                for q in range(k):
                    acc -= chol[j, q] * chol[k, q] * chol[q, q]
                if j == k:
                    chol[j, j] = acc if acc > 1e-300 else 1e-300
                else:
                    chol[j, k] = acc / chol[k, k]
        # predictor: the affine direction
        for i in range(m):
            rl[i] = lam[i] * t[i]
            rn[i] = nu[i] * s[i]
        _direction(g, m, n, chol, rd, rs, rp, rl, rn, t, nu, i_s, i_lam, i_delta, iw, ady, al, as_, at, an, tmp, gy)
        alpha = _max_step(s, as_, m, _max_step(t, at, m, _max_step(lam, al, m, _max_step(nu, an, m, 1.0))))
        mu_aff = 0.0
        for i in range(m):
            mu_aff += (lam[i] + alpha * al[i]) * (t[i] + alpha * at[i]) + (nu[i] + alpha * an[i]) * (s[i] + alpha * as_[i])
        mu_aff /= 2.0 * m
        sigma = (mu_aff / mu) ** 3 if mu > 0.0 else 0.0
        # corrector: centring and the second-order term
        for i in range(m):
            rl[i] = lam[i] * t[i] + al[i] * at[i] - sigma * mu
            rn[i] = nu[i] * s[i] + an[i] * as_[i] - sigma * mu
        _direction(g, m, n, chol, rd, rs, rp, rl, rn, t, nu, i_s, i_lam, i_delta, iw, dy, dl, ds, dt, dn, tmp, gy)
        alpha = _max_step(s, ds, m, _max_step(t, dt, m, _max_step(lam, dl, m, _max_step(nu, dn, m, 1.0 / 0.99))))
        alpha *= 0.99
        ok = alpha == alpha
        for j in range(n):
            ok = ok and dy[j] == dy[j]
        if not ok or alpha < 1e-12:
            return it    # no further progress is possible in floating point: the iterate stands
        for j in range(n):
            y[j] += alpha * dy[j]
        for i in range(m):
            s[i] += alpha * ds[i]
            t[i] += alpha * dt[i]
            lam[i] += alpha * dl[i]
            nu[i] += alpha * dn[i]
    return max_iter


@nb.njit(cache=True, fastmath=FAST)
def correct(st, c, a, pos, th, xi):
    """Step 1 of axis ``a``: ``xi`` (7) gets the corrected estimate x̂[k|k] and the integral z."""
    e0 = pos
    e1 = th
    for i in range(NE):
        e0 -= c.mpc_cm[a, 0, i] * st.est[a, i]
        e1 -= c.mpc_cm[a, 1, i] * st.est[a, i]
    for i in range(NE):
        xi[i] = st.est[a, i] + c.mpc_m[a, i, 0] * e0 + c.mpc_m[a, i, 1] * e1
    xi[NE] = st.zint[a]


@nb.njit(cache=True, fastmath=FAST)
def solve(st, c, a, xi, r, fv):
    """Step 2 of axis ``a``: the QP at ``xi``, solved here; holds its first move (V)."""
    n, m = qp_size(c)
    g = np.empty((m // 2, n))
    bnd, w1, w2, y = np.empty(m), np.empty(m), np.empty(m), np.empty(n)
    build_qp(c, a, xi, r, fv, g, bnd, w1, w2)
    st.iters[a] = solve_qp(g, bnd, w1, w2, m, n, int(c.mpc_iters), y)
    st.hold[a] = y[0] * c.max_voltage


@nb.njit(cache=True, fastmath=FAST)
def apply(st, c, a, xi, pos, r, fv):
    """Step 3 of axis ``a``: the voltage (the LQR's, the held move, the clamp and anti-windup), then
    the prediction. Returns V."""
    z = xi[NE]
    kr = c.mpc_uss[a]
    for i in range(NX):
        kr += c.outer_setpoint_weight * c.mpc_kxi[a, i] * c.mpc_xss[a, i]
    u = kr * r + fv + st.hold[a]
    for i in range(NXI):
        u -= c.mpc_kxi[a, i] * xi[i]
    err = pos - r
    # the integral pauses while a limit binds (a move is held): the LQR's integral would otherwise wind
    # up against the limit and throw the ball past the reference when it lets go
    z_next = z + c.sample_time * err if st.hold[a] == 0.0 else z
    vmax = c.max_voltage
    kz = c.mpc_kxi[a, NE]
    if c.saturate > 0.5:
        # clamping anti-windup: hold the integral while the voltage is limited and it would push further
        if u > vmax:
            u = vmax
            if -kz * err > 0.0:
                z_next = z
        elif u < -vmax:
            u = -vmax
            if -kz * err < 0.0:
                z_next = z
    st.zint[a] = z_next
    for i in range(NE):
        acc = c.mpc_bd[a, i] * u
        for j in range(NE):
            acc += c.mpc_ad[a, i, j] * xi[j]
        st.est[a, i] = acc
    return u


@nb.njit(cache=True, fastmath=FAST)
def _axis(st, c, a, pos, th, r, fv, now):
    """One axis: correct, solve (``now``), the voltage, predict. Returns V."""
    xi = np.empty(NXI)
    correct(st, c, a, pos, th, xi)
    if now:
        solve(st, c, a, xi, r, fv)
    return apply(st, c, a, xi, pos, r, fv)


def solves_now(st) -> bool:
    """Whether this sample solves its QP."""
    return bool(st["count"] < 0.5)


@nb.njit(cache=True)
def advance(st, c):
    """The samples since the last solve, after a sample."""
    st.count += 1.0
    if st.count >= c.mpc_every:
        st.count = 0.0


@nb.njit(cache=True, fastmath=FAST)
def mpc_step(st, c, x, y, thx, thy, xr, yr, ff):
    """One sample of both axes: returns (V_x, V_y, 0, 0); ``ff`` a feedforward row (its voltages)."""
    now = st.count < 0.5
    v = [0.0, 0.0]
    for a in range(2):   # one call site: the solver is compiled (and optimised) once, not once per axis
        v[a] = _axis(st, c, a, x if a == 0 else y, thx if a == 0 else thy, xr if a == 0 else yr,
                     ff[FF_VOLTX] if a == 0 else ff[FF_VOLTY], now)
    advance(st, c)
    return v[0], v[1], 0.0, 0.0


# --- the same law in C (``export.ccode`` assembles the module) ----------------------------------------
def _c_defines(rec) -> str:
    """The sizes the C's arrays take from this design (no heap: the workspace is part of the state)."""
    n, m = qp_size(rec)
    return (f"#define BP_MPC_N {n}      /* the QP's unknowns: blocks of free decisions */\n"
            f"#define BP_MPC_ROWS {m}  /* its one-sided rows (two per limit and sample or block) */\n"
            f"#define BP_MPC_NP {int(rec['mpc_np'])}     /* blocks over which the limits are checked */")


_C_STATE = """\
    /* per axis: the Kalman prediction of (x m, x' m/s, theta rad, theta' rad/s, i A, d N*m) */
    ballplate_est est[2][6];
    /* per axis: the integral of the ball error, m*s; the held perturbation, V; the last solve's iterations */
    ballplate_est zint[2];
    ballplate_est hold[2];
    ballplate_est iters[2];
    /* samples since the last solve */
    ballplate_est count;
    /* the QP solver's workspace (sized by the design, so the controller needs no heap) */
    ballplate_est qp_g[BP_MPC_ROWS / 2][BP_MPC_N];
    ballplate_est qp_bnd[BP_MPC_ROWS], qp_w1[BP_MPC_ROWS], qp_w2[BP_MPC_ROWS];
    ballplate_est qp_s[BP_MPC_ROWS], qp_t[BP_MPC_ROWS], qp_lam[BP_MPC_ROWS], qp_nu[BP_MPC_ROWS];
    ballplate_est qp_rs[BP_MPC_ROWS], qp_rp[BP_MPC_ROWS], qp_rl[BP_MPC_ROWS], qp_rn[BP_MPC_ROWS];
    ballplate_est qp_is[BP_MPC_ROWS], qp_ilam[BP_MPC_ROWS], qp_idelta[BP_MPC_ROWS], qp_iw[BP_MPC_ROWS];
    ballplate_est qp_dl[BP_MPC_ROWS], qp_ds[BP_MPC_ROWS], qp_dt[BP_MPC_ROWS], qp_dn[BP_MPC_ROWS];
    ballplate_est qp_al[BP_MPC_ROWS], qp_as[BP_MPC_ROWS], qp_at[BP_MPC_ROWS], qp_an[BP_MPC_ROWS];
    ballplate_est qp_gy[BP_MPC_ROWS / 2];
    ballplate_est qp_rd[BP_MPC_N], qp_dy[BP_MPC_N], qp_ady[BP_MPC_N], qp_tmp[BP_MPC_N], qp_y[BP_MPC_N];
    ballplate_est qp_chol[BP_MPC_N][BP_MPC_N];
    ballplate_est qp_unit[BP_MPC_NP + 1][7];"""

_C_CODE = r"""
/* --- the constrained MPC: control.mpc, line by line -------------------------------------------------- */
#define BP_NX 5
#define BP_NE 6
#define BP_NXI 7
#define BP_RES_TOL ((est_t)1e-9)
#define BP_MU_TOL ((est_t)1e-12)
#define BP_ABS(v) ((v) < EZERO ? -(v) : (v))
#define BP_MAX(a, b) ((a) > (b) ? (a) : (b))
static const int BP_STATE_OF[4] = {2, 3, 0, -1};   /* each limited quantity's entry of xi (V: none) */

/* -K_xi xi + ev: the voltage at xi */
static est_t bp_mpc_volt(const bp_config *P, int a, const est_t xi[BP_NXI], est_t ev)
{
    est_t v = ev;
    int i;
    for (i = 0; i < BP_NXI; i++)
        v -= P->mpc_kxi[a][i] * xi[i];
    return v;
}

/* xi <- Phi xi + s_c u + s_r r (one sample or one block) */
static void bp_mpc_advance(const est_t phi[BP_NXI][BP_NXI], const est_t sc[BP_NXI], const est_t sr[BP_NXI],
                           est_t xi[BP_NXI], est_t u, est_t r)
{
    est_t tmp[BP_NXI], acc;
    int i, k;
    for (i = 0; i < BP_NXI; i++) {
        acc = sc[i] * u + sr[i] * r;
        for (k = 0; k < BP_NXI; k++)
            acc += phi[i][k] * xi[k];
        tmp[i] = acc;
    }
    for (i = 0; i < BP_NXI; i++)
        xi[i] = tmp[i];
}

/* two rows: quantity q of value f at c = 0, coef per block's volt, within +-its limit, normalised */
static int bp_mpc_rows(ballplate_ctrl_state *st, const bp_config *P, int q, est_t f, const est_t coef[BP_MPC_N],
                       int nc, int row)
{
    const est_t lim = P->mpc_lim[q];
    int b;
    for (b = 0; b < nc; b++)
        st->qp_g[row >> 1][b] = coef[b] * (est_t)P->max_voltage / lim;
    st->qp_bnd[row] = (est_t)1 - f / lim;
    st->qp_bnd[row + 1] = (est_t)1 + f / lim;
    st->qp_w1[row] = st->qp_w1[row + 1] = P->mpc_w1[q];
    st->qp_w2[row] = st->qp_w2[row + 1] = P->mpc_w2[q];
    return row + 2;
}

/* the QP of axis a at xi (control.mpc.build_qp); returns its one-sided rows */
static int bp_mpc_build(ballplate_ctrl_state *st, const bp_config *P, int a, const est_t xi[BP_NXI], est_t r, est_t fv)
{
    const int nc = (int)P->mpc_nc, npt = (int)P->mpc_np;
    const int nf = ((int)P->mpc_block < 20 ? (int)P->mpc_block : 20) - 1;
    est_t kr = P->mpc_uss[a], ev, free_[BP_NXI], unit[BP_NXI], coef[BP_MPC_N], acc, v, f;
    int i, j, k, b, q, row;
    for (i = 0; i < BP_NX; i++)
        kr += (est_t)P->outer_setpoint_weight * P->mpc_kxi[a][i] * P->mpc_xss[a][i];
    ev = kr * r + fv;
    for (i = 0; i < BP_NXI; i++) {
        free_[i] = xi[i];
        unit[i] = EZERO;
    }
    for (b = 0; b < BP_MPC_N; b++)
        coef[b] = EZERO;
    coef[0] = (est_t)1;
    row = bp_mpc_rows(st, P, 3, bp_mpc_volt(P, a, free_, ev), coef, nc, 0);
    for (k = 0; k < nf; k++) {          /* the samples of the first block, one by one */
        bp_mpc_advance(P->mpc_phi1[a], P->mpc_sc1[a], P->mpc_sr1[a], free_, ev, r);
        bp_mpc_advance(P->mpc_phi1[a], P->mpc_sc1[a], P->mpc_sr1[a], unit, (est_t)1, EZERO);
        coef[0] = unit[2];
        row = bp_mpc_rows(st, P, 0, free_[2], coef, nc, row);
        coef[0] = unit[3];
        row = bp_mpc_rows(st, P, 1, free_[3], coef, nc, row);
        coef[0] = (est_t)1 + bp_mpc_volt(P, a, unit, EZERO);
        row = bp_mpc_rows(st, P, 3, bp_mpc_volt(P, a, free_, ev), coef, nc, row);
    }
    /* block by block: the response at block j's end to 1 V held through block b is qp_unit[j - b] */
    for (j = 0; j <= npt; j++)
        for (i = 0; i < BP_NXI; i++)
            st->qp_unit[j][i] = EZERO;
    for (i = 0; i < BP_NXI; i++) {
        free_[i] = xi[i];
        st->qp_unit[1][i] = npt >= 1 ? P->mpc_sc[a][i] : EZERO;
    }
    for (j = 1; j < npt; j++)
        for (i = 0; i < BP_NXI; i++) {
            acc = EZERO;
            for (k = 0; k < BP_NXI; k++)
                acc += P->mpc_phi[a][i][k] * st->qp_unit[j][k];
            st->qp_unit[j + 1][i] = acc;
        }
    for (j = 1; j <= npt; j++) {
        bp_mpc_advance(P->mpc_phi[a], P->mpc_sc[a], P->mpc_sr[a], free_, ev, r);
        for (q = 0; q < 4; q++) {
            for (b = 0; b < nc; b++) {
                v = EZERO;
                if (j > b)
                    v = q == 3 ? bp_mpc_volt(P, a, st->qp_unit[j - b], EZERO) : st->qp_unit[j - b][BP_STATE_OF[q]];
                if (q == 3 && b == j)
                    v += (est_t)1;
                coef[b] = v;
            }
            f = q == 3 ? bp_mpc_volt(P, a, free_, ev) : free_[BP_STATE_OF[q]];
            row = bp_mpc_rows(st, P, q, f, coef, nc, row);
        }
    }
    return row;
}

/* the Newton direction for the residuals, the L D L^T factors given (control.mpc._direction) */
static void bp_mpc_direction(ballplate_ctrl_state *st, int m, int n, const est_t *rl, const est_t *rn,
                             est_t *dy, est_t *dl, est_t *ds, est_t *dt, est_t *dn)
{
    est_t ai, v, acc, gdi;
    int i, j, k, p;
    for (j = 0; j < n; j++)
        st->qp_tmp[j] = -st->qp_rd[j];
    for (i = 0; i < m; i++) {
        ai = st->qp_rs[i] + rn[i] * st->qp_is[i];
        dl[i] = (st->qp_rp[i] + ai * st->qp_idelta[i] - rl[i] * st->qp_ilam[i]) * st->qp_iw[i];
        ds[i] = ai;
    }
    for (p = 0; p < m / 2; p++) {
        v = dl[2 * p] - dl[2 * p + 1];
        for (j = 0; j < n; j++)
            st->qp_tmp[j] -= st->qp_g[p][j] * v;
    }
    for (j = 0; j < n; j++) {
        acc = st->qp_tmp[j];
        for (k = 0; k < j; k++)
            acc -= st->qp_chol[j][k] * dy[k];
        dy[j] = acc;
    }
    for (j = n - 1; j >= 0; j--) {
        acc = dy[j] / st->qp_chol[j][j];
        for (k = j + 1; k < n; k++)
            acc -= st->qp_chol[k][j] * dy[k];
        dy[j] = acc;
    }
    for (p = 0; p < m / 2; p++) {
        acc = EZERO;
        for (j = 0; j < n; j++)
            acc += st->qp_g[p][j] * dy[j];
        st->qp_gy[p] = acc;
    }
    for (i = 0; i < m; i++) {
        gdi = (i & 1) == 0 ? st->qp_gy[i >> 1] : -st->qp_gy[i >> 1];
        dl[i] += gdi * st->qp_iw[i];
        ds[i] = (dl[i] - ds[i]) * st->qp_idelta[i];
        dt[i] = (-rl[i] - st->qp_t[i] * dl[i]) * st->qp_ilam[i];
        dn[i] = (-rn[i] - st->qp_nu[i] * ds[i]) * st->qp_is[i];
    }
}

static est_t bp_mpc_max_step(const est_t *v, const est_t *dv, int m, est_t alpha)
{
    int i;
    for (i = 0; i < m; i++)
        if (dv[i] < EZERO && -v[i] / dv[i] < alpha)
            alpha = -v[i] / dv[i];
    return alpha;
}

/* Mehrotra's predictor-corrector on the QP in st->qp_* (control.mpc.solve_qp); qp_y gets the answer */
static int bp_mpc_solve(ballplate_ctrl_state *st, int m, int n, int max_iter)
{
    est_t scale = (est_t)1, res, mu, v, acc, a, alpha, mu_aff, sigma, gyi, q3;
    int i, j, k, p, q, it, inside = 1, ok;
    for (j = 0; j < n; j++)
        st->qp_y[j] = EZERO;
    for (i = 0; i < m; i++)
        inside = inside && st->qp_bnd[i] >= EZERO;
    if (inside)
        return 0;
    for (i = 0; i < m; i++)
        scale = BP_MAX(scale, BP_MAX(BP_ABS(st->qp_bnd[i]), BP_MAX(st->qp_w1[i], st->qp_w2[i])));
    for (i = 0; i < m; i++) {
        st->qp_s[i] = BP_MAX(EZERO, -st->qp_bnd[i]) + (est_t)1;
        st->qp_t[i] = st->qp_bnd[i] + st->qp_s[i];
        st->qp_lam[i] = (est_t)1;
        st->qp_nu[i] = (est_t)1;
    }
    for (it = 0; it < max_iter; it++) {
        for (j = 0; j < n; j++)
            st->qp_rd[j] = st->qp_y[j];
        for (p = 0; p < m / 2; p++) {
            acc = EZERO;
            v = st->qp_lam[2 * p] - st->qp_lam[2 * p + 1];
            for (j = 0; j < n; j++) {
                acc += st->qp_g[p][j] * st->qp_y[j];
                st->qp_rd[j] += st->qp_g[p][j] * v;
            }
            st->qp_gy[p] = acc;
        }
        res = EZERO;
        mu = EZERO;
        for (i = 0; i < m; i++) {
            gyi = (i & 1) == 0 ? st->qp_gy[i >> 1] : -st->qp_gy[i >> 1];
            st->qp_rp[i] = gyi - st->qp_s[i] + st->qp_t[i] - st->qp_bnd[i];
            st->qp_rs[i] = st->qp_w1[i] + st->qp_w2[i] * st->qp_s[i] - st->qp_lam[i] - st->qp_nu[i];
            res = BP_MAX(res, BP_MAX(BP_ABS(st->qp_rp[i]), BP_ABS(st->qp_rs[i])));
            mu += st->qp_lam[i] * st->qp_t[i] + st->qp_nu[i] * st->qp_s[i];
        }
        mu /= (est_t)2 * (est_t)m;
        for (j = 0; j < n; j++)
            res = BP_MAX(res, BP_ABS(st->qp_rd[j]));
        if (!(res == res && mu == mu) || res > (est_t)1e300) {
            for (j = 0; j < n; j++)
                st->qp_y[j] = EZERO;
            return -1;
        }
        if (res < BP_RES_TOL * scale && mu < BP_MU_TOL)
            return it;
        for (i = 0; i < m; i++) {
            st->qp_is[i] = (est_t)1 / st->qp_s[i];
            st->qp_ilam[i] = (est_t)1 / st->qp_lam[i];
            st->qp_idelta[i] = (est_t)1 / (st->qp_w2[i] + st->qp_nu[i] * st->qp_is[i]);
            st->qp_iw[i] = (est_t)1 / (st->qp_idelta[i] + st->qp_t[i] * st->qp_ilam[i]);
        }
        for (p = 0; p < m / 2; p++)
            st->qp_gy[p] = st->qp_iw[2 * p] + st->qp_iw[2 * p + 1];
        for (j = 0; j < n; j++)
            for (k = 0; k <= j; k++)
                st->qp_chol[j][k] = j == k ? (est_t)1 : EZERO;
        for (p = 0; p < m / 2; p++)
            for (j = 0; j < n; j++) {
                a = st->qp_g[p][j] * st->qp_gy[p];
                for (k = 0; k <= j; k++)
                    st->qp_chol[j][k] += a * st->qp_g[p][k];
            }
        for (j = 0; j < n; j++)          /* L D L^T in place (no square root: no libm) */
            for (k = 0; k <= j; k++) {
                acc = st->qp_chol[j][k];
                for (q = 0; q < k; q++)
                    acc -= st->qp_chol[j][q] * st->qp_chol[k][q] * st->qp_chol[q][q];
                if (j == k)
                    st->qp_chol[j][j] = acc > (est_t)1e-300 ? acc : (est_t)1e-300;
                else
                    st->qp_chol[j][k] = acc / st->qp_chol[k][k];
            }
        for (i = 0; i < m; i++) {        /* predictor: the affine direction */
            st->qp_rl[i] = st->qp_lam[i] * st->qp_t[i];
            st->qp_rn[i] = st->qp_nu[i] * st->qp_s[i];
        }
        bp_mpc_direction(st, m, n, st->qp_rl, st->qp_rn, st->qp_ady, st->qp_al, st->qp_as, st->qp_at, st->qp_an);
        alpha = bp_mpc_max_step(st->qp_s, st->qp_as, m, bp_mpc_max_step(st->qp_t, st->qp_at, m,
                bp_mpc_max_step(st->qp_lam, st->qp_al, m, bp_mpc_max_step(st->qp_nu, st->qp_an, m, (est_t)1))));
        mu_aff = EZERO;
        for (i = 0; i < m; i++)
            mu_aff += (st->qp_lam[i] + alpha * st->qp_al[i]) * (st->qp_t[i] + alpha * st->qp_at[i])
                      + (st->qp_nu[i] + alpha * st->qp_an[i]) * (st->qp_s[i] + alpha * st->qp_as[i]);
        mu_aff /= (est_t)2 * (est_t)m;
        q3 = mu > EZERO ? mu_aff / mu : EZERO;
        sigma = q3 * q3 * q3;
        for (i = 0; i < m; i++) {        /* corrector: centring and the second-order term */
            st->qp_rl[i] = st->qp_lam[i] * st->qp_t[i] + st->qp_al[i] * st->qp_at[i] - sigma * mu;
            st->qp_rn[i] = st->qp_nu[i] * st->qp_s[i] + st->qp_an[i] * st->qp_as[i] - sigma * mu;
        }
        bp_mpc_direction(st, m, n, st->qp_rl, st->qp_rn, st->qp_dy, st->qp_dl, st->qp_ds, st->qp_dt, st->qp_dn);
        alpha = bp_mpc_max_step(st->qp_s, st->qp_ds, m, bp_mpc_max_step(st->qp_t, st->qp_dt, m,
                bp_mpc_max_step(st->qp_lam, st->qp_dl, m, bp_mpc_max_step(st->qp_nu, st->qp_dn, m,
                (est_t)1 / (est_t)0.99))));
        alpha *= (est_t)0.99;
        ok = alpha == alpha;
        for (j = 0; j < n; j++)
            ok = ok && st->qp_dy[j] == st->qp_dy[j];
        if (!ok || alpha < (est_t)1e-12)
            return it;
        for (j = 0; j < n; j++)
            st->qp_y[j] += alpha * st->qp_dy[j];
        for (i = 0; i < m; i++) {
            st->qp_s[i] += alpha * st->qp_ds[i];
            st->qp_t[i] += alpha * st->qp_dt[i];
            st->qp_lam[i] += alpha * st->qp_dl[i];
            st->qp_nu[i] += alpha * st->qp_dn[i];
        }
    }
    return max_iter;
}

/* one axis: correct, solve (now), the voltage, predict (control.mpc.correct, solve, apply) */
static real_t bp_mpc_axis(ballplate_ctrl_state *st, const bp_config *P, int a, real_t pos_in, real_t th_in,
                          real_t r_in, int now)
{
    const est_t pos = (est_t)pos_in, th = (est_t)th_in, r = (est_t)r_in, vmax = (est_t)P->max_voltage;
    const est_t kz = P->mpc_kxi[a][BP_NE];
    est_t xi[BP_NXI], e0 = pos, e1 = th, kr, u, err, z, z_next, acc, carry = EZERO;
    int i, j, m;
    for (i = 0; i < BP_NE; i++) {
        e0 -= P->mpc_cm[a][0][i] * st->est[a][i];
        e1 -= P->mpc_cm[a][1][i] * st->est[a][i];
    }
    for (i = 0; i < BP_NE; i++)
        xi[i] = st->est[a][i] + P->mpc_m[a][i][0] * e0 + P->mpc_m[a][i][1] * e1;
    xi[BP_NE] = st->zint[a];
    z = xi[BP_NE];
    if (now) {
        m = bp_mpc_build(st, P, a, xi, r, EZERO);
        st->iters[a] = (est_t)bp_mpc_solve(st, m, (int)P->mpc_nc, (int)P->mpc_iters);
        st->hold[a] = st->qp_y[0] * vmax;
    }
    kr = P->mpc_uss[a];
    for (i = 0; i < BP_NX; i++)
        kr += (est_t)P->outer_setpoint_weight * P->mpc_kxi[a][i] * P->mpc_xss[a][i];
    u = kr * r + EZERO + st->hold[a];
    for (i = 0; i < BP_NXI; i++)
        u -= P->mpc_kxi[a][i] * xi[i];
    err = pos - r;
    /* the integral pauses while a limit binds (a move is held) */
    z_next = st->hold[a] == EZERO ? bp_add(z, &carry, BP_TS_EST * err) : z;   /* a plain sum: double */
    if (P->saturate > HALF) {
        /* clamping anti-windup: hold the integral while V is limited and it would push further */
        if (u > vmax) {
            u = vmax;
            if (-kz * err > EZERO)
                z_next = z;
        } else if (u < -vmax) {
            u = -vmax;
            if (-kz * err < EZERO)
                z_next = z;
        }
    }
    st->zint[a] = z_next;
    for (i = 0; i < BP_NE; i++) {
        acc = P->mpc_bd[a][i] * u;
        for (j = 0; j < BP_NE; j++)
            acc += P->mpc_ad[a][i][j] * xi[j];
        st->est[a][i] = acc;
    }
    return (real_t)u;
}

static void bp_law_step(ballplate_ctrl_state *st, const bp_config *P, const ballplate_meas *m,
                        const ballplate_refs *r, ballplate_out *o)
{
    const int now = st->count < (est_t)0.5;
    o->volt_x = bp_mpc_axis(st, P, 0, m->x, m->theta_x, r->x_ref, now);
    o->volt_y = bp_mpc_axis(st, P, 1, m->y, m->theta_y, r->y_ref, now);
    st->count += (est_t)1;
    if (st->count >= (est_t)P->mpc_every)
        st->count = EZERO;
    o->theta_ref_x = ZERO;   /* no motor-angle reference */
    o->theta_ref_y = ZERO;
}

/* the estimate starts at the measured ball and motor angle, at rest (control.mpc.mpc_reset) */
static void bp_law_init(ballplate_ctrl_state *st, real_t x, real_t y, real_t theta_x, real_t theta_y)
{
    int i, j;
    for (i = 0; i < 2; i++) {
        for (j = 0; j < BP_NE; j++)
            st->est[i][j] = EZERO;
        st->zint[i] = EZERO;
        st->hold[i] = EZERO;
        st->iters[i] = EZERO;
    }
    st->est[0][0] = x;
    st->est[0][2] = theta_x;
    st->est[1][0] = y;
    st->est[1][2] = theta_y;
    st->count = EZERO;
}
"""


#: the law ``mpc`` (registered in ``control.law``)
LAW = Law("mpc", "constrained MPC: the LQR plus the least perturbation keeping the motor angle, tilt rate, "
          "ball and voltage inside their limits (an interior-point QP per sample)",
          FIELDS, STATE, mpc_reset, mpc_step,
          c=CCode(_C_STATE, _C_CODE, est_fields=tuple(n for n, *_ in FIELDS), defines=_c_defines,
                  precisions=("double", "mixed")))
