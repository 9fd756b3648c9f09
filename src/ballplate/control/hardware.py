"""The sensors and the driver between the controller and the plant, as models (off by default).

- ball position, from one of two sensors:
  - resistive touch panel: white noise of standard deviation ``sensor.touch_noise`` on each axis,
    quantisation to ``sensor.touch_resolution``, a reading every 1/``sensor.touch_rate`` s;
  - camera (``camera.frame_rate`` > 0, in place of the panel): a frame every 1/frame_rate s, the
    position rounded to ``camera.pixel``, delivered ``camera.latency_frames`` frames late;
  both are one model, a position sensor with noise, quantisation, its own rate and a latency in
  frames, and the controller reads the newest frame it has received (held between frames);
- motor-angle encoder: the angle rounded to 2π / ``sensor.encoder_counts``;
- PWM driver: a command below ``driver.dead_band`` gives 0 V, the rest is rounded to the duty
  resolution supply / (2^``driver.pwm_bits`` - 1).

They act in ``sim.loop.sample``, the one sample every loop takes (fused, batch, multibody, generic),
from fields of the controller record (:data:`HARDWARE_FIELDS`, filled by :func:`fill`). The noise is
a counter-based hash (splitmix64) of (seed, frame, axis): the same seed gives the same noise on
every path, in any order of runs and threads, and each run of a sweep its own seed.

Frames in time: the plant is known at the controller's samples, so frame f (taken at f/rate s) is the
measurement of the first sample at or after that instant; a sensor whose rate divides the
controller's (100 Hz panel, 1 kHz loop) is exact, another is off by less than one sample period.
Before its first frame has arrived the controller reads the start position (the ball at rest there).
The frames in flight live in the sensor's own memory (:data:`STATE`), a part of the controller's
memory (``control.law.STATE_DTYPE``'s ``sensor``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .. import jit  # noqa: F401  (the kernel cache: see ballplate.jit)
from ..params import CAMERA_MAX_LATENCY

#: (name, unit, meaning) of the controller record's hardware fields
HARDWARE_FIELDS = (
    ("hw_pos_noise", "m", "position sensor noise σ"),
    ("hw_pos_step", "m", "position sensor quantisation step"),
    ("hw_pos_rate", "Hz", "position sensor rate (0: a reading every controller sample)"),
    ("hw_pos_latency", "frames", "frames between taking a reading and the controller receiving it"),
    ("hw_encoder_step", "rad", "encoder step 2π/counts (0: ideal)"),
    ("hw_pwm_step", "V", "PWM voltage step (0: ideal)"),
    ("hw_dead_band", "V", "driver dead band"),
    ("hw_seed", "-", "noise seed"),
)

MAX_LATENCY = CAMERA_MAX_LATENCY  # one limit: the Params validation refuses more
#: the position sensor's memory: the newest frame taken (-1: none yet), the start position (x, y) shown
#: until the first frame arrives, and x and y of the last MAX_LATENCY + 1 frames by frame number
#: modulo (latency + 1)
STATE = np.dtype([("newest", np.float64), ("start", np.float64, (2,)),
                  ("ring", np.float64, (2, MAX_LATENCY + 1))])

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
def _capture(c, f, x, y):
    """Frame ``f`` of the position sensor for the ball at (x, y): noise, then quantisation."""
    if c.hw_pos_noise > 0.0:
        seed = int(c.hw_seed)
        x += c.hw_pos_noise * gauss(seed, f, 0)
        y += c.hw_pos_noise * gauss(seed, f, 1)
    return _quantise(x, c.hw_pos_step), _quantise(y, c.hw_pos_step)


@nb.njit(cache=True)
def _framed(k, c, ss, x, y):
    """The position the controller holds at sample k from a sensor with its own rate and latency
    (``ss``: the sensor's memory, :data:`STATE`)."""
    n = int(c.hw_pos_latency) + 1                      # frames in flight, the newest included
    newest = k if c.hw_pos_rate <= 0.0 else int(math.floor(k * c.sample_time * c.hw_pos_rate + 1e-9))
    last = int(ss.newest)
    if newest > last:                                  # frames taken since the last sample: this one's view
        for f in range(max(last + 1, newest - n + 1), newest + 1):
            xs, ys = _capture(c, f, x, y)
            ss.ring[0, f % n] = xs
            ss.ring[1, f % n] = ys
        ss.newest = newest
    shown = newest - (n - 1)
    if shown < 0:
        return ss.start[0], ss.start[1]
    return ss.ring[0, shown % n], ss.ring[1, shown % n]


@nb.njit(cache=True, inline="always")
def sense(k, c, cs, x, y, thx, thy):
    """What the controller reads at sample k: ball position (x, y) and encoders (θx, θy). ``cs``: the
    controller memory (``control.law.STATE_DTYPE``), whose ``sensor`` holds the position sensor's frames."""
    if c.hw_pos_rate > 0.0 or c.hw_pos_latency > 0.0:
        x, y = _framed(k, c, cs.sensor, x, y)
    else:
        x, y = _capture(c, k, x, y)
    thx = _quantise(thx, c.hw_encoder_step)
    thy = _quantise(thy, c.hw_encoder_step)
    return x, y, thx, thy


@nb.njit(cache=True)
def sensor_reset(ss, x, y):
    """No frame taken yet (the first is taken at t = 0); until one arrives the start position shows
    (``ss``: the sensor's memory, :data:`STATE`)."""
    for i in range(ss.ring.shape[1]):
        ss.ring[0, i] = 0.0
        ss.ring[1, i] = 0.0
    ss.newest = -1.0
    ss.start[0] = x
    ss.start[1] = y


@nb.njit(cache=True, inline="always")
def _drive1(v, c):
    if abs(v) < c.hw_dead_band:
        return 0.0
    return _quantise(v, c.hw_pwm_step)


@nb.njit(cache=True, inline="always")
def drive(c, vx, vy):
    """The voltages the driver puts on the motors for the controller's commands."""
    return _drive1(vx, c), _drive1(vy, c)


def _position_sensor(p) -> tuple[float, float, float, float]:
    """(noise, step, rate, latency) of the position sensor Params ``p`` describes."""
    if p.camera.frame_rate > 0.0:
        return 0.0, p.camera.pixel, p.camera.frame_rate, p.camera.latency_frames
    return p.sensor.touch_noise, p.sensor.touch_resolution, p.sensor.touch_rate, 0.0


def fill(rec: np.ndarray, ps) -> None:
    """The hardware fields of controller records ``rec`` from one Params, or one per record."""
    ps = list(ps) if isinstance(ps, (list, tuple)) else [ps]
    vals = np.array([_position_sensor(p) + (
                      2.0 * math.pi / p.sensor.encoder_counts if p.sensor.encoder_counts > 0 else 0.0,
                      p.motor.supply_voltage / (2.0**p.driver.pwm_bits - 1.0) if p.driver.pwm_bits >= 1 else 0.0,
                      p.driver.dead_band, p.sensor.seed) for p in ps])
    vals = np.broadcast_to(vals, (len(rec), len(HARDWARE_FIELDS)))
    for j, (name, _, _) in enumerate(HARDWARE_FIELDS):
        rec[name] = vals[:, j]
