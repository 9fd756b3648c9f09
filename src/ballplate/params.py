"""Physical parameters of the platform: Table I, Table II and the C23 datasheet (appendix).

Everything here is SI (m, kg, s, rad, V, A, ohm, H). Values are frozen dataclasses; a TOML file may
override any subset (``load_params``). Every field is checked where it enters: a typo'd key, a
wrong type, NaN or a non-positive length/mass is refused with a message naming the field.

Datasheet presets are kept in the datasheet's own units (oz-in, V/KRPM, g·cm², mH) and converted by
``ballplate.datasheet``, so the conversion is code that is tested, not numbers typed twice.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from .datasheet import (
    DATASHEET,
    MOTOR_PRESETS,
    PAPER_MOTOR,
    g_cm2_to_kg_m2,
    oz_in_per_amp_to_nm_per_amp,
    oz_in_per_krpm_to_nm_s_per_rad,
    oz_in_to_nm,
    v_per_krpm_to_v_s_per_rad,
)
from .errors import InputError


def _num(unit: str, doc: str, *, positive: bool = True, minimum: float | None = None,
         maximum: float | None = None, **kw) -> Any:
    return field(metadata={"unit": unit, "doc": doc, "positive": positive, "min": minimum,
                           "max": maximum}, **kw)


@dataclass(frozen=True)
class Ball:
    """The steel ball (Table I)."""
    radius: float = _num("m", "ball radius (Table I: r = 10 mm)", minimum=0.001, maximum=0.1)
    mass: float = _num("kg", "ball mass (Table I: 32.882 g, steel)", minimum=0.0001, maximum=10.0)
    inertia_factor: float = _num("-", "I_b / (m r^2); 2/5 for a solid sphere, which gives 5/7 in eq. (4)",
                                 maximum=1.0)


@dataclass(frozen=True)
class Platform:
    """The glass platform on its universal joint (Table I, §IV-A)."""
    side: float = _num("m", "edge of the square plate (§IV-A: 200 x 200 mm)", minimum=0.02, maximum=2.0)
    mass: float = _num("kg", "platform mass (Table I: 501.93 g, glass)", minimum=0.001, maximum=100.0)
    lever_arm: float = _num("m", "L: pivot to coupler joint (Table I: L = 100 mm)", minimum=0.005, maximum=1.5)
    thickness: float = _num("m", "plate thickness (501.93 g of glass at 2500 kg/m^3 over 200x200 mm)", minimum=0.0001, maximum=0.1)
    pivot_depth: float = _num("m", "tilt axes below the plate's top surface (the ball centre sits radius + this above them)",
                              positive=False, minimum=0.0, maximum=0.2)


@dataclass(frozen=True)
class Linkage:
    """Driving link and coupler of each axis (Table I, Fig. 3)."""
    driving_link: float = _num("m", "d: motor shaft to coupler joint (Table I: d = 25 mm)", minimum=0.001, maximum=1.0)
    coupler: float = _num("m", "l: coupler length (Table I: l = 31 mm)", minimum=0.001, maximum=1.0)
    driving_link_mass: float = _num("kg", "driving link mass (Table I: 1.136 g)", minimum=1e-06, maximum=10.0)
    coupler_mass: float = _num("kg", "coupler mass (Table I: 0.733 g)", minimum=1e-06, maximum=10.0)
    max_motor_angle: float = _num("rad", "limit on the outer loop's output theta_ref; 30 deg keeps the loaded "
                                  "inner loop's overshoot clear of the linkage's toggle at 65.8 deg",
                                  maximum=math.pi / 2)


@dataclass(frozen=True)
class Motor:
    """A permanent-magnet DC motor (Table II, datasheet), SI units."""
    name: str = field(metadata={"unit": "", "doc": "datasheet preset this motor came from"})
    resistance: float = _num("ohm", "armature resistance R", minimum=0.001, maximum=1000.0)
    inductance: float = _num("H", "armature inductance L_a", minimum=1e-06, maximum=1.0)
    torque_constant: float = _num("N*m/A", "torque sensitivity K_t", minimum=0.0001, maximum=10.0)
    back_emf_constant: float = _num("V*s/rad", "back-EMF constant K_b", minimum=0.0001, maximum=10.0)
    rotor_inertia: float = _num("kg*m^2", "rotor inertia J", minimum=1e-09, maximum=1.0)
    viscous_damping: float = _num("N*m*s/rad", "viscous damping b", positive=False, minimum=0.0, maximum=10.0)
    friction_torque: float = _num("N*m", "dry friction torque: Coulomb while turning, stiction (breakaway) at rest",
                                  positive=False, minimum=0.0, maximum=10.0)
    supply_voltage: float = _num("V", "supply voltage (the saturation of the inner loop's output)", minimum=0.1, maximum=1000.0)
    rated_current: float = _num("A", "rated current (datasheet)", minimum=0.001, maximum=1000.0)


@dataclass(frozen=True)
class IdentifiedMotor:
    """The paper's identified first-order motor model K/(s + p), eq. (23)/(24)."""
    gain: float = _num("rad/s^2/V", "numerator K of theta/V = K / (s (s + p)) (eq. 23: 1796)", minimum=1.0, maximum=1000000.0)
    pole: float = _num("1/s", "pole p (eq. 23: 61.41)", minimum=0.01, maximum=100000.0)


SENSOR_FRAMES = ("world", "platform")


@dataclass(frozen=True)
class Sensor:
    """The ball-position sensor (the paper's Transform Sensor between platform and ball).

    ``frame = "world"``: the platform-to-ball translation resolved in world axes, Simscape's default
    measurement frame; ``"platform"``: resolved in the platform's own axes (a touch panel's reading).
    """
    frame: str = field(metadata={"unit": "", "doc": "axes the ball position is resolved in: world | platform"})
    touch_noise: float = _num("m", "resistive touch panel: white noise on each axis, standard deviation (0: ideal)",
                              positive=False, minimum=0.0, maximum=0.01, default=0.0)
    touch_resolution: float = _num("m", "touch panel quantisation step of the reported position (0: ideal)",
                                   positive=False, minimum=0.0, maximum=0.01, default=0.0)
    touch_rate: float = _num("Hz", "touch panel sample rate: a new reading every 1/rate s, held between "
                             "(0: a reading at every controller sample)",
                             positive=False, minimum=0.0, maximum=100000.0, default=0.0)
    encoder_counts: float = _num("counts/rev", "motor-angle encoder, counts per revolution (0: ideal)",
                                 positive=False, minimum=0.0, maximum=1e9, default=0.0)
    seed: float = _num("-", "seed of the sensor noise (a run's noise is a function of it and the frame)",
                       positive=False, minimum=0.0, maximum=2.0**53, default=0.0)
    touch_dropout: float = _num("-", "touch panel: probability that a reading is missing, per reading (one every "
                                "controller sample when touch_rate is 0: 0.05 at 1 kHz is 50 a second; the raw loop "
                                "holds the last reading)", positive=False, minimum=0.0, maximum=1.0, default=0.0)
    touch_spike: float = _num("-", "touch panel: probability that a reading is a spike, a point anywhere on the "
                              "plate (uniform)", positive=False, minimum=0.0, maximum=1.0, default=0.0)
    touch_bounce: float = _num("-", "touch panel: probability that a reading bounces, a point on the way from the "
                               "ball to the panel's centre (uniform along it: a contact making or breaking)",
                               positive=False, minimum=0.0, maximum=1.0, default=0.0)


PIVOT_HEIGHT = 0.08   # m, the scene's floor to the universal joint's centre (not in Table I; it changes nothing
                      # dynamic: where the MJCF puts the mechanism and the camera sees it)
CAMERA_MAX_LATENCY = 10   # frames: the controller's memory holds this many past frames
CAMERA_MODES = ("model", "rendered")
ESTIMATOR_KINDS = ("none", "kalman", "kalman-ca")


@dataclass(frozen=True)
class Camera:
    """A camera over the plate in place of the touch panel (off by default: frame_rate 0).

    It takes a frame every 1/frame_rate s, reports the ball's position rounded to the pixel, and the
    controller receives each frame ``latency_frames`` frames after it was taken (exposure, transfer and
    image processing).
    """
    frame_rate: float = _num("Hz", "frames per second (0: no camera, the touch panel measures)",
                             positive=False, minimum=0.0, maximum=10000.0, default=0.0)
    latency_frames: float = _num("frames", f"whole frames between taking a frame and the controller reading it "
                                 f"(0 to {CAMERA_MAX_LATENCY})", positive=False, minimum=0.0,
                                 maximum=float(CAMERA_MAX_LATENCY), default=0.0)
    pixel: float = _num("m", "the plate's length per pixel: the reported position is rounded to it (0: exact)",
                        positive=False, minimum=0.0, maximum=0.01, default=0.0)
    # mode "rendered" (sense.camera): the frames are images of the MuJoCo scene, and a detector finds the ball
    mode: str = field(default="model", metadata={"unit": "", "choices": CAMERA_MODES,
                      "doc": "model: the position rounded to `pixel`; rendered: MuJoCo renders each frame and a "
                             "colour detector finds the ball (simulate: the multibody plant's scene, or a compiled "
                             "plant's state posed in it)"})
    resolution: tuple = field(default=(256, 256), metadata={"unit": "px", "pair": True,
                              "doc": "rendered frames' width and height, pixels (16 to 2048)"})
    height: float = _num("m", "rendered: the camera's centre above the plate's top surface at level", minimum=0.05,
                         maximum=5.0, default=0.45)
    fovy_deg: float = _num("deg", "rendered: the lens's vertical field of view", minimum=1.0, maximum=150.0,
                           default=30.0)
    mount_x: float = _num("m", "rendered: where the camera really is, off the nominal (over the pivot) along x",
                          positive=False, minimum=-0.5, maximum=0.5, default=0.0)
    mount_y: float = _num("m", "rendered: the camera's mounting error along y", positive=False, minimum=-0.5,
                          maximum=0.5, default=0.0)
    mount_z: float = _num("m", "rendered: the camera's mounting error in height", positive=False, minimum=-0.5,
                          maximum=0.5, default=0.0)
    mount_roll_deg: float = _num("deg", "rendered: the camera's mounting error, a rotation about x", positive=False,
                                 minimum=-20.0, maximum=20.0, default=0.0)
    mount_pitch_deg: float = _num("deg", "rendered: the mounting error, a rotation about y", positive=False,
                                  minimum=-20.0, maximum=20.0, default=0.0)
    mount_yaw_deg: float = _num("deg", "rendered: the mounting error, a rotation about z", positive=False,
                                minimum=-180.0, maximum=180.0, default=0.0)
    k1: float = _num("-", "rendered: the lens's radial distortion, r^2 term (OpenCV's k1)", positive=False,
                     minimum=-1.0, maximum=1.0, default=0.0)
    k2: float = _num("-", "rendered: radial distortion, r^4 term (OpenCV's k2)", positive=False, minimum=-1.0,
                     maximum=1.0, default=0.0)
    exposure: float = _num("s", "rendered: exposure time; the frame is the mean of sub_frames renders over it "
                           "(motion blur; 0: an instant)", positive=False, minimum=0.0, maximum=0.1, default=0.004)
    sub_frames: float = _num("-", "rendered: renders averaged over the exposure", minimum=1.0, maximum=16.0,
                             default=3.0)
    noise: float = _num("DN", "rendered: sensor noise, standard deviation in 8-bit levels", positive=False,
                        minimum=0.0, maximum=100.0, default=2.0)
    light: float = _num("-", "rendered: lighting level (1: the scene's lights as built)", minimum=0.05,
                        maximum=4.0, default=1.0)
    cast_r: float = _num("-", "rendered: colour cast, the red channel's gain", minimum=0.0, maximum=4.0,
                         default=1.0)
    cast_g: float = _num("-", "rendered: colour cast, the green channel's gain", minimum=0.0, maximum=4.0,
                         default=1.0)
    cast_b: float = _num("-", "rendered: colour cast, the blue channel's gain", minimum=0.0, maximum=4.0,
                         default=1.0)


@dataclass(frozen=True)
class Detector:
    """The ball detector of rendered frames (``sense.detect``): an HSV colour threshold (OpenCV's scales:
    hue 0-180, saturation and value 0-255), the largest blob of about the ball's size, its centroid.
    ``ballplate calibrate colour`` picks the thresholds from frames."""
    hue_min: float = _num("-", "lowest hue of the ball (OpenCV 0-180; the ball is orange, about 10)", positive=False,
                          minimum=0.0, maximum=180.0, default=0.0)
    hue_max: float = _num("-", "highest hue of the ball", positive=False, minimum=0.0, maximum=180.0, default=25.0)
    sat_min: float = _num("-", "lowest saturation (0-255)", positive=False, minimum=0.0, maximum=255.0, default=120.0)
    val_min: float = _num("-", "lowest value, brightness (0-255; low enough for the ball's shaded rim: cut off, it "
                          "pulls the centroid to the lit side)", positive=False, minimum=0.0, maximum=255.0,
                          default=30.0)
    min_area: float = _num("-", "smallest blob accepted, as a fraction of the ball's expected area in pixels",
                           minimum=0.01, maximum=1.0, default=0.3)
    max_area: float = _num("-", "largest blob accepted, as a multiple of the ball's expected area", minimum=1.0,
                           maximum=100.0, default=3.0)


@dataclass(frozen=True)
class Calibration:
    """The camera model the detector uses to turn pixels into plate coordinates (``ballplate calibrate
    camera`` writes it). ``fx`` = 0: the nominal model (the camera as designed: over the pivot at
    ``camera.height``, looking straight down, ``camera.fovy_deg``, no distortion)."""
    fx: float = _num("px", "focal length along x (0: use the nominal camera)", positive=False, minimum=0.0,
                     maximum=1e6, default=0.0)
    fy: float = _num("px", "focal length along y", positive=False, minimum=0.0, maximum=1e6, default=0.0)
    cx: float = _num("px", "principal point, x (OpenCV's: pixel centres at whole numbers)", positive=False,
                     minimum=-1e5, maximum=1e5, default=0.0)
    cy: float = _num("px", "principal point, y", positive=False, minimum=-1e5, maximum=1e5, default=0.0)
    k1: float = _num("-", "radial distortion, r^2 term", positive=False, minimum=-10.0, maximum=10.0, default=0.0)
    k2: float = _num("-", "radial distortion, r^4 term", positive=False, minimum=-100.0, maximum=100.0, default=0.0)
    x: float = _num("m", "the camera's centre in world axes, x (the pivot at x = y = 0)", positive=False,
                    minimum=-10.0, maximum=10.0, default=0.0)
    y: float = _num("m", "the camera's centre, y", positive=False, minimum=-10.0, maximum=10.0, default=0.0)
    z: float = _num("m", "the camera's centre, z (world: the floor at 0; the level plate's top is at 0.08 m + "
                    "platform.pivot_depth)", positive=False, minimum=-10.0, maximum=10.0, default=0.0)
    rx: float = _num("rad", "the camera's orientation, world to camera (OpenCV's), a rotation vector, x",
                     positive=False, minimum=-7.0, maximum=7.0, default=0.0)
    ry: float = _num("rad", "rotation vector, y", positive=False, minimum=-7.0, maximum=7.0, default=0.0)
    rz: float = _num("rad", "rotation vector, z", positive=False, minimum=-7.0, maximum=7.0, default=0.0)


@dataclass(frozen=True)
class Estimator:
    """The ball-position estimator between the position sensor and the law (``control.hardware``), off by
    default. A Kalman filter per axis, updated with each reading at the sample it was taken, its innovation
    gated (an outlier is skipped), and moved on from that sample to the controller's (the latency
    compensated). ``kind = "kalman"``: on the plant's linear model, the ball accelerated by the plate
    (eq. 4, the motor angle from the encoders as its input, known at every sample); ``"kalman-ca"``: on a
    constant-acceleration ball (white jerk), no model of the rig."""
    kind: str = field(default="none", metadata={"unit": "", "choices": ESTIMATOR_KINDS,
                      "doc": "none: the law reads the sensor; kalman: the plate-model filter's latency-compensated "
                             "estimate; kalman-ca: a constant-acceleration filter's"})
    accel: float = _num("m/s^2/sqrt(Hz)", "kalman: what the linear model misses (the linkage's nonlinearity, rolling "
                        "friction, a push), as white acceleration of this spectral density^(1/2) (m/s^2 per "
                        "sqrt(Hz))", minimum=1e-6, maximum=1e6, default=0.1)
    jerk: float = _num("m/s^3/sqrt(Hz)", "kalman-ca: the ball's jerk, as white noise of this spectral density^(1/2) "
                       "(m/s^3 per sqrt(Hz)): how fast its acceleration may change", minimum=1e-6, maximum=1e6,
                       default=3.0)
    measurement: float = _num("m", "Kalman: the standard deviation a reading is given: its noise, and how far it is "
                              "trusted against the model (a 30 Hz camera 2 frames late: 4 mm, though it detects to "
                              "0.3 mm, keeps pid's loop from kicking the plate at every frame's correction)",
                              minimum=1e-7, maximum=0.1, default=0.004)
    gate: float = _num("-", "Kalman: a reading whose innovation exceeds this many standard deviations is skipped "
                       "(0: none skipped)", positive=False, minimum=0.0, maximum=100.0, default=5.0)
    gate_misses: float = _num("-", "Kalman: after this many readings skipped in a row the next one restarts the filter "
                              "(a real jump is not an outlier)", minimum=1.0, maximum=1000.0, default=5.0)


@dataclass(frozen=True)
class Driver:
    """The motor driver between the controller's voltage and the motor (off by default: ideal)."""
    pwm_bits: float = _num("bit", "PWM duty resolution: the voltage is rounded to supply/(2^bits - 1) (0: ideal)",
                           positive=False, minimum=0.0, maximum=32.0, default=0.0)
    dead_band: float = _num("V", "driver dead band: a command below it gives 0 V (0: none)",
                            positive=False, minimum=0.0, maximum=100.0, default=0.0)


@dataclass(frozen=True)
class Contact:
    """The ball's contact with the plate, one law for both plants (``models.contact``): rolling without
    slip while the plate pushes on the ball, flight when it would have to pull, a landing that
    re-establishes rolling with a normal restitution."""
    restitution: float = _num("-", "normal coefficient of restitution of a landing (0: the ball stays on the plate "
                              "when it lands, as the Simscape Spatial Contact Force's defaults give for this ball "
                              "(1e6 N/m, 1e3 N*s/m: damping ratio 2.8); 1: elastic)",
                              positive=False, minimum=0.0, maximum=1.0, default=0.0)


MPC_MAX_HORIZON = 16            # blocks of the MPC's decisions (the solver's size, control.mpc)
MPC_MAX_CONSTRAINT_HORIZON = 40  # blocks over which its constraints are checked


@dataclass(frozen=True)
class Mpc:
    """The constrained MPC (``--controller mpc``, ``control.mpc``): its limits, horizon and weights.

    Limits are in degrees here (a file's edge) and converted once, by ``design.mpc``. The weights are
    Bryson's: the deviation of each quantity that costs as much as the others (the LQR's defaults,
    ``design.LqrWeights``); the MPC is that LQR wherever no limit binds.
    """
    motor_angle_limit_deg: float = _num("deg", "limit of |theta|, the motor angle, at every sample (below the "
                                        "linkage's fold, 65.8 deg for Table I)", maximum=89.0, default=40.0)
    tilt_limit_deg: float = _num("deg", "limit of the plate's tilt |alpha| about each axis", maximum=45.0, default=10.0)
    tilt_rate_limit_deg_s: float = _num("deg/s", "limit of the tilt's rate (Project Moab's plate: 300 deg/s)",
                                        maximum=1e5, default=300.0)
    back_off_deg: float = _num("deg", "the predictions keep the motor angle this far inside its limit: the margin for "
                               "what the linear model does not foresee (an unmeasured push, the linkage's "
                               "nonlinearity; without it test 3's pushes overrun the limit by 0.1 deg on the "
                               "multibody plant)", positive=False, minimum=0.0, maximum=30.0, default=1.0)
    plate_margin: float = _num("m", "the ball's centre is kept this far inside the usable plate (a soft limit)",
                               positive=False, minimum=0.0, maximum=1.0, default=0.0)
    block: float = _num("samples", "controller samples per decision block of the horizon", minimum=1.0,
                        maximum=1000.0, default=5.0)
    solve_every: float = _num("samples", "controller samples from one solve to the next (1: every sample; more "
                              "holds the first block's move between solves: cheaper, but the fast LQR under a held "
                              "move chatters against a limit)", minimum=1.0, maximum=1000.0, default=1.0)
    horizon: float = _num("blocks", f"blocks of free decisions (1 to {MPC_MAX_HORIZON}); after them the LQR alone",
                          minimum=1.0, maximum=float(MPC_MAX_HORIZON), default=16.0)
    constraint_horizon: float = _num("blocks", f"blocks over which the limits are checked, >= horizon (to "
                                     f"{MPC_MAX_CONSTRAINT_HORIZON}); beyond the horizon they check the LQR's free "
                                     "tail, which a hard push can make infeasible whatever the moves: its soft "
                                     "penalty then bends them (test 3 with a 25 deg limit ran to 40 deg at 30 "
                                     "blocks, kept 24 at 16)", minimum=1.0,
                                     maximum=float(MPC_MAX_CONSTRAINT_HORIZON), default=16.0)
    iterations: float = _num("-", "most interior-point iterations per solve (the solver's bounded cost)",
                             minimum=5.0, maximum=200.0, default=40.0)
    soft_penalty: float = _num("-", "weight of a limit's violation against the cost of one block's move at full "
                               "voltage (linear and quadratic; the voltage's x10)", minimum=1e-3, maximum=1e6,
                               default=100.0)
    position: float = _num("m", "Bryson weight: ball error", minimum=1e-9, maximum=1e6, default=0.01)
    speed: float = _num("m/s", "Bryson weight: ball speed", minimum=1e-9, maximum=1e6, default=0.05)
    motor_angle: float = _num("rad", "Bryson weight: motor angle", minimum=1e-9, maximum=1e6, default=0.35)
    motor_speed: float = _num("rad/s", "Bryson weight: motor speed", minimum=1e-9, maximum=1e6, default=10.0)
    integral: float = _num("m*s", "Bryson weight: integral of the ball error", minimum=1e-9, maximum=1e6,
                           default=0.005)
    voltage: float = _num("V", "Bryson weight: voltage", minimum=1e-9, maximum=1e6, default=12.0)


@dataclass(frozen=True)
class Environment:
    gravity: float = _num("m/s^2", "gravitational acceleration (standard gravity reproduces eq. 34's 1.75119)", minimum=0.1, maximum=100.0)


@dataclass(frozen=True)
class Params:
    """All physical parameters of the platform, SI units."""
    ball: Ball
    platform: Platform
    linkage: Linkage
    motor: Motor
    identified_motor: IdentifiedMotor
    environment: Environment
    sensor: Sensor
    driver: Driver = field(default_factory=Driver)
    camera: Camera = field(default_factory=Camera)
    contact: Contact = field(default_factory=Contact)
    mpc: Mpc = field(default_factory=Mpc)
    detector: Detector = field(default_factory=Detector)
    calibration: Calibration = field(default_factory=Calibration)
    estimator: Estimator = field(default_factory=Estimator)

    def with_overrides(self, overrides: dict[str, dict[str, Any]]) -> "Params":
        """A copy with some fields replaced (same validation as the TOML loader)."""
        return _apply(self, overrides, source="overrides")


def motor_preset(name: str, supply_voltage: float | None = None) -> Motor:
    """A datasheet winding as a :class:`Motor`, converted to SI.

    Parameters
    ----------
    name : one of :data:`MOTOR_PRESETS`, e.g. ``"C23-L40-10"`` (the paper's motor).
    supply_voltage : defaults to the datasheet's terminal voltage of that winding.
    """
    if name not in DATASHEET:
        raise InputError(f"motor.preset: unknown motor {name!r}; allowed: {', '.join(MOTOR_PRESETS)}")
    v, kt, kb, r, l_mh, j, fric, damp, i_rated = DATASHEET[name]
    return Motor(
        name=name,
        resistance=r,
        inductance=l_mh * 1e-3,
        torque_constant=oz_in_per_amp_to_nm_per_amp(kt),
        back_emf_constant=v_per_krpm_to_v_s_per_rad(kb),
        rotor_inertia=g_cm2_to_kg_m2(j),
        viscous_damping=oz_in_per_krpm_to_nm_s_per_rad(damp),
        friction_torque=oz_in_to_nm(fric),
        supply_voltage=float(v if supply_voltage is None else supply_voltage),
        rated_current=i_rated,
    )


def default_params() -> Params:
    """The paper's platform: Table I, Table II / datasheet C23-L40-10 at 12 V, eq. (23)."""
    return Params(
        ball=Ball(radius=0.010, mass=0.032882, inertia_factor=2.0 / 5.0),
        platform=Platform(side=0.200, mass=0.50193, lever_arm=0.100,
                          thickness=0.50193 / (2500.0 * 0.200 * 0.200),
                          pivot_depth=0.50193 / (2500.0 * 0.200 * 0.200) / 2),
        linkage=Linkage(driving_link=0.025, coupler=0.031, driving_link_mass=0.001136,
                        coupler_mass=0.000733, max_motor_angle=math.radians(30.0)),
        motor=motor_preset(PAPER_MOTOR, supply_voltage=12.0),
        identified_motor=IdentifiedMotor(gain=1796.0, pole=61.41),
        environment=Environment(gravity=9.80665),
        sensor=Sensor(frame="world"),
        driver=Driver(),
        camera=Camera(),
        contact=Contact(),
        mpc=Mpc(),
        detector=Detector(),
        calibration=Calibration(),
        estimator=Estimator(),
    )


# --- limits: one table, derived from the parameters -------------------------------------------------
@dataclass(frozen=True)
class Limits:
    """What any input (scenario, CLI, API, HMI) may ask of this platform, SI units."""
    reference: float      # m: |x_ref|, |y_ref| — the ball's centre stays a radius inside the edge
    push_force: float     # N: one push component, and all pushes acting at once
    push_duration: float  # s: one push
    max_gain: float       # outer PID gains K_P (rad/m), K_I (rad/(m·s)), K_D (rad·s/m)
    voltage: float        # V: the motor supply (the inner loop's limit)
    motor_angle: float    # rad: the outer loop's limit on θ_ref
    duration: float       # s: one run


def limits(p: "Params | None" = None) -> Limits:
    """The limits of :class:`Limits` for ``p``: the usable plate half-side is side/2 - ball radius;
    a push may reach ten times the ball's weight, and at least 1 N (beyond that a finger throws the ball
    off any plate);
    a gain beyond 200 is an order of magnitude past every design of §IV-E and §V."""
    p = p or default_params()
    return Limits(reference=p.platform.side / 2 - p.ball.radius,
                  push_force=max(1.0, 10.0 * p.ball.mass * p.environment.gravity), push_duration=10.0, max_gain=200.0,
                  voltage=p.motor.supply_voltage, motor_angle=p.linkage.max_motor_angle, duration=3600.0)


# --- validation -----------------------------------------------------------------------------------
SECTIONS = {f.name: f.type for f in fields(Params)}


def short_text(value: Any, limit: int = 40) -> str:
    """A user's value for a message: as written when it is a short printable name, else its repr,
    cut, so that a message stays one short line."""
    if isinstance(value, str) and value.isprintable() and len(value) <= limit and value.strip() == value and value:
        return value
    r = repr(value)
    return r if len(r) <= limit else r[:limit] + "..."


def check_number(where: str, value: Any, *, positive: bool = True, minimum: float | None = None,
                 maximum: float | None = None, unit: str = "") -> float:
    """Return ``value`` as float or raise :class:`InputError` naming ``where``."""
    u = f" {unit}" if unit and unit != "-" else ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: expected a number{u}, got {type(value).__name__} {short_text(value)}")
    try:
        v = float(value)
    except OverflowError:
        raise InputError(f"{where}: must be a finite number{u}, got an integer of {len(str(abs(value)))} digits") from None
    if not math.isfinite(v):
        raise InputError(f"{where}: must be a finite number{u}, got {short_text(value)}")
    if positive and v <= 0:
        raise InputError(f"{where}: must be > 0{u}, got {short_text(value)}")
    if minimum is not None and v < minimum:
        raise InputError(f"{where}: must be >= {minimum:g}{u}, got {short_text(value)}")
    if maximum is not None and v > maximum:
        raise InputError(f"{where}: must be <= {maximum:g}{u}, got {short_text(value)}")
    return v


def is_number_field(f) -> bool:
    """Whether a Params field holds one number (the others: a name, a choice, a pair)."""
    return f.type in ("float", float)


def _check_special(where: str, f, value: Any) -> Any:
    """A choice (a name from a list) or a pair of whole numbers, checked; returns the value to store."""
    m = f.metadata
    if "choices" in m:
        if value not in m["choices"]:
            raise InputError(f"{where}: must be one of {', '.join(m['choices'])}, got {short_text(value)}")
        return value
    if not (isinstance(value, (list, tuple)) and len(value) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and 16 <= v <= 2048 for v in value)):
        raise InputError(f"{where}: must be [width, height], two whole numbers of pixels from 16 to 2048, "
                         f"got {short_text(value)}")
    return (int(value[0]), int(value[1]))


def _validate_section(name: str, obj: Any) -> None:
    for f in fields(obj):
        m = f.metadata
        if "choices" in m or "pair" in m:
            _check_special(f"{name}.{f.name}", f, getattr(obj, f.name))
            continue
        if f.type == "str" or f.type is str:
            continue
        check_number(f"{name}.{f.name}", getattr(obj, f.name), positive=m["positive"],
                     minimum=m["min"], maximum=m["max"], unit=m["unit"])


def validate(p: Params) -> Params:
    """Check every field of ``p`` and the geometry; return ``p`` or raise :class:`InputError`."""
    for s in SECTIONS:
        _validate_section(s, getattr(p, s))
    if p.sensor.frame not in SENSOR_FRAMES:
        raise InputError(f"sensor.frame: must be one of {', '.join(SENSOR_FRAMES)}, got {p.sensor.frame!r}")
    cam, sen = p.camera, p.sensor
    if cam.latency_frames != math.floor(cam.latency_frames):
        raise InputError(f"camera.latency_frames: must be a whole number of frames, 0 to {CAMERA_MAX_LATENCY}, "
                         f"got {cam.latency_frames:g}")
    if 0.0 < cam.frame_rate < 1.0:
        raise InputError(f"camera.frame_rate: must be 0 (no camera) or 1 to 10000 Hz, got {cam.frame_rate:g} Hz")
    if 0.0 < sen.touch_rate < 1.0:
        raise InputError(f"sensor.touch_rate: must be 0 (every sample) or 1 to 100000 Hz, got {sen.touch_rate:g} Hz")
    if cam.frame_rate == 0.0 and (cam.latency_frames > 0.0 or cam.pixel > 0.0):
        raise InputError("camera.frame_rate: latency_frames and pixel describe a camera; give its frame_rate "
                         "(> 0 Hz) too, or leave them 0")
    if cam.frame_rate > 0.0 and (sen.touch_noise > 0.0 or sen.touch_resolution > 0.0 or sen.touch_rate > 0.0
                                 or sen.touch_dropout > 0.0 or sen.touch_spike > 0.0 or sen.touch_bounce > 0.0):
        raise InputError("camera.frame_rate: a camera replaces the touch panel; set sensor.touch_noise, "
                         "touch_resolution, touch_rate and the touch faults to 0 (or camera.frame_rate to 0)")
    lk, pl = p.linkage, p.platform
    # the four-bar must close: the coupler has to span the link tip and the platform arm
    if lk.driving_link >= pl.lever_arm:
        raise InputError("linkage.driving_link: must be shorter than platform.lever_arm "
                         f"(d = {lk.driving_link} m, L = {pl.lever_arm} m)")
    if lk.coupler <= lk.driving_link:
        raise InputError("linkage.coupler: must be longer than linkage.driving_link so the linkage "
                         f"closes over the motor range (l = {lk.coupler} m, d = {lk.driving_link} m)")
    if pl.lever_arm > pl.side / 2 * math.sqrt(2) + 1e-12:
        raise InputError(f"platform.lever_arm: must lie on the plate (<= {pl.side / 2 * math.sqrt(2):g} m)")
    if p.ball.radius * 2 >= pl.side:
        raise InputError("ball.radius: the ball must be smaller than the plate")
    if cam.sub_frames != math.floor(cam.sub_frames):
        raise InputError(f"camera.sub_frames: must be a whole number, got {cam.sub_frames:g}")
    if cam.mode == "rendered" and cam.frame_rate == 0.0:
        raise InputError("camera.mode: a rendered camera needs its camera.frame_rate (> 0 Hz)")
    if cam.mode == "rendered" and cam.pixel > 0.0:
        raise InputError("camera.pixel: a rendered camera has real pixels (camera.resolution); leave pixel 0")
    if cam.mode == "rendered" and cam.exposure > 1.0 / cam.frame_rate:
        raise InputError(f"camera.exposure: must not exceed the frame period, {1.0 / cam.frame_rate:g} s, "
                         f"got {cam.exposure:g} s")
    est = p.estimator
    if est.gate_misses != math.floor(est.gate_misses):
        raise InputError(f"estimator.gate_misses: must be a whole number of readings, got {est.gate_misses:g}")
    det = p.detector
    if det.hue_min > det.hue_max:
        raise InputError(f"detector.hue_min: must be <= detector.hue_max ({det.hue_max:g}), got {det.hue_min:g}")
    cal = p.calibration
    if 0.0 < cal.fx and (cal.fy == 0.0 or cal.cx <= 0.0 or cal.cy <= 0.0 or cal.z <= PIVOT_HEIGHT):
        raise InputError("calibration.fx: a calibration is whole: fy, cx, cy > 0 and the camera above the plate "
                         f"(z > {PIVOT_HEIGHT:g} m); write it with `ballplate calibrate camera --out`")
    if sen.touch_dropout + sen.touch_spike + sen.touch_bounce > 1.0:
        raise InputError("sensor.touch_dropout: touch_dropout + touch_spike + touch_bounce must not exceed 1")
    mpc = p.mpc
    for name in ("block", "solve_every", "horizon", "constraint_horizon", "iterations"):
        if getattr(mpc, name) != math.floor(getattr(mpc, name)):
            raise InputError(f"mpc.{name}: must be a whole number, got {getattr(mpc, name):g}")
    if mpc.constraint_horizon < mpc.horizon:
        raise InputError(f"mpc.constraint_horizon: must be >= mpc.horizon ({mpc.horizon:g} blocks), "
                         f"got {mpc.constraint_horizon:g}")
    if mpc.plate_margin >= pl.side / 2 - p.ball.radius:
        raise InputError(f"mpc.plate_margin: must be < the usable half-side, {pl.side / 2 - p.ball.radius:g} m")
    return p


def refuse_rendered(p: Params, where: str) -> None:
    """A one-line refusal where a path cannot render frames (``simulate`` can: the multibody plant's
    scene, or a compiled plant's state posed in it)."""
    if p.camera.mode == "rendered":
        raise InputError(f"camera.mode: {where} cannot render a camera's frames (simulate can); set camera.mode = "
                         "\"model\" here")


def _apply(base: Params, data: dict[str, Any], source: str) -> Params:
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected a table of sections")
    sections = {}
    for sname, svalue in data.items():
        if sname not in SECTIONS:
            raise InputError(f"{source}: unknown section [{short_text(sname)}]; allowed: {', '.join(SECTIONS)}")
        if not isinstance(svalue, dict):
            raise InputError(f"{sname}: expected a table [{sname}], got {type(svalue).__name__}")
        current = getattr(base, sname)
        svalue = dict(svalue)
        if sname == "motor" and "preset" in svalue:
            preset = svalue.pop("preset")
            if not isinstance(preset, str):
                raise InputError(f"motor.preset: expected a string, one of {', '.join(MOTOR_PRESETS)}")
            current = motor_preset(preset)  # a supply_voltage given beside it is applied (and checked) below
        if sname == "sensor" and "frame" in svalue:
            frame = svalue.pop("frame")
            if frame not in SENSOR_FRAMES:
                raise InputError(f"sensor.frame: must be one of {', '.join(SENSOR_FRAMES)}, got {short_text(frame)}")
            current = replace(current, frame=frame)
        allowed = {f.name for f in fields(current)} - {"name", "frame"}
        for key in svalue:
            if key not in allowed:
                extra = ", preset" if sname == "motor" else ""
                raise InputError(f"{sname}.{short_text(key)}: unknown key; allowed: {', '.join(sorted(allowed))}{extra}")
        special = {f.name: f for f in fields(current) if "choices" in f.metadata or "pair" in f.metadata}
        for key in [k for k in svalue if k in special]:
            current = replace(current, **{key: _check_special(f"{sname}.{key}", special[key], svalue.pop(key))})
        for key, value in svalue.items():
            f = next(f for f in fields(current) if f.name == key)
            m = f.metadata
            check_number(f"{sname}.{key}", value, positive=m["positive"], minimum=m["min"],
                         maximum=m["max"], unit=m["unit"])
        new = replace(current, **{k: float(v) for k, v in svalue.items()})
        changed = any(getattr(new, k) != getattr(current, k) for k in svalue if k != "supply_voltage")
        if sname == "motor" and changed and current.name in MOTOR_PRESETS:
            new = replace(new, name=f"{current.name} (modified)")
        sections[sname] = new
    return validate(replace(base, **sections))


MAX_INPUT_BYTES = 1_000_000   # a params or scenario file is a few kB


def read_text_file(path: str | Path, flag: str, *, max_bytes: int = MAX_INPUT_BYTES, kind: str = "TOML") -> str:
    """The UTF-8 text of a small input file, or an InputError (missing, unreadable, binary, huge)."""
    path = Path(path)
    try:
        # a FIFO, a device or a folder is refused before it is opened (reading a FIFO would wait forever)
        if path.exists() and not path.is_file():
            raise InputError(f"{flag}: {short_text(str(path))} is not a regular file")
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"{flag}: cannot read {short_text(str(path))}: {exc.strerror}") from None
    if len(raw) > max_bytes:
        raise InputError(f"{flag}: {short_text(path.name)} is larger than {max_bytes // 1000:,} kB; not a {kind} file "
                         "this command reads")
    try:
        return raw.decode("utf-8-sig")      # a byte-order mark (spreadsheets write one) is not content
    except UnicodeDecodeError:
        raise InputError(f"{flag}: {short_text(path.name)} is not a UTF-8 text ({kind}) file") from None


def load_params(path: str | Path | None = None) -> Params:
    """The default parameters, overridden by the TOML file at ``path`` (any subset of keys)."""
    p = default_params()
    if path is None:
        return p
    path = Path(path)
    text = read_text_file(path, "--params")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"--params: {path.name} is not valid TOML: {exc}") from None
    except ValueError:   # e.g. an integer of more digits than Python converts
        raise InputError(f"--params: {path.name} holds a number too long to read") from None
    return _apply(p, data, source=path.name)


def params_toml(p: Params | None = None) -> str:
    """The complete parameter file, commented with units, ready to copy and edit."""
    p = p or default_params()
    out = ["# ballplate parameters, SI units. Any subset may be given to --params FILE.",
           "# Sources: Table I (mechanism), Table II and the C23 datasheet (motor), eq. (23) (identified motor).", ""]
    for sname in SECTIONS:
        sec = getattr(p, sname)
        out.append(f"[{sname}]")
        if sname == "motor":
            out.append(f"# preset = \"{PAPER_MOTOR}\"  # load a datasheet winding first; allowed: "
                       + ", ".join(MOTOR_PRESETS))
        for f in fields(sec):
            if f.name == "frame" or "choices" in f.metadata:
                out.append(f'{f.name} = "{getattr(sec, f.name)}"  # {f.metadata["doc"]}')
                continue
            if "pair" in f.metadata:
                out.append(f"{f.name} = {list(getattr(sec, f.name))}  # [{f.metadata['unit']}] {f.metadata['doc']}")
                continue
            if f.name == "name":
                out.append(f"# this motor: {sec.name}")
                continue
            v = getattr(sec, f.name)
            out.append(f"{f.name} = {v!r}  # [{f.metadata['unit']}] {f.metadata['doc']}")
        out.append("")
    return "\n".join(out)
