"""The three-arm plate's closed loop, compiled: ``runner.simulate``'s run (:func:`run_three_arm`) and the
batch's runs (:func:`run_batch_three_arm`, ``runner.batch_simulate``) on ``plants.three_arm``.

A run is what ``runner.simulate`` runs through its Python loop with ``compiled=False`` (``runner.closed_loop`` with
``runner.ThreeArmRig``), sample by sample in the same order: the sensors and the law on the
measurement (``loop.sample``: the plate's tilt the law asks for, latched per RC frame), the mixer
(``control.arm_mixer.mix``: that tilt's inverse kinematics, rounded and held within the travel, per
frame), then the plant's step with the three servos' commands. Its summary is the batch's
(``loop.SUMMARY``, folded by the same accumulators), with the three-arm plate's own quantities where the
universal joint's have none: ``max_voltage`` the largest |drive| of the three servos, ``max_motor_angle``
the largest |arm angle| (the arms are the actuators: ``sim.verdict``'s ``max_motor_angle_deg`` for one
run), the plate left when the ball's centre passes the disc's rim (``ThreeArmPlant.ball_on_plate``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..control import law
from ..control.arm_mixer import mix, new_hold
from ..jit import FAST
from ..plants import three_arm as ta
from .loop import A_FELL, NACC, _acc_finish, _acc_init, _acc_sample, _window, record_row, sample


@nb.njit(cache=True, fastmath=FAST)
def on_plate(s, p):
    """``ThreeArmPlant.ball_on_plate``: the state a number and the ball's centre within the disc."""
    for i in range(s.shape[0]):
        if not math.isfinite(s[i]):
            return False
    return math.hypot(s[0], s[2]) <= p.half_side


@nb.njit(cache=True, fastmath=FAST)
def run_three_arm(s, p, c, mx, ref_t, ref_x, ref_y, ref_ff, pushes, n_steps, n_sub, record_every, rec, arms):
    """One run for ``n_steps`` samples from state ``s`` (overwritten with the last), recording every
    ``record_every``-th sample into ``rec`` (``loop.COLUMNS``: the tilts α, β are both the measurement's
    θ and the plate's angles, ``volt_x``, ``volt_y`` servos 1 and 2) and ``arms`` (``runner.ARM_COLUMNS``:
    t, each arm's angle, command and drive), as ``runner.closed_loop`` with ``runner.ThreeArmRig`` records
    them. Returns (rows written, the sample at which the ball left the plate or -1)."""
    ts = c.sample_time
    memory = np.zeros(1, law.STATE_DTYPE)
    cs = memory[0]
    hold = new_hold()
    xm, ym = ta.measure(s, p)
    law.controller_reset(cs, xm, ym, s[4], s[6])
    row = 0
    fell = -1
    for k in range(n_steps + 1):
        xm, ym = ta.measure(s, p)
        t, xr, yr, fx, fy, tx, ty = sample(k, cs, c, xm, ym, s[4], s[6], ref_t, ref_x, ref_y, ref_ff, pushes)
        c1, c2, c3 = mix(k, ts, mx, tx, ty, p, hold)
        if k % record_every == 0 and row < rec.shape[0]:
            v1, v2, v3 = ta.drive_volts(s, c1, c2, c3, p)
            fn = 0.0 if s[ta.S_AIR] != 0.0 else ta.rolling_normal_force(s, v1, v2, v3, fx, fy, p)
            record_row(rec, row, t, xm, ym, xr, yr, s[4], s[6], s[4], s[6], v1, v2, fx, fy, fn, s[ta.S_GAP])
            th1, th2, th3 = ta.arm_angles(s[4], s[6], p)
            arms[row, 0], arms[row, 1], arms[row, 2], arms[row, 3] = t, th1, th2, th3
            arms[row, 4], arms[row, 5], arms[row, 6] = c1, c2, c3
            arms[row, 7], arms[row, 8], arms[row, 9] = v1, v2, v3
            row += 1
        if not on_plate(s, p):
            fell = k
            break
        if k < n_steps:
            ta.plant_step(s, c1, c2, c3, fx, fy, ts, n_sub, p)
    memory[0].sensor.newest += 0.0    # the memory's last use: alive through the loop
    return row, fell


@nb.njit(cache=True, parallel=True, fastmath=FAST)
def run_batch_three_arm(s0, p_batch, c_batch, m_batch, ref_t, ref_x, ref_y, ref_ff, pushes, n_steps, n_sub, band,
                        t_window, t_track, summary):
    """Many closed loops on the three-arm plate in parallel, one per row of ``p_batch`` (three-arm records,
    ``models.three_arm_record``), ``c_batch`` (controller records) and ``m_batch`` (the mixers' settings,
    ``control.arm_mixer.mixer_settings``), keeping ``loop.run_batch``'s summary per run."""
    for j in nb.prange(p_batch.shape[0]):
        _one(s0, p_batch[j], c_batch[j], m_batch[j], ref_t, ref_x, ref_y, ref_ff, pushes, n_steps, n_sub, band,
             t_window, t_track, summary[j])


# a function of its own, called from the prange loop, for the reason loop._batch_one gives
@nb.njit(cache=True, fastmath=FAST)
def _one(s0, p, c, mx, ref_t, ref_x, ref_y, ref_ff, pushes, n_steps, n_sub, band, t_window, t_track, out):
    ts = c.sample_time
    s = s0.copy()
    memory = np.zeros(1, law.STATE_DTYPE)   # the controller's, alive to the end (see loop.run_compiled)
    cs = memory[0]
    hold = new_hold()
    acc = np.empty(NACC)
    _acc_init(acc)
    xm, ym = ta.measure(s, p)
    law.controller_reset(cs, xm, ym, s[4], s[6])
    xr_f, yr_f, bx, by, w_start, w_end = _window(ts, n_steps, band, t_window, ref_t, ref_x, ref_y)
    for k in range(n_steps + 1):
        xm, ym = ta.measure(s, p)
        t, xr, yr, fx, fy, tx, ty = sample(k, cs, c, xm, ym, s[4], s[6], ref_t, ref_x, ref_y, ref_ff, pushes)
        c1, c2, c3 = mix(k, ts, mx, tx, ty, p, hold)
        v1, v2, v3 = ta.drive_volts(s, c1, c2, c3, p)
        th1, th2, th3 = ta.arm_angles(s[4], s[6], p)
        # the accumulators fold |V| and |θ| over two values: the three servos' in two
        _acc_sample(acc, t, ts, xm, ym, xr, yr, v1, max(abs(v2), abs(v3)), max(abs(th1), abs(th2)), th3,
                    s[ta.S_GAP], t_window, xr_f, yr_f, bx, by, w_start, w_end, t_track)
        if not on_plate(s, p):
            acc[A_FELL] = t
            break
        if k < n_steps:
            ta.plant_step(s, c1, c2, c3, fx, fy, ts, n_sub, p)
    _acc_finish(acc, out, ts, n_steps, t_window, w_start)
    memory[0].sensor.newest += 0.0    # the memory's last use: alive through the loop
