"""The equations of motion of the whole mechanism, derived once by Kane's method (sympy.physics.mechanics).

This file is the model's documentation and its source: ``python -m ballplate.models.codegen`` derives
the equations and writes the compiled code ``ballplate/models/eom.py`` from them (numba,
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
from typing import Any

import sympy as sm
import sympy.physics.mechanics as me

from .constants import PLANT_FIELDS

P_NAMES = tuple(name for name, _, _ in PLANT_FIELDS)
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
    extra: dict[str, Any] = {}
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
