"""Hardware in the loop: a plant in real time, an external controller over UDP or a serial line
(``ballplate hil``; the serial side is ``export.hil_serial``).

Frame layout, version 1 (every field little-endian; floats IEEE-754 binary32):

=======  ======  =====================================================================
offset   type    field
=======  ======  =====================================================================
0        u8[2]   magic ``B`` ``P`` (0x42 0x50)
2        u8      version, 1
3        u8      type: 1 measurement (bridge -> controller), 2 voltages (controller -> bridge)
4        u32     sequence number: the sample k; a voltage frame echoes the k it answers
8        ...     payload
n-4      u32     CRC-32 (zlib.crc32: reflected 0xEDB88320, init and final xor 0xFFFFFFFF) of bytes 0..n-5
=======  ======  =====================================================================

Measurement payload (frame 40 bytes): u32 t_us (t = k·T_s in µs), f32 x, y (m, the ball as the
sensor reports it), θ_x, θ_y (rad, the motor shafts), x_ref, y_ref (m). Voltage payload (frame 20
bytes): f32 V_x, V_y (V).

Timing, per sample k at wall time t0 + k·T_s: the bridge sends measurement k, waits for voltage
frame k until ``deadline`` · T_s after the send, then holds the voltage over the plant's step to
k+1. A voltage frame for an earlier k is *late* (counted, not applied); no frame k by the deadline
is *missing*, and the bridge then holds the last voltage it applied (``on_silence="hold"``) or
applies 0 V (``"zero"``); a frame with a bad size, magic, version, type or CRC is *corrupt*
(counted, dropped). A controller re-initialises on sequence 0. When the bridge finds itself a whole
period behind its schedule (the machine stalled) it counts an *overrun* and restarts the schedule
from now instead of sending a burst of catch-up frames. The bridge binds loopback
(127.0.0.1) unless told otherwise.
"""

from __future__ import annotations

import ipaddress
import math
import select
import socket
import struct
import time
import zlib
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

MAGIC = b"BP"
VERSION = 1
TYPE_MEAS, TYPE_VOLT = 1, 2
_HEAD = struct.Struct("<2sBBI")
_MEAS = struct.Struct("<I6f")
_VOLT = struct.Struct("<2f")
_CRC = struct.Struct("<I")
MEAS_SIZE = _HEAD.size + _MEAS.size + _CRC.size      # 40
VOLT_SIZE = _HEAD.size + _VOLT.size + _CRC.size      # 20
OK, BAD_SIZE, BAD_MAGIC, BAD_VERSION, BAD_TYPE, BAD_CRC = 0, -1, -2, -3, -4, -5


def _frame(kind: int, seq: int, payload: bytes) -> bytes:
    body = _HEAD.pack(MAGIC, VERSION, kind, seq & 0xFFFFFFFF) + payload
    return body + _CRC.pack(zlib.crc32(body))


def pack_meas(seq: int, t: float, x: float, y: float, thx: float, thy: float, xr: float, yr: float) -> bytes:
    return _frame(TYPE_MEAS, seq, _MEAS.pack(int(round(t * 1e6)) & 0xFFFFFFFF, x, y, thx, thy, xr, yr))


def pack_volt(seq: int, vx: float, vy: float) -> bytes:
    return _frame(TYPE_VOLT, seq, _VOLT.pack(vx, vy))


def check_frame(buf: bytes, kind: int, size: int) -> int:
    if len(buf) != size:
        return BAD_SIZE
    magic, ver, typ, _ = _HEAD.unpack_from(buf)
    if magic != MAGIC:
        return BAD_MAGIC
    if ver != VERSION:
        return BAD_VERSION
    if typ != kind:
        return BAD_TYPE
    if _CRC.unpack_from(buf, size - 4)[0] != zlib.crc32(buf[:size - 4]):
        return BAD_CRC
    return OK


def unpack_meas(buf: bytes):
    """(status, seq, (t_s, x, y, θx, θy, x_ref, y_ref)); status :data:`OK` or a BAD_* code."""
    st = check_frame(buf, TYPE_MEAS, MEAS_SIZE)
    if st != OK:
        return st, None, None
    seq = _HEAD.unpack_from(buf)[3]
    t_us, *vals = _MEAS.unpack_from(buf, _HEAD.size)
    return OK, seq, (t_us * 1e-6, *vals)


def unpack_volt(buf: bytes):
    """(status, seq, (V_x, V_y))."""
    st = check_frame(buf, TYPE_VOLT, VOLT_SIZE)
    if st != OK:
        return st, None, None
    return OK, _HEAD.unpack_from(buf)[3], _VOLT.unpack_from(buf, _HEAD.size)


# --- the bridge -------------------------------------------------------------------------------------
def parse_hostport(text: str, flag: str) -> tuple[str, int]:
    """'HOST:PORT' -> (host, port), an InputError naming ``flag`` otherwise."""
    if not isinstance(text, str) or text.count(":") != 1:
        raise InputError(f"{flag}: expected HOST:PORT, e.g. 127.0.0.1:9000, got {text!r}")
    host, port = text.split(":")
    try:
        port_n = int(port)
    except ValueError:
        raise InputError(f"{flag}: the port must be a whole number, got {port!r}") from None
    if not 0 <= port_n <= 65535:
        raise InputError(f"{flag}: the port must be 0-65535, got {port_n}")
    try:
        ipaddress.IPv4Address(host)
    except ValueError:
        raise InputError(f"{flag}: expected an IPv4 address such as 127.0.0.1, got {host!r}") from None
    return host, port_n


def is_loopback(host: str) -> bool:
    return ipaddress.IPv4Address(host).is_loopback


@dataclass
class HilStats:
    samples: int
    sample_time: float
    missing: int
    late: int
    corrupt: int
    overruns: int             # times the schedule was a whole period behind and restarted from now
    periods: np.ndarray       # s: wall time between successive measurement sends
    send_lag: np.ndarray      # s: each send's wall time after its schedule t0 + k·T_s

    def as_dict(self) -> dict:
        def pct(a, q):
            return float(np.percentile(a, q)) * 1e6 if len(a) else None
        return {"samples": self.samples, "sample_time_s": self.sample_time,
                "rate_hz": 1.0 / self.sample_time,
                "missing_frames": self.missing, "late_frames": self.late, "corrupt_frames": self.corrupt,
                "overruns": self.overruns,
                "missed_frame_rate": self.missing / self.samples if self.samples else None,
                "period_us": {"p50": pct(self.periods, 50), "p99": pct(self.periods, 99),
                              "max": float(self.periods.max()) * 1e6 if len(self.periods) else None,
                              "min": float(self.periods.min()) * 1e6 if len(self.periods) else None},
                "jitter_us": {"p50": pct(np.abs(self.periods - self.sample_time), 50),
                              "p99": pct(np.abs(self.periods - self.sample_time), 99),
                              "max": float(np.abs(self.periods - self.sample_time).max()) * 1e6
                              if len(self.periods) else None},
                "send_lag_us": {"p50": pct(self.send_lag, 50), "p99": pct(self.send_lag, 99),
                                "max": float(self.send_lag.max()) * 1e6 if len(self.send_lag) else None}}


#: how long a lockstep frame waits for its answer before it counts as missing
LOCKSTEP_WAIT_S = 2.0

SPIN_S = 3e-4   # the last stretch before a sample is spun, not slept: sleep overshoots by ~60 µs


def _wait_until(target: float) -> None:
    while True:
        left = target - time.perf_counter()
        if left <= 0:
            return
        if left > SPIN_S:
            time.sleep(left - SPIN_S)


class UdpLink:
    """The bridge's side of UDP: one datagram per frame, to the controller at ``addr``, from ``bind``."""

    name = "UDP"

    def __init__(self, addr: tuple[str, int], bind: tuple[str, int] = ("127.0.0.1", 0)):
        self.addr = addr
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise InputError(f"--bind: cannot bind {bind[0]}:{bind[1]}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.garbage = 0   # a datagram is a frame or nothing: no stream to resynchronise

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.addr)

    def frames(self) -> list[bytes]:
        """Every datagram waiting, oldest first (without blocking)."""
        out = []
        while True:
            try:
                out.append(self.sock.recv(256))
            except BlockingIOError:
                return out

    def close(self) -> None:
        self.sock.close()

    def __str__(self) -> str:
        return f"UDP {self.addr[0]}:{self.addr[1]}"


def run_hil(link, scenario, plant, *, sample_time: float = 1e-3,
            duration: float | None = None, on_silence: str = "hold", deadline: float = 0.8,
            bind: tuple[str, int] = ("127.0.0.1", 0), lockstep: bool = False):
    """Run ``plant`` (a ``plants.Plant``) in real time against the controller behind ``link``: a
    :class:`UdpLink`, a ``hil_serial.SerialLink``, or a (host, port) tuple for UDP from ``bind``.
    The bridge closes the link when it is done.

    References and pushes from ``scenario`` at t = k·T_s, as ``sim.loop.sample``. Returns
    (rows of ``sim.loop.COLUMNS``, fell_at, fell_position, :class:`HilStats`).

    ``lockstep``: no clock; each frame waits up to :data:`LOCKSTEP_WAIT_S` for its answer, so a host
    that cannot keep the sample rate (a loaded machine, a debugger on the board) still runs the loop
    the controller would close in real time; its periods and lags then measure the link, not a
    schedule, and a missing frame is one the controller never answered.
    """
    from ..params import refuse_servo
    from ..sim import loop
    refuse_servo(plant.params, "hil", "the board's frames carry voltages")
    if on_silence not in ("hold", "zero"):
        raise InputError(f"--on-silence: must be hold or zero, got {on_silence!r}")
    if not 0.05 <= deadline <= 0.95:
        raise InputError(f"deadline: a fraction of the sample time from 0.05 to 0.95, got {deadline!r}")
    ts = float(sample_time)
    dur = float(duration if duration is not None else scenario.duration)
    n = int(round(dur / ts))
    ref_t, ref_x, ref_y = scenario.ref_arrays(ts)
    pushes = scenario.push_array()
    if isinstance(link, tuple):
        link = UdpLink(link, bind)
    # the plant's first step compiles (numba): take it before the clock starts, then start afresh
    plant.reset(None)
    plant.step((0.0, 0.0), (0.0, 0.0), ts)
    plant.platform_angles()
    m = plant.reset(None)
    rows = []
    periods = np.empty(n + 1)
    lags = np.empty(n + 1)
    missing = late = corrupt = overruns = 0
    held = (0.0, 0.0)
    fell_at = fell_pos = None
    t0 = time.perf_counter() + 0.01
    last_send = None
    try:
        for k in range(n + 1):
            target = t0 + k * ts
            if lockstep:
                target = time.perf_counter()
            elif time.perf_counter() - target > ts:
                # a whole period behind (the machine stalled): start the schedule again from now
                # rather than send a burst of catch-up frames
                overruns += 1
                t0 = time.perf_counter() - k * ts
                target = t0 + k * ts
            _wait_until(target)
            t = k * ts
            xr, yr = loop.reference_at(t, ref_t, ref_x, ref_y)
            fx, fy = loop.push_at(t, pushes)
            sent = time.perf_counter()
            link.send(pack_meas(k, t, m.x, m.y, m.theta_x, m.theta_y, xr, yr))
            lags[k] = sent - target
            periods[k] = sent - last_send if last_send is not None else math.nan
            last_send = sent
            got = None
            end = sent + (LOCKSTEP_WAIT_S if lockstep else deadline * ts)
            while got is None:
                left = end - time.perf_counter()
                if left <= 0 or not select.select([link], [], [], left)[0]:
                    break
                for buf in link.frames():   # everything that is there: stale frames first
                    st, seq, volts = unpack_volt(buf)
                    if st != OK or seq > k:
                        corrupt += 1
                    elif seq < k:
                        late += 1
                    else:
                        got = volts
            if got is None:
                missing += 1
                v = held if on_silence == "hold" else (0.0, 0.0)
            else:
                v = held = (float(got[0]), float(got[1]))
            ax, ay = plant.platform_angles()
            rows.append((t, m.x, m.y, xr, yr, m.theta_x, m.theta_y, ax, ay, v[0], v[1], fx, fy, math.nan, plant.gap()))
            if not plant.ball_on_plate():
                fell_at, fell_pos = t, plant.plate_position()
                break
            if k < n:
                m = plant.step(v, (fx, fy), ts)
    finally:
        link.close()
    k_done = len(rows)
    # a serial stream's bytes that belonged to no frame (noise, a frame cut short): one corrupt frame each run
    stats = HilStats(k_done, ts, missing, late, corrupt + link.garbage, overruns, periods[1:k_done], lags[:k_done])
    data = np.array(rows, dtype=float).reshape(-1, len(loop.COLUMNS))
    return data, fell_at, fell_pos, stats
