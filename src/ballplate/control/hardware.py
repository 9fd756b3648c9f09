"""The sensors and the driver between the controller and the plant, as models (off by default).

- resistive touch panel: white noise of standard deviation ``sensor.touch_noise`` on each axis, then
  quantisation to ``sensor.touch_resolution``;
- motor-angle encoder: the angle rounded to 2π / ``sensor.encoder_counts``;
- PWM driver: a command below ``driver.dead_band`` gives 0 V, the rest is rounded to the duty
  resolution supply / (2^``driver.pwm_bits`` - 1).

They act in ``sim.loop.sample``, the one sample every loop takes (fused, batch, multibody, generic),
from fields of the controller record (:data:`HARDWARE_FIELDS`, filled by :func:`fill`). The noise is
a counter-based hash (splitmix64) of (seed, sample, axis): the same seed gives the same noise on
every path, in any order of runs and threads, and each run of a sweep its own seed.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

#: (name, unit, meaning) of the controller record's hardware fields
HARDWARE_FIELDS = (
    ("hw_touch_noise", "m", "touch panel noise σ"),
    ("hw_touch_resolution", "m", "touch panel quantisation step"),
    ("hw_encoder_step", "rad", "encoder step 2π/counts (0: ideal)"),
    ("hw_pwm_step", "V", "PWM voltage step (0: ideal)"),
    ("hw_dead_band", "V", "driver dead band"),
    ("hw_seed", "-", "noise seed"),
)

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)


@nb.njit(cache=True, inline="always")
def _mix(z):
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@nb.njit(cache=True, inline="always")
def _unit(seed, k, stream):
    """A uniform number in (0, 1] from (seed, sample, stream)."""
    z = _mix(_mix(np.uint64(seed) * _GOLD + np.uint64(stream)) ^ np.uint64(k))
    return (float(z >> np.uint64(11)) + 1.0) * 2.0**-53


@nb.njit(cache=True, inline="always")
def gauss(seed, k, stream):
    """A standard normal number from (seed, sample, stream): Box-Muller on two hashed uniforms."""
    u1 = _unit(seed, k, 2 * stream)
    u2 = _unit(seed, k, 2 * stream + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@nb.njit(cache=True, inline="always")
def _quantise(v, step):
    return v if step <= 0.0 else step * math.floor(v / step + 0.5)


@nb.njit(cache=True, inline="always")
def sense(k, c, x, y, thx, thy):
    """What the controller reads at sample k: touch panel (x, y) and encoders (θx, θy)."""
    if c.hw_touch_noise > 0.0:
        seed = int(c.hw_seed)
        x += c.hw_touch_noise * gauss(seed, k, 0)
        y += c.hw_touch_noise * gauss(seed, k, 1)
    x = _quantise(x, c.hw_touch_resolution)
    y = _quantise(y, c.hw_touch_resolution)
    thx = _quantise(thx, c.hw_encoder_step)
    thy = _quantise(thy, c.hw_encoder_step)
    return x, y, thx, thy


@nb.njit(cache=True, inline="always")
def _drive1(v, c):
    if abs(v) < c.hw_dead_band:
        return 0.0
    return _quantise(v, c.hw_pwm_step)


@nb.njit(cache=True, inline="always")
def drive(c, vx, vy):
    """The voltages the driver puts on the motors for the controller's commands."""
    return _drive1(vx, c), _drive1(vy, c)


def fill(rec: np.ndarray, ps) -> None:
    """The hardware fields of controller records ``rec`` from one Params, or one per record."""
    ps = list(ps) if isinstance(ps, (list, tuple)) else [ps]
    vals = np.array([(p.sensor.touch_noise, p.sensor.touch_resolution,
                      2.0 * math.pi / p.sensor.encoder_counts if p.sensor.encoder_counts > 0 else 0.0,
                      p.motor.supply_voltage / (2.0**p.driver.pwm_bits - 1.0) if p.driver.pwm_bits >= 1 else 0.0,
                      p.driver.dead_band, p.sensor.seed) for p in ps])
    vals = np.broadcast_to(vals, (len(rec), len(HARDWARE_FIELDS)))
    for j, (name, _, _) in enumerate(HARDWARE_FIELDS):
        rec[name] = vals[:, j]
