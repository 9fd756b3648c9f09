"""The three-arm plate (Project Moab's layout), derived once by Kane's method (sympy.physics.mechanics).

This file is the second mechanism's documentation and its source: ``python -m
ballplate.models.codegen_three_arm`` derives the equations and writes ``models/eom_three_arm.py``
(numba, straight-line) from them. Tests check that file against this derivation at random states,
and its energy against its own integration.

The mechanism (the same bodies as ``plants.multibody_three_arm.build_mjcf``):

- N: the world, z up, origin O at the plate's central joint.
- The central joint holds the plate's centre and lets it tilt about two axes (a ball joint whose
  yaw is held: with three pushrods on spherical ends the yaw would be free to first order). It is
  written as the universal joint of ``models.derivation``: a gimbal G turned by α about -N.y (lifts
  the +x edge), the plate P turned by β about G.x (lifts the +y edge). The plate is a disc (diameter
  ``plate_side``, thickness, mass ``plate_mass``), its centre of mass ``plate_com_height`` above O.
- Three arms at azimuths φ_i = 0°, 120°, 240° (arm 0 under the +x edge; e_i = cos φ_i N.x + sin φ_i N.y,
  t_i = -sin φ_i N.x + cos φ_i N.y). Arm i turns by θ_i about -t_i on a fixed shaft at
  S_i = (R - a)·e_i - l·N.z (R the rods' radius on the plate, a the arm, l the rod), so its tip
  A_i = S_i + a (cos θ_i e_i + sin θ_i N.z) rises with θ_i; the arm is a thin rod (mass m_a, length a)
  on the servo's geared rotor (inertia J about the shaft).
- A pushrod of length l on two spherical joints from A_i to the plate point Q_i = R (cos φ_i P.x +
  sin φ_i P.y); massless (a hobby rig's rods weigh a gram against a plate of hundreds: ``rod`` adds no
  body). The closure |Q_i - A_i| = l is a configuration constraint: the three arm angles are
  dependent coordinates of (α, β). At α = β = 0 the arms are level and the rods vertical.
- The ball: as in ``models.derivation`` (centre at (x, y, h) in P, rolling without slip or spin
  relative to the plate), with its own inertia factor (a ping-pong ball is a thin shell: 2/3).

Coordinates q = (α, β, x, y) independent, (θ_1, θ_2, θ_3) dependent; speeds u = (u_α, u_β, v_x, v_y)
independent, (w_1, w_2, w_3) dependent. Loads: gravity on every mass, the push F (plate axes) on the
ball's centre, the arms' torques τ_i (each about its own shaft, + lifting its tip). The result is
M(q)·u̇ = f(q, u, F, τ), seven rows: four of Kane's equations and the three acceleration constraints.

Inverse kinematics (tilt → arm angles) is the closure solved for θ_i (``arm_trig`` of the generated
code: A cos θ + B sin θ + C = 0, the branch through θ = 0 at the level plate); forward kinematics
(arm angles → tilt) is :func:`forward_kinematics`, Newton on the three closures.

For small angles: ẍ = -(g/(1 + k))·α, k the ball's inertia factor, and θ_i ≈ (R/a)(α cos φ_i + β sin φ_i).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sm
import sympy.physics.mechanics as me

from .three_arm_record import ARMS, AZIMUTHS, THREE_ARM_FIELDS

P_NAMES = tuple(name for name, _, _ in THREE_ARM_FIELDS)
STATE_ARGS = ("al", "be", "x", "y", "th_1", "th_2", "th_3", "u_al", "u_be", "v_x", "v_y", "w_1", "w_2", "w_3")
INPUT_NAMES = ("F_x", "F_y", "tau_1", "tau_2", "tau_3")
ARM_NAMES = tuple(f"th_{i + 1}" for i in range(ARMS))


@dataclass
class Derivation:
    """The symbolic result: M·u̇ = f (rows: Kane's four, then the three acceleration constraints)."""
    mass_matrix: sm.Matrix      # 7 x 7, columns (u̇_α, u̇_β, v̇_x, v̇_y, ẇ_1, ẇ_2, ẇ_3)
    forcing: sm.Matrix          # 7 x 1
    closure: tuple[sm.Expr, ...]            # |Q_i - A_i|² - l², zero when assembled
    dependent_speeds: tuple[sm.Expr, ...]   # w_i in terms of the independent speeds
    energy: sm.Expr
    ball_world: tuple[sm.Expr, sm.Expr]
    normal_force: sm.Expr       # the plate's push on the ball along P.z (in terms of ud_* symbols)
    symbols: dict[str, sm.Symbol]
    # rolling only: the landing's momenta and the ball's spin (``models.derivation``'s, the same laws)
    landing_momentum: tuple[sm.Expr, ...] = ()
    ball_spin: tuple[sm.Expr, ...] = ()


def derive(phase: str = "rolling") -> Derivation:
    """Derive the three-arm plate's equations of motion (see the module docstring).

    ``phase="flight"``: the ball off the plate, as ``models.derivation.derive``'s flight phase: its
    centre C = x·P.x + y·P.y + z·P.z gains the coordinate z and the speed v_z, and it enters as a
    particle (its spin decoupled, carried by the plants); eight rows. The rolling phase also yields the
    landing's generalized momenta (``landing_momentum``: the perfectly plastic landing of a rough
    sphere, ``models.derivation._landing_momentum``) and the rolling ball's spin."""
    t = me.dynamicsymbols._t
    al, be, x, y = me.dynamicsymbols("al be x y")
    u_al, u_be, v_x, v_y = me.dynamicsymbols("u_al u_be v_x v_y")
    th = me.dynamicsymbols("th_1 th_2 th_3")
    w = me.dynamicsymbols("w_1 w_2 w_3")
    p = {n: sm.Symbol(n, real=True) for n in P_NAMES}
    F_x, F_y = sm.symbols("F_x F_y", real=True)
    tau = sm.symbols("tau_1 tau_2 tau_3", real=True)
    m, r, k_i, h = p["ball_mass"], p["ball_radius"], p["ball_inertia_factor"], p["ball_height"]
    big_r, a, l, g = p["attach_radius"], p["arm_length"], p["rod_length"], p["gravity"]
    m_a, j_r = p["arm_mass"], p["rotor_inertia"]
    m_p, side, thick, z_p = p["plate_mass"], p["plate_side"], p["plate_thickness"], p["plate_com_height"]

    n_frame = me.ReferenceFrame("N")
    gim = n_frame.orientnew("G", "Axis", (al, -n_frame.y))
    pf = gim.orientnew("P", "Axis", (be, gim.x))
    gim.set_ang_vel(n_frame, -u_al * n_frame.y)
    pf.set_ang_vel(gim, u_be * gim.x)
    o = me.Point("O")
    o.set_vel(n_frame, 0)
    speeds = {al.diff(t): u_al, be.diff(t): u_be, x.diff(t): v_x, y.diff(t): v_y}
    speeds.update({th[i].diff(t): w[i] for i in range(ARMS)})

    if phase == "flight":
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
        ball_frame.set_ang_vel(n_frame, pf.ang_vel_in(n_frame) + (-v_y / r) * pf.x + (v_x / r) * pf.y)
        unit = me.outer(pf.x, pf.x) + me.outer(pf.y, pf.y) + me.outer(pf.z, pf.z)
        ball = me.RigidBody("ball", c, ball_frame, m, (k_i * m * r**2 * unit, c))
    else:
        raise ValueError(f"phase: 'rolling' or 'flight', got {phase!r}")

    # the plate: a disc, its centre of mass z_p above O
    pc = o.locatenew("Pc", z_p * pf.z)
    pc.v2pt_theory(o, n_frame, pf)
    rad = side / 2
    i_xx = m_p * (3 * rad**2 + thick**2) / 12
    plate = me.RigidBody("plate", pc, pf, m_p, (me.inertia(pf, i_xx, i_xx, m_p * rad**2 / 2), pc))

    bodies = [ball, plate]
    loads = [(c, F_x * pf.x + F_y * pf.y)]
    closure = []
    j_arm = j_r + m_a * a**2 / 12      # rotor plus the arm's own inertia about its centre
    for i, phi in enumerate(AZIMUTHS):
        cph, sph = sm.cos(sm.pi * phi / 180), sm.sin(sm.pi * phi / 180)
        e_i = cph * n_frame.x + sph * n_frame.y
        t_i = -sph * n_frame.x + cph * n_frame.y
        arm = n_frame.orientnew(f"A{i + 1}", "Axis", (th[i], -t_i))
        arm.set_ang_vel(n_frame, -w[i] * t_i)
        shaft = o.locatenew(f"S{i + 1}", (big_r - a) * e_i - l * n_frame.z)
        shaft.set_vel(n_frame, 0)
        reach = sm.cos(th[i]) * e_i + sm.sin(th[i]) * n_frame.z      # = arm's image of e_i
        tip = shaft.locatenew(f"T{i + 1}", a * reach)
        mid = shaft.locatenew(f"M{i + 1}", a / 2 * reach)
        for pt in (tip, mid):
            pt.set_vel(n_frame, pt.pos_from(o).dt(n_frame).subs(speeds))
        bodies.append(me.RigidBody(f"arm_{i + 1}", mid, arm, m_a, (j_arm * me.outer(t_i, t_i), mid)))
        loads.append((arm, -tau[i] * t_i))
        q_i = o.locatenew(f"Q{i + 1}", big_r * (cph * pf.x + sph * pf.y))
        gap2 = sm.expand(sm.expand_trig(q_i.pos_from(tip).magnitude()**2 - l**2))
        # sin² + cos² of the arm's angle is 1: the closure is then linear in its cos and sin (the IK's form)
        closure.append(sm.expand(gap2.subs(sm.sin(th[i])**2, 1 - sm.cos(th[i])**2)))
    def centre(b):
        return b.masscenter if isinstance(b, me.RigidBody) else b.point

    for b in bodies:
        loads.append((centre(b), -b.mass * g * n_frame.z))

    vel_cons = [sm.diff(cl, t).subs(speeds) for cl in closure]
    q_ind, u_ind = [al, be, x, y], [u_al, u_be, v_x, v_y]
    if phase == "flight":
        q_ind, u_ind = q_ind + [z], u_ind + [v_z]
    kd = [qq.diff(t) - uu for qq, uu in zip(q_ind + list(th), u_ind + list(w))]
    kane = me.KanesMethod(n_frame, q_ind=q_ind, u_ind=u_ind, kd_eqs=kd, q_dependent=list(th),
                          configuration_constraints=closure, u_dependent=list(w), velocity_constraints=vel_cons)
    kane.kanes_equations(bodies, loads)
    # each velocity constraint holds one dependent speed: w_i = -(∂c_i/∂α u_α + ∂c_i/∂β u_β)/(∂c_i/∂θ_i)
    dep = {w[i]: sm.solve(vel_cons[i], w[i])[0] for i in range(ARMS)}

    energy = sum((b.kinetic_energy(n_frame) for b in bodies), sm.Integer(0))
    for b in bodies:
        energy += b.mass * g * centre(b).pos_from(o).dot(n_frame.z)
    extra: dict = {"symbols": {}}
    if phase == "rolling":
        ud = {uu.diff(t): sm.Symbol("ud_" + str(uu.func), real=True) for uu in u_ind + list(w)}
        acc_c = c.acc(n_frame).subs(ud).subs(speeds)
        normal = m * acc_c.dot(pf.z) + m * g * n_frame.z.dot(pf.z)
        extra["symbols"] = {str(v): v for v in ud.values()}
        from .derivation import _landing_momentum
        extra["landing_momentum"], spin_syms = _landing_momentum(bodies, ball, pf, n_frame, u_ind, list(w), dep)
        extra["symbols"].update({str(v): v for v in spin_syms})
        extra["ball_spin"] = tuple(ball.frame.ang_vel_in(n_frame).dot(e) for e in (n_frame.x, n_frame.y, n_frame.z))
    else:
        normal = sm.Integer(0)

    funcs = [al, be, x, y, *th, u_al, u_be, v_x, v_y, *w] + ([z, v_z] if phase == "flight" else [])
    plain = {f: sm.Symbol(str(f.func), real=True) for f in funcs}
    rep = lambda e: me.msubs(e, plain)  # noqa: E731
    syms = {**{str(k.func): v for k, v in plain.items()}, **p, "F_x": F_x, "F_y": F_y,
            **{str(v): v for v in tau}, **extra["symbols"]}
    cw = c.pos_from(o)
    return Derivation(mass_matrix=rep(kane.mass_matrix), forcing=rep(kane.forcing),
                      closure=tuple(rep(cl) for cl in closure),
                      dependent_speeds=tuple(rep(dep[w[i]]) for i in range(ARMS)), energy=rep(energy),
                      ball_world=(rep(cw.dot(n_frame.x)), rep(cw.dot(n_frame.y))), normal_force=rep(normal),
                      symbols=syms, landing_momentum=tuple(rep(e) for e in extra.get("landing_momentum", ())),
                      ball_spin=tuple(rep(e) for e in extra.get("ball_spin", ())))


def lambdified(dv: Derivation):
    """The derivation as numpy functions, for checks: ``accelerations(state, inputs, record)`` -> u̇ (7)
    by a dense solve, ``closure(state, record)``, ``dependent_speeds(state, record)``, ``energy``; ``state``
    a dict of :data:`STATE_ARGS`, ``inputs`` of :data:`INPUT_NAMES`, ``record`` a three-arm record."""
    import numpy as np
    s = dv.symbols
    args = [s[n] for n in STATE_ARGS + INPUT_NAMES + P_NAMES]
    f_m = sm.lambdify(args, dv.mass_matrix, "numpy")
    f_f = sm.lambdify(args, dv.forcing, "numpy")
    f_c = sm.lambdify(args, list(dv.closure), "numpy")
    f_d = sm.lambdify(args, list(dv.dependent_speeds), "numpy")
    f_e = sm.lambdify(args, dv.energy, "numpy")

    def values(state, inputs, rec):
        return ([state[n] for n in STATE_ARGS] + [inputs.get(n, 0.0) for n in INPUT_NAMES]
                + [float(rec[n]) for n in P_NAMES])

    return {"accelerations": lambda st, inp, rec: np.linalg.solve(np.asarray(f_m(*values(st, inp, rec)), float),
                                                                  np.asarray(f_f(*values(st, inp, rec)), float).ravel()),
            "closure": lambda st, rec: np.asarray(f_c(*values(st, {}, rec)), float),
            "dependent_speeds": lambda st, rec: np.asarray(f_d(*values(st, {}, rec)), float),
            "energy": lambda st, rec: float(f_e(*values(st, {}, rec)))}
