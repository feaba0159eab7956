"""A synthetic image sequence with known poses: a textured facade filmed by a camera driving
past it (a sideways survey, as the thesis's Turin video), including a stop; for the tests, the
shipped example and the documentation.

World frame (OpenCV's camera axes at the start): x along the facade (driving direction), y down,
z towards the facade; the facade is the plane z = D. Camera k has the centre C_k and the
attitude R_k (camera-to-world, camera axes x right, y down, z forward). A facade point
X = A (tu, tv, 1)' of texture pixel (tu, tv), A = [[1/ppm, 0, x0], [0, 1/ppm, y0], [0, 0, D]],
images at K R_k' (X - C_k), so frame k is the texture warped by the homography

    H_k = K R_k' (A - C_k e3'),

rendered with ``cv2.warpPerspective`` (bilinear) plus Gaussian sensor noise. The true relative
orientation of frames i -> j in tmmkit's convention (x right, y up, z towards the viewer;
S = diag(1, -1, -1)) is R = S R_i' R_j S, b = S R_i' (C_j - C_i) (as for KITTI's poses).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError
from tmmkit.frames.rotations import rot_x, rot_y
from tmmkit.io.atomic import atomic_path
from tmmkit.photo.camera import Camera

S = np.diag([1.0, -1.0, -1.0])
WIDTH, HEIGHT, FOCAL_PX = 480, 320, 400.0
"""The synthetic camera: 480 x 320 px, c = 400 px, principal point at the centre."""
DISTANCE_M = 10.0
"""Distance of the facade [m]."""
PX_PER_M = 60.0
"""Texture resolution [px/m] (1.5 texture pixels per image pixel at DISTANCE_M)."""
NOISE = 2.0
"""Sensor noise [grey levels, 1 sigma]."""
JPEG_QUALITY = 90
"""Motion-JPEG quality of the rendered video (0-100)."""


@dataclass
class SyntheticSequence:
    """Poses and camera of a rendered sequence (module docstring)."""

    camera: Camera
    R: np.ndarray
    """(n, 3, 3) camera-to-world attitudes (OpenCV camera axes)."""
    C: np.ndarray
    """(n, 3) camera centres [m] in the world frame."""
    fps: float
    moving: np.ndarray
    """(n,) False for the repeated frames of the stop (same pose as the frame before)."""

    def true_relative(self, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """(R2, b [m]) of frames i -> j in tmmkit's convention (module docstring)."""
        return S @ self.R[i].T @ self.R[j] @ S, S @ self.R[i].T @ (self.C[j] - self.C[i])

    def true_model_pose(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """(M_j, C_j [m]) in the model frame of frame 0 (tmmkit's convention)."""
        return self.true_relative(0, j)

    def homography(self, k: int) -> np.ndarray:
        """H_k: texture pixels -> pixels of frame k."""
        A = np.array([[1 / PX_PER_M, 0, X0_M], [0, 1 / PX_PER_M, -TEXTURE_H_M / 2],
                      [0, 0, DISTANCE_M]])
        return self.camera.K @ self.R[k].T @ (A - np.outer(self.C[k], [0, 0, 1.0]))

    def true_overlap(self, i: int, j: int) -> float:
        """Share of frame i seen in frame j (the plane's exact homography footprint)."""
        import cv2

        w, h = self.camera.width, self.camera.height
        H = self.homography(i) @ np.linalg.inv(self.homography(j))
        q = np.array([[0, 0, 1], [w, 0, 1], [w, h, 1], [0, h, 1]], float) @ H.T
        poly = (q[:, :2] / q[:, 2:]).astype(np.float32)
        frame = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)
        return float(cv2.intersectConvexConvex(poly, frame)[0] / (w * h))


X0_M = -10.0
"""Facade texture's left edge [m] (world x)."""
TEXTURE_W_M, TEXTURE_H_M = 50.0, 16.0
"""Facade texture size [m]."""


def facade_texture(seed: int = 0) -> np.ndarray:
    """A facade texture (uint8): blurred noise at three scales and a grid of dark windows."""
    import cv2

    rng = np.random.default_rng(seed)
    h, w = int(TEXTURE_H_M * PX_PER_M), int(TEXTURE_W_M * PX_PER_M)
    tex = np.zeros((h, w), np.float32)
    for sigma, amp in ((1.5, 1.0), (5.0, 1.4), (18.0, 1.8)):
        n = cv2.GaussianBlur(rng.normal(size=(h, w)).astype(np.float32), (0, 0), sigma)
        tex += amp * n / n.std()
    step = int(2.5 * PX_PER_M)
    for y in range(int(0.6 * PX_PER_M), h - step // 2, step):
        for x in range(int(0.4 * PX_PER_M), w - step // 2, step):
            tex[y:y + int(1.3 * PX_PER_M), x:x + int(1.0 * PX_PER_M)] -= 2.5
    tex = (tex - tex.min()) / (tex.max() - tex.min())
    return np.clip(255 * tex, 0, 255).astype(np.uint8)


def facade_sequence(n_frames: int = 70, *, step_m: float = 0.25, stop: tuple[int, int] = (30, 12),
                    yaw_deg: float = 3.0, fps: float = 10.0) -> SyntheticSequence:
    """Poses of the drive past the facade: ``step_m`` per frame along x with a slow swing of the
    heading (+-``yaw_deg``, period 40 frames: the curves), small pitch and height changes, and a
    stop of ``stop[1]`` frames from frame ``stop[0]`` (the pose repeated)."""
    if n_frames < 3:
        raise InputError("a synthetic sequence needs at least 3 frames")
    moving = np.ones(n_frames, dtype=bool)
    s0, ns = stop
    moving[s0 + 1:s0 + 1 + ns] = False
    k = np.cumsum(moving) - 1  # the motion's own clock (frozen during the stop)
    x = step_m * k
    R = np.array([rot_y(np.radians(yaw_deg) * np.sin(2 * np.pi * t / 40.0))
                  @ rot_x(np.radians(0.5) * np.sin(2 * np.pi * t / 25.0)) for t in k])
    C = np.column_stack([x, 0.05 * np.sin(2 * np.pi * k / 30.0), 0.1 * np.sin(2 * np.pi * k / 50)])
    cam = Camera(WIDTH, HEIGHT, FOCAL_PX, WIDTH / 2, HEIGHT / 2)
    return SyntheticSequence(cam, R, C, fps, moving)


def render(seq: SyntheticSequence, texture: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Frame k (uint8) of the sequence: the warped texture plus sensor noise."""
    import cv2

    img = cv2.warpPerspective(texture, seq.homography(k), (seq.camera.width, seq.camera.height),
                              flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    noisy = img.astype(np.float32) + rng.normal(0.0, NOISE, img.shape).astype(np.float32)
    return np.clip(noisy, 0, 255).astype(np.uint8)


def write_video(path: str | Path, seq: SyntheticSequence, *, seed: int = 0,
                quality: int = JPEG_QUALITY) -> Path:
    """Render the sequence into a Motion-JPEG AVI (written atomically; the temporary name keeps
    the suffix, which OpenCV needs to choose the container)."""
    import cv2

    tex = facade_texture(seed)
    rng = np.random.default_rng(seed + 1)
    path = Path(path)
    with atomic_path(path) as tmp:
        w = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"MJPG"), seq.fps,
                            (seq.camera.width, seq.camera.height), isColor=False)
        if not w.isOpened():
            raise InputError(f"{path}: OpenCV cannot write a Motion-JPEG video here")
        w.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
        for k in range(len(seq.C)):
            w.write(render(seq, tex, k, rng))
        w.release()
    return path


def write_frames(folder: str | Path, seq: SyntheticSequence, *, seed: int = 0) -> list[Path]:
    """Render the sequence as PNG files frame_000.png ... into ``folder``."""
    import cv2

    tex = facade_texture(seed)
    rng = np.random.default_rng(seed + 1)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for k in range(len(seq.C)):
        p = folder / f"frame_{k:03d}.png"
        with atomic_path(p) as tmp:  # the temporary name keeps the suffix (.png)
            cv2.imwrite(str(tmp), render(seq, tex, k, rng))
        out.append(p)
    return out
