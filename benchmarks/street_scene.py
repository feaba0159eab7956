"""A textured street scene with known truth for the phone-photo triplet of issue 11
(benchmarks/bench_phone_triplet.py).

World frame (OpenCV's camera axes of an upright camera looking across the street): x along the
street, y down, z across it (towards the far side); the ground is the plane y = +H_CAM (the camera
height above it, 1.6 m). The scene is a set of textured axis-aligned rectangles:

- the far side's building fronts, planes z = z_k (12-17 m, one per building, 6-12 m wide, 7-16 m
  high) with the side walls x = const between two buildings of different setback;
- parked cars, boxes 4.2 x 1.5 x 1.8 m at z ~ 8 m in front of them;
- the ground (y = H_CAM) from the camera's side to the buildings;
- a uniform sky (no texture) above.

Each pixel of the (distorted) image is cast as a ray: the distorted normalised coordinates are
undistorted (Brown k1, k2, OpenCV's iterative undistortion to 1e-12), turned into the world by the
camera's attitude, intersected with every rectangle, and the nearest hit is shaded by its
texture: a unique coarse texture (1.5 cm per texel, three octaves of blurred noise) and a tiled
fine one (3 mm per texel) at a per-surface offset, windows on the fronts, a grey level per
surface. The image is then blurred (optics, Gaussian 0.6 px), gets sensor noise (2 grey levels)
and is JPEG-compressed (quality 88) and decoded: the input of SIFT.

Camera k: centre C_k, attitude R_k (camera-to-world, OpenCV axes). tmmkit's convention
(x right, y up, z towards the viewer; S = diag(1, -1, -1)): the relative orientation of images
i -> j is R = S R_i' R_j S, b = S R_i' (C_j - C_i), so that R_12 R_23 = R_13 exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from tmmkit.frames.rotations import rot_x, rot_y, rot_z

S = np.diag([1.0, -1.0, -1.0])
WIDTH, HEIGHT = 3264, 2448
H_CAM = 1.6
"""Camera height above the ground [m]."""
COARSE_M, FINE_M = 0.015, 0.003
"""Texel sizes of the coarse (unique) and fine (tiled) textures [m]."""
COARSE_N, FINE_N = 4096, 2048
BLUR_PX, NOISE, JPEG_QUALITY = 0.6, 2.0, 88


@dataclass
class Rect:
    """An axis-aligned rectangle: the plane x[axis] = value, bounded on the two other axes."""

    axis: int
    value: float
    lo: tuple[float, float]
    hi: tuple[float, float]
    grey: float
    offset: tuple[float, float]
    """Texture offset [m] (so that no two surfaces show the same texture)."""
    windows: tuple[float, float] | None = None
    """Window pitch (along, up) [m] on a front."""


@dataclass
class Scene:
    rects: list[Rect]
    coarse: np.ndarray
    fine: np.ndarray


@dataclass
class Shot:
    """One photo: camera matrix, distortion, attitude R (camera-to-world), centre C."""

    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    C: np.ndarray


def true_relative(a: Shot, b: Shot) -> tuple[np.ndarray, np.ndarray]:
    """(R2, b [m]) of images a -> b in tmmkit's convention (module docstring)."""
    return S @ a.R.T @ b.R @ S, S @ a.R.T @ (b.C - a.C)


def _noise_texture(n: int, rng: np.random.Generator, octaves) -> np.ndarray:
    """Periodic (tileable) noise (n, n), float32, unit std: white noise filtered in the
    frequency domain by a sum of Gaussians (blur sigma [texels], amplitude), each octave
    normalised to unit variance before weighting."""
    F = np.fft.rfft2(rng.normal(size=(n, n)))
    fy = np.fft.fftfreq(n)[:, None]
    fx = np.fft.rfftfreq(n)[None, :]
    f2 = fx**2 + fy**2
    H = np.zeros_like(f2)
    w = np.full(f2.shape[1], 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    for sigma, amp in octaves:
        G = np.exp(-2.0 * np.pi**2 * sigma**2 * f2)
        H += amp * G / np.sqrt(np.sum(w * G**2) / n**2)
    tex = np.fft.irfft2(F * H, s=(n, n)).astype(np.float32)
    return tex / tex.std()


def make_scene(seed: int) -> Scene:
    """A random street (module docstring), seeded."""
    rng = np.random.default_rng(seed)
    rects: list[Rect] = []
    x, z_prev, h_prev = -25.0, None, None

    def off():
        return (float(rng.uniform(0, COARSE_N * COARSE_M)), float(rng.uniform(0, COARSE_N * COARSE_M)))

    while x < 45.0:
        w = float(rng.uniform(6.0, 12.0))
        z = float(rng.uniform(12.0, 17.0))
        h = float(rng.uniform(7.0, 16.0))
        top = H_CAM - h
        rects.append(Rect(2, z, (x, top), (x + w, H_CAM), float(rng.uniform(90, 170)), off(),
                          (float(rng.uniform(2.2, 3.5)), float(rng.uniform(2.8, 3.4)))))
        if z_prev is not None and abs(z - z_prev) > 0.2:  # side wall at x between the two
            zlo, zhi = min(z, z_prev), max(z, z_prev)
            # the wall of the building set further forward, as high as it is
            hh = h if z < z_prev else h_prev
            rects.append(Rect(0, x, (H_CAM - hh, zlo), (H_CAM, zhi), float(rng.uniform(70, 150)),
                              off()))
        x, z_prev, h_prev = x + w, z, h
    # ground: from the near side to the buildings (y = H_CAM plane, bounded in x and z)
    rects.append(Rect(1, H_CAM, (-25.0, -3.0), (45.0, 17.0), 110.0, off()))
    # parked cars (boxes): front face z = zc, top y = H_CAM - 1.5, the ends x = const
    xc = -12.0
    while xc < 35.0:
        xc += float(rng.uniform(1.0, 7.0))
        if xc > 35.0:
            break
        zc, L, Hc, D = float(rng.uniform(7.5, 9.0)), 4.2, 1.5, 1.8
        g = float(rng.uniform(40, 200))
        rects.append(Rect(2, zc, (xc, H_CAM - Hc), (xc + L, H_CAM - 0.15), g, off()))
        rects.append(Rect(1, H_CAM - Hc, (xc, zc), (xc + L, zc + D), g * 0.9, off()))
        rects.append(Rect(0, xc, (H_CAM - Hc, zc), (H_CAM - 0.15, zc + D), g * 0.8, off()))
        rects.append(Rect(0, xc + L, (H_CAM - Hc, zc), (H_CAM - 0.15, zc + D), g * 0.8, off()))
        xc += L
    coarse = _noise_texture(COARSE_N, rng, ((1.0, 0.6), (4.0, 1.0), (16.0, 1.2), (60.0, 0.8)))
    fine = _noise_texture(FINE_N, rng, ((0.8, 1.0), (2.5, 0.8)))
    return Scene(rects, coarse, fine)


_OTHER = {0: (2, 1), 1: (0, 2), 2: (0, 1)}
"""Texture axes (u, v) of a rectangle of each plane axis (world axes; for a front: x, y)."""


def render(scene: Scene, shot: Shot, rng: np.random.Generator) -> np.ndarray:
    """The photo (uint8, WIDTH x HEIGHT) of the shot, JPEG-compressed (module docstring)."""
    u, v = np.meshgrid(np.arange(WIDTH, dtype=np.float32), np.arange(HEIGHT, dtype=np.float32))
    pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    und = cv2.undistortPoints(pts, shot.K, shot.dist, None, None, None,
                                  (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-12))
    xy = und.reshape(HEIGHT, WIDTH, 2)
    R = shot.R.astype(np.float32)
    d = [R[i, 0] * xy[..., 0] + R[i, 1] * xy[..., 1] + R[i, 2] for i in range(3)]
    C = shot.C
    depth = np.full((HEIGHT, WIDTH), np.inf, np.float32)
    which = np.full((HEIGHT, WIDTH), -1, np.int16)
    tu = np.zeros((HEIGHT, WIDTH), np.float32)
    tv = np.zeros((HEIGHT, WIDTH), np.float32)
    for k, r in enumerate(scene.rects):
        a = r.axis
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (r.value - C[a]) / d[a]
        ia, ib = _OTHER[a]
        pa = C[ia] + t * d[ia]
        pb = C[ib] + t * d[ib]
        # bounds: lo/hi are given on the two other axes in the order (first, second) of
        # the rectangle's definition: fronts (x, y), side walls (y, z), ground / roofs (x, z)
        if a == 0:
            py, pz = C[1] + t * d[1], C[2] + t * d[2]
            inside = (py >= r.lo[0]) & (py <= r.hi[0]) & (pz >= r.lo[1]) & (pz <= r.hi[1])
        elif a == 1:
            px, pz = C[0] + t * d[0], C[2] + t * d[2]
            inside = (px >= r.lo[0]) & (px <= r.hi[0]) & (pz >= r.lo[1]) & (pz <= r.hi[1])
        else:
            px, py = C[0] + t * d[0], C[1] + t * d[1]
            inside = (px >= r.lo[0]) & (px <= r.hi[0]) & (py >= r.lo[1]) & (py <= r.hi[1])
        hit = inside & (t > 0.1) & (t < depth)
        depth[hit] = t[hit]
        which[hit] = k
        tu[hit], tv[hit] = pa[hit], pb[hit]
    hit = which >= 0
    idx = np.where(hit, which, 0)
    ou = np.array([r.offset[0] for r in scene.rects], np.float32)[idx]
    ov = np.array([r.offset[1] for r in scene.rects], np.float32)[idx]
    mc = np.mod((tu + ou) / COARSE_M, COARSE_N).astype(np.float32)
    nc = np.mod((tv + ov) / COARSE_M, COARSE_N).astype(np.float32)
    coarse = cv2.remap(scene.coarse, mc, nc, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    mf = np.mod((tu + 7 * ou) / FINE_M, FINE_N).astype(np.float32)
    nf = np.mod((tv + 7 * ov) / FINE_M, FINE_N).astype(np.float32)
    fine = cv2.remap(scene.fine, mf, nf, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    grey = np.array([r.grey for r in scene.rects], np.float32)[idx]
    val = grey + 28.0 * coarse + 10.0 * fine
    for k, r in enumerate(scene.rects):
        if r.windows is None:
            continue
        m = which == k
        pu, pv = r.windows
        fu = np.mod(tu[m] - r.lo[0], pu) / pu
        fv = np.mod(tv[m] - r.hi[1], pv) / pv
        win = (fu > 0.3) & (fu < 0.75) & (fv > 0.25) & (fv < 0.7) & (tv[m] < H_CAM - 3.0)
        val[m] = np.where(win, 0.45 * val[m], val[m])
    sky = 215.0 - 25.0 * (v / HEIGHT)
    img = np.where(hit, val, sky).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), BLUR_PX)
    img += rng.normal(0.0, NOISE, img.shape).astype(np.float32)
    img8 = np.clip(img, 0, 255).astype(np.uint8)
    _, buf = cv2.imencode(".jpg", img8, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


WALKS = {
    "converging": ((15.0, 30.0), -1.0, (3.5, 5.5), (18.0, 28.0)),
    "diverging": ((-25.0, -10.0), 1.0, (2.5, 4.5), (10.0, 20.0)),
}
"""Walks: (first heading range [deg], turning sense, step range [m], turn range [deg]).
``converging``: the person turns back towards the buildings already photographed (the views
converge: pair 1-3 is 7-11 m and 36-56 deg apart); ``diverging``: the person turns ahead (pair
1-3 overlaps little)."""


def walk(seed: int, kind: str = "converging", focal_px: float = 2900.0, k1: float = 0.089,
         k2: float = -0.232):
    """Three shots of a person walking along the street (x) and turning (:data:`WALKS`), pitch
    up 4-10 deg, roll +-2 deg, height changes +-5 cm, a little motion across the street
    (+-0.3 m); seeded."""
    yaw_range, sense, step_range, turn_range = WALKS[kind]
    rng = np.random.default_rng(10_000 + seed)
    K = np.array([[focal_px, 0, (WIDTH - 1) / 2], [0, focal_px, (HEIGHT - 1) / 2], [0, 0, 1.0]])
    dist = np.array([k1, k2, 0.0, 0.0, 0.0])
    shots, x, yaw = [], 0.0, float(rng.uniform(*yaw_range))
    for k in range(3):
        if k:
            x += float(rng.uniform(*step_range))
            yaw += sense * float(rng.uniform(*turn_range))
        pitch = float(rng.uniform(4, 10))
        roll = float(rng.uniform(-2, 2))
        # camera-to-world: heading about the world's y (down) axis, then pitch up, roll
        R = rot_y(np.radians(yaw)) @ rot_x(np.radians(pitch)) @ rot_z(np.radians(roll))
        C = np.array([x, float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.3, 0.3))])
        shots.append(Shot(K, dist, R, C))
    return shots
