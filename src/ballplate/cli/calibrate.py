"""``ballplate calibrate camera|colour``: the rendered camera's model and the detector's colour
thresholds, found from rendered frames (``ballplate.calibrate``), written into a params file."""

from __future__ import annotations

import json
import os
import sys
from dataclasses import asdict, replace
from pathlib import Path

from ..errors import InputError


def _write_params(p, out: str) -> None:
    """The complete params file of ``p`` at ``out``, whole or not at all (written beside, then moved)."""
    from ..params import params_toml
    path = _check_out(out)
    tmp = path.with_name(f".{path.name}.partial")
    try:
        tmp.write_text(params_toml(p), encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise InputError(f"--out: cannot write {path}: {exc.strerror or exc}") from None


def _check_out(out: str | None) -> Path:
    """``--out``'s file, checked before any work: a name in an existing, writable folder."""
    from ..params import short_text
    path = Path(out or "")
    if out is None or not out.strip() or path.is_dir():
        raise InputError(f"--out: expected a file name for the params, got {short_text(out)}")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"--out: {short_text(str(parent))} is not an existing folder")
    if not os.access(parent, os.W_OK):
        raise InputError(f"--out: the folder {short_text(str(parent))} cannot be written")
    return path


def _json(out: dict, section: str, value) -> int:
    """``--json``: the result with its params section as a table."""
    out = {k: v for k, v in out.items() if k != section}
    out[section] = asdict(value)
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


def _cmd_camera(args) -> int:
    from ..calibrate import calibrate_camera
    from ..params import check_number, load_params
    p = load_params(args.params)
    tilt = check_number("--tilt", args.tilt, positive=False, minimum=5.0, maximum=60.0, unit="deg")
    views = check_number("--views", args.views, minimum=5, maximum=200)
    if views != int(views):
        raise InputError(f"--views: must be a whole number from 5 to 200, got {args.views:g}")
    if args.out:
        _check_out(args.out)
    r = calibrate_camera(p, tilt_deg=tilt, free_views=int(views))
    cal = r["calibration"]
    if args.out:
        _write_params(replace(p, calibration=cal), args.out)
    if args.json:
        return _json(r, "calibration", cal)
    t = r["true"]
    print(f"camera calibrated from {r['views']} views of the board on the plate and {r['free_views']} held before "
          f"the camera (of {args.views:g} asked); {r['views_dropped']} of them dropped as far off the fit")
    print(f"  focal length   {cal.fx:8.2f} x {cal.fy:.2f} px   (true {t['focal_px']:.2f}; error {r['focal_error_px']:.2f} px)")
    print(f"  centre         ({cal.x * 1e3:.2f}, {cal.y * 1e3:.2f}, {cal.z * 1e3:.2f}) mm   (true ({t['x'] * 1e3:.2f}, "
          f"{t['y'] * 1e3:.2f}, {t['z'] * 1e3:.2f}); error {r['position_error_mm']:.3f} mm)")
    print(f"  orientation    error {r['angle_error_deg']:.4f} deg")
    print(f"  lens           k1 {cal.k1:.4f}, k2 {cal.k2:.4f}   (true {t['k1']:g}, {t['k2']:g}; the two trade off "
          "over a small image: judge the fit by the reprojection)")
    print(f"  reprojection   {r['reprojection_error_px']:.3f} px RMS")
    if args.out:
        print(f"  wrote {args.out} (its [calibration] is what the detector now uses)")
    return 0


def _cmd_colour(args) -> int:
    from ..calibrate import calibrate_colour
    from ..params import load_params
    p = load_params(args.params)
    if p.camera.mode != "rendered":
        raise InputError('camera.mode: colour calibration renders frames; set [camera] mode = "rendered"')
    if args.out:
        _check_out(args.out)
    r = calibrate_colour(p)
    if args.out:
        _write_params(replace(p, detector=r["detector"]), args.out)
    if args.json:
        return _json(r, "detector", r["detector"])
    d = r["detector"]
    print(f"ball colour from {r['frames']} frames: hue {d.hue_min:.0f}-{d.hue_max:.0f}, saturation >= {d.sat_min:.0f}, "
          f"value >= {d.val_min:.0f} (OpenCV's scales)")
    print(f"  found in {r['found']} of {r['frames']} frames; largest error {r['max_error_mm']:.2f} mm with this params' "
          f"camera model; background pixels accepted {100 * r['background_accepted']:.3f} %")
    if args.out:
        print(f"  wrote {args.out}")
    return 0


def register(sub) -> None:
    sp = sub.add_parser("calibrate", help="the rendered camera's model, or the ball's colour, from rendered frames")
    which = sp.add_subparsers(dest="what", required=True)
    cam = which.add_parser("camera", help="intrinsics, lens and pose from views of a checkerboard (OpenCV)",
                           description="Render a 9 x 7 checkerboard of 20 mm squares on the plate at 17 tilts and held "
                                       "freely before the camera, find its corners, calibrate the camera (OpenCV) and "
                                       "report the errors against the true camera; --out writes the params with the "
                                       "[calibration] the detector then uses.")
    cam.add_argument("--params", metavar="FILE", help='params with [camera] mode = "rendered" (the true camera)')
    cam.add_argument("--out", metavar="FILE", help="write the params with this [calibration] here")
    cam.add_argument("--tilt", type=float, default=25.0,
                     help="the plate's tilt in the board's views, 5 to 60 deg (default 25; beyond the linkage's "
                          "reach on purpose: the views are posed, as a hand tilts a board, not driven)")
    cam.add_argument("--views", type=float, default=30, metavar="N",
                     help="views of the board held before the camera to aim for (5 to 200, default 30; those "
                          "whose corners are not all found are not kept)")
    cam.add_argument("--json", action="store_true", help="print the result as JSON")
    cam.set_defaults(func=_cmd_camera)
    col = which.add_parser("colour", aliases=["color"], help="the detector's HSV thresholds for the ball",
                           description="Render the ball at 13 places on the level plate under the params' lighting "
                                       "and pick the [detector]'s HSV thresholds from its pixels; refused where the "
                                       "ball cannot be told from the plate.")
    col.add_argument("--params", metavar="FILE", help='params with [camera] mode = "rendered"')
    col.add_argument("--out", metavar="FILE", help="write the params with this [detector] here")
    col.add_argument("--json", action="store_true", help="print the result as JSON")
    col.set_defaults(func=_cmd_colour)
