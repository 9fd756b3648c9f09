"""The ball's contact (``models.contact``): flight and landing in the compiled plant against closed
forms, conservation laws, the rolling model they come from, and the multibody plant."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ballplate.models import eom
from ballplate.models.constants import refresh_derived
from ballplate.models.contact import REST_SPEED, bounce, damping_ratio
from ballplate.params import default_params
from ballplate.plants import NonlinearPlant
from ballplate.plants import compiled as pc
from ballplate.plants.multibody import MultibodyPlant

P = default_params().with_overrides({"motor": {"friction_torque": 0.0}})
G = P.environment.gravity


def _plant(restitution, *, still=False, conservative=False, params=P):
    pl = NonlinearPlant(params.with_overrides({"contact": {"restitution": restitution}}))
    if still or conservative:
        rec = pl._rec
        if still:
            rec["rotor_inertia"] = 1e6          # the plate cannot move: set in the record, past any motor
        if conservative:
            for k in ("torque_constant", "back_emf_constant", "viscous_damping", "friction_torque"):
                rec[k] = 0.0                    # no armature, no friction: nothing dissipates
        refresh_derived(rec)
        pl.record = rec[0]
    return pl


def _drop(restitution, height=0.01, dt=1e-4, seconds=0.2, plant=None):
    pl = plant or _plant(restitution, still=True, conservative=True)
    pl.reset({"gap": height})
    t, gap, rate, energy = [], [], [], []
    for k in range(int(seconds / dt)):
        t.append(k * dt)
        gap.append(pl.gap())
        rate.append(pl.state[pc.S_GAP_RATE])
        energy.append(pc.mechanical_energy(pl.state, pl.record))
        pl.step((0.0, 0.0), (0.0, 0.0), dt)
    return np.array(t), np.array(gap), np.array(rate), np.array(energy)


@pytest.mark.slow
@pytest.mark.parametrize("e", [0.0, 0.5, 0.9])
def test_a_dropped_ball_follows_the_closed_form(e):
    h = 0.01
    want = bounce(h, e, G)
    t, gap, rate, energy = _drop(e, h)
    land = np.flatnonzero((rate[1:] >= 0.0) & (rate[:-1] < 0.0))[0] + 1   # the first sample after the touch
    assert t[land - 1] < want["time_to_land"] <= t[land]
    assert -rate[land - 1] == pytest.approx(want["landing_speed"] - G * (want["time_to_land"] - t[land - 1]),
                                            rel=1e-6)
    after = gap[land:]
    if e == 0.0:
        assert np.all(after == 0.0)                    # plastic: it stays
        return
    assert after.max() == pytest.approx(want["bounce_height"], rel=2e-3)
    again = land + np.flatnonzero((rate[land + 1:] >= 0.0) & (rate[land:-1] < 0.0))[0] + 1
    assert t[again] - t[land] == pytest.approx(want["bounce_time"], abs=2.5e-4)
    # Newton's law with e: the ball leaves with e times its arrival speed (the plate does not move)
    assert rate[land] == pytest.approx(e * want["landing_speed"] - G * (t[land] - want["time_to_land"]), rel=1e-3)


def test_an_elastic_bounce_conserves_energy_and_a_plastic_one_loses_the_arrival():
    h = 0.01
    _, gap, _, energy = _drop(1.0, h)
    assert np.ptp(energy) < 1e-9 * energy[0]           # through flight, landing and the flight back up
    assert gap[-1] > 0.0 or gap.max() > 0.99 * h
    _, _, _, energy0 = _drop(0.0, h)
    m = P.ball.mass
    assert energy0[0] - energy0[-1] == pytest.approx(m * G * h, rel=1e-3)   # all of m g h went into the impact


def test_flight_conserves_the_whole_mechanisms_energy():
    # a conservative mechanism swinging with the ball in the air: plate, links, couplers and the
    # flying ball exchange energy through the linkage alone
    pl = _plant(1.0, conservative=True)
    pl.reset({"gap": 0.02, "x": 0.03, "y": -0.02})
    pl.state[5], pl.state[8] = -3.0, 2.0               # the motors turning: the plate swings
    e0 = pc.mechanical_energy(pl.state, pl.record)
    for _ in range(40):
        pl.step((0.0, 0.0), (0.0, 0.0), 1e-3)
        assert pl.state[pc.S_AIR] == 1.0
    assert pc.mechanical_energy(pl.state, pl.record) == pytest.approx(e0, rel=1e-8)


def _state(rng, rec):
    s = np.zeros(pc.NS)
    s[4], s[7] = rng.uniform(-0.5, 0.5, 2)
    s[0], s[2] = rng.uniform(-0.09, 0.09, 2)
    s[5], s[8] = rng.uniform(-10, 10, 2)
    s[1], s[3] = rng.uniform(-0.5, 0.5, 2)
    s[6], s[9] = rng.uniform(-2, 2, 2)
    return s


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_landing_on_a_rolling_ball_changes_nothing(seed):
    # the landing conserves the rolling model's generalized momenta, derived apart from its mass
    # matrix: a ball that already rolls (no normal speed, the rolling spin) must come out as it went in
    rec = _plant(0.0).record
    s = _state(np.random.default_rng(seed), rec)
    pc.lift_off(s, rec)
    before = s.copy()
    pc.land(s, rec)
    assert s[pc.S_AIR] == 0.0
    np.testing.assert_allclose(s[:10], before[:10], rtol=1e-10, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), e=st.sampled_from([0.0, 0.5, 1.0]))
def test_a_landing_never_makes_energy(seed, e):
    rng = np.random.default_rng(seed)
    rec = _plant(e).record
    s = _state(rng, rec)
    pc.lift_off(s, rec)
    s[pc.S_GAP_RATE] = -rng.uniform(0.01, 2.0)                     # arriving
    s[pc.S_SPIN:pc.S_SPIN + 3] += rng.uniform(-100, 100, 3)        # with a spin of its own
    e0 = pc.mechanical_energy(s, rec)
    arrive = -s[pc.S_GAP_RATE]
    pc.land(s, rec)
    assert pc.mechanical_energy(s, rec) <= e0 + 1e-12
    if e * arrive > REST_SPEED:
        assert s[pc.S_AIR] == 1.0 and s[pc.S_GAP_RATE] == pytest.approx(e * arrive, rel=1e-12)
    else:
        assert s[pc.S_AIR] == 0.0 and s[pc.S_GAP_RATE] == 0.0


def test_lift_off_is_continuous_and_keeps_the_rolling_spin():
    rec = _plant(0.0).record
    s = _state(np.random.default_rng(3), rec)
    e_roll = pc.mechanical_energy(s, rec)
    pc.lift_off(s, rec)
    assert pc.mechanical_energy(s, rec) == pytest.approx(e_roll, rel=1e-12)   # the same motion, two models


def test_the_contact_law_is_the_same_in_mujoco():
    # the same drop in MuJoCo (its soft contact made as stiff as its step allows, models.contact)
    h = 0.01
    for e in (0.0, 0.5):
        p = P.with_overrides({"contact": {"restitution": e}})
        mb = MultibodyPlant(p)
        mb.reset({"gap": h})
        gaps = []
        for _ in range(800):
            mb.step((0.0, 0.0), (0.0, 0.0), 2.5e-4)
            gaps.append(mb.gap())
        gaps = np.array(gaps)
        land = np.flatnonzero(gaps <= 0.0)[0]
        assert (land + 1) * 2.5e-4 == pytest.approx(bounce(h, e, G)["time_to_land"], abs=5e-4)
        rebound = gaps[land:].max()
        measured = math.sqrt(max(rebound, 0.0) / h)      # the restitution a bounce of that height means
        print(f"restitution {e}: MuJoCo bounced {rebound * 1e3:.4f} mm, e = {measured:.3f}")
        # MuJoCo resolves most of an impact in one step, and bounces somewhat more than asked for
        # (models.contact: measured 0.59 for 0.5 here); asked for 0, it must not bounce
        assert e - 0.02 <= measured <= e + 0.12


def test_restitution_and_damping_ratio_are_one_relation():
    for e in (0.1, 0.5, 0.9):
        z = damping_ratio(e)
        assert math.exp(-z * math.pi / math.sqrt(1 - z * z)) == pytest.approx(e, rel=1e-12)
    assert damping_ratio(0.0) == 1.0


def test_the_flight_is_generated_from_the_flight_derivation():
    # the generated flight accelerations against the symbolic flight model, at random states
    import sympy as sm

    from ballplate.models.derivation import derive
    fv = derive(phase="flight")
    s = fv.symbols
    rec = _plant(0.0).record
    rng = np.random.default_rng(11)
    names = [n for n in rec.dtype.names if n in s]
    args = [s[n] for n in ("th_x", "th_y", "x", "y", "z", "al", "be", "w_x", "w_y", "v_x", "v_y", "v_z", "u_al",
                           "u_be", "F_x", "F_y", "tau_x", "tau_y")] + [s[n] for n in names]
    f_m = sm.lambdify(args, fv.mass_matrix, "numpy")
    f_f = sm.lambdify(args, fv.forcing, "numpy")
    for _ in range(10):
        thx, thy = rng.uniform(-0.5, 0.5, 2)
        al, be = eom.platform_angles(thx, thy, rec)
        trig = (math.sin(thx), math.cos(thx), math.sin(thy), math.cos(thy), math.sin(al), math.cos(al),
                math.sin(be), math.cos(be))
        wx, wy = rng.uniform(-8, 8, 2)
        ua, ub = eom.platform_rates(*trig, wx, wy, rec)
        x, y, vx, vy, vz = rng.uniform(-0.1, 0.1, 5)
        z = rec.ball_height + rng.uniform(0, 0.05)
        fx, fy, tx, ty = rng.uniform(-0.2, 0.2, 4)
        v = [thx, thy, x, y, z, al, be, wx, wy, vx, vy, vz, ua, ub, fx, fy, tx, ty] + [float(rec[n]) for n in names]
        want = np.linalg.solve(np.asarray(f_m(*v), float), np.asarray(f_f(*v), float).ravel())
        got, _ = eom.flight_accelerations_and_mobility(*trig, x, y, z, wx, wy, vx, vy, vz, ua, ub, fx, fy, tx, ty, rec)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
