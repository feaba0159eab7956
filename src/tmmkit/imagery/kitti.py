"""The camera of a KITTI odometry sequence from its ``calib.txt`` (Geiger et al. 2012).

Each line of ``calib.txt`` is a 3 x 4 projection matrix P = K [I | t] of one rectified camera,
row by row, optionally after a tag (``P0:`` ... ``P3:``, ``Tr:``); the images are rectified, so
the camera has no distortion: focal_px = P[0, 0], focal_y_px = P[1, 1], cx = P[0, 2],
cy = P[1, 2]. The file holds no image size: it is given, or read from the first image of a
folder ``image_0``, ``image_l`` or ``image_2`` beside the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tmmkit.errors import InputError
from tmmkit.photo.camera import Camera

IMAGE_FOLDERS = ("image_0", "image_l", "image_2")


def read_kitti_calib(path: str | Path, index: int = 0) -> np.ndarray:
    """The projection matrix (3, 4) of camera ``index`` (line ``index``) of a calib.txt."""
    p = Path(path)
    try:
        lines = [ln.split() for ln in p.read_text(encoding="utf-8").splitlines() if ln.strip()]
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{p}: cannot read the calibration ({e})") from None
    if not 0 <= index < len(lines):
        raise InputError(f"{p}: no camera {index} (the file has {len(lines)} lines)")
    f = lines[index]
    if f and f[0].endswith(":"):
        f = f[1:]
    try:
        P = np.array([float(v) for v in f])
    except ValueError:
        raise InputError(f"{p}, line {index + 1}: expected 12 numbers (a 3 x 4 projection "
                         "matrix)") from None
    if P.size != 12 or not np.all(np.isfinite(P)):
        raise InputError(f"{p}, line {index + 1}: expected 12 finite numbers (a 3 x 4 "
                         f"projection matrix), found {P.size}")
    P = P.reshape(3, 4)
    if not (P[0, 0] > 0 and P[1, 1] > 0 and P[2, 2] == 1.0):
        raise InputError(f"{p}, line {index + 1}: not a projection matrix K [I | t] "
                         "(fx, fy > 0, P[2, 2] = 1)")
    return P


def kitti_camera(path: str | Path, size: tuple[int, int] | None = None, index: int = 0) -> Camera:
    """The rectified camera ``index`` of a calib.txt (module docstring)."""
    import cv2

    P = read_kitti_calib(path, index)
    if size is None:
        folder = Path(path).parent
        imgs = [q for d in IMAGE_FOLDERS if (folder / d).is_dir()
                for q in sorted((folder / d).glob("*.png"))[:1]]
        if not imgs:
            raise InputError(f"{path}: calib.txt has no image size and no image folder "
                             f"({', '.join(IMAGE_FOLDERS)}) is beside it; give the size")
        img = cv2.imread(str(imgs[0]), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(f"{imgs[0]}: cannot read the image")
        size = (img.shape[1], img.shape[0])
    return Camera(int(size[0]), int(size[1]), float(P[0, 0]), float(P[0, 2]), float(P[1, 2]),
                  focal_y_px=float(P[1, 1]))
