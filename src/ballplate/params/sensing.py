"""The sensing sections of the parameters: the touch panel ([sensor]), the camera ([camera]), its
detector ([detector]) and calibration ([calibration]), and the estimator ([estimator]). SI units."""

from __future__ import annotations

from dataclasses import dataclass, field

from .numbers import number_field as _num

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
