"""The constrained MPC's C (``control.mpc``, line by line): the QP built and solved in the state's
workspace, the Kalman filter and the voltage; ``export.ccode`` assembles the module from it. No heap
(the workspace is part of ``ballplate_ctrl_state``, sized by the design's ``#define``s), no libm (the
factorisation is L D Lᵀ, not Cholesky), double or mixed builds (the solver runs in ``est_t``)."""

from __future__ import annotations

# --- the same law in C (``export.ccode`` assembles the module) ----------------------------------------
C_STATE = """\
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

C_CODE = r"""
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
