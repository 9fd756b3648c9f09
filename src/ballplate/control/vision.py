"""What a camera rig's software does with a frame: find the ball (an HSV colour threshold, the largest
blob of about the ball's size, its centroid) and turn its pixel into plate coordinates through a camera
model (a pinhole with radial distortion, OpenCV's conventions) and the plate's tilt.

The camera model is the *calibrated* one (``Params.calibration``, written by ``ballplate calibrate
camera``) or, without a calibration, the nominal one (the camera as designed). The renderer in
``plants.camera`` uses the true camera (``Params.camera``'s mounting errors and lens); the difference
between the two is what calibration removes.

Conventions (OpenCV's): pixel centres at whole numbers, (0, 0) the top-left pixel's centre; camera axes
x right, y down, z forward; ``R`` takes world vectors into camera axes, the camera's centre ``C`` is in
world coordinates (m), so a world point P is seen at K·dist(R·(P - C)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..params import PIVOT_HEIGHT, Params


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera with radial distortion: intrinsics ``k`` (3 x 3), ``dist`` (k1, k2, p1, p2, k3),
    rotation ``r`` (world -> camera) and centre ``c`` (world, m), image ``size`` (width, height)."""
    k: np.ndarray
    dist: np.ndarray
    r: np.ndarray
    c: np.ndarray
    size: tuple[int, int]

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels (n x 2) of world points (n x 3)."""
        rvec, _ = cv2.Rodrigues(self.r)
        tvec = -self.r @ self.c
        px, _ = cv2.projectPoints(np.asarray(points, float).reshape(-1, 1, 3), rvec, tvec, self.k, self.dist)
        return px.reshape(-1, 2)

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """Unit directions in world axes (n x 3) of the rays through pixels (n x 2)."""
        n = cv2.undistortPoints(np.asarray(pixels, float).reshape(-1, 1, 2), self.k, self.dist).reshape(-1, 2)
        d = np.column_stack([n, np.ones(len(n))]) @ self.r      # R' [x, y, 1]: camera axes into world
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def focal_px(height_px: int, fovy_deg: float) -> float:
    """The focal length in pixels of a lens with this vertical field of view (MuJoCo's ``fovy``)."""
    return (height_px / 2) / math.tan(math.radians(fovy_deg) / 2)


def _rot(axis: int, deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def camera_axes(p: Params, *, true: bool) -> tuple[np.ndarray, np.ndarray]:
    """(centre, axes) of the camera in world coordinates: axes' columns are the camera's x (image right),
    y (image down) and z (its view) in world axes. Nominal: over the pivot, ``camera.height`` above the
    plate's top at level, image right along +x, image down along -y, looking down; ``true`` adds the
    mounting errors (a rotation roll about x, then pitch about y, then yaw about z, and an offset)."""
    cam = p.camera
    top = PIVOT_HEIGHT + p.platform.pivot_depth
    centre = np.array([0.0, 0.0, top + cam.height])
    axes = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]).T
    if true:
        centre = centre + np.array([cam.mount_x, cam.mount_y, cam.mount_z])
        turn = _rot(2, cam.mount_yaw_deg) @ _rot(1, cam.mount_pitch_deg) @ _rot(0, cam.mount_roll_deg)
        axes = turn @ axes
    return centre, axes


def true_camera(p: Params) -> CameraModel:
    """The camera as the renderer has it: its real pose and lens."""
    w, h = p.camera.resolution
    f = focal_px(h, p.camera.fovy_deg)
    k = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
    c, axes = camera_axes(p, true=True)
    return CameraModel(k, np.array([p.camera.k1, p.camera.k2, 0.0, 0.0, 0.0]), axes.T, c, (w, h))


def detector_camera(p: Params) -> CameraModel:
    """The camera model the detector uses: the calibration if there is one, else the nominal camera."""
    cal, (w, h) = p.calibration, p.camera.resolution
    if cal.fx > 0.0:
        k = np.array([[cal.fx, 0.0, cal.cx], [0.0, cal.fy, cal.cy], [0.0, 0.0, 1.0]])
        r, _ = cv2.Rodrigues(np.array([cal.rx, cal.ry, cal.rz]))
        return CameraModel(k, np.array([cal.k1, cal.k2, 0.0, 0.0, 0.0]), r, np.array([cal.x, cal.y, cal.z]), (w, h))
    f = focal_px(h, p.camera.fovy_deg)
    c, axes = camera_axes(p, true=False)
    return CameraModel(np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]]), np.zeros(5),
                       axes.T, c, (w, h))


def expected_radius_px(p: Params, cam: CameraModel) -> float:
    """The ball's radius in pixels seen from the camera over the plate's centre."""
    top = PIVOT_HEIGHT + p.platform.pivot_depth
    return float(cam.k[1, 1]) * p.ball.radius / max(float(cam.c[2]) - top - p.ball.radius, 1e-6)


@dataclass(frozen=True)
class Detection:
    """The ball in a frame: centroid (u, v) in pixels, blob area (px), or ``found`` False."""
    found: bool
    u: float = math.nan
    v: float = math.nan
    area: float = 0.0


def ball_mask(image: np.ndarray, p: Params) -> np.ndarray:
    """The pixels of an RGB frame within the detector's HSV thresholds (uint8 0/255)."""
    d = p.detector
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    return cv2.inRange(hsv, (int(d.hue_min), int(d.sat_min), int(d.val_min)), (int(d.hue_max), 255, 255))


def detect(image: np.ndarray, p: Params, radius_px: float) -> Detection:
    """The largest blob of the ball's colour whose area lies within ``detector.min_area`` and
    ``max_area`` of the ball's expected area (π·radius_px²), and its centroid (the mask's first
    moments: sub-pixel)."""
    mask = ball_mask(image, p)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    expected = math.pi * radius_px**2
    lo, hi = p.detector.min_area * expected, p.detector.max_area * expected
    best, best_area = 0, 0
    for i in range(1, n):
        a = int(stats[i, cv2.CC_STAT_AREA])
        if lo <= a <= hi and a > best_area:
            best, best_area = i, a
    if best == 0:
        return Detection(False)
    x0, y0, w, h = (int(stats[best, j]) for j in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                   cv2.CC_STAT_HEIGHT))
    m = cv2.moments((labels[y0:y0 + h, x0:x0 + w] == best).astype(np.uint8), binaryImage=True)
    return Detection(True, x0 + m["m10"] / m["m00"], y0 + m["m01"] / m["m00"], float(best_area))


def plate_pose_from_tilt(alpha: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """(axes, origin) of the plate at tilt (α, β), as the mechanism's joints compose them
    (``plants.multibody``'s MJCF: the gimbal turns α about -y, the platform β about its x), the origin at
    the pivot."""
    return _rot(1, -math.degrees(alpha)) @ _rot(0, math.degrees(beta)), np.array([0.0, 0.0, PIVOT_HEIGHT])


def plate_point(cam: CameraModel, u: float, v: float, plate_r: np.ndarray, plate_origin: np.ndarray,
                height: float) -> np.ndarray:
    """The world point where the ray through pixel (u, v) meets the plane ``height`` above the plate's
    origin along its normal (the ball's centre: its radius above the top surface). ``plate_r``: the
    plate's axes in world (columns), ``plate_origin``: its origin (the pivot) in world."""
    d = cam.rays(np.array([[u, v]]))[0]
    n = plate_r[:, 2]
    p0 = plate_origin + height * n
    s = float(n @ (p0 - cam.c)) / float(n @ d)
    return cam.c + s * d


def reading(point: np.ndarray, plate_r: np.ndarray, plate_origin: np.ndarray, frame: str) -> tuple[float, float]:
    """The sensor's (x, y) of a world point, as ``plants.multibody.measure_state`` reports the ball: the
    platform-to-point vector in world axes (``frame = "world"``) or in the platform's (``"platform"``)."""
    r = point - plate_origin
    if frame == "world":
        return float(r[0]), float(r[1])
    q = plate_r.T @ r
    return float(q[0]), float(q[1])
