"""The sensing chain of issue 24: touch-panel faults, the Kalman estimator, and (below) the rendered
camera with its detector and calibration. Truth: the discrete Riccati equation (scipy), the fault rates
as drawn, a known projection, and the closed loops on the paper's tests."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from ballplate.control import hardware, law
from ballplate.params import default_params
from ballplate.sim.runner import simulate
from ballplate.sim.scenario import load_scenario


def _ca_model(dt: float, q: float):
    f = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    qm = q * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2], [dt**3 / 6, dt**2 / 2, dt]])
    return f, qm


def test_the_kalman_filter_reaches_the_riccati_steady_state():
    dt, jerk, r = 1 / 30, 3.0, 5e-4
    f, qm = _ca_model(dt, jerk**2)
    h = np.array([[1.0, 0.0, 0.0]])
    p_prior = scipy.linalg.solve_discrete_are(f.T, h.T, qm, np.array([[r * r]]))   # the predicted covariance
    gain = p_prior @ h.T / (h @ p_prior @ h.T + r * r)
    xs, ps = np.zeros((1, 3)), np.diag([r * r, 0.25, 100.0])[None]     # one axis
    for _ in range(400):
        hardware.kalman_predict(xs, ps, 0, dt, jerk**2)
        prior = ps[0].copy()
        hardware.kalman_update(xs, ps, 0, 0.0, r * r)
    assert prior == pytest.approx(p_prior, rel=1e-6)
    assert ps[0] == pytest.approx(p_prior - gain @ h @ p_prior, rel=1e-6)
    # and it follows a constant acceleration exactly (the model's own motion: no lag once converged)
    xs, ps = np.zeros((1, 3)), np.diag([r * r, 0.25, 100.0])[None]
    for i in range(1, 300):
        hardware.kalman_predict(xs, ps, 0, dt, jerk**2)
        hardware.kalman_update(xs, ps, 0, 0.5 * 2.0 * (i * dt) ** 2, r * r)
    assert xs[0] == pytest.approx([(299 * dt) ** 2, 2.0 * 299 * dt, 2.0], rel=1e-6)


def test_the_plate_model_filter_reaches_its_riccati_steady_state_and_follows_the_plate():
    """The plate-model filter per sample (1 ms), a reading every 33 samples: its covariance before a
    reading is the discrete Riccati solution of the 33-sample model (scipy); and a ball accelerated by
    a known motor angle (x'' = -b·θ) is followed without lag (the angle is the model's input)."""
    ts, every, accel, r = 1e-3, 33, 0.1, 4e-3
    f1 = np.array([[1.0, ts], [0.0, 1.0]])
    q1 = accel**2 * np.array([[ts**3 / 3, ts**2 / 2], [ts**2 / 2, ts]])
    f, q = np.eye(2), np.zeros((2, 2))
    for _ in range(every):                 # the 33-sample model: F = F1^33, Q summed through it
        f, q = f1 @ f, f1 @ q @ f1.T + q1
    h = np.array([[1.0, 0.0]])
    p_prior = scipy.linalg.solve_discrete_are(f.T, h.T, q, np.array([[r * r]]))
    st = (0.0, 0.0, r * r, 0.0, 0.25)                  # p, v, P00, P01, P11
    b, theta = 1.75, 0.01
    for k in range(1, 40 * every + 1):
        st = hardware.model_predict(*st, -b * theta, ts, accel**2)
        if k % every == 0:
            prior = np.array([[st[2], st[3]], [st[3], st[4]]])
            t = k * ts
            st = hardware.model_update(*st, -0.5 * b * theta * t * t, r * r)
    assert prior == pytest.approx(p_prior, rel=1e-6)
    assert st[:2] == pytest.approx((-0.5 * b * theta * t * t, -b * theta * t), rel=1e-9, abs=1e-12)


def _record(p):
    rec = np.zeros(1, law.CONTROLLER_DTYPE)     # the sensor reads only its own fields of the record
    hardware.fill(rec, p)
    return rec[0]


def test_touch_faults_are_drawn_at_their_rates_per_seed():
    p = default_params().with_overrides({"sensor": {"touch_dropout": 0.05, "touch_spike": 0.01, "touch_bounce": 0.02,
                                                    "seed": 7}})
    c = _record(p)
    n = 40000
    xy = np.array([hardware.capture(c, f, 0.03, -0.02) for f in range(n)])
    missing = np.isnan(xy[:, 0])
    exact = ~missing & (xy[:, 0] == 0.03) & (xy[:, 1] == -0.02)
    on_the_way = ~missing & ~exact & (np.abs(xy[:, 1] + xy[:, 0] * 2 / 3) < 1e-15) & (np.abs(xy[:, 0]) <= 0.03)
    spike = ~missing & ~exact & ~on_the_way          # a spike lands on that segment with probability 0
    for got, rate in ((missing, 0.05), (spike, 0.01), (on_the_way, 0.02)):
        assert abs(got.mean() - rate) < 4 * math.sqrt(rate / n), (got.mean(), rate)    # binomial, four sigma
    assert np.all(np.abs(xy[spike]) <= 0.1) and np.std(xy[spike, 0]) > 0.05          # anywhere on the plate
    other = np.array([hardware.capture(_record(p.with_overrides({"sensor": {"seed": 8}})), f, 0.03, -0.02)
                      for f in range(200)])
    assert not np.array_equal(np.isnan(other[:, 0]), missing[:200])


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["pid", "mpc"])
def test_the_filtered_loop_keeps_the_ball_on_a_faulty_panel(controller):
    """5 % dropouts, 1 % spikes, 10 µm noise: with the Kalman filter the law settles tests 1-3 and the
    ball stays down (hops: pid 11, 11, 28; mpc 3, 0, 3; an ideal sensor's pid 15, 10, 7). The raw loop
    (stated in the note): pid ~1000 micro-hops per test, mpc a sustained oscillation and off the plate
    in test 3. The lqr is left out: it folds the linkage on test 1's push with an ideal sensor too."""
    base = default_params().with_overrides({"sensor": {"touch_dropout": 0.05, "touch_spike": 0.01,
                                                       "touch_noise": 1e-5, "seed": 1}})
    kal = base.with_overrides({"estimator": {"kind": "kalman"}})
    for name in ("test1", "test2", "test3"):
        m = simulate(load_scenario(name), params=kal, controller=controller).metrics()
        assert m["ball_on_plate"] and m["stability"] == "settled", (name, m["stability"])
        assert m["linkage_folded_at_s"] is None and m["hops"] < 50, m["hops"]
    raw = simulate(load_scenario("test1"), params=base, controller=controller).metrics()
    assert raw["hops"] > 200 or raw["stability"] != "settled"        # what the filter is for


def test_without_faults_or_estimator_the_sensor_is_unchanged():
    """The estimator off and no faults: the paper's test 1 is what it was (the fields default to off)."""
    sc = load_scenario("test1")
    p = default_params()
    a = simulate(sc, params=p, duration=3.0)
    b = simulate(sc, params=p.with_overrides({"sensor": {"touch_dropout": 0.0}, "estimator": {"kind": "none"}}),
                 duration=3.0)
    assert np.array_equal(a.data, b.data)
    k = simulate(sc, params=p.with_overrides({"estimator": {"kind": "kalman", "measurement": 1e-6}}), duration=3.0)
    assert not np.array_equal(a.data, k.data)
    assert np.max(np.abs(k.col("x") - a.col("x"))) < 5e-4      # an exact reading, barely filtered: the same run


# --- the rendered camera, the detector, the projection -------------------------------------------
def _camera_params(**camera):
    base = {"mode": "rendered", "frame_rate": 30.0, "noise": 0.0}
    return default_params().with_overrides({"camera": {**base, **camera}})


def test_the_detector_finds_drawn_discs_to_a_fifth_of_a_pixel():
    """Discs drawn anti-aliased at known sub-pixel centres (OpenCV's fixed-point drawing, 1/256 px) on a
    grey plate beside a grey blob (the mechanism) and a speck of the ball's colour too small to be it:
    the centroid of the thresholded blob is the centre to within 0.2 px, 0.06 px on average (what a
    binary mask of an 11 px disc allows: measured 0.16 px at most over these 200)."""
    import cv2

    from ballplate.control import vision
    p = _camera_params()
    rng = np.random.default_rng(1)
    err = []
    for u0, v0 in rng.uniform(30.0, 220.0, (200, 2)):
        img = np.full((256, 256, 3), (180, 200, 215), np.uint8)
        cv2.circle(img, (20, 240), 15, (60, 60, 70), -1)                  # the mechanism, grey
        cv2.circle(img, (240, 12), 3, (255, 115, 13), -1)                 # a speck of orange: too small
        cv2.circle(img, (round(u0 * 256), round(v0 * 256)), 11 * 256, (255, 115, 13), -1, lineType=cv2.LINE_AA,
                   shift=8)
        d = vision.detect(img, p, 11.0)
        assert d.found
        err.append(math.hypot(d.u - u0, d.v - v0))
    assert max(err) < 0.2 and np.mean(err) < 0.08, (max(err), np.mean(err))
    assert not vision.detect(np.full_like(img, 128), p, 11.0).found


def test_the_projection_through_a_known_pose_inverts_and_matches_the_renderer():
    """The true camera (mounted off by mm and degrees, a distorting lens): a point on the ball's plane
    of a tilted plate projects to a pixel whose ray comes back to it (1e-9 m); and the renderer draws
    the ball where the model projects its centre (the conventions of OpenCV and MuJoCo agree)."""
    from ballplate.control import vision
    from ballplate.plants.camera import RenderedCamera, plate_pose
    p = _camera_params(mount_x=0.004, mount_y=-0.003, mount_z=0.01, mount_roll_deg=1.5, mount_pitch_deg=-1.0,
                       mount_yaw_deg=3.0, k1=-0.08, k2=0.02)
    rc = RenderedCamera(p)
    try:
        cam = rc.cam
        h = p.platform.pivot_depth + p.ball.radius
        for tilt, ball in (((0.0, 0.0), (0.0, 0.0)), ((0.05, -0.03), (0.06, 0.04)), ((-0.08, 0.02), (-0.07, -0.05))):
            q = rc.pose_plate(tilt, ball)
            img = rc.frame([q], 0)
            r, o = plate_pose(rc.model, rc.data)
            centre = o + r @ np.array([ball[0], ball[1], h])
            uv = cam.project(centre[None])[0]
            back = vision.plate_point(cam, uv[0], uv[1], r, o, h)
            assert np.allclose(back, centre, atol=1e-9)
            d = vision.detect(img, p, vision.expected_radius_px(p, cam))
            assert d.found and math.hypot(d.u - uv[0], d.v - uv[1]) < 0.5, (d, uv)
    finally:
        rc.close()


@pytest.mark.slow
def test_calibration_recovers_a_misplaced_camera_within_a_millimetre_and_a_tenth_of_a_degree():
    """The true camera 4, -3, 12 mm off and turned 1.2, -0.8, 2.5 deg, through a lens with k1 = -0.06:
    calibrated from rendered board views, its centre within 1 mm and its axes within 0.1 deg; the
    nominal camera (what the detector has without it) is 13 mm and 2.9 deg off."""
    from ballplate.calibrate import calibrate_camera
    from ballplate.control import vision
    from ballplate.params import Calibration
    p = _camera_params(mount_x=0.004, mount_y=-0.003, mount_z=0.012, mount_roll_deg=1.2, mount_pitch_deg=-0.8,
                       mount_yaw_deg=2.5, k1=-0.06, k2=0.02)
    r = calibrate_camera(p)
    assert r["position_error_mm"] < 1.0 and r["angle_error_deg"] < 0.1 and r["reprojection_error_px"] < 0.3
    assert r["views"] >= 15 and r["free_views"] >= 15
    nominal, true = vision.detector_camera(p), vision.true_camera(p)
    assert np.linalg.norm(nominal.c - true.c) * 1e3 > 10.0
    # the detector now uses it: a point projected by the true camera comes back within a millimetre
    q = p.with_overrides({"calibration": {k: getattr(r["calibration"], k) for k in Calibration.__dataclass_fields__}})
    cam = vision.detector_camera(q)
    rot, org = np.eye(3), np.array([0.0, 0.0, 0.08])
    h = p.platform.pivot_depth + p.ball.radius
    for x, y in ((0.0, 0.0), (0.07, 0.05), (-0.08, 0.06)):
        pt = org + np.array([x, y, h])
        u, v = true.project(pt[None])[0]
        assert np.linalg.norm(vision.plate_point(cam, u, v, rot, org, h) - pt) < 1e-3
        assert np.linalg.norm(vision.plate_point(nominal, u, v, rot, org, h) - pt) > 5e-3


@pytest.mark.slow
def test_a_rendered_camera_in_the_loop_detects_to_half_a_millimetre_and_the_estimator_keeps_the_ball():
    """Multibody plant, datasheet friction, 256 x 256 at 30 Hz, two frames late, through test 1's first
    push (12 s): the detection error RMS <= 0.5 mm and max <= 2 mm; pid with the Kalman filter settles
    and keeps the ball; without it the ball leaves the plate within a second."""
    sc = load_scenario("test1")
    p = _camera_params(latency_frames=2.0, noise=2.0).with_overrides({"estimator": {"kind": "kalman"}})
    r = simulate(sc, plant="multibody", params=p, controller="pid", duration=12.0)
    m = r.metrics()
    d = m["detection"]
    assert d["frames"] == 361 and d["missed"] == 0
    assert d["rms_mm"] <= 0.5 and d["max_mm"] <= 2.0, d
    assert m["ball_on_plate"] and m["axes"]["x"]["settled"] and m["axes"]["y"]["settled"]
    log = np.array(r.frames)
    true_x = np.interp(log[:, 0], r.t, r.col("x"))       # the frames' truth is the ball's, as recorded
    assert np.max(np.abs(log[:, 1] - true_x)) < 2e-3
    raw = simulate(sc, plant="multibody", params=p.with_overrides({"estimator": {"kind": "none"}}), controller="pid",
                   duration=12.0)
    assert raw.fell_at is not None and raw.fell_at < 1.5


def test_a_rendered_camera_is_refused_where_there_is_no_scene(run_cli, tmp_path):
    """The batch, the HMI and the Gymnasium environment cannot render frames: one line each, exit 2."""
    from ballplate.errors import InputError
    from ballplate.gym.config import params_option
    from ballplate.sim.runner import batch_simulate
    f = tmp_path / "cam.toml"
    f.write_text('[camera]\nmode = "rendered"\nframe_rate = 30\n')
    for cmd in (["hmi", "--params", str(f)], ["calibrate", "camera", "--params", str(f), "--tilt", "2"]):
        rc, out, err = run_cli(*cmd)
        assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    rc, out, err = run_cli("hmi", "--params", str(f))
    assert "camera.mode" in err and "HMI" in err
    p = _camera_params()
    with pytest.raises(InputError, match="camera.mode"):
        batch_simulate(load_scenario("test1"), params=p, duration=0.1)
    with pytest.raises(InputError, match="camera.mode"):
        params_option(p)
    f.write_text('[camera]\nmode = "rendered"\n')
    rc, out, err = run_cli("simulate", "test1", "--params", str(f), "--plant", "multibody")
    assert rc == 2 and "camera.mode" in err and "frame_rate" in err


@pytest.mark.slow
def test_the_compiled_plant_seen_through_the_same_renderer_reads_as_the_multibody_does():
    """The nonlinear plant's state posed in the render model (the generic loop): the readings are as
    good as on the multibody plant (RMS <= 0.5 mm), and the two runs agree to a millimetre."""
    sc = load_scenario("test1")
    p = _camera_params(latency_frames=2.0).with_overrides({"estimator": {"kind": "kalman"}})
    a = simulate(sc, plant="nonlinear", params=p, controller="pid", duration=4.0)
    b = simulate(sc, plant="multibody", params=p, controller="pid", duration=4.0)
    assert a.detection["frames"] == b.detection["frames"] == 121
    assert a.detection["rms_mm"] <= 0.5 and a.detection["max_mm"] <= 2.0, a.detection
    assert np.max(np.abs(a.cols("x", "y") - b.cols("x", "y"))) < 1e-3
