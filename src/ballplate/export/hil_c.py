"""The board side of the HIL frames in C, and the host controllers: ``ballplate_hil.h`` and
``ballplate_hil.c`` (pack, unpack, CRC-32 of the frames of ``export.hil``), ``hil_host_controller.c``
(the exported controller as the UDP controller of ``ballplate hil``), ``PROTOCOL.md``, and building and
starting a host controller for a run."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from .hil import MEAS_SIZE, TYPE_MEAS, TYPE_VOLT, VERSION, VOLT_SIZE

C_HEADER = r"""/* ballplate_hil.h: the HIL frames of `ballplate hil`, version 1 (see PROTOCOL.md).
 * Little-endian on the wire whatever the board's byte order; floats IEEE-754 binary32.
 * C99, <stdint.h> only: no heap, no globals. */
#ifndef BALLPLATE_HIL_H
#define BALLPLATE_HIL_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define BALLPLATE_HIL_VERSION 1
#define BALLPLATE_HIL_TYPE_MEAS 1
#define BALLPLATE_HIL_TYPE_VOLT 2
#define BALLPLATE_HIL_MEAS_SIZE 40   /* bytes */
#define BALLPLATE_HIL_VOLT_SIZE 20   /* bytes */
/* unpack's results */
#define BALLPLATE_HIL_OK 0
#define BALLPLATE_HIL_BAD_SIZE (-1)
#define BALLPLATE_HIL_BAD_MAGIC (-2)
#define BALLPLATE_HIL_BAD_VERSION (-3)
#define BALLPLATE_HIL_BAD_TYPE (-4)
#define BALLPLATE_HIL_BAD_CRC (-5)

/* bridge -> controller */
typedef struct {
    uint32_t seq;        /* the sample k (0: start, re-initialise the controller) */
    uint32_t t_us;       /* us: k * T_s */
    float x, y;          /* m: the ball, plate axes */
    float theta_x;       /* rad: motor shafts */
    float theta_y;
    float x_ref, y_ref;  /* m: references */
} ballplate_hil_meas;

/* controller -> bridge */
typedef struct {
    uint32_t seq;          /* the k of the measurement it answers */
    float volt_x, volt_y;  /* V */
} ballplate_hil_volt;

/* CRC-32 as zlib.crc32 (reflected polynomial 0xEDB88320, init and final xor 0xFFFFFFFF). */
uint32_t ballplate_hil_crc32(const uint8_t *p, uint32_t n);
/* Pack into buf (at least the frame's size); return the frame's size. */
int ballplate_hil_pack_meas(const ballplate_hil_meas *m, uint8_t *buf);
int ballplate_hil_pack_volt(const ballplate_hil_volt *v, uint8_t *buf);
/* Unpack n bytes; return BALLPLATE_HIL_OK or a BALLPLATE_HIL_BAD_* code (out untouched then). */
int ballplate_hil_unpack_meas(const uint8_t *buf, uint32_t n, ballplate_hil_meas *m);
int ballplate_hil_unpack_volt(const uint8_t *buf, uint32_t n, ballplate_hil_volt *v);

#ifdef __cplusplus
}
#endif
#endif
"""

C_SOURCE = r"""/* ballplate_hil.c: pack and unpack the HIL frames (PROTOCOL.md), byte by byte so that the
 * board's byte order and struct padding never reach the wire. */
#include "ballplate_hil.h"

uint32_t ballplate_hil_crc32(const uint8_t *p, uint32_t n)
{
    uint32_t crc = 0xFFFFFFFFUL, i;
    int b;
    for (i = 0; i < n; i++) {
        crc ^= p[i];
        for (b = 0; b < 8; b++)
            crc = (crc & 1UL) ? (crc >> 1) ^ 0xEDB88320UL : crc >> 1;
    }
    return crc ^ 0xFFFFFFFFUL;
}

static void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)((v >> 24) & 0xFFu);
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* a float's bits through a union: C99's defined way to reinterpret them */
static void put_f32(uint8_t *p, float f)
{
    union { float f; uint32_t u; } v;
    v.f = f;
    put_u32(p, v.u);
}

static float get_f32(const uint8_t *p)
{
    union { float f; uint32_t u; } v;
    v.u = get_u32(p);
    return v.f;
}

static void put_head(uint8_t *buf, uint8_t type, uint32_t seq)
{
    buf[0] = 0x42u;   /* 'B' */
    buf[1] = 0x50u;   /* 'P' */
    buf[2] = BALLPLATE_HIL_VERSION;
    buf[3] = type;
    put_u32(buf + 4, seq);
}

static int check(const uint8_t *buf, uint32_t n, uint32_t size, uint8_t type)
{
    if (n != size) return BALLPLATE_HIL_BAD_SIZE;
    if (buf[0] != 0x42u || buf[1] != 0x50u) return BALLPLATE_HIL_BAD_MAGIC;
    if (buf[2] != BALLPLATE_HIL_VERSION) return BALLPLATE_HIL_BAD_VERSION;
    if (buf[3] != type) return BALLPLATE_HIL_BAD_TYPE;
    if (get_u32(buf + size - 4) != ballplate_hil_crc32(buf, size - 4)) return BALLPLATE_HIL_BAD_CRC;
    return BALLPLATE_HIL_OK;
}

int ballplate_hil_pack_meas(const ballplate_hil_meas *m, uint8_t *buf)
{
    put_head(buf, BALLPLATE_HIL_TYPE_MEAS, m->seq);
    put_u32(buf + 8, m->t_us);
    put_f32(buf + 12, m->x);
    put_f32(buf + 16, m->y);
    put_f32(buf + 20, m->theta_x);
    put_f32(buf + 24, m->theta_y);
    put_f32(buf + 28, m->x_ref);
    put_f32(buf + 32, m->y_ref);
    put_u32(buf + 36, ballplate_hil_crc32(buf, 36));
    return BALLPLATE_HIL_MEAS_SIZE;
}

int ballplate_hil_pack_volt(const ballplate_hil_volt *v, uint8_t *buf)
{
    put_head(buf, BALLPLATE_HIL_TYPE_VOLT, v->seq);
    put_f32(buf + 8, v->volt_x);
    put_f32(buf + 12, v->volt_y);
    put_u32(buf + 16, ballplate_hil_crc32(buf, 16));
    return BALLPLATE_HIL_VOLT_SIZE;
}

int ballplate_hil_unpack_meas(const uint8_t *buf, uint32_t n, ballplate_hil_meas *m)
{
    int st = check(buf, n, BALLPLATE_HIL_MEAS_SIZE, BALLPLATE_HIL_TYPE_MEAS);
    if (st != BALLPLATE_HIL_OK) return st;
    m->seq = get_u32(buf + 4);
    m->t_us = get_u32(buf + 8);
    m->x = get_f32(buf + 12);
    m->y = get_f32(buf + 16);
    m->theta_x = get_f32(buf + 20);
    m->theta_y = get_f32(buf + 24);
    m->x_ref = get_f32(buf + 28);
    m->y_ref = get_f32(buf + 32);
    return BALLPLATE_HIL_OK;
}

int ballplate_hil_unpack_volt(const uint8_t *buf, uint32_t n, ballplate_hil_volt *v)
{
    int st = check(buf, n, BALLPLATE_HIL_VOLT_SIZE, BALLPLATE_HIL_TYPE_VOLT);
    if (st != BALLPLATE_HIL_OK) return st;
    v->seq = get_u32(buf + 4);
    v->volt_x = get_f32(buf + 8);
    v->volt_y = get_f32(buf + 12);
    return BALLPLATE_HIL_OK;
}
"""

C_HOST_CONTROLLER = r"""/* hil_host_controller.c: the exported controller as the external controller of `ballplate hil`,
 * on the host, over UDP (POSIX sockets; a board does the same with its network stack).
 *
 *   hil_host_controller PORT [--drop-every N] [--silent-after K] [--idle-exit S]
 *
 * Binds 127.0.0.1:PORT (0: any free port; the port is printed on the first line of stdout), answers
 * each measurement frame with a voltage frame to its sender. --drop-every N leaves every Nth answer
 * out and --silent-after K stops answering from sample K on (both to test the bridge's handling of
 * missing frames). Exits after S s (default 2) without frames, printing its counts on stderr. */
#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/time.h>
#include "ballplate_ctrl.h"
#include "ballplate_hil.h"

int main(int argc, char **argv)
{
    struct sockaddr_in me, peer;
    socklen_t plen;
    ballplate_ctrl_state st;
    ballplate_hil_meas hm;
    ballplate_hil_volt hv;
    ballplate_meas m;
    ballplate_refs r;
    ballplate_out o;
    uint8_t in[64], out[BALLPLATE_HIL_VOLT_SIZE];
    struct timeval tv;
    long drop_every = 0, silent_after = -1, frames = 0, corrupt = 0, dropped = 0;
    double idle = 2.0;
    int fd, i, started = 0;
    ssize_t n;

    if (argc < 2) {
        fprintf(stderr, "usage: %s PORT [--drop-every N] [--silent-after K] [--idle-exit S]\n", argv[0]);
        return 2;
    }
    for (i = 2; i + 1 < argc; i += 2) {
        if (!strcmp(argv[i], "--drop-every")) drop_every = atol(argv[i + 1]);
        else if (!strcmp(argv[i], "--silent-after")) silent_after = atol(argv[i + 1]);
        else if (!strcmp(argv[i], "--idle-exit")) idle = atof(argv[i + 1]);
        else { fprintf(stderr, "unknown option %s\n", argv[i]); return 2; }
    }
    fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (fd < 0) { perror("socket"); return 1; }
    memset(&me, 0, sizeof me);
    me.sin_family = AF_INET;
    me.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    me.sin_port = htons((unsigned short)atoi(argv[1]));
    if (bind(fd, (struct sockaddr *)&me, sizeof me) < 0) { perror("bind"); return 1; }
    plen = sizeof me;
    getsockname(fd, (struct sockaddr *)&me, &plen);
    printf("port %d\n", ntohs(me.sin_port));
    fflush(stdout);
    tv.tv_sec = (long)idle;
    tv.tv_usec = (long)((idle - (double)(long)idle) * 1e6);
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    for (;;) {
        plen = sizeof peer;
        n = recvfrom(fd, in, sizeof in, 0, (struct sockaddr *)&peer, &plen);
        if (n < 0) break;   /* idle: the bridge is done */
        if (ballplate_hil_unpack_meas(in, (uint32_t)n, &hm) != BALLPLATE_HIL_OK) { corrupt++; continue; }
        frames++;
        m.x = hm.x; m.y = hm.y; m.theta_x = hm.theta_x; m.theta_y = hm.theta_y;
        r.x_ref = hm.x_ref; r.y_ref = hm.y_ref;
        if (hm.seq == 0 || !started) {
            ballplate_ctrl_init(&st, m.x, m.y, m.theta_x, m.theta_y);
            started = 1;
        }
        ballplate_ctrl_step(&st, &m, &r, &o);
        if ((drop_every > 0 && (long)(hm.seq % (unsigned long)drop_every) == drop_every - 1)
            || (silent_after >= 0 && (long)hm.seq >= silent_after)) {
            dropped++;
            continue;
        }
        hv.seq = hm.seq;
        hv.volt_x = (float)o.volt_x;
        hv.volt_y = (float)o.volt_y;
        ballplate_hil_pack_volt(&hv, out);
        sendto(fd, out, sizeof out, 0, (struct sockaddr *)&peer, plen);
    }
    fprintf(stderr, "frames %ld corrupt %ld dropped %ld\n", frames, corrupt, dropped);
    return 0;
}
"""


def protocol_markdown() -> str:
    return f"""# ballplate HIL protocol, version {VERSION}

`ballplate hil --udp HOST:PORT` runs a plant in real time and exchanges one UDP datagram each way per
sample with an external controller at HOST:PORT. The board side of the frames is `ballplate_hil.c`
(`ballplate_hil_pack_*`, `ballplate_hil_unpack_*`, `ballplate_hil_crc32`); `hil_host_controller.c`
is a complete controller for the host.

All fields little-endian; floats IEEE-754 binary32.

| offset | type | field |
| --- | --- | --- |
| 0 | u8[2] | magic `B` `P` (0x42 0x50) |
| 2 | u8 | version, {VERSION} |
| 3 | u8 | type: {TYPE_MEAS} measurement (bridge → controller), {TYPE_VOLT} voltages (controller → bridge) |
| 4 | u32 | sequence number: the sample k; a voltage frame echoes the k it answers |
| 8 | … | payload |
| n−4 | u32 | CRC-32 of bytes 0…n−5 (zlib.crc32: reflected polynomial 0xEDB88320, init and final xor 0xFFFFFFFF; check value of "123456789": 0xCBF43926) |

Measurement payload ({MEAS_SIZE}-byte frame): u32 `t_us` (k·T_s in µs), f32 `x`, `y` (m, the ball as
the sensor reports it, plate axes), `theta_x`, `theta_y` (rad, the motor shafts), `x_ref`, `y_ref` (m).

Voltage payload ({VOLT_SIZE}-byte frame): f32 `volt_x`, `volt_y` (V).

## Timing

Sample k is sent at wall time t0 + k·T_s. The bridge waits for voltage frame k until a deadline
(default 0.8·T_s after the send) and holds that voltage over the plant's step to k+1.

- **late**: a voltage frame for an earlier k: counted, not applied;
- **missing**: no voltage frame k by the deadline: the bridge holds the last voltage it applied
  (`--on-silence hold`, the default) or applies 0 V (`--on-silence zero`);
- **corrupt**: wrong size, magic, version, type or CRC: counted, dropped.

The controller re-initialises (`ballplate_ctrl_init` with the measurement) on sequence number 0.
The bridge binds 127.0.0.1 (loopback only) unless `--bind` names another address.

## Over a serial line

`ballplate hil --serial DEVICE --baud N` sends the same frames, back to back, on a raw 8N1 line.
A stream has no datagram boundaries: each side finds a frame by its header (magic, version, a type
that fixes the size) and keeps it only if its CRC holds; otherwise it drops one byte and looks
again. Bytes that belonged to no frame count as corrupt. At 10 bits a byte a sample's
{MEAS_SIZE} + {VOLT_SIZE} bytes take 600 bits on the wire: 5.21 ms at 115,200 baud (at most 153 Hz with
the 0.8 deadline), 0.60 ms at 1,000,000 (1 kHz fits). `hil_serial_controller.c` is the host side
(a device, or `pty` for a pseudo-terminal pair).
"""


#: the host controllers of an export and the feature macros each needs beyond C99
HOST_CONTROLLERS = {"hil_host_controller": ("-D_POSIX_C_SOURCE=200809L",),
                    "hil_serial_controller": ("-D_DEFAULT_SOURCE", "-D_XOPEN_SOURCE=600")}


def build_host_controller(export_dir, build_dir, name: str = "hil_host_controller") -> Path:
    """Compile ``NAME.c`` of an export (a host controller: UDP or serial; warnings are errors) into
    ``build_dir``."""
    import subprocess

    from .toolchain import CFLAGS, find_compiler
    cc = find_compiler()
    if cc is None:
        raise InputError("hil: no C compiler (cc or gcc) on this machine; install gcc (Debian: apt-get install gcc libc6-dev)")
    src, exe = Path(export_dir), Path(build_dir) / name
    r = subprocess.run([cc, *CFLAGS, *HOST_CONTROLLERS[name], "-o", str(exe), str(src / f"{name}.c"),
                        str(src / "ballplate_ctrl.c"), str(src / "ballplate_hil.c")], capture_output=True, text=True)
    if r.returncode != 0:
        raise InputError(f"hil: {name}.c does not compile: {r.stderr.strip().splitlines()[0] if r.stderr else r.returncode}")
    return exe


def start_host_controller(exe, *args: str, first: str = "0", announces: str = "port"):
    """Start a host controller (``exe first *args``) and read what it announces on its first line of
    stdout: the UDP one its port (``port N``), the serial one its device (``device PATH``). Returns
    (process, the announced value: an int port or a path). The caller stops it."""
    import subprocess
    proc = subprocess.Popen([str(exe), first, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None   # a pipe, asked for above
    line = proc.stdout.readline().split()
    if len(line) != 2 or line[0] != announces:
        proc.kill()
        raise RuntimeError(f"{Path(str(exe)).name} did not report its {announces}: {line!r}")
    return proc, int(line[1]) if announces == "port" else line[1]
