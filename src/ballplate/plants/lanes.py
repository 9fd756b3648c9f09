"""The compiled nonlinear plant, :data:`LANES` runs at a time, written so the compiler vectorises it.

The batch (``sim.loop.run_batch``) integrates many independent runs. One run's RK4 step is a long
chain of dependent arithmetic that keeps a core's SIMD units idle; :data:`LANES` runs stepped in
lockstep fill them, one run per lane. This module holds the lockstep forms of ``plants.compiled``'s
step and measurement. They call the *same* functions (``compiled.rk4_substep``, ``compiled.measure``'s
formula): only the data layout differs, plus the sines and cosines of ``plants.trig`` (libm's are
calls, which stop the vectoriser). A run's trajectory equals the one-run kernel's to rounding
(``tests/test_sim.py`` checks 1e-9 m over 20 s runs).

Layout: one flat float64 array per block, row r of lane l at ``r * LANES + l`` (rows: :data:`ROWS`);
a constant stride lets the compiler prove the rows apart, so the loops need no run-time alias checks.
The parameters of each lane sit the same way in their own array (:func:`pack_params`), field i of
``models.constants.PLANT_DTYPE`` in row i.
"""

from __future__ import annotations

from collections import namedtuple
from typing import Any

import numba as nb
import numpy as np

from .. import jit  # noqa: F401  (the kernel cache: see ballplate.jit)
from ..models.constants import PLANT_DTYPE
from . import compiled as pc

LANES = 32  # four AVX-512 registers of float64 per vector step; a block of 32 runs in lockstep
#: rows of a block: the state (``compiled`` order), the held inputs, what the sensor measures
ROWS = ("x", "vx", "y", "vy", "theta_x", "omega_x", "i_x", "theta_y", "omega_y", "i_y",
        "gap", "gap_rate", "spin_x", "spin_y", "spin_z", "airborne",
        "volt_x", "volt_y", "push_x", "push_y", "meas_x", "meas_y", "normal")
R_VOLT, R_PUSH, R_MEAS, R_NORMAL = 16, 18, 20, 22
NROWS = len(ROWS)
PLANT_NAMES: tuple[str, ...] = tuple(PLANT_DTYPE.names or ())
NPARAMS = len(PLANT_NAMES)
# No reassociation here: the reduction in trig.sincos relies on the order of its subtractions.
LANE_FAST = {"contract", "nsz", "arcp"}

LaneParams = namedtuple("LaneParams", PLANT_NAMES)  # type: ignore[misc]  # the fields are the record's
# lane l's parameters as a record the plant's functions read by name (p.ball_mass, ...); generated
# from the field list so the two cannot disagree
_src = ("def _lane_params(P, l):\n    return LaneParams("
        + ", ".join(f"P[{i} * LANES + l]" for i in range(NPARAMS)) + ")\n")
_ns: dict[str, Any] = {"LaneParams": LaneParams, "LANES": LANES}
exec(compile(_src, f"<{__name__}._lane_params>", "exec"), _ns)
lane_params = nb.njit(inline="always")(_ns["_lane_params"])


_vals = "def _rec_values(p):\n    return (" + ", ".join(f"p.{name}" for name in PLANT_NAMES) + ",)\n"
_ns2: dict = {}
exec(compile(_vals, f"<{__name__}._rec_values>", "exec"), _ns2)
rec_values = nb.njit(inline="always")(_ns2["_rec_values"])


@nb.njit(cache=True)
def pack_params(P, lane, rec):
    """Write plant record ``rec`` (``PLANT_DTYPE``) as lane ``lane`` of the parameter block ``P``."""
    for i, v in enumerate(rec_values(rec)):
        P[i * LANES + lane] = v


@nb.njit(cache=True)
def substep(X, E, P, h, dry):
    """Every lane of block ``X`` one substep of ``h`` s forward, with its held inputs and, with ``dry``,
    the motors' dry friction. ``E``: a scratch block of :data:`NROWS` rows.

    Every lane takes the rolling step in lockstep (:func:`_rolling`, SIMD); the lanes whose ball is in
    flight or may lift off (normal force at the start below :data:`NEAR_LIFT_OFF`) are then stepped one
    by one by the one-run kernel's ``compiled.hybrid_substep``, from the state they started with."""
    _rolling(X, E, P, h, dry)
    _phases(X, E, P, h, dry)


#: N: a lane whose normal force is below this is stepped by the one-run kernel's own code, libm's sines
#: included, so that a lift-off is decided by the same arithmetic in both kernels (where the ball
#: chatters on the plate, a sign decided on a rounding error would part the two runs)
NEAR_LIFT_OFF = 1e-6


@nb.njit(cache=True, fastmath=LANE_FAST, error_model="numpy")
def _phases(X, E, P, h, dry):
    """Take the rolling end states ``E`` where they hold; step the others with their phase changes."""
    L = LANES
    s = np.empty(pc.NS)
    for l in range(X.shape[0] // NROWS):
        if X[pc.S_AIR * L + l] == 0.0 and not E[R_NORMAL * L + l] < NEAR_LIFT_OFF:
            for i in range(pc.NR):
                X[i * L + l] = E[i * L + l]
            X[R_NORMAL * L + l] = E[R_NORMAL * L + l]
            continue
        p = lane_params(P, l)
        for i in range(pc.NS):
            s[i] = X[i * L + l]
        X[R_NORMAL * L + l] = pc.hybrid_substep(s, X[R_VOLT * L + l], X[(R_VOLT + 1) * L + l], X[R_PUSH * L + l],
                                                X[(R_PUSH + 1) * L + l], h, dry, p)
        for i in range(pc.NS):
            X[i * L + l] = s[i]


@nb.njit(cache=True, fastmath=LANE_FAST, error_model="numpy")
def _rolling(X, E, P, h, dry):
    """Every lane's rolling RK4 substep (``compiled.rk4_substep``, the same function) into ``E``, with the
    normal force at its start in row ``normal``; ``X`` is left as it is."""
    L = LANES
    # the bound read from the array, not the constant: with a constant trip count LLVM's cost model
    # declines to vectorise (measured: 790 against 250 ns a lane-substep)
    for l in range(X.shape[0] // NROWS):
        p = lane_params(P, l)
        st = (X[0 * L + l], X[1 * L + l], X[2 * L + l], X[3 * L + l], X[4 * L + l],
              X[5 * L + l], X[6 * L + l], X[7 * L + l], X[8 * L + l], X[9 * L + l])
        end, fn = pc.rk4_substep(st, X[R_VOLT * L + l], X[(R_VOLT + 1) * L + l], X[R_PUSH * L + l],
                              X[(R_PUSH + 1) * L + l], h, dry, p, True)
        E[R_NORMAL * L + l] = fn
        E[0 * L + l] = end[0]
        E[1 * L + l] = end[1]
        E[2 * L + l] = end[2]
        E[3 * L + l] = end[3]
        E[4 * L + l] = end[4]
        E[5 * L + l] = end[5]
        E[6 * L + l] = end[6]
        E[7 * L + l] = end[7]
        E[8 * L + l] = end[8]
        E[9 * L + l] = end[9]


@nb.njit(cache=True, fastmath=LANE_FAST, error_model="numpy")
def measure(X, P):
    """Each lane's sensor reading (``compiled.measure``) into the rows ``meas_x``, ``meas_y``."""
    L = LANES
    for l in range(X.shape[0] // NROWS):
        p = lane_params(P, l)
        x, y = pc.measure_state(X[0 * L + l], X[2 * L + l], X[4 * L + l], X[7 * L + l], X[pc.S_GAP * L + l], p,
                                True)
        X[R_MEAS * L + l] = x
        X[(R_MEAS + 1) * L + l] = y
