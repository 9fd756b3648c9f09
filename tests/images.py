"""What a written figure or video must be to count as one: a decodable image of the size it was drawn
at, with ink on it (a blank or all-black canvas, or a text-only error image, fails)."""

from pathlib import Path

import numpy as np


def assert_png(path: Path, *, min_ink: float = 0.01, max_ink: float = 0.7, size: tuple[int, int] | None = None):
    import matplotlib.image as mpimg
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name}: not a PNG"
    img = mpimg.imread(path)
    h, w = img.shape[:2]
    assert h >= 150 and w >= 150, f"{path.name}: {w} x {h} px"
    if size is not None:
        assert (w, h) == size, f"{path.name}: {w} x {h} px, drawn at {size}"
    rgb = img[..., :3]
    ink = float(np.mean(np.any(rgb < 0.9, axis=-1)))   # the share of pixels that are not (near) white
    assert min_ink <= ink <= max_ink, f"{path.name}: {ink:.3f} of the pixels inked"
    assert len(np.unique(rgb.reshape(-1, 3).round(2), axis=0)) > 8, f"{path.name}: too few colours for a plot"


def assert_video(path: Path, *, min_frames: int = 10):
    import imageio.v2 as imageio
    with imageio.get_reader(path) as r:
        n = r.count_frames()
        first = r.get_data(0)
    assert n >= min_frames, f"{path.name}: {n} frames"
    assert first.ndim == 3 and first.std() > 5, f"{path.name}: the first frame is flat"
