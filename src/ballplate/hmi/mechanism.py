"""The mechanism as the HMI's 3-D view draws it: base, universal joint, motors, driving links,
couplers, plate, ball and reference, placed from the same parameters and the same geometry that
build the MuJoCo model (``plants.multibody.build_mjcf``, ``models.linkage.LinkageGeometry``).

:func:`mechanism_points` is pure (SI, the MJCF's world frame: the base on z = 0, z up, the universal
joint's centre at ``PIVOT_HEIGHT``); :class:`MechanismView` turns it into ``ui.scene`` objects in mm.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

from ..models.linkage import LinkageGeometry
from ..params import Params

EXAGGERATION = 5.0   # the "tilt x5" view: 1° of tilt is hard to see on a 200 mm plate


def plate_rotation(alpha_x: float, alpha_y: float) -> np.ndarray:
    """The platform's orientation: R = Ry(-α_x)·Rx(α_y), the universal joint's α_x (about -y, lifts
    the +x edge) outside α_y (about x, lifts the +y edge), as the MJCF nests its two hinges."""
    ca, sa, cb, sb = math.cos(alpha_x), math.sin(alpha_x), math.cos(alpha_y), math.sin(alpha_y)
    ry = np.array([[ca, 0.0, -sa], [0.0, 1.0, 0.0], [sa, 0.0, ca]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cb, -sb], [0.0, sb, cb]])
    return ry @ rx


def mechanism_points(p: Params, theta_x: float, theta_y: float, alpha_x: float, alpha_y: float,
                     ball: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """Where the mechanism's joints are for motor angles θ and platform angles α (rad), in m.

    Keys: ``pivot`` (the universal joint), ``shaft_x/y`` (motor shafts), ``tip_x/y`` (driving link
    meets coupler), ``attach_x/y`` (coupler meets plate), ``R`` (the plate's rotation) and, given
    the ball's plate coordinates (m), ``ball``. The links follow θ and the plate follows α, each as
    given: a state that closes the loop (any plant's) has each coupler ``l`` long.
    """
    from ..plants.multibody import PIVOT_HEIGHT
    g = LinkageGeometry.from_params(p)
    pivot = np.array([0.0, 0.0, PIVOT_HEIGHT])
    r = plate_rotation(alpha_x, alpha_y)
    (mx, mz), big_l = g.motor_shaft, g.lever_arm
    (ax, az), (ay, azy) = g.link_tip(theta_x), g.link_tip(theta_y)
    out = {"pivot": pivot, "R": r,
           # the x motor turns about -y in the x-z plane, the y motor about +x in the y-z plane (MJCF)
           "shaft_x": pivot + [mx, 0.0, mz], "tip_x": pivot + [float(ax), 0.0, float(az)],
           "shaft_y": pivot + [0.0, mx, mz], "tip_y": pivot + [0.0, float(ay), float(azy)],
           "attach_x": pivot + r @ [big_l, 0.0, 0.0], "attach_y": pivot + r @ [0.0, big_l, 0.0]}
    if ball is not None:
        out["ball"] = pivot + r @ [ball[0], ball[1], p.platform.pivot_depth + p.ball.radius]
    return out


def segment_pose(a, b) -> tuple[list[float], list[list[float]], float]:
    """(midpoint, rotation, length) placing a cylinder (three.js: along its local y) from a to b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    length = float(np.linalg.norm(d))
    u = d / length
    c = float(u[1])                      # cos of the angle between +y and u
    if c < -1.0 + 1e-9:                  # pointing down y: half a turn about x
        rot = np.diag([1.0, -1.0, -1.0])
    else:                                # Rodrigues: the shortest turn taking +y onto u
        v = np.array([u[2], 0.0, -u[0]])   # y × u
        k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
        rot = np.eye(3) + k + k @ k / (1.0 + c)
    return ((a + b) / 2).tolist(), rot.tolist(), length


class MechanismView:
    """The mechanism in a ``ui.scene`` (mm), updated from ``LiveSim.state()``.

    The plate, ball, reference and attachment points are children of one group that turns with the
    plate; the links turn about their shafts; the couplers are placed between the link tips and the
    plate's attachment points each update (and stretched to span them).
    """

    def __init__(self, scene, p: Params):
        from ..plants import multibody as mb
        self.p = p
        self.scene = scene
        mm = 1e3
        pl, b = p.platform, p.ball
        self._last: tuple | None = None
        with scene:
            scene.box(2 * mb.BASE_HALF_SIDE * mm, 2 * mb.BASE_HALF_SIDE * mm, mb.BASE_THICKNESS * mm) \
                .move(0, 0, mb.BASE_THICKNESS / 2 * mm).material("#4b505c")
            post = mb.PIVOT_HEIGHT - mb.PEG_GAP - mb.BASE_THICKNESS
            scene.cylinder(mb.PEG_RADIUS * mm, mb.PEG_RADIUS * mm, post * mm).rotate(math.pi / 2, 0, 0) \
                .move(0, 0, (mb.BASE_THICKNESS + post / 2) * mm).material("#70757f")
            scene.sphere(mb.GIMBAL_RADIUS * mm).move(0, 0, mb.PIVOT_HEIGHT * mm).material("#333333")
            pts = mechanism_points(p, 0.0, 0.0, 0.0, 0.0)
            for axis, turn in (("x", (math.pi / 2, 0, 0)), ("y", (0, 0, math.pi / 2))):
                # the motor hub along the motor's axis: y for the x motor, x for the y motor
                scene.cylinder(mb.HUB_RADIUS * mm, mb.HUB_RADIUS * mm, 2 * mb.HUB_RADIUS * mm).rotate(*turn) \
                    .move(*(pts[f"shaft_{axis}"] * mm)).material("#222222")
            self.links = {a: scene.cylinder(mb.LINK_RADIUS * mm, mb.LINK_RADIUS * mm, 1.0).material("#c0c0cc")
                          for a in "xy"}
            self.couplers = {a: scene.cylinder(mb.COUPLER_RADIUS * mm, mb.COUPLER_RADIUS * mm, 1.0)
                             .material("#e08a2e") for a in "xy"}
            self.plate = scene.group().move(*(pts["pivot"] * mm))
            with self.plate:
                scene.box(pl.side * mm, pl.side * mm, pl.thickness * mm) \
                    .move(0, 0, (pl.pivot_depth - pl.thickness / 2) * mm).material("#7fb8e6", opacity=0.55)
                for a in (("x", (pl.lever_arm * mm, 0, 0)), ("y", (0, pl.lever_arm * mm, 0))):
                    scene.sphere(mb.LINK_RADIUS * 1.5 * mm).move(*a[1]).material("#e08a2e")
                self.ball = scene.sphere(b.radius * mm).material("#b8b8c8")
                self.ref = scene.cylinder(6, 6, 0.6).rotate(math.pi / 2, 0, 0).material("#e53935")
        self.update({"theta_x": 0.0, "theta_y": 0.0, "alpha_x": 0.0, "alpha_y": 0.0, "x": 0.0, "y": 0.0,
                     "x_ref": 0.0, "y_ref": 0.0, "ball_on_plate": True})

    def update(self, s: dict, gain: float = 1.0) -> None:
        """Place everything for state ``s``; ``gain`` multiplies every angle (the x5 view)."""
        mm = 1e3
        # what is drawn, rounded to what a few pixels show: an unchanged picture sends nothing
        key = (round(s["theta_x"] * gain, 4), round(s["theta_y"] * gain, 4), round(s["alpha_x"] * gain, 4),
               round(s["alpha_y"] * gain, 4), round(s["x"] * mm, 1), round(s["y"] * mm, 1),
               round(s["x_ref"] * mm, 1), round(s["y_ref"] * mm, 1), bool(s["ball_on_plate"]),
               round(s.get("gap", 0.0) * mm, 1))
        if key == self._last:
            return
        self._last = key
        # one message for the whole picture (NiceGUI's own batching, when this version has it):
        # ten small ones per update were 30-40 kB/s and 200 scripts a second for the browser
        with getattr(self.scene, "_batch_calls", contextlib.nullcontext)():
            self._place(key)

    def _place(self, key: tuple) -> None:
        mm, p = 1e3, self.p
        tx, ty, ax, ay = key[:4]
        pts = mechanism_points(p, tx, ty, ax, ay)
        self.plate.rotate_R(pts["R"].round(5).tolist())
        for a in "xy":
            for obj, start, end in ((self.links[a], pts[f"shaft_{a}"], pts[f"tip_{a}"]),
                                    (self.couplers[a], pts[f"tip_{a}"], pts[f"attach_{a}"])):
                mid, rot, length = segment_pose(start * mm, end * mm)
                obj.move(*(round(v, 2) for v in mid)).rotate_R([[round(v, 5) for v in row] for row in rot])
                obj.scale(1.0, round(length, 1), 1.0)
        top = p.platform.pivot_depth * mm
        # the ball in the air is drawn above the plate along its normal (the whole group turns with it)
        self.ball.move(key[4], key[5], top + p.ball.radius * mm + key[9]).visible(key[8])
        self.ref.move(key[6], key[7], top + 0.3)
