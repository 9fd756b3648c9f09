"""A compiled law from outside ballplate, for the tests: a PD on the ball with a fixed inner loop.

Registered only by naming this module in ``$BALLPLATE_LAWS`` (the tests put this folder on
PYTHONPATH): nothing in ballplate knows it. Outer: θ_ref = -(K_P (x_ref - x) - K_D ẋ), ẋ by a backward
difference of the measurement; inner: V = K_i (θ_ref - θ) - K_id θ̇, within the supply. No C emitter, so
``export c`` must refuse it.
"""

import numba as nb
import numpy as np

from ballplate.control.lawspec import Law

FIELDS = (
    ("pdfix_kp", (), "rad/m", "the PD's K_P on the ball error"),
    ("pdfix_kd", (), "rad*s/m", "its K_D on the ball's velocity"),
    ("pdfix_inner", (), "V/rad", "the inner loop's proportional gain"),
    ("pdfix_inner_kd", (), "V*s/rad", "the inner loop's damping on the motor's speed"),
)
STATE = np.dtype([("previous", np.float64, (2,)), ("previous_angle", np.float64, (2,))])


@nb.njit(cache=True)
def reset(st, x, y, thx, thy):
    st.previous[0] = x
    st.previous[1] = y
    st.previous_angle[0] = thx
    st.previous_angle[1] = thy


@nb.njit(cache=True)
def step(st, c, x, y, thx, thy, xr, yr, ff):
    ts, vmax, thmax = c.sample_time, c.max_voltage, c.max_motor_angle
    vx_ball = (x - st.previous[0]) / ts
    vy_ball = (y - st.previous[1]) / ts
    st.previous[0] = x
    st.previous[1] = y
    rx = min(max(-(c.pdfix_kp * (xr - x) - c.pdfix_kd * vx_ball), -thmax), thmax)
    ry = min(max(-(c.pdfix_kp * (yr - y) - c.pdfix_kd * vy_ball), -thmax), thmax)
    wx = (thx - st.previous_angle[0]) / ts
    wy = (thy - st.previous_angle[1]) / ts
    st.previous_angle[0] = thx
    st.previous_angle[1] = thy
    vx = min(max(c.pdfix_inner * (rx - thx) - c.pdfix_inner_kd * wx, -vmax), vmax)
    vy = min(max(c.pdfix_inner * (ry - thy) - c.pdfix_inner_kd * wy, -vmax), vmax)
    return vx, vy, rx, ry


def design(p, options):
    from ballplate.sim.controllers import ControllerDesign
    return ControllerDesign("pdfix", "pdfix", fields={"pdfix_kp": 16.5, "pdfix_kd": 7.8, "pdfix_inner": 60.0, "pdfix_inner_kd": 0.2},
                            notes={"about": "a test fixture: a PD on the ball, a PD on the motor"})


LAW = Law("pdfix", "a PD on the ball giving the motor angle, a PD on the motor giving the voltage (a test fixture)",
          FIELDS, STATE,
          reset, step, motor_angle_reference=True,
          controllers={"pdfix": ("a PD on the ball, a PD on the motor (test fixture)", design)})
