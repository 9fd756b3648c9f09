"""The MPC in Python with its QP solved by OSQP: the reference the compiled solver is checked
against, and a controller of the generic loop (``simulate(scenario, controller=OsqpMpc())``, or
``ballplate simulate --controller ballplate.sim.mpc_osqp:OsqpMpc``).

Everything but the solver is the compiled law's own code (``control.mpc``: the Kalman correction,
the QP's rows, the voltage and the prediction), so a difference between the two paths is the solvers'.
The QP's matrix does not depend on the state (only the rows' bounds do), so each axis's OSQP problem
is set up once, its sparsity fixed; each solve updates the bounds and starts warm from the last
solution. OSQP is a first-order method: at its default tolerances its answer is ~1e-3 off; here it
runs to 1e-6 and then *polishes* (solves the KKT system of the active set it found), which gives the
exact solution when that set is right (in the tests, to ~1e-11 V of the interior-point solver's).
"""

from __future__ import annotations

import time

import numpy as np
import osqp
import scipy.sparse as sp

from ..control import ControllerOptions, mpc
from ..params import Params, default_params, load_params
from .controllers import design_controller

#: OSQP's settings here: tight enough that polishing finds the active set, polished to the exact answer;
#: a fixed step ρ = 1 (OSQP's adaptive ρ, from 0.1, ran out of 100,000 iterations on 4 samples of test 3)
SETTINGS = {"eps_abs": 1e-6, "eps_rel": 1e-6, "polishing": True, "polish_refine_iter": 10, "max_iter": 100000,
            "verbose": False, "warm_starting": True, "rho": 1.0, "adaptive_rho": False}


def record(p: Params | None = None, sample_time: float = 1e-3) -> np.ndarray:
    """A one-row controller record of the ``mpc`` design for ``p``."""
    p = p or default_params()
    opts = ControllerOptions(sample_time=sample_time)
    return design_controller("mpc", p, opts).records(opts, p)


def full_rows(g: np.ndarray) -> np.ndarray:
    """The one-sided rows G = [g0; −g0; g1; −g1; ...] of ``build_qp``'s pair rows."""
    out = np.empty((2 * g.shape[0], g.shape[1]))
    out[0::2], out[1::2] = g, -g
    return out


class AxisQP:
    """One axis's QP in OSQP: variables (y, s), min ½yᵀy + w1ᵀs + ½ sᵀ diag(w2) s subject to
    G y − s ≤ bnd and s ≥ 0 (``control.mpc.build_qp``), the slacks scaled (see below)."""

    def __init__(self, c, axis: int):
        self.c, self.axis = c, axis
        self.n, self.m = mpc.qp_size(c)
        self.g = np.empty((self.m // 2, self.n))
        self.bnd, self.w1, self.w2 = np.empty(self.m), np.empty(self.m), np.empty(self.m)
        mpc.build_qp(c, axis, np.zeros(mpc.NXI), 0.0, 0.0, self.g, self.bnd, self.w1, self.w2)
        n, m = self.n, self.m
        # the slacks in units of 1/√w2 (s = s'/√w2: penalty (w1/√w2) s' + ½ s'²): P becomes the identity;
        # with s itself (w2 up to 1e3 beside y's 1) ADMM ran out of 100,000 iterations on some samples
        root = np.sqrt(self.w2)
        p_mat = sp.eye(n + m, format="csc")
        a_mat = sp.bmat([[sp.csc_matrix(full_rows(self.g)), sp.diags(-1.0 / root)], [None, sp.eye(m)]], format="csc")
        self.lower = np.concatenate([np.full(m, -np.inf), np.zeros(m)])
        self.solver = osqp.OSQP()
        self.solver.setup(p_mat, np.concatenate([np.zeros(n), self.w1 / root]), a_mat, self.lower,
                          np.concatenate([self.bnd, np.full(m, np.inf)]), **SETTINGS)
        self.failed = 0
        self.unpolished = 0
        self.statuses: list[str] = []

    def solve_bounds(self, bnd: np.ndarray) -> np.ndarray:
        """y for these rows' bounds (the matrix fixed): zeros if OSQP gives no solution (the LQR)."""
        self.solver.update(u=np.concatenate([bnd, np.full(self.m, np.inf)]))
        res = self.solver.solve(raise_error=False)
        if res.info.status_polish != 1:
            # polishing missed the active set: go on from this solution to a tighter tolerance, where it
            # finds it (seen on states far outside the limits: 3 in 1,000 random ones)
            self.solver.update_settings(eps_abs=1e-8, eps_rel=1e-8)
            res = self.solver.solve(raise_error=False)
            self.solver.update_settings(eps_abs=SETTINGS["eps_abs"], eps_rel=SETTINGS["eps_rel"])
            self.unpolished += res.info.status_polish != 1
        if res.info.status_val not in (1, 2) or res.x is None or not np.all(np.isfinite(res.x)):   # solved (inaccurate)
            self.failed += 1
            self.statuses.append(res.info.status)
            return np.zeros(self.n)
        return np.asarray(res.x[:self.n])

    def solve(self, xi, r: float, fv: float) -> np.ndarray:
        """y at the state ``xi`` (7), reference ``r`` (m), feedforward voltage ``fv`` (V)."""
        mpc.build_qp(self.c, self.axis, np.asarray(xi, dtype=float), r, fv, self.g, self.bnd, self.w1, self.w2)
        return self.solve_bounds(self.bnd)


class OsqpMpc:
    """The ``mpc`` controller, its QP solved by OSQP, as a Python controller: ``reset(m)``,
    ``step(k, m, ref) -> (V_x, V_y)`` (``sim.user``). ``params_file``: a parameter TOML (the CLI's
    ``--controller-params`` gives its keyword arguments); ``solve_s`` collects each sample's solve time."""

    def __init__(self, params: Params | None = None, sample_time: float = 1e-3, params_file: str | None = None):
        p = load_params(params_file) if params_file is not None else params
        self.rec = record(p, sample_time)
        self.c = self.rec[0]
        self._st = np.zeros(1, mpc.STATE)
        self.st = self._st[0]
        self.qp = [AxisQP(self.c, a) for a in (0, 1)]
        self.solve_s: list[float] = []

    def reset(self, m) -> None:
        mpc.mpc_reset(self.st, m.x, m.y, m.theta_x, m.theta_y)

    def _solve(self, a: int, xi, r: float) -> None:
        """Axis ``a``'s QP at ``xi``: the first move held (V), by OSQP."""
        self._st["hold"][0, a] = self.qp[a].solve(xi, r, 0.0)[0] * self.c["max_voltage"]

    def step(self, k, m, ref):
        now = mpc.solves_now(self.st)
        out = []
        t0 = time.perf_counter()
        for a, (pos, th, r) in enumerate(((m.x, m.theta_x, ref.x), (m.y, m.theta_y, ref.y))):
            xi = np.empty(mpc.NXI)
            mpc.correct(self.st, self.c, a, pos, th, xi)
            if now:
                self._solve(a, xi, r)
            out.append(mpc.apply(self.st, self.c, a, xi, pos, r, 0.0))
        if now:
            self.solve_s.append(time.perf_counter() - t0)
        mpc.advance(self.st, self.c)
        return out[0], out[1]
