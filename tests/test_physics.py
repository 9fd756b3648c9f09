"""The physics core against independent truth: its own symbolic derivation (the generated code must be
that derivation), conservation of energy, the paper's small-angle eq. (1), the multibody plant in
MuJoCo (open loop from random states, closed loop on tests 1-6), and deliberately wrong models
(ablations) that these checks must reject."""

import math

import numpy as np
import pytest

from ballplate.errors import InputError
from ballplate.models import eom
from ballplate.models.constants import plant_records, refresh_derived
from ballplate.models.derivation import STATE_ARGS, derive, lambdified
from ballplate.params import default_params
from ballplate.plants import NonlinearPlant
from ballplate.plants import compiled as pc
from ballplate.plants.multibody import MultibodyPlant
from ballplate.sim.runner import batch_simulate, simulate
from ballplate.sim.scenario import load_scenario

P = default_params()
P0 = P.with_overrides({"motor": {"friction_torque": 0.0}})
REC = plant_records([P])[0]


@pytest.fixture(scope="module")
def truth():
    return lambdified(derive())


def _trig(thx, thy, al, be):
    return (math.sin(thx), math.cos(thx), math.sin(thy), math.cos(thy), math.sin(al), math.cos(al), math.sin(be),
            math.cos(be))


def _random_state(rng, rec=REC):
    thx, thy = rng.uniform(-0.6, 0.6, 2)
    al, be = eom.platform_angles(thx, thy, rec)
    st = {"th_x": thx, "th_y": thy, "x": rng.uniform(-0.1, 0.1), "y": rng.uniform(-0.1, 0.1), "al": al, "be": be,
          "w_x": rng.uniform(-8, 8), "w_y": rng.uniform(-8, 8), "v_x": rng.uniform(-0.5, 0.5),
          "v_y": rng.uniform(-0.5, 0.5)}
    st["u_al"], st["u_be"] = eom.platform_rates(*_trig(thx, thy, al, be), st["w_x"], st["w_y"], rec)
    return st


def test_generated_code_is_the_derivation(truth):
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(40):
        st = _random_state(rng)
        inp = {"F_x": rng.uniform(-0.5, 0.5), "F_y": rng.uniform(-0.5, 0.5), "tau_x": rng.uniform(-0.1, 0.1),
               "tau_y": rng.uniform(-0.1, 0.1)}
        # the closure holds and the dependent speeds satisfy the velocity constraints
        assert np.max(np.abs(truth["closure"](st, REC))) < 1e-15
        assert truth["dependent_speeds"](st, REC) == pytest.approx([st["u_al"], st["u_be"]], rel=1e-12, abs=1e-15)
        want = truth["accelerations"](st, inp, REC)
        got = np.array(eom.accelerations(*_trig(st["th_x"], st["th_y"], st["al"], st["be"]),
                                         *[st[n] for n in STATE_ARGS[2:4] + STATE_ARGS[6:]], inp["F_x"], inp["F_y"],
                                         inp["tau_x"], inp["tau_y"], REC))
        worst = max(worst, float(np.max(np.abs(got - want) / (np.abs(want) + 1e-9))))
    assert worst <= 1e-9


def test_small_angles_reduce_to_eq1():
    # motors too heavy to move: the plate stays at its angle, and eq. (1) is what is left
    recs = plant_records([P])
    recs[0]["rotor_inertia"] = 1e6      # beyond any motor a user may enter: set in the record itself
    refresh_derived(recs)
    rec = recs[0]
    for alpha_motor in (1e-3, -2e-3):
        al, be = eom.platform_angles(alpha_motor, 0.0, rec)
        acc = eom.accelerations(*_trig(alpha_motor, 0.0, al, be), 0.03, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, rec)
        assert acc[2] == pytest.approx(-9.80665 * math.sin(al) / 1.4, rel=1e-6)   # eq. (1), 5/7 g
        assert al == pytest.approx(0.025 / 0.1 * alpha_motor, rel=1e-3)           # eq. (2)


def _free_mechanism(gravity: float):
    # no motor torque at all (open circuit), no friction: the mechanism alone
    recs = plant_records([P])
    for k, v in (("friction_torque", 0.0), ("viscous_damping", 0.0), ("torque_constant", 0.0),
                 ("back_emf_constant", 0.0), ("gravity", gravity)):
        recs[0][k] = v                  # an ideal mechanism, past what a user may enter
    refresh_derived(recs)
    return recs[0]


def _kinetic(s, rec):
    still = s.copy()
    still[[1, 3, 5, 8]] = 0.0
    return pc.mechanical_energy(s, rec) - pc.mechanical_energy(still, rec)


@pytest.mark.parametrize("gravity, duration", [(1e-9, 10.0), (9.80665, 0.4)])
def test_energy_is_conserved_without_dissipation(gravity, duration):
    rec = _free_mechanism(gravity)
    s = np.zeros(pc.NS)
    s[0], s[1], s[2], s[3] = 0.02, 0.004, -0.01, -0.003
    s[4], s[5], s[7], s[8] = 0.05, 0.02, -0.03, -0.015
    e0 = pc.mechanical_energy(s, rec)
    drift, kinetic = 0.0, 0.0
    for _ in range(int(round(duration / 1e-3))):
        pc.plant_step(pc.NONLINEAR, s, 0.0, 0.0, 0.0, 0.0, 1e-3, 1, rec)
        drift = max(drift, abs(pc.mechanical_energy(s, rec) - e0))
        kinetic = max(kinetic, _kinetic(s, rec))
    assert np.all(np.isfinite(s)) and kinetic > 0
    assert drift <= 1e-6 * kinetic


def _open_loop(plant, volts, x0, duration):
    plant.reset(x0)
    rows = []
    for _ in range(int(round(duration / 1e-3))):
        plant.step(volts, (0.0, 0.0), 1e-3)
        rows.append((*plant.plate_position(), *plant.platform_angles()))
    return np.array(rows)


def _ablated_plant(truth_fn):
    """A plant stepping a lambdified derivation (RK4, 0.25 ms), armature circuits as in plants.compiled."""
    class Ablated:
        def __init__(self):
            self.s = None

        def reset(self, x0):
            self.s = np.zeros(10)
            self.s[0], self.s[2] = x0["x"], x0["y"]
            self.s[4], self.s[7] = x0.get("theta_x", 0.0), x0.get("theta_y", 0.0)

        def _f(self, s, v):
            al, be = eom.platform_angles(s[4], s[7], REC0)
            st = dict(zip(STATE_ARGS, (s[4], s[7], s[0], s[2], al, be, s[5], s[8], s[1], s[3], 0.0, 0.0)))
            st["u_al"], st["u_be"] = truth_fn["dependent_speeds"](st, REC0)
            tau = [REC0["torque_constant"] * s[6] - REC0["viscous_damping"] * s[5],
                   REC0["torque_constant"] * s[9] - REC0["viscous_damping"] * s[8]]
            a = truth_fn["accelerations"](st, {"tau_x": tau[0], "tau_y": tau[1]}, REC0)
            di = [(v[i] - REC0["resistance"] * s[6 + 3 * i] - REC0["back_emf_constant"] * s[5 + 3 * i])
                  / REC0["inductance"] for i in (0, 1)]
            return np.array([s[1], a[2], s[3], a[3], s[5], a[0], di[0], s[8], a[1], di[1]])

        def step(self, v, f, dt):
            h = dt / 4
            for _ in range(4):
                k1 = self._f(self.s, v)
                k2 = self._f(self.s + h / 2 * k1, v)
                k3 = self._f(self.s + h / 2 * k2, v)
                k4 = self._f(self.s + h * k3, v)
                self.s = self.s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

        def plate_position(self):
            return self.s[0], self.s[2]

        def platform_angles(self):
            return eom.platform_angles(self.s[4], self.s[7], REC0)
    return Ablated()


REC0 = plant_records([P0])[0]
# open-loop runs that exercise both axes, the plate's acceleration and the tilted y linkage
OPEN_LOOP = [((0.3, -0.25), {"x": 0.06, "y": -0.05, "theta_x": 0.3, "theta_y": -0.2}),
             ((-0.2, 0.35), {"x": -0.03, "y": 0.07, "theta_x": -0.35, "theta_y": 0.1})]
OPEN_LOOP_TOL_MM = 0.02
OPEN_LOOP_TOL_DEG = 0.01
OPEN_LOOP_S = 0.15


@pytest.fixture(scope="module")
def multibody_open_loop():
    # a fine MuJoCo step (its integrator is first order): the converged mechanism
    return [_open_loop(MultibodyPlant(P0, timestep=5e-5), v, x0, OPEN_LOOP_S) for v, x0 in OPEN_LOOP]


def _deviation(a, b):
    """The worst of ball-position and platform-angle deviation, each as a fraction of its tolerance."""
    return max(np.max(np.abs(a[:, :2] - b[:, :2])) * 1e3 / OPEN_LOOP_TOL_MM,
               math.degrees(np.max(np.abs(a[:, 2:] - b[:, 2:]))) / OPEN_LOOP_TOL_DEG)


def test_nonlinear_matches_multibody_open_loop(multibody_open_loop):
    for (v, x0), mb in zip(OPEN_LOOP, multibody_open_loop):
        nl = _open_loop(NonlinearPlant(P0), v, x0, OPEN_LOOP_S)
        assert _deviation(nl, mb) < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("ablate", ["ball_rotation", "planar_y", "decoupled_axes"])
def test_ablated_models_fail_the_same_check(multibody_open_loop, ablate):
    wrong = lambdified(derive(ablate=ablate))
    dev = max(_deviation(_open_loop(_ablated_plant(wrong), v, x0, OPEN_LOOP_S), mb)
              for (v, x0), mb in zip(OPEN_LOOP, multibody_open_loop))
    assert dev > 3.0, dev


def test_the_unablated_lambdified_model_passes(multibody_open_loop, truth):
    # the same stepping code with the right derivation: so the ablations fail for their physics alone
    (v, x0), mb = OPEN_LOOP[0], multibody_open_loop[0]
    assert _deviation(_open_loop(_ablated_plant(truth), v, x0, OPEN_LOOP_S), mb) < 1.0


# --- closed loop: nonlinear against multibody on the paper's tests ---------------------------------
def _hops(res):
    from ballplate.sim.metrics import hops
    return hops(res.t, res.col("gap"))


@pytest.mark.parametrize("name", [f"test{i}" for i in range(1, 7)])
def test_plants_agree_without_friction(name):
    # whole runs, hops and landings included (models.contact): the ball's flight is modelled in both
    sc = load_scenario(name)
    a = simulate(sc, plant="nonlinear", params=P0)
    b = simulate(sc, plant="multibody", params=P0)
    assert a.fell_at is None and b.fell_at is None and len(a.t) == len(b.t)
    ha, hb = _hops(a), _hops(b)
    assert len(ha) == len(hb)
    for x, y in zip(ha, hb):
        assert x["t_s"] == pytest.approx(y["t_s"], abs=0.005)
    dev = max(np.max(np.abs(a.col(c) - b.col(c))) for c in ("x", "y"))
    # test 3's ball is thrown 67 mm high (its last push): 2 mm there, 0.5 mm elsewhere
    assert dev < (2e-3 if name == "test3" else 0.5e-3)


@pytest.mark.parametrize("name", ["test1", "test2", "test4", "test6"])
def test_plants_agree_with_friction(name):
    sc = load_scenario(name)
    ma = simulate(sc, plant="nonlinear").metrics()
    mb = simulate(sc, plant="multibody").metrics()
    window = sc.first_event_after_start
    for ax in ("x", "y"):
        sa, sb = ma["axes"][ax]["settling_time_s"], mb["axes"][ax]["settling_time_s"]
        # "settled" in the window's last 2 % is as good as "never": both say the loop hunts
        sa, sb = (None if v is None or v > 0.98 * window else v for v in (sa, sb))
        assert (sa is None) == (sb is None)
        if sa is not None:
            assert sa == pytest.approx(sb, rel=0.05)
        ra, rb = ma["axes"][ax]["motor_ripple_deg"], mb["axes"][ax]["motor_ripple_deg"]
        assert ra == pytest.approx(rb, rel=0.2, abs=0.01)
    # the pushes' peaks, hops and all: 10 % until the first hop; after it, where the stick-slip's
    # phase at the landing decides how high the next hop goes (test 4: 0.4 against 2.4 mm), 25 %
    assert ma["ball_on_plate"] and mb["ball_on_plate"] and ma["hops"] == mb["hops"]
    first = min([h["t_s"] for h in ma["hop_list"] + mb["hop_list"]], default=math.inf)
    for da, db in zip(ma["disturbances"], mb["disturbances"], strict=True):
        rel = 0.1 if da["t_s"] + 2.0 < first else 0.25     # a push's response is over within 2 s
        assert da["peak_deviation_mm"] == pytest.approx(db["peak_deviation_mm"], rel=rel)


@pytest.mark.parametrize("name", ["test1", "test4"])
def test_friction_needs_no_regularisation(name):
    # the dry friction's only numerical parameter is the step: ten times finer moves nothing
    sc = load_scenario(name)
    fine = NonlinearPlant(P)
    fine.n_sub = lambda dt: 10
    a = simulate(sc, plant="nonlinear").metrics()
    b = simulate(sc, plant=fine).metrics()
    for ax in ("x", "y"):
        sa, sb = a["axes"][ax]["settling_time_s"], b["axes"][ax]["settling_time_s"]
        assert (sa is None) == (sb is None)
        if sa is not None:
            assert sa == pytest.approx(sb, rel=0.02)


def test_stiction_holds_and_coulomb_slips():
    # one motor, platform and ball at rest at the centre: a current whose torque stays under the
    # friction torque moves nothing (no creep); above it, the motor accelerates
    p = P.with_overrides({"motor": {"viscous_damping": 0.0}})
    rec = plant_records([p])[0]
    tf, kt, r = p.motor.friction_torque, p.motor.torque_constant, p.motor.resistance
    for frac, moves in ((0.8, False), (1.3, True)):
        s = np.zeros(pc.NS)
        v = frac * tf / kt * r      # the voltage whose stalled current gives frac * T_f
        for _ in range(500):
            pc.plant_step(pc.NONLINEAR, s, v, 0.0, 0.0, 0.0, 1e-3, 1, rec)
        if moves:
            assert s[5] > 0.5
        else:
            assert abs(s[4]) < 1e-9 and abs(s[5]) < 1e-9


# --- silent fallbacks are errors -------------------------------------------------------------------
def test_batch_refuses_plants_it_cannot_run():
    sc = load_scenario("test1")
    for bad in ("multibody", "nonlinaer"):
        with pytest.raises(InputError, match="plant"):
            batch_simulate(sc, plant=bad, duration=0.1)


def test_multibody_refuses_a_sample_time_it_cannot_keep():
    from ballplate.control import ControllerOptions
    with pytest.raises(InputError, match="sample_time"):
        simulate(load_scenario("test1"), plant="multibody", options=ControllerOptions(sample_time=1.1e-3),
                 duration=0.1)


def test_a_linkage_past_its_reach_is_a_reported_divergence():
    # beyond the coupler's reach the closure has no solution: NaN, and the run says it diverged
    assert all(math.isnan(v) for v in eom.platform_angles(2.5, 0.0, REC))
    s = np.zeros(pc.NS)
    s[4] = math.nan
    assert not pc.on_plate(s, REC)          # a state that is no number is never "on the plate"
    res = simulate(load_scenario("test1"), plant="nonlinear", initial_state={"theta_x": 2.5}, duration=0.5)
    m = res.metrics()
    assert m["stability"] == "diverged" and not m["ball_on_plate"]


@pytest.mark.slow
def test_the_compiled_equations_are_the_generators_output():
    # eom.py is generated: edited by hand or left stale after a derivation change, it is wrong physics
    from ballplate.models.codegen import GENERATED, generate_source
    assert GENERATED.read_text() == generate_source(), "run: python -m ballplate.models.codegen"
