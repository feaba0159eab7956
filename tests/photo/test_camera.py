"""Camera model: distortion against OpenCV, accurate undistortion, readers and their errors."""

import cv2
import numpy as np
import pytest

from tmmkit.cli.main import main
from tmmkit.errors import InputError
from tmmkit.photo.camera import EXAMPLE_TOML, Camera, read_camera_toml, read_opencv_calibration

RNG = np.random.default_rng(3)


def _grid(cam: Camera, n: int = 400) -> np.ndarray:
    return np.column_stack([RNG.uniform(0, cam.width, n), RNG.uniform(0, cam.height, n)])


def test_brown_distortion_matches_opencv_projectpoints():
    cam = Camera(1920, 1080, 1400.0, 955.0, 545.0, "brown",
                 {"k1": -0.3, "k2": 0.12, "k3": -0.02, "p1": 1e-3, "p2": -5e-4})
    xy = RNG.uniform(-0.6, 0.6, (300, 2))
    ours = cam.normalized_to_pixel(xy)
    obj = np.column_stack([xy, np.ones(len(xy))])
    cvp, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), cam.K, cam.opencv_dist)
    assert np.max(np.abs(ours - cvp[:, 0])) < 1e-9


def test_fisheye_distortion_matches_opencv():
    cam = Camera(1920, 1080, 900.0, 960.0, 540.0, "fisheye",
                 {"k1": 0.05, "k2": -0.01, "k3": 0.002, "k4": -0.0005})
    xy = RNG.uniform(-1.2, 1.2, (300, 2))
    ours = cam.normalized_to_pixel(xy)
    cvp = cv2.fisheye.distortPoints(xy[:, None, :], cam.K, cam.opencv_dist)[:, 0]
    assert np.max(np.abs(ours - cvp)) < 1e-8


@pytest.mark.parametrize("model", ["brown", "fisheye"])
def test_undistortion_is_exact_to_1e6_px(model):
    d = {"k1": -0.3, "k2": 0.1, "p1": 5e-4} if model == "brown" else {"k1": 0.1, "k2": -0.02}
    cam = Camera(1920, 1080, 1400.0, 960.0, 540.0, model, d)
    ideal = RNG.uniform(-0.55, 0.55, (500, 2)) * [1.0, 0.6]
    uv = cam.normalized_to_pixel(ideal)
    back = cam.pixel_to_normalized(uv)
    err_px = np.max(np.abs(back - ideal)) * cam.focal_px
    assert err_px < 1e-6


def test_opencv_default_undistort_is_worse_than_tie_point_noise():
    # The figure: OpenCV's default 5 iterations leave ~0.26 px at k1 = -0.3.
    cam = Camera(1920, 1080, 1400.0, 960.0, 540.0, "brown", {"k1": -0.3})
    ideal = np.column_stack([np.linspace(-0.68, 0.68, 200), np.linspace(-0.38, 0.38, 200)])
    uv = cam.normalized_to_pixel(ideal)
    cv = cv2.undistortPoints(uv[:, None], cam.K, cam.opencv_dist)[:, 0]
    cv_err = np.max(np.linalg.norm(cv - ideal, axis=1)) * cam.focal_px
    ours = np.max(np.linalg.norm(cam.pixel_to_normalized(uv) - ideal, axis=1)) * cam.focal_px
    assert cv_err > 0.15
    assert ours < 1e-6


def test_pixels_image_coordinates_rays():
    cam = Camera(1920, 1080, 1400.0, 960.0, 540.0)
    xe = cam.pixel_to_image(np.array([[1060.0, 440.0]]))
    assert np.allclose(xe, [[100.0, 100.0]])  # x right, y up from the principal point
    assert np.allclose(cam.rays(np.array([[960.0, 540.0]])), [[0, 0, -1400.0]])
    assert np.allclose(cam.image_to_pixel(xe), [[1060.0, 440.0]])
    with pytest.raises(InputError, match="pixel_size_mm"):
        cam.c_mm  # noqa: B018
    cam.pixel_size_mm = 0.0015
    assert cam.c_mm == pytest.approx(2.1) and np.allclose(cam.image_to_mm(xe), [[0.15, 0.15]])


def test_toml_reader_and_example(tmp_path):
    p = tmp_path / "cam.toml"
    p.write_text(EXAMPLE_TOML)
    cam = read_camera_toml(p)
    assert (cam.width, cam.height, cam.focal_px, cam.cx, cam.cy) == (1920, 1080, 1400.0, 960.0, 540.0)
    p.write_text('[camera]\nwidth = 1920\nheight = 1080\nfocal_px = 1400.0\ncx = 960.0\ncy = 540.0\n'
                 'model = "fisheye"\n[camera.distortion]\nk1 = 0.1\n')
    cam = read_camera_toml(p)
    assert cam.model == "fisheye" and cam.dist["k1"] == 0.1 and cam.dist["k4"] == 0.0


def test_toml_missing_field_is_clear(tmp_path, capsys):
    p = tmp_path / "cam.toml"
    p.write_text("[camera]\nwidth = 1920\nheight = 1080\ncx = 960.0\ncy = 540.0\n")
    with pytest.raises(InputError, match="focal_px"):
        read_camera_toml(p)
    p.write_text("[camera]\nwidth = 1920\nheight = 1080\nfocal_px = 1.0\ncx = 1\ncy = 1\nmodel = 'x'\n")
    with pytest.raises(InputError, match="camera model"):
        read_camera_toml(p)


def test_opencv_filestorage_reader(tmp_path):
    K = np.array([[707.0912, 0, 601.8873], [0, 707.0912, 183.1104], [0, 0, 1]])
    D = np.array([[-0.2, 0.05, 1e-4, -2e-4, 0.0]])
    p = str(tmp_path / "calib.yaml")
    fs = cv2.FileStorage(p, cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 1226)
    fs.write("image_height", 370)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", D)
    fs.release()
    cam = read_opencv_calibration(p)
    assert cam.model == "brown" and cam.dist["k1"] == -0.2 and cam.dist["p2"] == -2e-4
    assert np.allclose(cam.K, K)


def test_cli_camera_example_parses(capsys, tmp_path):
    assert main(["photo", "camera", "--example"]) == 0
    out = capsys.readouterr().out
    p = tmp_path / "c.toml"
    p.write_text(out)
    assert read_camera_toml(p).focal_px == 1400.0
