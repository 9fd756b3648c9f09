"""References that move: paths for the ball to follow, each with its velocity and acceleration.

A scenario's ``[reference]`` table names one (SI units)::

    [reference]
    path = "circle"        # circle | figure8 | square | waypoints | csv
    centre = [0.0, 0.0]    # m
    radius = 0.05          # m
    period = 4.0           # s, one lap
    direction = "ccw"      # ccw | cw
    start = 0.0            # s: the reference waits at the centre until then
    ramp = 4.0             # s: the path grows from its centre to its full size over this time

- ``circle``: ``radius``; starts at (centre x + radius, centre y).
- ``figure8``: ``size = [a, b]``: x = a·sin(ωt), y = b·sin(2ωt) about the centre (it spans ±a, ±b),
  starting at the centre.
- ``square``: ``side``, ``corner`` (the corners' radius, default a tenth of the side), at constant speed
  along the rounded square, starting at the middle of its right side.
- ``waypoints``: ``points = [[x, y], ...]`` and ``speed`` (m/s): a C² cubic spline through the points,
  timed by the distance between them at that speed; ``closed = true`` (the default when the first and
  last points are the same) makes it periodic and repeats it.
- ``csv``: ``file`` with columns t, x, y (s, m; a header line is allowed), a C² cubic spline through
  them; the reference holds the last point after the file's end.

A path starts from its centre, at rest, where a ball at rest waits for it: over ``ramp`` seconds
(default one lap for circle, figure8 and square, none for waypoints and csv) it grows from the centre to
its full size, the growth a quintic smooth step (its first two derivatives 0 at both ends), so that
the reference's velocity and acceleration never jump. Without it a circle would start with a 50 mm
step and a figure-8 at full speed from rest.

A path is sampled once per run into the reference table the compiled loops read (one row per
controller sample): :meth:`Path.sample`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FilePath

import numpy as np

from ..errors import InputError
from ..params import check_number, read_text_file, short_text

KINDS = ("circle", "figure8", "square", "waypoints", "csv")
_COMMON = {"path", "centre", "start", "ramp"}
_KEYS = {"circle": {"radius", "period", "direction"}, "figure8": {"size", "period", "direction"},
         "square": {"side", "corner", "period", "direction"}, "waypoints": {"points", "speed", "closed"},
         "csv": {"file"}}
MAX_POINTS = 10_000


@dataclass(frozen=True)
class Path:
    """A moving reference: ``kind`` and its parameters (see the module docstring), SI."""
    kind: str
    centre: tuple[float, float] = (0.0, 0.0)
    start: float = 0.0
    period: float | None = None          # s: one lap (None: not periodic)
    radius: float = 0.0
    size: tuple[float, float] = (0.0, 0.0)
    side: float = 0.0
    corner: float = 0.0
    sign: float = 1.0                    # +1 counter-clockwise, -1 clockwise
    knots: tuple = ()                    # waypoints / csv: ((t, x, y), ...) the spline passes through
    closed: bool = False
    source: str = ""                     # csv: the file
    ramp: float = 0.0                    # s: the growth from the centre to the full path (see above)
    toml: str = ""                       # the [reference] table it was read from, as TOML (to write it back)

    # --- sampling ----------------------------------------------------------------------------------
    def sample(self, t) -> tuple[np.ndarray, ...]:
        """(x, y, vx, vy, ax, ay) at times ``t`` (s): m, m/s, m/s²."""
        t = np.asarray(t, dtype=float)
        tau = np.maximum(t - self.start, 0.0)
        moving = (t >= self.start).astype(float)    # before the start: the first point, at rest
        x, y, vx, vy, ax, ay = getattr(self, f"_{self.kind}")(tau)
        vx, vy, ax, ay = vx * moving, vy * moving, ax * moving, ay * moving
        if self.ramp <= 0.0:
            return x, y, vx, vy, ax, ay
        # grown from the centre: c + f (p - c), f the quintic smooth step over the ramp
        u = np.clip(tau / self.ramp, 0.0, 1.0)
        f = u**3 * (10 - 15 * u + 6 * u * u)
        df = np.where(u < 1.0, 30 * u * u * (1 - u) ** 2 / self.ramp, 0.0) * moving
        ddf = np.where(u < 1.0, 60 * u * (1 - u) * (1 - 2 * u) / self.ramp**2, 0.0) * moving
        out = []
        for p, v, a, c in ((x, vx, ax, self.centre[0]), (y, vy, ay, self.centre[1])):
            d = p - c
            out.append((c + f * d, df * d + f * v, ddf * d + 2 * df * v + f * a))
        (x, vx, ax), (y, vy, ay) = out
        return x, y, vx, vy, ax, ay

    def _circle(self, tau):
        w = 2 * math.pi / self.period
        th = w * tau
        c, s = np.cos(th), np.sin(th)
        r, g = self.radius, self.sign
        return (self.centre[0] + r * c, self.centre[1] + g * r * s, -r * w * s, g * r * w * c,
                -r * w * w * c, -g * r * w * w * s)

    def _figure8(self, tau):
        w = 2 * math.pi / self.period
        a, b = self.size
        g = self.sign
        s1, c1, s2, c2 = np.sin(w * tau), np.cos(w * tau), np.sin(2 * w * tau), np.cos(2 * w * tau)
        return (self.centre[0] + a * s1, self.centre[1] + g * b * s2, a * w * c1, g * 2 * b * w * c2,
                -a * w * w * s1, -g * 4 * b * w * w * s2)

    def _square(self, tau):
        h, rc = self.side / 2, self.corner
        straight = self.side - 2 * rc
        seg = [straight / 2, math.pi / 2 * rc, straight, math.pi / 2 * rc, straight, math.pi / 2 * rc,
               straight, math.pi / 2 * rc, straight / 2]
        lap = sum(seg)
        v = lap / self.period
        s = np.mod(v * tau, lap)
        x, y = np.empty_like(s), np.empty_like(s)
        tx, ty = np.empty_like(s), np.empty_like(s)
        kappa = np.zeros_like(s)        # the path's curvature (1/m), towards its inside
        # counter-clockwise from the middle of the right side: up, corner, left, corner, down, ...
        edges = np.cumsum([0.0] + seg)
        starts = [(h, 0.0), (h, h - rc), (h - rc, h), (-h + rc, h), (-h, h - rc), (-h, -h + rc),
                  (-h + rc, -h), (h - rc, -h), (h, -h + rc)]
        dirs = [(0, 1), None, (-1, 0), None, (0, -1), None, (1, 0), None, (0, 1)]
        centres = {1: (h - rc, h - rc), 3: (-h + rc, h - rc), 5: (-h + rc, -h + rc), 7: (h - rc, -h + rc)}
        for i in range(len(seg)):
            sel = (s >= edges[i]) & (s < edges[i + 1]) if i < len(seg) - 1 else s >= edges[i]
            d = s[sel] - edges[i]
            if dirs[i] is not None:
                x[sel] = starts[i][0] + dirs[i][0] * d
                y[sel] = starts[i][1] + dirs[i][1] * d
                tx[sel], ty[sel] = dirs[i]
            else:
                cx, cy = centres[i]
                a0 = math.atan2(starts[i][1] - cy, starts[i][0] - cx)
                a = a0 + d / rc
                x[sel], y[sel] = cx + rc * np.cos(a), cy + rc * np.sin(a)
                tx[sel], ty[sel] = -np.sin(a), np.cos(a)
                kappa[sel] = 1.0 / rc
        g = self.sign
        # centripetal acceleration v²κ along the inward normal (the tangent turned left)
        nx, ny = -ty, tx
        return (self.centre[0] + x, self.centre[1] + g * y, v * tx, g * v * ty,
                v * v * kappa * nx, g * v * v * kappa * ny)

    def _spline(self):
        from scipy.interpolate import CubicSpline
        k = np.asarray(self.knots, dtype=float)
        bc = "periodic" if self.closed else ("clamped" if self.kind == "waypoints" else "not-a-knot")
        return k[0, 0], k[-1, 0], CubicSpline(k[:, 0], k[:, 1:], axis=0, bc_type=bc)

    def _waypoints(self, tau):
        t0, t1, sp = self._spline()
        tt = t0 + (np.mod(tau, t1 - t0) if self.closed else np.clip(tau, t0, t1))
        p, v, a = sp(tt), sp(tt, 1), sp(tt, 2)
        if not self.closed:   # at rest at the last point once there
            done = tau > t1
            v[done], a[done] = 0.0, 0.0
        return p[:, 0], p[:, 1], v[:, 0], v[:, 1], a[:, 0], a[:, 1]

    def _csv(self, tau):
        t0, t1, sp = self._spline()
        tt = np.clip(tau + t0, t0, t1)
        p, v, a = sp(tt), sp(tt, 1), sp(tt, 2)
        out = (tau + t0 < t0) | (tau + t0 > t1)
        v[out], a[out] = 0.0, 0.0
        return p[:, 0], p[:, 1], v[:, 0], v[:, 1], a[:, 0], a[:, 1]

    # --- what the runs and the metrics need ---------------------------------------------------------
    def table(self, duration: float, sample_time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ref_t, ref_x, ref_y): one row per controller sample over ``duration``, the table the
        compiled loops read by index."""
        n = int(round(duration / sample_time))
        t = np.arange(n + 1) * sample_time
        x, y, *_ = self.sample(t)
        return t, x, y

    def end(self) -> float | None:
        """When the path stops moving (s), or None for a periodic one."""
        if self.kind in ("circle", "figure8", "square") or self.closed:
            return None
        k = np.asarray(self.knots, dtype=float)
        return self.start + k[-1, 0] - k[0, 0]

    def describe(self) -> str:
        c = f"about ({self.centre[0] * 1e3:g}, {self.centre[1] * 1e3:g}) mm"
        turn = "" if self.sign > 0 else ", clockwise"
        if self.kind == "circle":
            return f"circle of radius {self.radius * 1e3:g} mm {c}, {self.period:g} s a lap{turn}"
        if self.kind == "figure8":
            return (f"figure-8 of ±{self.size[0] * 1e3:g} x ±{self.size[1] * 1e3:g} mm {c}, "
                    f"{self.period:g} s a lap{turn}")
        if self.kind == "square":
            return (f"square of side {self.side * 1e3:g} mm (corners {self.corner * 1e3:g} mm) {c}, "
                    f"{self.period:g} s a lap{turn}")
        if self.kind == "waypoints":
            return f"spline through {len(self.knots)} waypoints" + (f", {self.period:g} s a lap" if self.period else "")
        return f"spline through {len(self.knots)} rows of {self.source}"


def _vec2(where: str, v, *, minimum=None, maximum=None, unit="m") -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise InputError(f"{where}: expected [x, y] ({unit})")
    x, y = (check_number(f"{where}[{i}]", v[i], positive=minimum is not None and minimum > 0,
                         minimum=minimum, maximum=maximum, unit=unit) for i in range(2))
    return x, y


def path_from_dict(d: dict, where: str, reach: float, base_dir: FilePath | None = None) -> Path:
    """Build and check a :class:`Path` from a scenario's ``[reference]`` table; every point of it must
    stay within ``reach`` (m) of the plate's centre on each axis (``params.limits().reference``)."""
    kind = d.get("path")
    if kind not in KINDS:
        raise InputError(f"{where}.path: one of {', '.join(KINDS)}, got {short_text(kind)}")
    allowed = _COMMON | _KEYS[kind]
    for k in d:
        if k not in allowed:
            raise InputError(f"{where}.{short_text(k)}: unknown key for a {kind} path; allowed: {', '.join(sorted(allowed))}")
    centre = _vec2(f"{where}.centre", d.get("centre", [0.0, 0.0]), minimum=-reach, maximum=reach)
    start = check_number(f"{where}.start", d.get("start", 0.0), positive=False, minimum=0.0, maximum=3600.0, unit="s")
    periodic = kind in ("circle", "figure8", "square")
    kw: dict = {"kind": kind, "centre": centre, "start": start}
    if "ramp" in d or not periodic:
        kw["ramp"] = check_number(f"{where}.ramp", d.get("ramp", 0.0), positive=False, minimum=0.0, maximum=3600.0,
                                  unit="s")
    if "direction" in _KEYS[kind]:
        direction = d.get("direction", "ccw")
        if direction not in ("ccw", "cw"):
            raise InputError(f"{where}.direction: ccw or cw, got {short_text(direction)}")
        kw["sign"] = 1.0 if direction == "ccw" else -1.0
    if "period" in _KEYS[kind]:
        if "period" not in d:
            raise InputError(f"{where}.period: missing: the time of one lap, s")
        kw["period"] = check_number(f"{where}.period", d["period"], minimum=0.1, maximum=3600.0, unit="s")
    if kind == "circle":
        kw["radius"] = check_number(f"{where}.radius", d.get("radius"), minimum=1e-4, maximum=2 * reach, unit="m")
    elif kind == "figure8":
        kw["size"] = _vec2(f"{where}.size", d.get("size"), minimum=1e-4, maximum=2 * reach)
    elif kind == "square":
        side = check_number(f"{where}.side", d.get("side"), minimum=1e-3, maximum=4 * reach, unit="m")
        corner = check_number(f"{where}.corner", d.get("corner", side / 10), minimum=1e-4, maximum=side / 2,
                              unit="m (at most half the side)")
        kw.update(side=side, corner=corner)
    elif kind == "waypoints":
        pts = d.get("points")
        if not isinstance(pts, list) or not 2 <= len(pts) <= MAX_POINTS:
            raise InputError(f"{where}.points: expected 2 to {MAX_POINTS} [x, y] pairs (m)")
        p = np.array([_vec2(f"{where}.points[{i}]", q, minimum=-reach, maximum=reach) for i, q in enumerate(pts)])
        speed = check_number(f"{where}.speed", d.get("speed"), minimum=1e-3, maximum=10.0, unit="m/s")
        seg = np.hypot(*np.diff(p, axis=0).T)
        if np.any(seg < 1e-6):
            i = int(np.argmax(seg < 1e-6))
            raise InputError(f"{where}.points[{i + 1}]: the same point as the one before it")
        closed = d.get("closed", bool(np.allclose(p[0], p[-1])))
        if not isinstance(closed, bool):
            raise InputError(f"{where}.closed: true or false")
        if closed and not np.allclose(p[0], p[-1]):
            p = np.vstack([p, p[:1]])
            seg = np.hypot(*np.diff(p, axis=0).T)
        elif closed and len(p) < 4:
            raise InputError(f"{where}.points: a closed path needs at least three distinct points")
        t = np.concatenate([[0.0], np.cumsum(seg)]) / speed
        kw.update(knots=tuple(map(tuple, np.column_stack([t, p]))), closed=closed,
                  period=float(t[-1]) if closed else None)
    else:   # csv
        f = d.get("file")
        if not isinstance(f, str) or not f.strip():
            raise InputError(f"{where}.file: expected the path of a CSV file with columns t, x, y (s, m)")
        fp = FilePath(f) if base_dir is None or FilePath(f).is_absolute() else base_dir / f
        text = read_text_file(fp, f"{where}.file", kind="CSV")
        rows: list[list[float]] = []
        for n, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            parts = line.split(",")
            try:
                vals = [float(v) for v in parts]
            except ValueError:
                if not rows and n == 1:
                    continue      # a header line
                raise InputError(f"{where}.file: line {n} is not three numbers t, x, y") from None
            if len(vals) != 3 or not all(map(math.isfinite, vals)):
                raise InputError(f"{where}.file: line {n} is not three finite numbers t, x, y")
            rows.append(vals)
        if not 2 <= len(rows) <= 1_000_000:
            raise InputError(f"{where}.file: expected 2 to 1,000,000 rows of t, x, y")
        k = np.array(rows)
        if np.any(np.diff(k[:, 0]) <= 0):
            i = int(np.argmax(np.diff(k[:, 0]) <= 0)) + 2
            raise InputError(f"{where}.file: the times must increase; row {i} does not")
        kw.update(knots=tuple(map(tuple, k)), source=fp.name)
    if periodic and "ramp" not in d:
        kw["ramp"] = kw["period"]     # one lap from the centre out
    table = dict(d)
    if kind == "csv":
        table["file"] = str(fp.resolve())   # written back, it must be found from anywhere
    kw["toml"] = "\n".join(f"{k} = {_toml_value(v)}" for k, v in table.items())
    path = Path(**kw)
    _check_reach(path, where, reach)
    return path


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def _check_reach(path: Path, where: str, reach: float) -> None:
    """Every point of the path on the plate: sampled finely over its ramp and a whole lap after it
    (the ramp alone would see a path that has not reached its size), or over its whole length."""
    end = path.end()              # None only for a periodic path, whose period is then set
    span = path.ramp + (path.period or (end - path.start if end is not None else 0.0) or 1.0)
    t = path.start + np.linspace(0.0, span, 8001)
    x, y, *_ = path.sample(t)
    far = max(float(np.max(np.abs(x))), float(np.max(np.abs(y))))
    if far > reach + 1e-12:
        raise InputError(f"{where}: the {path.kind} reaches {far * 1e3:.1f} mm from the centre on an axis; "
                         f"at most {reach * 1e3:.1f} mm (the usable plate)")
