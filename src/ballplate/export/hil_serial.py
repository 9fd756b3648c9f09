"""The HIL bridge over a serial port (``ballplate hil --serial DEVICE --baud N``): the same frames and
CRC as over UDP (``export.hil``), on a byte stream.

A stream has no datagram boundaries, so the reader finds each frame by its header: the magic
``B`` ``P``, the version, a type that fixes the frame's size; the CRC decides. A candidate that fails
is not a frame: the reader drops its first byte and looks again (resynchronisation), and counts one
*garbage* run per stretch of bytes that belonged to no frame, so noise on the line shows up in the
bridge's corrupt count.

Timing on the wire: 8N1 framing sends 10 bits per byte, so a sample's exchange (the 40-byte
measurement out, the 20-byte answer back, one after the other) takes 600 bits: 5.21 ms at 115,200 baud,
0.60 ms at 1,000,000. :func:`wire_timing` says before the run whether a rate can carry the loop.
"""

from __future__ import annotations

import math

from ..errors import InputError
from .hil import MAGIC, MEAS_SIZE, TYPE_MEAS, TYPE_VOLT, VERSION, VOLT_SIZE, check_frame

BITS_PER_BYTE = 10          # 8N1: a start bit, 8 data bits, a stop bit
SIZES = {TYPE_MEAS: MEAS_SIZE, TYPE_VOLT: VOLT_SIZE}
MIN_BAUD, MAX_BAUD = 1200, 4_000_000


def wire_timing(baud: int, sample_time: float, deadline: float = 0.8) -> dict:
    """What one sample's frames cost on a serial line at ``baud``, against the bridge's deadline
    (a fraction of ``sample_time`` within which the answer must be back)."""
    byte_s = BITS_PER_BYTE / baud
    meas, volt = MEAS_SIZE * byte_s, VOLT_SIZE * byte_s
    budget = deadline * sample_time
    return {"baud": baud, "bits_per_byte": BITS_PER_BYTE, "measurement_ms": meas * 1e3, "voltage_ms": volt * 1e3,
            "wire_ms_per_sample": (meas + volt) * 1e3, "deadline_ms": budget * 1e3,
            "fits": meas + volt < budget, "max_rate_hz": deadline / (meas + volt)}


def timing_line(t: dict, sample_time: float) -> str:
    """The one line said before a serial run: whether this rate carries this loop."""
    head = (f"serial at {t['baud']:,} baud (8N1, 10 bits a byte): a sample's frames take "
            f"{t['wire_ms_per_sample']:.2f} ms on the wire ({MEAS_SIZE} bytes out, {VOLT_SIZE} back)")
    rate = 1.0 / sample_time
    if t["fits"]:
        return (f"{head}, within the {t['deadline_ms']:.2f} ms a {rate:g} Hz loop allows "
                f"(the controller's own time comes on top)")
    return (f"{head}: more than the {t['deadline_ms']:.2f} ms a {rate:g} Hz loop allows, so this rate cannot "
            f"carry it (at most {math.floor(t['max_rate_hz']):d} Hz; {_baud_for(sample_time):,} baud or more for "
            f"{rate:g} Hz)")


def _baud_for(sample_time: float, deadline: float = 0.8) -> int:
    """The smallest of the usual rates that carries a loop at ``sample_time``."""
    for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1000000, 2000000, 3000000, 4000000):
        if wire_timing(b, sample_time, deadline)["fits"]:
            return b
    return MAX_BAUD


class FrameReader:
    """Frames out of a byte stream, by header and CRC; what belongs to no frame is dropped and
    counted (:attr:`garbage`: stretches of such bytes)."""

    def __init__(self):
        self.buf = bytearray()
        self.garbage = 0
        self._in_garbage = False

    def feed(self, data: bytes) -> list[bytes]:
        self.buf += data
        out: list[bytes] = []
        while True:
            i = self.buf.find(MAGIC)
            if i < 0:   # keep a trailing 'B': it may begin the next frame
                self._drop(len(self.buf) - (1 if self.buf.endswith(MAGIC[:1]) else 0))
                return out
            self._drop(i)
            if len(self.buf) < 4:
                return out
            size = SIZES.get(self.buf[3]) if self.buf[2] == VERSION else None
            if size is None:
                self._drop(1)
                continue
            if len(self.buf) < size:
                return out
            frame = bytes(self.buf[:size])
            if check_frame(frame, self.buf[3], size) != 0:   # a header by chance, or a frame hit by noise
                self._drop(1)
                continue
            del self.buf[:size]
            self._in_garbage = False
            out.append(frame)

    def _drop(self, n: int) -> None:
        if n <= 0:
            return
        del self.buf[:n]
        if not self._in_garbage:
            self.garbage += 1
            self._in_garbage = True


class SerialLink:
    """The bridge's side of a serial port (pyserial), 8N1 at ``baud``, raw."""

    name = "serial"

    def __init__(self, device: str, baud: int):
        import serial
        if not isinstance(baud, int) or not MIN_BAUD <= baud <= MAX_BAUD:
            raise InputError(f"--baud: a whole number of bit/s from {MIN_BAUD} to {MAX_BAUD:,}, got {baud!r}")
        try:
            self.port = serial.Serial(device, baudrate=baud, bytesize=8, parity="N", stopbits=1, timeout=0,
                                      xonxoff=False, rtscts=False, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            reason = getattr(exc, "strerror", None) or str(exc).split(":")[-1].strip() or type(exc).__name__
            raise InputError(f"--serial: cannot open {device!r} at {baud} baud: {reason}") from None
        self.device, self.baud = device, baud
        self.reader = FrameReader()

    @property
    def garbage(self) -> int:
        return self.reader.garbage

    def fileno(self) -> int:
        return self.port.fileno()

    def send(self, frame: bytes) -> None:
        self.port.write(frame)

    def frames(self) -> list[bytes]:
        n = self.port.in_waiting
        return self.reader.feed(self.port.read(n)) if n else []

    def close(self) -> None:
        self.port.close()

    def __str__(self) -> str:
        return f"serial {self.device} at {self.baud} baud"


C_SERIAL_CONTROLLER = r"""/* hil_serial_controller.c: the exported controller as the external controller of
 * `ballplate hil --serial`, on the host, over a serial line (POSIX termios; a board does the same
 * with its UART: read bytes, find frames by their header and CRC, answer each measurement).
 *
 *   hil_serial_controller DEVICE|pty BAUD [--idle-exit S]
 *
 * DEVICE is opened raw, 8N1, at BAUD. "pty" makes a pseudo-terminal pair instead and prints its
 * other end on the first line of stdout ("device /dev/pts/N"): `ballplate hil --serial` opens that
 * end. Waits up to 60 s for the first frame (the bridge takes seconds to start), then exits after
 * S s (default 2) without a byte, printing its counts on stderr. */
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <termios.h>
#include <unistd.h>
#include "ballplate_ctrl.h"
#include "ballplate_hil.h"

static speed_t speed_of(long baud)
{
    switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 500000: return B500000;
    case 921600: return B921600;
    case 1000000: return B1000000;
    case 2000000: return B2000000;
    default: return 0;
    }
}

/* raw 8N1: no echo, no line editing, no translation of bytes, no flow control */
static int make_raw(int fd, long baud)
{
    struct termios t;
    speed_t sp = speed_of(baud);
    if (tcgetattr(fd, &t) < 0) return -1;
    t.c_iflag &= ~(tcflag_t)(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON | IXOFF);
    t.c_oflag &= ~(tcflag_t)OPOST;
    t.c_lflag &= ~(tcflag_t)(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
    t.c_cflag &= ~(tcflag_t)(CSIZE | PARENB | CSTOPB);
    t.c_cflag |= (tcflag_t)(CS8 | CLOCAL | CREAD);
    t.c_cc[VMIN] = 1;
    t.c_cc[VTIME] = 0;
    if (sp && (cfsetispeed(&t, sp) < 0 || cfsetospeed(&t, sp) < 0)) return -1;
    return tcsetattr(fd, TCSANOW, &t);
}

static int write_all(int fd, const uint8_t *p, size_t n)
{
    while (n > 0) {
        ssize_t w = write(fd, p, n);
        if (w < 0) {
            if (errno == EINTR) continue;
            return -1;
        }
        p += w;
        n -= (size_t)w;
    }
    return 0;
}

int main(int argc, char **argv)
{
    ballplate_ctrl_state st;
    ballplate_hil_meas hm;
    ballplate_hil_volt hv;
    ballplate_meas m;
    ballplate_refs r;
    ballplate_out o;
    uint8_t buf[512], out[BALLPLATE_HIL_VOLT_SIZE];
    size_t have = 0, i;
    long baud, frames = 0, garbage = 0;
    double idle = 2.0, waited = 0.0, wait;
    int fd, started = 0, in_garbage = 0;
    struct timeval tv;
    fd_set rd;

    if (argc < 3) {
        fprintf(stderr, "usage: %s DEVICE|pty BAUD [--idle-exit S]\n", argv[0]);
        return 2;
    }
    baud = atol(argv[2]);
    if (!speed_of(baud)) { fprintf(stderr, "unsupported baud rate %s\n", argv[2]); return 2; }
    if (argc == 5 && !strcmp(argv[3], "--idle-exit")) idle = atof(argv[4]);
    if (!strcmp(argv[1], "pty")) {
        fd = posix_openpt(O_RDWR | O_NOCTTY);
        if (fd < 0 || grantpt(fd) < 0 || unlockpt(fd) < 0) { perror("pty"); return 1; }
        if (make_raw(fd, baud) < 0) { perror("termios"); return 1; }
        printf("device %s\n", ptsname(fd));
    } else {
        fd = open(argv[1], O_RDWR | O_NOCTTY);
        if (fd < 0) { perror(argv[1]); return 1; }
        if (make_raw(fd, baud) < 0) { perror("termios"); return 1; }
        printf("device %s\n", argv[1]);
    }
    fflush(stdout);
    for (;;) {
        ssize_t n;
        FD_ZERO(&rd);
        FD_SET(fd, &rd);
        wait = frames ? idle : 60.0;   /* before the first frame the bridge may still be starting */
        tv.tv_sec = (long)wait;
        tv.tv_usec = (long)((wait - (double)(long)wait) * 1e6);
        if (select(fd + 1, &rd, NULL, NULL, &tv) <= 0) break;   /* idle: the bridge is done */
        n = read(fd, buf + have, sizeof buf - have);
        if (n <= 0) {
            if (n < 0 && errno == EINTR) continue;
            /* EIO on a pty: its other end is not open yet (wait, within the idle time) or was closed (done) */
            if (n < 0 && errno == EIO && !frames && (waited += 1e-3) < 60.0) { usleep(1000); continue; }
            break;
        }
        have += (size_t)n;
        /* every whole measurement frame in the buffer; a byte that starts none is dropped */
        i = 0;
        while (have - i >= 4) {
            if (buf[i] != 0x42u || buf[i + 1] != 0x50u || buf[i + 2] != BALLPLATE_HIL_VERSION
                || buf[i + 3] != BALLPLATE_HIL_TYPE_MEAS) {
                if (!in_garbage) { garbage++; in_garbage = 1; }
                i++;
                continue;
            }
            if (have - i < BALLPLATE_HIL_MEAS_SIZE) break;
            if (ballplate_hil_unpack_meas(buf + i, BALLPLATE_HIL_MEAS_SIZE, &hm) != BALLPLATE_HIL_OK) {
                if (!in_garbage) { garbage++; in_garbage = 1; }
                i++;
                continue;
            }
            i += BALLPLATE_HIL_MEAS_SIZE;
            in_garbage = 0;
            frames++;
            m.x = hm.x; m.y = hm.y; m.theta_x = hm.theta_x; m.theta_y = hm.theta_y;
            r.x_ref = hm.x_ref; r.y_ref = hm.y_ref;
            if (hm.seq == 0 || !started) {
                ballplate_ctrl_init(&st, m.x, m.y, m.theta_x, m.theta_y);
                started = 1;
            }
            ballplate_ctrl_step(&st, &m, &r, &o);
            hv.seq = hm.seq;
            hv.volt_x = (float)o.volt_x;
            hv.volt_y = (float)o.volt_y;
            ballplate_hil_pack_volt(&hv, out);
            if (write_all(fd, out, sizeof out) < 0) { perror("write"); return 1; }
        }
        memmove(buf, buf + i, have - i);
        have -= i;
    }
    fprintf(stderr, "frames %ld garbage %ld\n", frames, garbage);
    return 0;
}
"""
