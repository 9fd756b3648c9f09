"""The three-arm plate's kinematics (``models.three_arm``): inverse (the plate's tilt -> the arms' angles,
the derivation's closure solved in its generated code ``eom_three_arm.arm_trig``) and forward (the
arms' angles -> the tilt, Gauss-Newton on the inverse). Compiled: the controller's command mixer and
both plants call them."""

from __future__ import annotations

import math

import numba as nb

from ..jit import FAST
from . import eom_three_arm as eom
from .three_arm_record import AZIMUTHS

_COS = tuple(math.cos(math.radians(a)) for a in AZIMUTHS)
_SIN = tuple(math.sin(math.radians(a)) for a in AZIMUTHS)


@nb.njit(cache=True, fastmath=FAST)
def inverse_kinematics(al, be, p):
    """The arms' angles (θ_1, θ_2, θ_3), rad, that close the pushrods at the plate's tilt (α, β): NaN where
    a rod cannot close. ``p``: a three-arm record (``models.three_arm_record``)."""
    s1, c1, s2, c2, s3, c3 = eom.arm_trig(math.sin(al), math.cos(al), math.sin(be), math.cos(be), p)
    return math.atan2(s1, c1), math.atan2(s2, c2), math.atan2(s3, c3)


@nb.njit(cache=True, fastmath=FAST)
def forward_kinematics(th1, th2, th3, p):
    """The plate's tilt (α, β), rad, at the arms' angles θ: the least-squares tilt of the three closures
    (exact where the angles are the inverse kinematics' of some tilt), by Gauss-Newton from the
    small-angle solution θ_i = (R/a)(α cos φ_i + β sin φ_i). Returns (α, β, residual rad)."""
    k = p.arm_length / p.attach_radius * 2.0 / 3.0
    al = k * (th1 * _COS[0] + th2 * _COS[1] + th3 * _COS[2])
    be = k * (th1 * _SIN[0] + th2 * _SIN[1] + th3 * _SIN[2])
    res = math.inf
    for _ in range(30):
        t1, t2, t3 = inverse_kinematics(al, be, p)
        r1, r2, r3 = t1 - th1, t2 - th2, t3 - th3
        res = math.sqrt(r1 * r1 + r2 * r2 + r3 * r3)
        if not res > 1e-14:
            break
        h = 1e-7
        a1, a2, a3 = inverse_kinematics(al + h, be, p)
        b1, b2, b3 = inverse_kinematics(al - h, be, p)
        ja = ((a1 - b1) / (2 * h), (a2 - b2) / (2 * h), (a3 - b3) / (2 * h))
        a1, a2, a3 = inverse_kinematics(al, be + h, p)
        b1, b2, b3 = inverse_kinematics(al, be - h, p)
        jb = ((a1 - b1) / (2 * h), (a2 - b2) / (2 * h), (a3 - b3) / (2 * h))
        # the normal equations of the 3 x 2 Jacobian
        aa = ja[0] * ja[0] + ja[1] * ja[1] + ja[2] * ja[2]
        ab = ja[0] * jb[0] + ja[1] * jb[1] + ja[2] * jb[2]
        bb = jb[0] * jb[0] + jb[1] * jb[1] + jb[2] * jb[2]
        ga = ja[0] * r1 + ja[1] * r2 + ja[2] * r3
        gb = jb[0] * r1 + jb[1] * r2 + jb[2] * r3
        det = aa * bb - ab * ab
        al -= (bb * ga - ab * gb) / det
        be -= (aa * gb - ab * ga) / det
    return al, be, res
