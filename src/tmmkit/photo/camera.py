"""Interior orientation: the camera model (thesis 4.1-4.2).

Pixel coordinates (u, v) are measured from the top-left corner of the top-left pixel's centre
convention of OpenCV: x right, y down, in pixels. Image coordinates (xi, eta) are measured from
the principal point, x right, y UP, in pixels (multiply by ``pixel_size`` for millimetres); the
image vector of a point is (xi, eta, -c) with c the principal distance in pixels, z towards the
viewer (thesis eq 73-76, 80).

Lens distortion follows OpenCV's models on normalised coordinates x = (u - cx)/f, y = (v - cy)/f:

- ``brown`` (Brown 1966 / Conrady, OpenCV's default): r^2 = x^2 + y^2,
  x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2),
  y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y;
- ``fisheye`` (OpenCV cv2.fisheye, Kannala & Brandt 2006): theta = atan(r),
  theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8), x_d = x theta_d / r.

Undistortion inverts these by Newton's method to 1e-12 in normalised units (well below 1e-6 px),
unlike OpenCV's default 5 fixed-point iterations of undistortPoints.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tmmkit.errors import InputError, NumericalError

MODELS = ("brown", "fisheye")
BROWN_KEYS = ("k1", "k2", "k3", "p1", "p2")
FISHEYE_KEYS = ("k1", "k2", "k3", "k4")

EXAMPLE_TOML = """\
# tmmkit camera file (TOML). Pixel coordinates: origin at the top-left corner, x right, y down
# (as OpenCV); tie point files use the same pixel coordinates unless told otherwise.
[camera]
width = 1920        # image width [px]
height = 1080       # image height [px]
focal_px = 1400.0   # principal distance c [px] (OpenCV fx; fy may differ: focal_y_px)
cx = 960.0          # principal point, x [px]
cy = 540.0          # principal point, y [px]
pixel_size_mm = 0.0 # optional: pixel size [mm] to report image coordinates in mm (0 = unknown)
model = "brown"     # "brown": k1 k2 k3 p1 p2  |  "fisheye": k1 k2 k3 k4 (OpenCV models)

[camera.distortion] # coefficients on normalised coordinates, default 0
k1 = 0.0
k2 = 0.0
k3 = 0.0
p1 = 0.0
p2 = 0.0
"""


@dataclass
class Camera:
    """Pinhole camera with Brown or fish-eye distortion (OpenCV conventions, pixels)."""

    width: int
    height: int
    focal_px: float
    cx: float
    cy: float
    model: str = "brown"
    dist: dict[str, float] = field(default_factory=dict)
    focal_y_px: float | None = None
    pixel_size_mm: float = 0.0

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise InputError(f"camera model must be one of {', '.join(MODELS)}, got {self.model!r}")
        keys = BROWN_KEYS if self.model == "brown" else FISHEYE_KEYS
        unknown = set(self.dist) - set(keys)
        if unknown:
            raise InputError(
                f"distortion coefficients {sorted(unknown)} are not part of the {self.model} model"
                f" ({', '.join(keys)})"
            )
        self.dist = {k: float(self.dist.get(k, 0.0)) for k in keys}
        if not (self.focal_px > 0 and self.width > 0 and self.height > 0):
            raise InputError("camera: focal_px, width and height must be positive")
        if self.focal_y_px is None:
            self.focal_y_px = self.focal_px

    # ---- constructors -------------------------------------------------------------------
    @classmethod
    def from_opencv(
        cls, K: np.ndarray, dist: np.ndarray, size: tuple[int, int], model: str = "brown"
    ) -> Camera:
        """From an OpenCV camera matrix K (3 x 3), distortion vector and (width, height).

        ``brown``: OpenCV order (k1, k2, p1, p2[, k3]); ``fisheye``: (k1, k2, k3, k4).
        """
        K = np.asarray(K, dtype=float)
        d = np.asarray(dist, dtype=float).ravel()
        if K.shape != (3, 3):
            raise InputError(f"camera matrix must be 3 x 3, got {K.shape}")
        if model == "brown":
            if d.size not in (0, 4, 5, 8, 12, 14):
                raise InputError(f"OpenCV distortion vector of length {d.size} is not supported")
            if d.size > 5 and np.any(d[5:] != 0):
                raise InputError("rational / thin-prism distortion terms (k4..) are not supported")
            d = np.concatenate([d, np.zeros(5)])[:5]
            coeffs = {"k1": d[0], "k2": d[1], "p1": d[2], "p2": d[3], "k3": d[4]}
        elif model == "fisheye":
            if d.size != 4:
                raise InputError(f"fisheye distortion needs 4 coefficients, got {d.size}")
            coeffs = dict(zip(FISHEYE_KEYS, d, strict=True))
        else:
            raise InputError(f"camera model must be one of {', '.join(MODELS)}, got {model!r}")
        return cls(int(size[0]), int(size[1]), float(K[0, 0]), float(K[0, 2]), float(K[1, 2]),
                   model, coeffs, focal_y_px=float(K[1, 1]))

    @property
    def K(self) -> np.ndarray:
        """OpenCV camera matrix."""
        return np.array([[self.focal_px, 0.0, self.cx], [0.0, self.focal_y_px, self.cy], [0, 0, 1.0]])

    @property
    def opencv_dist(self) -> np.ndarray:
        """Distortion vector in OpenCV order ((k1, k2, p1, p2, k3) or fisheye (k1..k4))."""
        d = self.dist
        if self.model == "brown":
            return np.array([d["k1"], d["k2"], d["p1"], d["p2"], d["k3"]])
        return np.array([d[k] for k in FISHEYE_KEYS])

    @property
    def c_mm(self) -> float:
        """Principal distance [mm] (needs ``pixel_size_mm``)."""
        return self.focal_px * self._pixel_mm()

    def image_to_mm(self, xe: np.ndarray) -> np.ndarray:
        """Image coordinates [px] to [mm] with the pixel size."""
        return _points(xe) * self._pixel_mm()

    def _pixel_mm(self) -> float:
        if not self.pixel_size_mm > 0:
            raise InputError("camera: pixel_size_mm is not set, image coordinates stay in pixels")
        return self.pixel_size_mm

    @property
    def has_distortion(self) -> bool:
        return any(v != 0.0 for v in self.dist.values())

    # ---- distortion on normalised coordinates (y down, OpenCV) -----------------------------
    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Distorted normalised coordinates of ideal ones, (n, 2) -> (n, 2)."""
        xy = np.asarray(xy, dtype=float)
        x, y = xy[:, 0], xy[:, 1]
        d = self.dist
        if self.model == "brown":
            r2 = x * x + y * y
            rad = 1.0 + r2 * (d["k1"] + r2 * (d["k2"] + r2 * d["k3"]))
            xd = x * rad + 2 * d["p1"] * x * y + d["p2"] * (r2 + 2 * x * x)
            yd = y * rad + d["p1"] * (r2 + 2 * y * y) + 2 * d["p2"] * x * y
            return np.column_stack([xd, yd])
        r = np.hypot(x, y)
        th = np.arctan(r)
        th2 = th * th
        thd = th * (1 + th2 * (d["k1"] + th2 * (d["k2"] + th2 * (d["k3"] + th2 * d["k4"]))))
        s = np.where(r > 1e-15, thd / np.where(r > 1e-15, r, 1.0), 1.0)
        return xy * s[:, None]

    def undistort_normalized(self, xyd: np.ndarray, tol: float = 1e-13, max_iter: int = 50) -> np.ndarray:
        """Ideal normalised coordinates of distorted ones by Newton's method (vectorised)."""
        xyd = np.asarray(xyd, dtype=float)
        if not self.has_distortion:
            return xyd.copy()
        if self.model == "fisheye":
            return self._undistort_fisheye(xyd, tol, max_iter)
        d = self.dist
        k1, k2, k3, p1, p2 = d["k1"], d["k2"], d["k3"], d["p1"], d["p2"]
        xy = xyd.copy()
        for _ in range(max_iter):
            x, y = xy[:, 0], xy[:, 1]
            r2 = x * x + y * y
            rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            drad = k1 + r2 * (2 * k2 + 3 * k3 * r2)  # d rad / d r2
            fx = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xyd[:, 0]
            fy = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - xyd[:, 1]
            a = rad + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x
            b = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y
            c = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y
            e = rad + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x
            det = a * e - b * c
            if np.any(np.abs(det) < 1e-12):
                raise NumericalError("undistortion: the distortion model folds over at a point")
            dx = (e * fx - b * fy) / det
            dy = (a * fy - c * fx) / det
            xy[:, 0] -= dx
            xy[:, 1] -= dy
            if np.max(np.abs(dx) + np.abs(dy)) < tol:
                return xy
        raise NumericalError("undistortion did not converge (points outside the calibrated field?)")

    def _undistort_fisheye(self, xyd: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
        d = self.dist
        thd = np.hypot(xyd[:, 0], xyd[:, 1])
        th = thd.copy()
        for _ in range(max_iter):
            t2 = th * th
            f = th * (1 + t2 * (d["k1"] + t2 * (d["k2"] + t2 * (d["k3"] + t2 * d["k4"])))) - thd
            df = 1 + t2 * (3 * d["k1"] + t2 * (5 * d["k2"] + t2 * (7 * d["k3"] + 9 * t2 * d["k4"])))
            step = f / df
            th -= step
            if np.max(np.abs(step)) < tol:
                break
        else:
            raise NumericalError("fisheye undistortion did not converge")
        if np.any(th >= np.pi / 2):
            raise NumericalError("fisheye undistortion: a point lies at or beyond 90 degrees")
        s = np.where(thd > 1e-15, np.tan(th) / np.where(thd > 1e-15, thd, 1.0), 1.0)
        return xyd * s[:, None]

    # ---- pixels, image coordinates, rays -------------------------------------------------
    def pixel_to_normalized(self, uv: np.ndarray, undistort: bool = True) -> np.ndarray:
        uv = _points(uv)
        xy = np.column_stack([(uv[:, 0] - self.cx) / self.focal_px, (uv[:, 1] - self.cy) / self.focal_y_px])
        return self.undistort_normalized(xy) if undistort else xy

    def normalized_to_pixel(self, xy: np.ndarray, distort: bool = True) -> np.ndarray:
        xy = _points(xy)
        if distort:
            xy = self.distort_normalized(xy)
        return np.column_stack([self.cx + self.focal_px * xy[:, 0], self.cy + self.focal_y_px * xy[:, 1]])

    def undistort_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Pixel coordinates of the ideal (distortion-free) pinhole image of the same camera."""
        return self.normalized_to_pixel(self.pixel_to_normalized(uv), distort=False)

    def pixel_to_image(self, uv: np.ndarray, undistort: bool = True) -> np.ndarray:
        """Image coordinates (xi, eta) [px, y up, from the principal point] of pixels (u, v)."""
        xy = self.pixel_to_normalized(uv, undistort)
        return np.column_stack([self.focal_px * xy[:, 0], -self.focal_px * xy[:, 1]])

    def image_to_pixel(self, xe: np.ndarray, distort: bool = True) -> np.ndarray:
        """Pixels (u, v) of ideal image coordinates (xi, eta) [px, y up]."""
        xe = _points(xe)
        xy = np.column_stack([xe[:, 0] / self.focal_px, -xe[:, 1] / self.focal_px])
        return self.normalized_to_pixel(xy, distort)

    def rays(self, uv: np.ndarray, undistort: bool = True) -> np.ndarray:
        """Image vectors (xi, eta, -c) [px] of pixels: the ray directions in the camera frame."""
        xe = self.pixel_to_image(uv, undistort)
        return np.column_stack([xe, np.full(len(xe), -self.focal_px)])


def _points(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1 and a.size == 2:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != 2:
        raise InputError(f"expected points of shape (n, 2), got {a.shape}")
    return a


def camera_toml(cam: Camera, comment: str = "") -> str:
    """The TOML camera file of ``cam`` (read back by :func:`read_camera_toml` to the same
    camera; ``comment`` becomes the first line)."""
    out = [f"# {c}" for c in comment.splitlines()] + [
        "[camera]", f"width = {cam.width}", f"height = {cam.height}",
        f"focal_px = {cam.focal_px!r}", f"focal_y_px = {cam.focal_y_px!r}", f"cx = {cam.cx!r}",
        f"cy = {cam.cy!r}", f'model = "{cam.model}"']
    if cam.pixel_size_mm:
        out.append(f"pixel_size_mm = {cam.pixel_size_mm!r}")
    if cam.has_distortion:
        out += ["", "[camera.distortion]", *(f"{k} = {v!r}" for k, v in cam.dist.items())]
    return "\n".join(out) + "\n"


# ---- readers -------------------------------------------------------------------------------
def read_camera_toml(path: str | Path) -> Camera:
    """Read a camera file (see :data:`EXAMPLE_TOML`); errors name the missing or bad field."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not a text file ({e.reason} at byte {e.start})") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{path}: not a valid TOML file ({e})") from None
    cam = data.get("camera")
    if not isinstance(cam, dict):
        raise InputError(f"{path}: missing the [camera] table")
    return camera_from_mapping(cam, str(path))


def camera_from_mapping(cam: dict, source: str = "camera") -> Camera:
    """Build a camera from the mapping of a [camera] table; errors name ``source`` and the field."""
    for key in ("width", "height", "focal_px", "cx", "cy"):
        if key not in cam:
            raise InputError(f"{source}: [camera] is missing the field {key!r}")
    model = cam.get("model", "brown")
    if not isinstance(model, str):
        raise InputError(f"{source}: [camera] model must be one of {', '.join(MODELS)}, "
                         f"got {model!r}")
    table = cam.get("distortion", {})
    if not isinstance(table, dict):
        raise InputError(f"{source}: [camera] distortion must be a table of coefficients "
                         f"(e.g. [camera.distortion] k1 = 0.1), got {table!r}")
    dist = dict(table)
    for k in (*BROWN_KEYS, "k4"):
        if k in cam:
            dist[k] = cam[k]

    def number(where: str, key: str, v) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise InputError(f"{source}: [camera{where}] {key} must be a finite number, got {v!r}")
        return float(v)

    vals = {k: number("", k, cam[k]) for k in ("width", "height", "focal_px", "cx", "cy")}
    for k in ("width", "height"):
        if not (vals[k].is_integer() and 0 < vals[k] < 1e6):
            raise InputError(f"{source}: [camera] {k} must be a whole number of pixels > 0, "
                             f"got {cam[k]!r}")
    dist = {k: number(".distortion", k, v) for k, v in dist.items()}
    fy = number("", "focal_y_px", cam["focal_y_px"]) if "focal_y_px" in cam else None
    ps = number("", "pixel_size_mm", cam.get("pixel_size_mm", 0.0))
    if fy is not None and not fy > 0:
        raise InputError(f"{source}: [camera] focal_y_px must be positive, got {cam['focal_y_px']!r}")
    try:
        return Camera(int(vals["width"]), int(vals["height"]), vals["focal_px"], vals["cx"],
                      vals["cy"], model, dist, focal_y_px=fy, pixel_size_mm=ps)
    except InputError as e:
        raise InputError(f"{source}: {e}") from None


def read_opencv_calibration(path: str | Path, model: str | None = None) -> Camera:
    """Read an OpenCV FileStorage calibration (YAML/XML/JSON as written by calibrateCamera tools).

    Keys: ``camera_matrix`` (or ``K``), ``distortion_coefficients`` (or ``D``/``dist_coeffs``),
    ``image_width``, ``image_height``; ``model`` or a 4-element ``D`` selects the fisheye model.
    """
    import cv2

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: file not found")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        def node(*names: str):
            for n in names:
                nd = fs.getNode(n)
                if not nd.empty():
                    return nd
            return None

        k = node("camera_matrix", "K", "cameraMatrix")
        d = node("distortion_coefficients", "D", "dist_coeffs", "distCoeffs")
        w, h = node("image_width", "width"), node("image_height", "height")
        if k is None:
            raise InputError(f"{path}: no camera_matrix in the calibration file")
        if w is None or h is None:
            raise InputError(f"{path}: image_width / image_height missing in the calibration file")
        K = k.mat()
        D = d.mat() if d is not None else np.zeros(5)
        m = node("model", "distortion_model")
        if model is None:
            model = m.string() if m is not None else ("fisheye" if np.size(D) == 4 else "brown")
        if model in ("plumb_bob", "radtan"):
            model = "brown"
        if model == "equidistant":
            model = "fisheye"
        return Camera.from_opencv(K, D, (int(w.real()), int(h.real())), model)
    finally:
        fs.release()
