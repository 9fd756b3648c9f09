"""The rendered camera in the loop (``[camera] mode = "rendered"``): at each frame the scene is rendered
(``plants.camera``), the ball detected and put on the plate (``control.vision``), and that reading goes
into the one position sensor every loop shares (``control.hardware``: its frame timing, latency, the
hold of a missing reading, the estimator). Only the multibody plant has a scene to render."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..control import vision
from ..errors import InputError
from ..models.linkage import LinkageGeometry
from ..params import Params
from ..plants.camera import RenderedCamera, plate_pose


class CameraSensor:
    """Frames of a multibody plant's scene as the camera of ``p`` takes them, every 1/frame_rate s of the
    controller's samples (``ts``), each exposed over ``camera.exposure`` (its sub-frames at the samples
    nearest to evenly spread instants: the exposure's resolution is one sample)."""

    def __init__(self, p: Params, ts: float, video=None):
        if p.camera.frame_rate * ts > 1.0 + 1e-9:
            raise InputError(f"camera.frame_rate: a rendered camera takes at most one frame per controller sample "
                             f"(<= {1.0 / ts:g} Hz at this sample time), got {p.camera.frame_rate:g} Hz")
        self.p, self.ts = p, ts
        # the frames the controller saw, with the detector's view drawn on them (``overlay``), to an MP4
        self.writer = None
        if video is not None:
            import imageio.v2 as imageio
            self.writer = imageio.get_writer(video, fps=p.camera.frame_rate, codec="libx264", quality=7,
                                             macro_block_size=8, ffmpeg_log_level="error")
        self.rc = RenderedCamera(p)
        self.model_cam = vision.detector_camera(p)
        self.radius_px = vision.expected_radius_px(p, self.model_cam)
        n = int(p.camera.sub_frames)
        span = p.camera.exposure / ts
        self.offsets = sorted({int(round(span * j / (n - 1))) for j in range(n)} if n > 1 else {0})
        self.history: deque = deque(maxlen=self.offsets[-1] + 1)
        self.last_frame = -1
        self.height = p.platform.pivot_depth + p.ball.radius
        self.linkage = LinkageGeometry.from_params(p)
        self.frame_axes = p.sensor.frame
        # per frame: t, true x, true y (the mean over the exposure), read x, y (NaN: no ball found), u, v
        self.log: list[tuple[float, ...]] = []
        self.last_image: np.ndarray | None = None

    def close(self) -> None:
        self.rc.close()
        if self.writer is not None:
            self.writer.close()

    def overlay(self, image: np.ndarray, det, r: np.ndarray, o: np.ndarray, t: float, err_mm: float) -> np.ndarray:
        """The frame twice its size with what the detector made of it: the plate's outline and a 20 mm
        grid through the camera model it uses (where that model is wrong, the grid is off the plate), the
        blob accepted (green outline) and its centroid (red cross); the time and the reading's error."""
        import cv2
        z = 2
        big = cv2.resize(image, None, fx=z, fy=z, interpolation=cv2.INTER_NEAREST)
        half = self.p.platform.side / 2
        top = self.p.platform.pivot_depth
        for v in np.arange(-half, half + 1e-9, 0.02):
            for line in (np.array([[v, -half, top], [v, half, top]]), np.array([[-half, v, top], [half, v, top]])):
                pts = self.model_cam.project(o + line @ r.T) * z + (z - 1) / 2
                edge = abs(abs(v) - half) < 1e-9
                cv2.line(big, tuple(int(round(c)) for c in pts[0]), tuple(int(round(c)) for c in pts[1]),
                         (255, 255, 255) if edge else (150, 150, 150), 1, cv2.LINE_AA)
        if det.found:
            mask = vision.ball_mask(image, self.p)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            near = [c for c in contours if cv2.pointPolygonTest(c, (det.u, det.v), False) >= 0]
            if near:
                cv2.drawContours(big, [(near[0] * z + (z - 1) // 2)], -1, (0, 220, 0), 1)
            cu, cv_ = int(round(det.u * z + (z - 1) / 2)), int(round(det.v * z + (z - 1) / 2))
            cv2.drawMarker(big, (cu, cv_), (255, 0, 0), cv2.MARKER_CROSS, 10, 1)
        text = f"t = {t:5.2f} s  " + (f"error {err_mm:.2f} mm" if det.found else "no ball found")
        cv2.rectangle(big, (0, 0), (big.shape[1] - 1, 22), (20, 20, 20), -1)      # a dark band: legible on glass
        cv2.putText(big, text + "   (+x right, +y up)", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                    cv2.LINE_AA)
        return big

    def observe(self, k: int, qpos: np.ndarray, theta: tuple[float, float]) -> tuple[bool, float, float]:
        """Sample k with the scene at joint positions ``qpos`` and the encoders at ``theta`` (the motor
        angles, rad): (a frame was taken, its x, y). The plate's pose that puts the pixel on it is the
        measured one: the linkage's kinematics of the encoders' angles (``models.linkage``)."""
        self.history.append(qpos.copy())
        f = int(math.floor(k * self.ts * self.p.camera.frame_rate + 1e-9))   # as control.hardware counts
        if f <= self.last_frame:
            return False, math.nan, math.nan
        self.last_frame = f
        subs = [self.history[-1 - o] for o in reversed(self.offsets) if o < len(self.history)]
        truth, renders = [], []
        for q in subs:              # the current sample last: the plate's pose below is the frame's own
            renders.append(self.rc.render_pinhole(q))
            r, o = plate_pose(self.rc.model, self.rc.data)
            b = self.rc.data.xpos[self.rc.model.body("ball").id]
            truth.append(vision.reading(b, r, o, self.frame_axes))
        image = self.rc.finish(np.mean(renders, axis=0), f)
        self.last_image = image
        det = vision.detect(image, self.p, self.radius_px)
        x = y = math.nan
        if det.found:
            mr, mo = vision.plate_pose_from_tilt(float(self.linkage.platform_angle(theta[0])),
                                                 float(self.linkage.platform_angle(theta[1])))
            x, y = vision.reading(vision.plate_point(self.model_cam, det.u, det.v, mr, mo, self.height), mr, mo,
                                  self.frame_axes)
        tx, ty = np.mean(truth, axis=0)
        self.log.append((k * self.ts, float(tx), float(ty), x, y, det.u, det.v))
        if self.writer is not None:
            err = math.hypot(x - tx, y - ty) * 1e3
            self.writer.append_data(self.overlay(image, det, r, o, k * self.ts, err))
        return True, x, y

    def __enter__(self) -> "CameraSensor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class CameraRig:
    """A rig controller (``sim.runner.RigController``'s interface) with a rendered camera before its
    position sensor, for the compiled plants on the generic loop: at each sample the render model is
    posed at the plant's state (plate tilt, the ball on it and its height above, the motor angles) and
    the camera's reading replaces the ball's position."""

    def __init__(self, rig, camera: CameraSensor, plant):
        self.rig, self.camera, self.plant = rig, camera, plant
        self.seen = (0.0, 0.0)

    def reset(self, x, y, thx, thy) -> None:
        self.seen = (x, y)
        self.rig.reset(x, y, thx, thy)

    def control(self, k, x, y, thx, thy, xr, yr):
        tilt = self.plant.platform_angles()
        q = self.camera.rc.pose_plate(tilt, self.plant.plate_position(), lift=max(0.0, self.plant.gap()),
                                      theta=(thx, thy))
        taken, cx, cy = self.camera.observe(k, q, (thx, thy))
        if taken:
            self.seen = (cx, cy)
        return self.rig.control(k, self.seen[0], self.seen[1], thx, thy, xr, yr)

