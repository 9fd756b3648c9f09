"""A camera over the plate that renders the MuJoCo scene (``[camera] mode = "rendered"``).

Each frame is the mean of ``camera.sub_frames`` offscreen renders over the exposure (motion blur), seen
through the true camera (its mounting errors, ``control.vision.true_camera``), under the lighting level
and colour cast of the parameters, through the lens's radial distortion (``k1``, ``k2``, applied by
remapping the pinhole render), with Gaussian sensor noise (seeded by ``sensor.seed`` and the frame).

The renderer has its own copy of the model and data: it poses a copy at the plant's joint positions, so
rendering changes nothing the plant computes. In this copy alone the ball is painted a ping-pong orange
(a colour a threshold can find; the plant's videos keep theirs) and, for ``ballplate calibrate camera``,
a checkerboard of known squares may lie on the plate.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..control.vision import CameraModel, true_camera
from ..params import Params
from .multibody import build_mjcf, mujoco

BALL_RGBA = "1 0.45 0.05 1"     # orange: hue about 12 on OpenCV's 0-180 scale


def board_geoms(top: float, squares: tuple[int, int], square: float) -> str:
    """A checkerboard ``top`` above its body's origin: a white backing, black squares ``square`` m wide,
    ``squares`` (columns along x, rows along y), centred. Its inner corners are :func:`board_corners`,
    0.4 mm above ``top``."""
    nx, ny = squares
    out = [f'<geom type="box" pos="0 0 {top + 0.0001}" size="{nx * square / 2 + square / 2} '
           f'{ny * square / 2 + square / 2} 0.0001" rgba="1 1 1 1" contype="0" conaffinity="0" mass="0"/>']
    for i in range(nx):
        for j in range(ny):
            if (i + j) % 2 == 0:
                cx, cy = (i - (nx - 1) / 2) * square, (j - (ny - 1) / 2) * square
                out.append(f'<geom type="box" pos="{cx} {cy} {top + 0.0003}" size="{square / 2} {square / 2} 0.0001" '
                           'rgba="0 0 0 1" contype="0" conaffinity="0" mass="0"/>')
    return "\n".join(out)


def board_corners(squares: tuple[int, int], square: float) -> np.ndarray:
    """The board's inner corners in the plate's axes (z: the top surface), row by row along x, as
    ``cv2.findChessboardCorners`` orders them for a board seen with x to the image's right."""
    nx, ny = squares
    xs = (np.arange(nx - 1) - (nx - 2) / 2) * square
    ys = (np.arange(ny - 1) - (ny - 2) / 2) * square
    return np.array([[x, y, 0.0] for y in ys[::-1] for x in xs])


class RenderedCamera:
    """Renders frames of a plant's scene as the camera of ``p`` sees them."""

    def __init__(self, p: Params, *, board: tuple[tuple[int, int], float] | None = None):
        self.params = p
        self.cam: CameraModel = true_camera(p)
        w, h = p.camera.resolution
        xml = build_mjcf(p)
        xml = xml.replace('rgba="0.8 0.8 0.85 1"', f'rgba="{BALL_RGBA}"', 1)   # the ball's geom
        c, axes = self.cam.c, self.cam.r.T       # MuJoCo's camera: x right, y up, looking along -z
        mj_x, mj_y = axes[:, 0], -axes[:, 1]
        cam_xml = (f'<camera name="overhead" pos="{c[0]:.17g} {c[1]:.17g} {c[2]:.17g}" fovy="{p.camera.fovy_deg}" '
                   f'xyaxes="{" ".join(f"{v:.17g}" for v in (*mj_x, *mj_y))}"/>')
        if board is not None:   # one on the plate, one held freely before the camera (a mocap body)
            xml = xml.replace('<site name="ref"', board_geoms(p.platform.pivot_depth, *board) + '\n<site name="ref"', 1)
            cam_xml += (f'\n<body name="free_board" mocap="true" pos="0 0 -1">{board_geoms(0.0, *board)}</body>')
        xml = xml.replace("</worldbody>", cam_xml + "\n</worldbody>", 1)
        xml = xml.replace('offwidth="1280" offheight="960"', f'offwidth="{max(w, 1280)}" offheight="{max(h, 960)}"')
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        m.vis.quality.shadowsize = 0           # no shadow maps: half the cost in software GL, and no
        m.light_castshadow[:] = 0              # dark ball shadow for the threshold to merge with
        m.site_rgba[:, 3] = 0.0                # the reference marker is the simulation's, not the rig's
        lvl = p.camera.light
        m.light_diffuse[:] *= lvl
        m.light_ambient[:] *= lvl
        m.vis.headlight.diffuse[:] = np.asarray(m.vis.headlight.diffuse) * lvl
        m.vis.headlight.ambient[:] = np.asarray(m.vis.headlight.ambient) * lvl
        self.renderer = mujoco.Renderer(m, height=h, width=w)
        self._gain = np.array([p.camera.cast_r, p.camera.cast_g, p.camera.cast_b])
        self._maps = self._distortion_maps() if (p.camera.k1 or p.camera.k2) else None
        self._seed = int(p.sensor.seed)

    def _distortion_maps(self):
        """For each pixel of the distorted image, where it lies in the pinhole image (OpenCV inverts the
        distortion model): the maps of ``cv2.remap``."""
        w, h = self.cam.size
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        pts = np.stack([uu.ravel(), vv.ravel()], axis=1).reshape(-1, 1, 2)
        ideal = cv2.undistortPoints(pts, self.cam.k, self.cam.dist, P=self.cam.k).reshape(h, w, 2)
        return ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32)

    def close(self) -> None:
        self.renderer.close()

    def render_pinhole(self, qpos: np.ndarray) -> np.ndarray:
        """One render (float RGB, 0-255) of the scene at joint positions ``qpos``, no lens or noise."""
        self.data.qpos[:] = qpos                 # (the mocap board, where there is one, stays posed)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)     # the camera's and lights' poses (not in kinematics)
        self.renderer.update_scene(self.data, camera="overhead")
        return self.renderer.render().astype(np.float64)

    def frame(self, qposes, index: int) -> np.ndarray:
        """Frame ``index`` (uint8 RGB) exposed over the joint positions ``qposes`` (the sub-frames)."""
        return self.finish(np.mean([self.render_pinhole(q) for q in qposes], axis=0), index)

    def finish(self, img: np.ndarray, index: int) -> np.ndarray:
        """The exposure ``img`` (float RGB, the sub-frames' mean) as the sensor delivers frame ``index``:
        colour cast, the lens's distortion, noise, 8 bits."""
        img = img * self._gain
        if self._maps is not None:
            map_u, map_v = self._maps
            img = cv2.remap(img.astype(np.float32), map_u, map_v, interpolation=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_CONSTANT)
        if self.params.camera.noise > 0:
            rng = np.random.default_rng([self._seed, index])
            img = img + rng.normal(0.0, self.params.camera.noise, img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    def pose_plate(self, tilt: tuple[float, float], ball: tuple[float, float] | None = None, *, lift: float = 0.0,
                   theta: tuple[float, float] | None = None) -> np.ndarray:
        """Joint positions with the plate at tilt (α, β) (rad) and the ball at (x, y) on it (plate axes;
        None: far off the scene), ``lift`` m above touching; ``theta``: the motor angles (the links'
        pose; the couplers are left as they are, a camera over the plate does not see them). For views
        without a simulation (calibration) and for a compiled plant's state."""
        m, d = self.model, self.data
        d.qpos[:] = m.qpos0
        jid = lambda n: int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)])  # noqa: E731
        d.qpos[jid("tilt_x")], d.qpos[jid("tilt_y")] = tilt
        if theta is not None:
            d.qpos[jid("motor_x")], d.qpos[jid("motor_y")] = theta
        mujoco.mj_kinematics(m, d)
        pl = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "platform")
        rot, org = d.xmat[pl].reshape(3, 3), d.xpos[pl]
        b = jid("ball_free")
        if ball is None:
            d.qpos[b:b + 3] = (5.0, 5.0, -5.0)
        else:
            h = self.params.platform.pivot_depth + self.params.ball.radius + lift
            d.qpos[b:b + 3] = org + rot @ np.array([ball[0], ball[1], h])
        return d.qpos.copy()


def pose_free_board(rc: "RenderedCamera", pos, rot: np.ndarray, tilt_away: bool = True) -> np.ndarray:
    """Joint positions with the free board at ``pos`` (world, m) turned by ``rot`` (its axes in world),
    the plate turned on edge out of the view (its own board hidden) and the ball far off."""
    q = rc.pose_plate((math.pi / 2, 0.0) if tilt_away else (0.0, 0.0), None)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.asarray(rot, float).ravel())
    rc.data.mocap_pos[0], rc.data.mocap_quat[0] = pos, quat
    return q


def plate_pose(model, data) -> tuple[np.ndarray, np.ndarray]:
    """(axes, origin) of the platform body in world: columns of its rotation, the pivot."""
    pl = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "platform")
    return data.xmat[pl].reshape(3, 3).copy(), data.xpos[pl].copy()
