"""The controller record and the one compiled step every loop calls, whichever law it holds.

``CONTROLLER_DTYPE`` = the PID's fields (``control.pid.CONTROLLER_FIELDS``), ``law`` and the LQR's
matrices (``control.lqr.LQR_FIELDS``). ``law`` 0 is the cascade PID (Fig. 19), 1 the LQR with a
Kalman filter. The memory (:func:`new_state`) is 7 × 11: in rows 0-3 the PID uses columns 0-2 and
10, the LQR 3-9; rows 4-6 hold the position sensor's frames in flight (``control.hardware``).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .. import jit  # noqa: F401  (the kernel cache: see ballplate.jit)
from . import hardware, lqr, pid

CASCADE, LQR = 0, 1
LAWS = {"cascade": CASCADE, "lqr": LQR}
CONTROLLER_DTYPE = np.dtype([(n, np.float64) for n, _, _ in pid.CONTROLLER_FIELDS] + [("law", np.float64)]
                            + [(n, np.float64, shape) for n, shape, _, _ in lqr.LQR_FIELDS]
                            + [(n, np.float64) for n, _, _ in hardware.HARDWARE_FIELDS])
STATE_SHAPE = (4 + hardware.MEMORY_ROWS, pid.LAST_OUTPUT + 1)
assert lqr.ZINT < pid.LAST_OUTPUT   # the two laws' memories do not overlap
assert hardware.META == 4 and hardware.MAX_LATENCY + 1 <= STATE_SHAPE[1]   # the sensor's rows follow


#: a feedforward row that adds nothing (a reference without a path, or feedforward off)
NO_FEEDFORWARD = np.zeros(pid.FF_WIDTH)


def new_state() -> np.ndarray:
    """The controller's memory (see the module docstring)."""
    return np.zeros(STATE_SHAPE)


@nb.njit(cache=True)
def controller_reset(cs, x, y, thx, thy):
    """Both laws' memory for a start at this measurement (only the record's law reads its part)."""
    pid.pid_reset(cs, x, y, thx, thy)
    lqr.lqr_reset(cs, x, y, thx, thy)
    hardware.sensor_reset(cs, x, y)


@nb.njit(cache=True, inline="always")
def controller_step(cs, c, x, y, thx, thy, xr, yr, ff):
    """One sample: (V_x, V_y, θref_x, θref_y) from the measurement and the references (SI); ``ff`` a
    feedforward row (``control.pid.FF_WIDTH``; :data:`NO_FEEDFORWARD`: none)."""
    if c.law == LQR:
        return lqr.lqr_step(cs, c, x, y, thx, thy, xr, yr, ff)
    return pid.cascade_step(cs, c, x, y, thx, thy, xr, yr, ff)
