"""``ballplate calibrate``: the camera's model and the ball's colour, found from rendered frames as a
rig's owner finds them from real ones.

- :func:`calibrate_camera`: a checkerboard of known squares lies on the plate (``plants.camera``'s
  board), the plate is posed at tilts of up to ``tilt_deg`` (the views Zhang's method needs), each view is
  rendered through the *true* camera (its mounting errors and lens), the corners are found
  (``cv2.findChessboardCorners``, refined to sub-pixel), ``cv2.calibrateCamera`` gives the intrinsics
  and the lens's k1, k2, and ``cv2.solvePnP`` on every view's corners in world coordinates (the board's
  pose from the plate's measured tilt) gives the camera's pose. The result is the ``[calibration]``
  section the detector then uses; its errors against the true camera are reported.
- :func:`calibrate_colour`: the ball rendered at known places under the parameters' lighting; the HSV of
  the pixels inside its projected disc set the ``[detector]`` thresholds (percentiles with a margin).
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np

from .control import vision
from .errors import InputError
from .params import Calibration, Detector, Params
from .plants.camera import RenderedCamera, board_corners, plate_pose

BOARD = ((9, 7), 0.02)      # squares along x and y, and their side (m): 180 x 140 mm, 8 x 6 inner corners
SQUARE_TOP = 0.0004         # the squares' top above the plate's surface (plants.camera.board_geoms)


def _views(tilt_deg: float) -> list[tuple[float, float]]:
    """The plate's tilts (α, β) of the board's views: level, and two rings of eight directions at
    ``tilt_deg`` and half of it (a planar board's intrinsics need views tilted every way)."""
    out = [(0.0, 0.0)]
    for frac in (1.0, 0.5):
        t = math.radians(tilt_deg) * frac
        out += [(t * math.cos(a), t * math.sin(a)) for a in np.arange(8) * math.pi / 4 + (0.0 if frac == 1 else 0.4)]
    return out


def board_in(frame: np.ndarray, grid: tuple[int, int]) -> np.ndarray | None:
    """The board's inner corners in an RGB frame (n x 2, sub-pixel), or None where it is not whole."""
    gray = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)
    ok, corners = cv2.findChessboardCorners(gray, grid, flags=cv2.CALIB_CB_ADAPTIVE_THRESH)
    if not ok:
        return None
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4))
    return corners.reshape(-1, 2)


def _order(found: np.ndarray, predicted: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """The detected corners in the object points' order: of the four orderings of the grid OpenCV may
    return (a board's 180° symmetry, its rows' direction), the one nearest the nominal camera's view."""
    nx, ny = grid
    f = found.reshape(ny, nx, 2)
    best, err = found, math.inf
    for cand in (f, f[::-1, ::-1], f[:, ::-1], f[::-1, :]):
        c = cand.reshape(-1, 2)
        e = float(np.mean(np.sum((c - predicted) ** 2, axis=1)))
        if e < err:
            best, err = c, e
    return best


def _free_views(p: Params, rc_params: Params, local: np.ndarray, grid, *, n: int, seed: int):
    """Views of the board held freely before the camera (the intrinsics' views: distances from 0.6 to
    0.95 of the camera's height, tilts to 40°, turned every way), each kept when all its corners lie
    inside the image; the board's corners in its own frame (z = 0) and in the image."""
    from .plants.camera import pose_free_board
    rng = np.random.default_rng(seed)
    true = vision.true_camera(p)
    flat = local.copy()
    flat[:, 2] = 0.0
    own = local.copy()
    own[:, 2] = SQUARE_TOP
    w, h = p.camera.resolution
    obj: list[np.ndarray] = []
    img: list[np.ndarray] = []
    rc = RenderedCamera(rc_params, board=BOARD)
    try:
        tries = 0
        while len(obj) < n and tries < 10 * n:
            tries += 1
            dist = p.camera.height * rng.uniform(0.6, 0.95)
            ax = rng.normal(size=3)
            ang = math.radians(rng.uniform(0.0, 40.0))
            turn, _ = cv2.Rodrigues(ax / np.linalg.norm(ax) * ang)
            face = true.r.T @ np.diag([1.0, -1.0, -1.0])     # the board facing the camera, x to the right
            rot = face @ turn @ cv2.Rodrigues(np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)]))[0]
            centre = true.c + true.r.T @ np.array([rng.uniform(-0.3, 0.3) * dist * 0.3,
                                                   rng.uniform(-0.3, 0.3) * dist * 0.3, dist])
            pts = centre + own @ rot.T
            uv = true.project(pts)
            if not (np.all(uv > 6) and np.all(uv[:, 0] < w - 7) and np.all(uv[:, 1] < h - 7)):
                continue
            corners = board_in(rc.frame([pose_free_board(rc, centre, rot)], 0), grid)
            if corners is None:
                continue
            c = _order(corners, uv, grid)
            if np.max(np.hypot(*(c - uv).T)) > 3.0:     # a corner matched to the wrong one: not this view
                continue
            obj.append(flat.astype(np.float32))
            img.append(c.astype(np.float32))
    finally:
        rc.close()
    return obj, img


def calibrate_camera(p: Params, *, tilt_deg: float = 25.0, free_views: int = 30, seed: int = 0) -> dict:
    """The camera's intrinsics, lens and pose from rendered views of a checkerboard on the plate.

    Returns ``calibration`` (a :class:`Calibration`), ``position_error_mm`` and ``angle_error_deg``
    (against the true camera), ``focal_error_px``, ``reprojection_error_px`` (RMS, OpenCV's) and the
    views used."""
    if p.camera.mode != "rendered":
        raise InputError('camera.mode: calibration renders the camera\'s views; set [camera] mode = "rendered"')
    squares, side = BOARD
    grid = (squares[0] - 1, squares[1] - 1)
    local = board_corners(squares, side)
    local[:, 2] = p.platform.pivot_depth + SQUARE_TOP
    rc_params = replace(p, camera=replace(p.camera, noise=0.0))
    rc = RenderedCamera(rc_params, board=BOARD)
    nominal = vision.detector_camera(replace(p, calibration=Calibration()))
    obj, img, world = [], [], []
    try:
        for tilt in _views(tilt_deg):
            q = rc.pose_plate(tilt, None)
            frame = rc.frame([q], 0)
            r, o = plate_pose(rc.model, rc.data)
            pts_w = o + local @ r.T
            corners = board_in(frame, grid)
            if corners is None:
                continue
            c = _order(corners, nominal.project(pts_w), grid)
            flat = local.copy()
            flat[:, 2] = 0.0                # the board's own frame for calibrateCamera: a plane at z = 0
            obj.append(flat.astype(np.float32))
            img.append(c.astype(np.float32))
            world.append(pts_w)
    finally:
        rc.close()
    plate_views = len(obj)
    obj_f, img_f = _free_views(p, rc_params, local, grid, n=free_views, seed=seed)
    if len(obj) < 5:
        raise InputError(f"camera: the board was found in {len(obj)} of {len(_views(tilt_deg))} views; the camera "
                         "must see the whole plate (camera.height, camera.fovy_deg)")
    size = tuple(p.camera.resolution)
    flags = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    views_o, views_i = obj + obj_f, img + img_f
    rms, k, dist, _, _, _, _, per = cv2.calibrateCameraExtended(views_o, views_i, size, np.eye(3), np.zeros(5),
                                                              flags=flags)   # (no guess: both ignored)
    keep = per.ravel() <= 3.0 * float(np.median(per))   # the usual second pass: a view far off the fit is dropped
    if not keep.all():
        views_o = [v for v, ok in zip(views_o, keep) if ok]
        views_i = [v for v, ok in zip(views_i, keep) if ok]
        rms, k, dist, _, _ = cv2.calibrateCamera(views_o, views_i, size, np.eye(3), np.zeros(5), flags=flags)
    ok, rvec, tvec = cv2.solvePnP(np.concatenate(world), np.concatenate(img).astype(np.float64), k, dist,
                                  flags=cv2.SOLVEPNP_ITERATIVE)
    rot, _ = cv2.Rodrigues(rvec)
    centre = (-rot.T @ tvec).ravel()
    cal = Calibration(fx=float(k[0, 0]), fy=float(k[1, 1]), cx=float(k[0, 2]), cy=float(k[1, 2]),
                      k1=float(dist.ravel()[0]), k2=float(dist.ravel()[1]), x=float(centre[0]), y=float(centre[1]),
                      z=float(centre[2]), rx=float(rvec[0, 0]), ry=float(rvec[1, 0]), rz=float(rvec[2, 0]))
    true = vision.true_camera(p)
    turn = true.r @ rot.T
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(turn) - 1.0) / 2.0))))
    return {"calibration": cal, "views": plate_views, "free_views": len(obj_f), "views_dropped": int((~keep).sum()),
            "reprojection_error_px": float(rms),
            "position_error_mm": float(np.linalg.norm(centre - true.c) * 1e3), "angle_error_deg": angle,
            "focal_error_px": float(max(abs(k[0, 0] - true.k[0, 0]), abs(k[1, 1] - true.k[1, 1]))),
            "true": {"x": float(true.c[0]), "y": float(true.c[1]), "z": float(true.c[2]),
                     "focal_px": float(true.k[0, 0]), "k1": p.camera.k1, "k2": p.camera.k2}}


def calibrate_colour(p: Params, *, margin: float = 10.0) -> dict:
    """``[detector]`` thresholds from frames of the ball at 13 known places on the level plate under the
    parameters' lighting: the 0.5th and 99.5th percentiles of the hue, the 0.5th of saturation and value of
    the pixels inside 0.9 of its projected radius (its shaded rim included: a threshold that cuts it off
    pulls the centroid to the lit side), widened by ``margin`` levels (four times that for saturation and
    value). Returns ``detector`` and the
    detection error with it on those frames (mm, max) and the share of background pixels it accepts."""
    rc = RenderedCamera(p)
    cam = rc.cam
    h = p.platform.pivot_depth + p.ball.radius
    half = p.platform.side / 2 - 2 * p.ball.radius
    places = [(0.0, 0.0)] + [(a * half, b * half) for a in (-0.8, 0.8) for b in (-0.8, 0.8)] + \
             [(a * half, b * half) for a in (-0.4, 0.4) for b in (-0.4, 0.4)] + \
             [(0.0, 0.6 * half), (0.0, -0.6 * half), (0.6 * half, 0.0), (-0.6 * half, 0.0)]
    inside, outside, frames = [], [], []
    try:
        for ball in places:
            frame = rc.frame([rc.pose_plate((0.0, 0.0), ball)], 0)
            r, o = plate_pose(rc.model, rc.data)
            centre = o + r @ np.array([ball[0], ball[1], h])
            u, v = cam.project(centre[None])[0]
            rad = vision.expected_radius_px(p, cam)
            vv, uu = np.mgrid[0:frame.shape[0], 0:frame.shape[1]]
            d2 = (uu - u) ** 2 + (vv - v) ** 2
            hsv = cv2.cvtColor(frame, cv2.COLOR_RGB2HSV)
            inside.append(hsv[d2 < (0.9 * rad) ** 2])   # to its shaded rim: a threshold that cuts it off biases
            outside.append(hsv[d2 > (1.5 * rad) ** 2])
            frames.append((frame, r, o, centre))
    finally:
        rc.close()
    ins = np.concatenate(inside).astype(float)
    det = Detector(hue_min=float(max(0.0, np.percentile(ins[:, 0], 0.5) - margin)),
                   hue_max=float(min(180.0, np.percentile(ins[:, 0], 99.5) + margin)),
                   sat_min=float(max(0.0, np.percentile(ins[:, 1], 0.5) - 4 * margin)),
                   val_min=float(max(0.0, np.percentile(ins[:, 2], 0.5) - 4 * margin)),
                   min_area=p.detector.min_area, max_area=p.detector.max_area)
    q = replace(p, detector=det)
    out = np.concatenate(outside)
    accepted = ((out[:, 0] >= det.hue_min) & (out[:, 0] <= det.hue_max) & (out[:, 1] >= det.sat_min)
                & (out[:, 2] >= det.val_min))
    model_cam = vision.detector_camera(q)
    errs = []
    for frame, r, o, centre in frames:
        d = vision.detect(frame, q, vision.expected_radius_px(q, model_cam))
        if not d.found:
            errs.append(math.inf)
            continue
        pt = vision.plate_point(model_cam, d.u, d.v, r, o, h)
        errs.append(float(np.linalg.norm(pt - centre) * 1e3))
    found = int(np.isfinite(errs).sum())
    if found < len(frames) or accepted.mean() > 1e-3:
        raise InputError(f"camera.light: under this lighting the ball cannot be told from the plate (found in {found} "
                         f"of {len(frames)} frames, {100 * accepted.mean():.1f} % of the background taken for it); "
                         "light the scene better (camera.light, cast_*)")
    return {"detector": det, "frames": len(frames), "found": found,
            "max_error_mm": float(max(errs)), "background_accepted": float(accepted.mean())}
