"""The equations of motion of the whole mechanism, derived once by Kane's method (sympy.physics.mechanics).

This file is the model's documentation and its source: ``python -m ballplate.models.derivation``
derives the equations and writes the compiled code ``ballplate/models/eom.py`` from them (numba,
straight-line, common subexpressions shared). Tests check that file against this derivation at
random states.

The mechanism (§IV-A, §IV-C, Fig. 3, 6-13; the same bodies as ``plants.multibody.build_mjcf``):

- N: the world, z up, origin O at the universal joint's centre.
- The universal joint: a gimbal G turned by α about -N.y (lifts the +x edge), the platform P turned
  by β about G.x (lifts the +y edge): R = R₋ᵧ(α)·Rₓ(β). The plate is a box (side S, thickness T,
  mass M_p) whose centre of mass lies ``plate_com_height`` above O along P.z.
- Per axis a motor at the shaft S_x = (L - d, 0, -l) (turning about -N.y by θ_x) or S_y = (0, L - d,
  -l) (about +N.x by θ_y); rotor inertia J and a driving link (thin rod, mass m_l, length d) to the tip
  A. A coupler (thin rod, mass m_c, length l) joins A to the platform point Q = L·P.x (or L·P.y) through
  two spherical joints: the closure |Q - A| = l is a configuration constraint, so α and β are
  dependent coordinates of θ_x, θ_y. The y coupler's top moves with α as well as β (a 3-D chain). A
  thin rod is represented exactly (mass, centre, inertia about any axis across it) by m_c/6 at each end
  and 2m_c/3 at its middle.
- The ball: a homogeneous sphere (mass m, radius r, I_b = k m r²) with its centre C at (x, y, h) in P.
  It rolls without slipping and without spinning relative to the plate about the contact normal
  (MuJoCo's condim 4 torsional friction holds that spin): with the contact point at C - r·P.z,
  no slip gives ω_B = ω_P + (-ẏ/r)·P.x + (ẋ/r)·P.y. This is a nonholonomic constraint, which Kane's
  method handles directly (the ball's orientation never enters).

Coordinates q = (θ_x, θ_y, x, y) independent, (α, β) dependent; speeds u = (ω_x, ω_y, v_x, v_y)
independent, (u_α, u_β) dependent. Loads: gravity on every mass, the push F (in the plate's axes) on
the ball's centre, the motor torques τ_x, τ_y (armature torque K_t·i less friction: the plants add
them, see ``models.friction``). The result is M(q)·u̇ = f(q, u, F, τ), six rows: four of Kane's
equations and the two acceleration constraints.

For small angles this reduces to the paper's eq. (1)-(5): ẍ = -(m g / (I_b/r² + m))·α, α = (d/L)·θ.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import sympy as sm
import sympy.physics.mechanics as me

from .constants import PLANT_FIELDS

P_NAMES = tuple(name for name, _, _ in PLANT_FIELDS)
Q_NAMES = ("th_x", "th_y", "x", "y")
U_NAMES = ("w_x", "w_y", "v_x", "v_y")
DEP_Q, DEP_U = ("al", "be"), ("u_al", "u_be")
INPUT_NAMES = ("F_x", "F_y", "tau_x", "tau_y")


@dataclass
class Derivation:
    """The symbolic result: M·u̇ = f (rows: Kane's four, then the two acceleration constraints)."""
    mass_matrix: sm.Matrix      # 6 x 6, columns (ω̇_x, ω̇_y, v̇_x, v̇_y, u̇_α, u̇_β)
    forcing: sm.Matrix          # 6 x 1
    closure: tuple[sm.Expr, sm.Expr]          # |Q - A|² - l² for x and y (zero when assembled)
    dependent_speeds: tuple[sm.Expr, sm.Expr]  # u_α, u_β in terms of the independent speeds
    energy: sm.Expr             # kinetic plus potential energy
    ball_world: tuple[sm.Expr, sm.Expr]        # the ball centre in world axes (x, y)
    normal_force: sm.Expr       # the plate's push on the ball along P.z, N (in terms of u̇: ud_* symbols)
    symbols: dict[str, sm.Symbol]
    # rolling only: the landing (see ``derive``) and the ball's spin, for the change of phase
    landing_momentum: tuple[sm.Expr, ...] = ()   # the generalized momenta of the rolling model's
    #                                              independent speeds, at pre-impact (flight) speeds
    ball_spin: tuple[sm.Expr, ...] = ()          # the rolling ball's angular velocity, world axes


def derive(*, ablate: str | None = None, phase: str = "rolling") -> Derivation:
    """Derive the equations of motion (see the module docstring).

    ``phase="flight"``: the same mechanism with the ball off the plate. Its centre C = x·P.x + y·P.y +
    z·P.z gains the coordinate z (h while it touches) and the speed v_z = ż; nothing constrains its
    spin. The ball enters as a particle: a homogeneous sphere under forces through its centre (gravity,
    the push) keeps its angular velocity in N, so its rotation decouples from everything else and the
    plants carry it as three constants (state rows ``spin_*``). Coordinates (θ_x, θ_y, x, y, z), speeds
    (ω_x, ω_y, v_x, v_y, v_z), seven rows: five of Kane's and the two acceleration constraints.

    The rolling phase also yields the landing (``landing_momentum``): a ball arriving at the plate
    (z = h, ż < 0) is an impact whose contact impulses (normal, tangential, torsional: the no-slip,
    no-spin contact of the rolling model) do no work on any motion the rolling model allows. So the
    rolling model's generalized momenta p_r = Σ m v·v_r + H·ω_r (v_r, ω_r its partial velocities, the
    dependent speeds eliminated) are the same just before and just after: M u⁺ = (p(u⁻), 0) with M the
    rolling mass matrix (its first four rows are ∂p/∂u, the last two the velocity constraints B u = 0).
    This is the perfectly plastic landing of a rough sphere (rolling re-established, restitution 0);
    the plants add the normal restitution as an impulse of the flight model (``models.contact``).

    ``ablate`` derives a deliberately wrong model, for tests that must tell it apart from the right
    one: ``"ball_rotation"`` (the ball's spin ignores the plate's rotation: ω_B = (-ẏ/r, ẋ/r, 0), the
    paper's 2-D picture, which drops the c·α̈ drag of the plate on the ball), ``"planar_y"`` (the y
    coupler's top taken in the y-z plane only, ignoring α), ``"decoupled_axes"`` (the plate turned
    about fixed x and y axes at once, as two independent ball-and-beams (Fig. 2): the universal
    joint's cross terms such as 2·m·y·α̇·β̇ vanish).
    """
    t = me.dynamicsymbols._t
    th_x, th_y, x, y, al, be = me.dynamicsymbols("th_x th_y x y al be")
    w_x, w_y, v_x, v_y, u_al, u_be = me.dynamicsymbols("w_x w_y v_x v_y u_al u_be")
    p = {n: sm.Symbol(n, real=True) for n in P_NAMES}
    F_x, F_y, tau_x, tau_y = sm.symbols(INPUT_NAMES, real=True)
    m, r, k_i, h = p["ball_mass"], p["ball_radius"], p["ball_inertia_factor"], p["ball_height"]
    big_l, d, l, g = p["lever_arm"], p["driving_link"], p["coupler"], p["gravity"]
    m_l, m_c, j_r = p["link_mass"], p["coupler_mass"], p["rotor_inertia"]
    m_p, side, thick, z_p = p["plate_mass"], p["plate_side"], p["plate_thickness"], p["plate_com_height"]

    n_frame = me.ReferenceFrame("N")
    gim = n_frame.orientnew("G", "Axis", (al, -n_frame.y))
    pf = gim.orientnew("P", "Axis", (be, gim.x))
    gim.set_ang_vel(n_frame, -u_al * n_frame.y)
    pf.set_ang_vel(gim, u_be * gim.x)
    if ablate == "decoupled_axes":
        pf.set_ang_vel(n_frame, -u_al * n_frame.y + u_be * n_frame.x)
    o = me.Point("O")
    o.set_vel(n_frame, 0)
    speeds = {th_x.diff(t): w_x, th_y.diff(t): w_y, x.diff(t): v_x, y.diff(t): v_y,
              al.diff(t): u_al, be.diff(t): u_be}

    i_b = k_i * m * r**2
    if phase == "flight":
        # the ball off the plate: its centre free in P's axes, its spin decoupled (see the docstring)
        z, v_z = me.dynamicsymbols("z v_z")
        speeds[z.diff(t)] = v_z
        c = o.locatenew("C", x * pf.x + y * pf.y + z * pf.z)
        c.set_vel(n_frame, c.pos_from(o).dt(n_frame).subs(speeds))
        ball = me.Particle("ball", c, m)
    elif phase == "rolling":
        # the ball: centre C at (x, y, h) in P, rolling without slip or spin relative to the plate
        c = o.locatenew("C", x * pf.x + y * pf.y + h * pf.z)
        c.set_vel(n_frame, c.pos_from(o).dt(n_frame).subs(speeds))
        ball_frame = me.ReferenceFrame("B")
        rolling = (-v_y / r) * pf.x + (v_x / r) * pf.y
        ball_frame.set_ang_vel(n_frame, rolling if ablate == "ball_rotation" else pf.ang_vel_in(n_frame) + rolling)
        unit = me.outer(pf.x, pf.x) + me.outer(pf.y, pf.y) + me.outer(pf.z, pf.z)  # isotropic sphere
        ball = me.RigidBody("ball", c, ball_frame, m, (i_b * unit, c))
    else:
        raise ValueError(f"phase: 'rolling' or 'flight', got {phase!r}")

    # the plate: a box with its centre of mass z_p above O
    pc = o.locatenew("Pc", z_p * pf.z)
    pc.v2pt_theory(o, n_frame, pf)
    i_xx = m_p * (side**2 + thick**2) / 12
    plate = me.RigidBody("plate", pc, pf, m_p, (me.inertia(pf, i_xx, i_xx, m_p * side**2 / 6), pc))

    # motors: rotor + driving link (thin rod) on a fixed shaft
    lx = n_frame.orientnew("Lx", "Axis", (th_x, -n_frame.y))
    lx.set_ang_vel(n_frame, -w_x * n_frame.y)
    ly = n_frame.orientnew("Ly", "Axis", (th_y, n_frame.x))
    ly.set_ang_vel(n_frame, w_y * n_frame.x)
    s_x = o.locatenew("Sx", (big_l - d) * n_frame.x - l * n_frame.z)
    s_y = o.locatenew("Sy", (big_l - d) * n_frame.y - l * n_frame.z)
    for s in (s_x, s_y):
        s.set_vel(n_frame, 0)
    a_x = s_x.locatenew("Ax", d * lx.x)
    a_y = s_y.locatenew("Ay", d * ly.y)
    gx = s_x.locatenew("Gx", d / 2 * lx.x)
    gy = s_y.locatenew("Gy", d / 2 * ly.y)
    for pt, s, fr in ((a_x, s_x, lx), (a_y, s_y, ly), (gx, s_x, lx), (gy, s_y, ly)):
        pt.v2pt_theory(s, n_frame, fr)
    j_link = j_r + m_l * d**2 / 12  # rotor plus the rod's own inertia about its centre
    link_x = me.RigidBody("link_x", gx, lx, m_l, (j_link * me.outer(n_frame.y, n_frame.y), gx))
    link_y = me.RigidBody("link_y", gy, ly, m_l, (j_link * me.outer(n_frame.x, n_frame.x), gy))

    # couplers: from A to the platform point Q, thin rods as three equivalent particles
    q_x = o.locatenew("Qx", big_l * pf.x)
    q_x.v2pt_theory(o, n_frame, pf)
    if ablate == "planar_y":
        q_y = o.locatenew("Qy", big_l * sm.cos(be) * n_frame.y + big_l * sm.sin(be) * n_frame.z)
        q_y.set_vel(n_frame, q_y.pos_from(o).dt(n_frame).subs(speeds))
    else:
        q_y = o.locatenew("Qy", big_l * pf.y)
        q_y.v2pt_theory(o, n_frame, pf)
    bodies = [ball, plate, link_x, link_y]
    for name, a, q in (("x", a_x, q_x), ("y", a_y, q_y)):
        mid = a.locatenew("M" + name, q.pos_from(a) / 2)
        mid.set_vel(n_frame, (a.vel(n_frame) + q.vel(n_frame)) / 2)
        bodies += [me.Particle("ca" + name, a, m_c / 6), me.Particle("cm" + name, mid, 2 * m_c / 3),
                   me.Particle("cq" + name, q, m_c / 6)]

    loads = [(c, F_x * pf.x + F_y * pf.y), (lx, -tau_x * n_frame.y), (ly, tau_y * n_frame.x)]
    for b in bodies:
        loads.append((b.masscenter if isinstance(b, me.RigidBody) else b.point, -b.mass * g * n_frame.z))

    closure = [sm.expand(sm.expand_trig(q.pos_from(a).magnitude()**2 - l**2)) for a, q in ((a_x, q_x), (a_y, q_y))]
    vel_cons = [sm.diff(cl, t).subs(speeds) for cl in closure]
    q_ind, u_ind = [th_x, th_y, x, y], [w_x, w_y, v_x, v_y]
    if phase == "flight":
        q_ind, u_ind = q_ind + [z], u_ind + [v_z]
    kd = [qq.diff(t) - uu for qq, uu in zip(q_ind + [al, be], u_ind + [u_al, u_be])]
    kane = me.KanesMethod(n_frame, q_ind=q_ind, u_ind=u_ind, kd_eqs=kd,
                          q_dependent=[al, be], configuration_constraints=closure,
                          u_dependent=[u_al, u_be], velocity_constraints=vel_cons)
    kane.kanes_equations(bodies, loads)
    dep = sm.solve(vel_cons, [u_al, u_be], dict=True)[0]

    energy = sum((b.kinetic_energy(n_frame) for b in bodies), sm.Integer(0))
    for b in bodies:
        pt = b.masscenter if isinstance(b, me.RigidBody) else b.point
        energy += b.mass * g * pt.pos_from(o).dot(n_frame.z)
    cw = c.pos_from(o)
    extra = {}
    if phase == "rolling":
        # the contact's normal force N: m a_C = N P.z + (tangential contact force) + F - m g N.z, along
        # P.z (the paper assumes the ball always touches the plate; N < 0 says when that stops being true)
        ud = {uu.diff(t): sm.Symbol("ud_" + str(uu.func), real=True) for uu in (w_x, w_y, v_x, v_y, u_al, u_be)}
        acc_c = c.acc(n_frame).subs(ud).subs(speeds)
        normal = m * acc_c.dot(pf.z) + m * g * n_frame.z.dot(pf.z)
        extra["symbols"] = {str(v): v for v in ud.values()}
        extra["landing_momentum"], spin_syms = _landing_momentum(bodies, ball, pf, n_frame, u_ind, [u_al, u_be],
                                                                 dep)
        extra["symbols"].update({str(v): v for v in spin_syms})
        extra["ball_spin"] = tuple(ball.frame.ang_vel_in(n_frame).dot(e) for e in (n_frame.x, n_frame.y, n_frame.z))
    else:
        normal = sm.Integer(0)     # no contact in flight
        extra["symbols"] = {}

    # dynamic symbols -> plain symbols for code generation and numeric evaluation
    plain = {f: sm.Symbol(str(f.func), real=True) for f in (th_x, th_y, x, y, al, be, w_x, w_y, v_x, v_y, u_al, u_be)}
    if phase == "flight":
        plain.update({f: sm.Symbol(str(f.func), real=True) for f in (z, v_z)})
    rep = lambda e: me.msubs(e, plain)  # noqa: E731
    syms = {**{str(k.func): v for k, v in plain.items()}, **p, "F_x": F_x, "F_y": F_y, "tau_x": tau_x,
            "tau_y": tau_y, **extra["symbols"]}
    return Derivation(mass_matrix=rep(kane.mass_matrix), forcing=rep(kane.forcing),
                      closure=(rep(closure[0]), rep(closure[1])),
                      dependent_speeds=(rep(dep[u_al]), rep(dep[u_be])), energy=rep(energy),
                      ball_world=(rep(cw.dot(n_frame.x)), rep(cw.dot(n_frame.y))),
                      normal_force=rep(normal), symbols=syms,
                      landing_momentum=tuple(rep(e) for e in extra.get("landing_momentum", ())),
                      ball_spin=tuple(rep(e) for e in extra.get("ball_spin", ())))


SPIN_NAMES = ("spin_x", "spin_y", "spin_z")   # the flying ball's angular velocity, world axes, rad/s


def _landing_momentum(bodies, ball, pf, n_frame, u_ind, u_dep, dep):
    """The rolling model's generalized momenta of its independent speeds (see ``derive``), evaluated
    at the velocities just before a landing: every body's rolling velocity, except that the ball's
    centre also moves along the plate's normal at v_z (the gap's rate) and the ball spins at its own
    angular velocity (spin_x, spin_y, spin_z in world axes). Returns (4 expressions, spin symbols)."""
    v_z = sm.Symbol("v_z", real=True)
    spin = sm.symbols(SPIN_NAMES, real=True)
    spin_pre = spin[0] * n_frame.x + spin[1] * n_frame.y + spin[2] * n_frame.z
    u_all = list(u_ind) + list(u_dep)
    momenta = []
    for uk in u_all:
        total = sm.Integer(0)
        for b in bodies:
            if isinstance(b, me.RigidBody):
                v, w = b.masscenter.vel(n_frame), b.frame.ang_vel_in(n_frame)
                v_pre, w_pre = (v + v_z * pf.z, spin_pre) if b is ball else (v, w)
                total += b.mass * v_pre.dot(v.diff(uk, n_frame)) + b.inertia[0].dot(w_pre).dot(w.diff(uk, n_frame))
            else:
                v = b.point.vel(n_frame)
                total += b.mass * v.dot(v.diff(uk, n_frame))
        momenta.append(total)
    # the dependent speeds eliminated: p̃_r = p_r + Σ_d (∂u_d/∂u_r) p_d, as Kane's rows combine them
    n_ind = len(u_ind)
    out = tuple(momenta[r] + sum(sm.diff(dep[ud], u_ind[r]) * momenta[n_ind + i] for i, ud in enumerate(u_dep))
                for r in range(n_ind))
    return out, spin


STATE_ARGS = ("th_x", "th_y", "x", "y", "al", "be", "w_x", "w_y", "v_x", "v_y", "u_al", "u_be")


def lambdified(dv: Derivation):
    """The derivation as plain numpy functions (no code generation), for checks:
    ``accelerations(state, inputs, record)`` -> u̇ (6) by a dense solve, ``closure``, ``dependent_speeds``
    with ``state`` a dict of :data:`STATE_ARGS` (dependent ones from the closure), ``inputs`` of
    :data:`INPUT_NAMES`, ``record`` a ``models.constants`` record."""
    import numpy as np
    s = dv.symbols
    args = [s[n] for n in STATE_ARGS + INPUT_NAMES + P_NAMES]
    f_m = sm.lambdify(args, dv.mass_matrix, "numpy")
    f_f = sm.lambdify(args, dv.forcing, "numpy")
    f_c = sm.lambdify(args, list(dv.closure), "numpy")
    f_d = sm.lambdify(args, list(dv.dependent_speeds), "numpy")

    def values(state, inputs, rec):
        return ([state[n] for n in STATE_ARGS] + [inputs.get(n, 0.0) for n in INPUT_NAMES]
                + [float(rec[n]) for n in P_NAMES])

    def accelerations(state, inputs, rec):
        v = values(state, inputs, rec)
        return np.linalg.solve(np.asarray(f_m(*v), float), np.asarray(f_f(*v), float).ravel())

    return {"accelerations": accelerations,
            "closure": lambda state, rec: np.asarray(f_c(*values(state, {}, rec)), float),
            "dependent_speeds": lambda state, rec: np.asarray(f_d(*values(state, {}, rec)), float)}


# --- code generation ------------------------------------------------------------------------------
def _angle_solution(expr: sm.Expr, ang: sm.Symbol) -> tuple[sm.Expr, sm.Expr, sm.Expr]:
    """A, B, C of the closure written as A cos φ + B sin φ + C = 0 (it is exactly of that form)."""
    e = sm.expand(expr)
    cs, sn = sm.Symbol("_c"), sm.Symbol("_s")
    e = e.subs({sm.cos(ang): cs, sm.sin(ang): sn})
    poly = sm.Poly(e, cs, sn)
    if poly.total_degree() > 1:
        raise ValueError("closure is not linear in cos/sin of the dependent angle")
    a_, b_, c_ = poly.coeff_monomial(cs), poly.coeff_monomial(sn), poly.coeff_monomial(1)
    return a_, b_, c_


def _printer():
    from sympy.printing.pycode import PythonCodePrinter
    return PythonCodePrinter({"fully_qualified_modules": True})


def _emit(assignments, printer, indent="    "):
    return [f"{indent}{str(name)} = {printer.doprint(expr)}" for name, expr in assignments]


def _modified_pivots(n: int, nz: set[tuple[int, int]]) -> set[int]:
    """The pivots m_k_k that the elimination (``_elimination``) updates before it inverts them."""
    nz, out = set(nz), set()
    for k in range(n):
        for i in range(k + 1, n):
            if (i, k) in nz:
                for j in range(k + 1, n):
                    if (k, j) in nz:
                        nz.add((i, j))
                        if i == j:
                            out.add(i)
    return out


def _elimination(n: int, nz: set[tuple[int, int]], rhs: list[str], indent="    ",
                 const_pivots: dict[int, str] | None = None) -> list[str]:
    """Straight-line Gaussian elimination (no pivoting: the pivots are inertias, never zero) on the
    n x n matrix named m_i_j (entries absent from ``nz`` are structural zeros) for each right-hand side
    named rhs_i; leaves the solutions in ``{rhs}_i``. Each pivot is inverted once (``v_k``) and then
    multiplied: a division costs several multiplications, and the solve had one per eliminated entry
    and per unknown and right-hand side. ``const_pivots``: pivots that depend on the parameters alone,
    whose inverse the record holds (field name), so the solve does not divide by them at all."""
    lines = []
    nz = set(nz)
    const_pivots = const_pivots or {}
    for k in range(n):
        if k in const_pivots:
            lines.append(f"{indent}v_{k} = p.{const_pivots[k]}")
        else:
            lines.append(f"{indent}v_{k} = 1.0 / m_{k}_{k}")
        for i in range(k + 1, n):
            if (i, k) not in nz:
                continue
            lines.append(f"{indent}f_{i}_{k} = m_{i}_{k} * v_{k}")
            for j in range(k + 1, n):
                if (k, j) in nz:
                    lines.append(f"{indent}m_{i}_{j} = {'m_%d_%d - ' % (i, j) if (i, j) in nz else '-'}f_{i}_{k} * m_{k}_{j}")
                    nz.add((i, j))
            for r_ in rhs:
                lines.append(f"{indent}{r_}_{i} = {r_}_{i} - f_{i}_{k} * {r_}_{k}")
    for i in reversed(range(n)):
        for r_ in rhs:
            terms = "".join(f" - m_{i}_{j} * {r_}_{j}" for j in range(i + 1, n) if (i, j) in nz)
            lines.append(f"{indent}{r_}_{i} = ({r_}_{i}{terms}) * v_{i}")
    return lines


HEADER = '''"""GENERATED by ``python -m ballplate.models.derivation`` -- do not edit; edit the derivation.

The equations of motion of ``models.derivation`` (Kane's method) as compiled straight-line code.
State: motor angles th_x, th_y (rad), ball position x, y on the plate (m), their speeds w_x, w_y
(rad/s), v_x, v_y (m/s); inputs: push F_x, F_y on the ball in plate axes (N), motor torques tau_x,
tau_y (N*m); ``p`` a record of ``models.constants.PLANT_DTYPE``.
"""

import math

import numba as nb

from ..jit import FAST, into_lockstep

# called where they are used (compiled once each), inlined into the lockstep kernels: ballplate.jit
JIT = dict(cache=True, fastmath=FAST, inline=into_lockstep)
'''


TRIG_ARGS = ("s_th_x", "c_th_x", "s_th_y", "c_th_y", "s_al", "c_al", "s_be", "c_be")


def _trig_substitution(syms: dict) -> dict:
    """sin/cos of each angle -> one symbol: the compiled code takes sines and cosines, not angles (the
    closure yields cos α, sin α with a square root, no inverse trigonometric function)."""
    sub = {}
    for ang in ("th_x", "th_y", "al", "be"):
        sub[sm.sin(syms[ang])] = sm.Symbol("s_" + ang, real=True)
        sub[sm.cos(syms[ang])] = sm.Symbol("c_" + ang, real=True)
    return sub


class _Hoist:
    """Subexpressions of the parameters alone, moved out of the equations into the record.

    The compiled functions run four times a substep for every run; a product or quotient of lengths
    and masses is the same each time. Each such CSE term becomes a derived field of the plant record
    (``DERIVED_FIELDS``, computed once per record by the generated ``derived_constants``) that the
    equations read instead of recomputing: fewer flops, and no division by a constant in the loop.
    """

    def __init__(self, params: set):
        self.params = params
        self.fields: list[str] = []
        self.lines: list[str] = []   # derived_constants' body

    def split(self, repl, prefix: str, printer):
        const, out = set(), []
        self.lines.append(f"    # {prefix}")
        for sym, e in repl:
            if e.free_symbols <= self.params | const:
                const.add(sym)
                name = f"{prefix}_{sym}"
                self.fields.append(name)
                self.lines.append(f"    {sym} = {printer.doprint(e)}")
                self.lines.append(f"    out[{name!r}] = {sym}")
                out.append((sym, sm.Symbol(f"p.{name}")))
            else:
                out.append((sym, e))
        return out, const

    def constant(self, name: str, expr_src: str):
        """One more derived field from an expression in this section's names."""
        self.fields.append(name)
        self.lines.append(f"    out[{name!r}] = {expr_src}")


def _drop_dead(lines: list[str]) -> list[str]:
    """Drop ``name = ...`` lines whose name no later line reads (a term moved into the record leaves
    its former inputs, and a pivot the record inverts leaves its entry, unread)."""
    import re
    lines = list(lines)
    assign = re.compile(r"^\s+([A-Za-z_]\w*) = ")
    while True:
        dead = None
        for i, line in enumerate(lines):
            m = assign.match(line)
            if m and not any(re.search(rf"\b{m.group(1)}\b", later) for later in lines[i + 1:]):
                dead = i
                break
        if dead is None:
            return lines
        del lines[dead]


def generate_source(dv: Derivation | None = None, fv: Derivation | None = None) -> str:
    """The source of ``models/eom.py`` from the derivation (``dv`` rolling, ``fv`` flight)."""
    dv = dv or derive()
    s = dv.symbols
    pr = _printer()
    out = [HEADER]
    # names of the plain symbols as the code reads them
    param_sub = {s[n]: sm.Symbol(f"p.{n}") for n in P_NAMES}
    hoist = _Hoist(set(param_sub.values()))
    trig = _trig_substitution(s)
    angles = {s[a] for a in ("th_x", "th_y", "al", "be")}

    def prep(e):
        e = sm.expand_trig(e).xreplace(trig).xreplace(param_sub)
        left = e.free_symbols & angles
        if left:
            raise ValueError(f"an angle is left outside sin/cos: {left}")
        return e

    # closure: α from θ_x, β from (α, θ_y), each A cos φ + B sin φ + C = 0 with φ = atan2(B, A) - ψ,
    # cos ψ = -C/√(A²+B²) = q (the branch through φ = 0 at θ = 0, see models.linkage): so
    # cos φ = (A q + B √(1-q²))/ρ and sin φ = (B q - A √(1-q²))/ρ, no inverse trigonometry
    out.append("@nb.njit(**JIT)\ndef platform_trig(s_th_x, c_th_x, s_th_y, c_th_y, p):")
    out.append('    """(sin α, cos α, sin β, cos β) of the universal joint that closes both couplers at the motor\n'
               '    angles θ (given by their sines and cosines). NaN where a coupler cannot close."""')
    for name, cl in (("al", dv.closure[0]), ("be", dv.closure[1])):
        a_, b_, c_ = _angle_solution(cl, s[name])
        repl, red = sm.cse([prep(a_), prep(b_), prep(c_)], symbols=sm.numbered_symbols(f"c{name}_"))
        repl, _ = hoist.split(repl, "trig", pr)
        out += _emit(repl, pr)
        out.append(f"    a_, b_, c_ = {pr.doprint(red[0])}, {pr.doprint(red[1])}, {pr.doprint(red[2])}")
        out.append("    ir = 1.0 / math.sqrt(a_ * a_ + b_ * b_)")
        out.append("    q = -c_ * ir")
        out.append("    r = 1.0 - q * q")
        out.append("    sq = math.sqrt(r) if r >= 0.0 else math.nan")
        out.append(f"    c_{name} = (a_ * q + b_ * sq) * ir")
        out.append(f"    s_{name} = (b_ * q - a_ * sq) * ir")
    out.append("    return s_al, c_al, s_be, c_be\n\n")
    out.append("@nb.njit(**JIT)\ndef platform_angles(th_x, th_y, p):")
    out.append('    """(α, β), rad: the universal joint\'s angles at motor angles θ (NaN past the linkage\'s reach)."""')
    out.append("    s_al, c_al, s_be, c_be = platform_trig(math.sin(th_x), math.cos(th_x), math.sin(th_y), math.cos(th_y), p)")
    out.append("    return math.atan2(s_al, c_al), math.atan2(s_be, c_be)\n\n")

    targs = ", ".join(TRIG_ARGS)
    # dependent speeds
    repl, red = sm.cse([prep(e) for e in dv.dependent_speeds], symbols=sm.numbered_symbols("d_"))
    repl, _ = hoist.split(repl, "rates", pr)
    out.append(f"@nb.njit(**JIT)\ndef platform_rates({targs}, w_x, w_y, p):")
    out.append('    """(α̇, β̇) from the motor speeds (the velocity constraints), rad/s."""')
    out += _emit(repl, pr)
    out.append(f"    return {pr.doprint(red[0])}, {pr.doprint(red[1])}\n\n")

    # mass matrix and forcing, then the solve
    mm, ff = dv.mass_matrix, dv.forcing
    n = mm.shape[0]
    entries, names, nz = [], [], set()
    for i in range(n):
        for j in range(n):
            if mm[i, j] != 0:
                entries.append(prep(mm[i, j]))
                names.append(f"m_{i}_{j}")
                nz.add((i, j))
    fnames = [f"f_{i}" for i in range(n)]
    repl, red = sm.cse(entries + [prep(ff[i]) for i in range(n)], symbols=sm.numbered_symbols("k_"))
    repl, const = hoist.split(repl, "acc", pr)
    body = _emit(repl, pr) + [f"    {nm} = {pr.doprint(e)}" for nm, e in zip(names + fnames, red)]
    # pivots of the parameters alone (the ball's m + I/r² rows), never updated by the elimination
    const_pivots = {}
    modified = _modified_pivots(n, nz)
    for nm, e in zip(names, red):
        i, j = (int(v) for v in nm.split("_")[1:])
        if i == j and i not in modified and e.free_symbols <= const | hoist.params:
            const_pivots[i] = f"acc_v_{i}"
            hoist.constant(f"acc_v_{i}", f"1.0 / ({pr.doprint(e)})")
    args = f"{targs}, x, y, w_x, w_y, v_x, v_y, u_al, u_be, F_x, F_y, tau_x, tau_y, p"
    out.append(f"@nb.njit(**JIT)\ndef accelerations({args}):")
    out.append('    """u̇ = (ω̇_x, ω̇_y, v̇_x, v̇_y, u̇_α, u̇_β): M(q)·u̇ = f(q, u, F, τ) solved (see the derivation)."""')
    ret = "    return " + ", ".join(f"f_{i}" for i in range(n))
    out += _drop_dead(body + _elimination(n, nz, ["f"], const_pivots=const_pivots) + [ret])
    out[-1] += "\n\n"
    # the response to unit motor torques (what friction needs): same matrix, unit right-hand sides
    out.append(f"@nb.njit(**JIT)\ndef accelerations_and_mobility({args}):")
    out.append('    """As ``accelerations``, plus the mobility ∂u̇/∂(τ_x, τ_y) (6 x 2, row-major)."""')
    ret = ("    return (" + ", ".join(f"f_{i}" for i in range(n)) + "), ("
           + ", ".join(f"e_{i}, g_{i}" for i in range(n)) + ")")
    out += _drop_dead(body + [f"    e_{i} = {1.0 if i == 0 else 0.0}" for i in range(n)]
                      + [f"    g_{i} = {1.0 if i == 1 else 0.0}" for i in range(n)]
                      + _elimination(n, nz, ["f", "e", "g"], const_pivots=const_pivots) + [ret])
    out[-1] += "\n\n"

    # energy, the ball in world axes, the contact's normal force
    repl, red = sm.cse([prep(dv.energy)], symbols=sm.numbered_symbols("k_"))
    out.append(f"@nb.njit(cache=True)\ndef energy({targs}, x, y, w_x, w_y, v_x, v_y, u_al, u_be, p):")
    out.append('    """Kinetic plus potential energy of the mechanism, J (potential measured from the joint centre)."""')
    out += _emit(repl, pr)
    out.append(f"    return {pr.doprint(red[0])}\n\n")
    repl, red = sm.cse([prep(e) for e in dv.ball_world], symbols=sm.numbered_symbols("k_"))
    out.append("@nb.njit(**JIT)\ndef ball_world(x, y, s_al, c_al, s_be, c_be, p):")
    out.append('    """The ball centre relative to the joint, resolved in world axes (x, y), m."""')
    out += _emit(repl, pr)
    out.append(f"    return {pr.doprint(red[0])}, {pr.doprint(red[1])}\n\n")
    repl, red = sm.cse([prep(dv.normal_force)], symbols=sm.numbered_symbols("k_"))
    out.append(f"@nb.njit(**JIT)\ndef normal_force({targs}, x, y, w_x, w_y, v_x, v_y, u_al, u_be, ud_w_x, ud_w_y, "
               "ud_v_x, ud_v_y, ud_u_al, ud_u_be, p):")
    out.append('    """The plate\'s normal force on the ball, N, from the state and u̇ (< 0: the ball would lift off)."""')
    out += _emit(repl, pr)
    out.append(f"    return {pr.doprint(red[0])}\n\n")
    out += _contact_functions(dv, fv or derive(phase="flight"), prep, hoist, pr, targs)
    # the derived fields, and the function that fills them
    out.append("#: the plant record's fields computed from the others (``models.constants`` adds them)")
    out.append("DERIVED_FIELDS = (" + "".join(f"{f!r}, " for f in hoist.fields) + ")\n\n")
    out.append("def derived_constants(p):")
    out.append('    """The values of :data:`DERIVED_FIELDS` for record ``p`` (plain Python, once per record)."""')
    out.append("    out = {}")
    out += hoist.lines
    out.append("    return out\n")
    return "\n".join(out)


def _solve(mm: sm.Matrix, rhs: dict[str, list], prep, hoist: _Hoist, pr, prefix: str) -> list[str]:
    """Straight-line code solving M·u = rhs for each named right-hand side (lists of expressions;
    a number is a constant entry), results in ``{name}_i``; CSE shared across M and every rhs."""
    n = mm.shape[0]
    entries, names, nz = [], [], set()
    for i in range(n):
        for j in range(n):
            if mm[i, j] != 0:
                entries.append(prep(mm[i, j]))
                names.append(f"m_{i}_{j}")
                nz.add((i, j))
    sym_rhs = [(f"{k}_{i}", prep(e)) for k, col in rhs.items() for i, e in enumerate(col) if not isinstance(e, float)]
    repl, red = sm.cse(entries + [e for _, e in sym_rhs], symbols=sm.numbered_symbols(f"{prefix}_"))
    repl, _ = hoist.split(repl, prefix, pr)
    body = _emit(repl, pr) + [f"    {nm} = {pr.doprint(e)}" for nm, e in zip(names + [nm for nm, _ in sym_rhs], red)]
    body += [f"    {k}_{i} = {e!r}" for k, col in rhs.items() for i, e in enumerate(col) if isinstance(e, float)]
    return body + _elimination(n, nz, list(rhs))


def _contact_functions(dv: Derivation, fv: Derivation, prep, hoist: _Hoist, pr, targs: str) -> list[str]:
    """The generated code of the flight phase and of the changes of phase (``models.contact`` uses it)."""
    out = []
    # the rolling ball's spin (world axes): the flight's initial spin at lift-off
    repl, red = sm.cse([prep(e) for e in dv.ball_spin], symbols=sm.numbered_symbols("k_"))
    out.append(f"@nb.njit(**JIT)\ndef ball_spin({targs}, v_x, v_y, u_al, u_be, p):")
    out.append('    """The rolling ball\'s angular velocity in world axes, rad/s (ω_P plus rolling, the derivation)."""')
    out += _emit(repl, pr)
    out.append("    return " + ", ".join(pr.doprint(e) for e in red) + "\n\n")
    # the landing: rolling mass matrix, right-hand side the pre-impact generalized momenta
    land_args = f"{targs}, x, y, w_x, w_y, v_x, v_y, u_al, u_be, v_z, spin_x, spin_y, spin_z, p"
    out.append(f"@nb.njit(**JIT)\ndef landing_speeds({land_args}):")
    out.append('    """Rolling speeds (ω_x, ω_y, v_x, v_y, u_α, u_β) just after a perfectly plastic landing of the ball\n'
               '    arriving with these speeds, gap rate v_z and spin (world axes): M u⁺ = (p(u⁻), 0), the derivation."""')
    rhs = {"f": list(dv.landing_momentum) + [0.0, 0.0]}
    out += _drop_dead(_solve(dv.mass_matrix, rhs, prep, hoist, pr, "ld")
                      + ["    return " + ", ".join(f"f_{i}" for i in range(6))])
    out[-1] += "\n\n"
    # the flight: accelerations and the mobility (friction), and the response to a normal impulse
    n = fv.mass_matrix.shape[0]
    fl_args = f"{targs}, x, y, z, w_x, w_y, v_x, v_y, v_z, u_al, u_be, F_x, F_y, tau_x, tau_y, p"
    out.append(f"@nb.njit(**JIT)\ndef flight_accelerations_and_mobility({fl_args}):")
    out.append('    """The ball in flight: u̇ = (ω̇_x, ω̇_y, v̇_x, v̇_y, v̇_z, u̇_α, u̇_β) and the mobility ∂u̇/∂(τ_x, τ_y)\n'
               '    (7 x 2, row-major), from the flight derivation."""')
    rhs = {"f": list(fv.forcing), "e": [1.0 if i == 0 else 0.0 for i in range(n)],
           "g": [1.0 if i == 1 else 0.0 for i in range(n)]}
    ret = ("    return (" + ", ".join(f"f_{i}" for i in range(n)) + "), ("
           + ", ".join(f"e_{i}, g_{i}" for i in range(n)) + ")")
    out += _drop_dead(_solve(fv.mass_matrix, rhs, prep, hoist, pr, "fl") + [ret])
    out[-1] += "\n\n"
    out.append(f"@nb.njit(**JIT)\ndef flight_impulse_response({targs}, x, y, z, p):")
    out.append('    """Δu of the flight model for a unit normal impulse between plate and ball (N·s): its generalized\n'
               '    impulse is 1 on v_z alone, v_z being the contact points\' normal relative speed."""')
    rhs = {"e": [1.0 if i == 4 else 0.0 for i in range(n)]}
    out += _drop_dead(_solve(fv.mass_matrix, rhs, prep, hoist, pr, "fi")
                      + ["    return " + ", ".join(f"e_{i}" for i in range(n))])
    out[-1] += "\n\n"
    repl, red = sm.cse([prep(e) for e in fv.ball_world], symbols=sm.numbered_symbols("k_"))
    out.append("@nb.njit(**JIT)\ndef flight_ball_world(x, y, z, s_al, c_al, s_be, c_be, p):")
    out.append('    """The flying ball\'s centre relative to the joint, resolved in world axes (x, y), m."""')
    out += _emit(repl, pr)
    out.append(f"    return {pr.doprint(red[0])}, {pr.doprint(red[1])}\n\n")
    repl, red = sm.cse([prep(fv.energy)], symbols=sm.numbered_symbols("k_"))
    out.append(f"@nb.njit(cache=True)\ndef flight_energy({targs}, x, y, z, w_x, w_y, v_x, v_y, v_z, u_al, u_be, p):")
    out.append('    """Kinetic plus potential energy with the ball in flight, J, less the ball\'s spin energy (constant\n'
               '    in flight: ``models.contact`` adds it)."""')
    out += _emit(repl, pr)
    out.append(f"    return {pr.doprint(red[0])}\n\n")
    return out


GENERATED = Path(__file__).with_name("eom.py")


def main() -> None:
    GENERATED.write_text(generate_source())
    print(f"wrote {GENERATED}")


if __name__ == "__main__":
    main()
