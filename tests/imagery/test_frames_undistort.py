"""Frames (video sampling, folder times, GNSS positions) and undistortion (Brown and fish-eye
through OpenCV's maps against tmmkit's own camera model; margins and mask images)."""

import cv2
import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.imagery.frames import FrameSource, positions_at, uncovered_warning
from tmmkit.imagery.undistort import EDGE_PX, make_undistorter
from tmmkit.io.trajectory import LocalFrame, Trajectory
from tmmkit.photo.camera import Camera


def test_video_frames_sampled_at_an_interval(facade_video):
    path, _ = facade_video
    src = FrameSource(path, interval=0.5)
    frames = list(src)
    # 56 frames at 10 fps: every 5th frame, times k / fps
    assert [f.index for f in frames] == list(range(0, 56, 5))
    assert [f.time for f in frames] == pytest.approx([k / 10 for k in range(0, 56, 5)])
    assert src.expected_count() == len(frames) and src.size == (480, 320)
    assert frames[0].name == "facade_000000" and frames[0].image.dtype == np.uint8


def test_folder_frames_with_times_file_and_fps(tmp_path):
    for k in range(4):
        cv2.imwrite(str(tmp_path / f"{k:06d}.png"), np.full((20, 30), 10 * k, np.uint8))
    (tmp_path / "notes.txt").write_text("ignored")
    times = tmp_path / "times.txt"
    times.write_text("0.000000e+00\n1.036223e-01\n2.072447e-01\n3.108670e-01\n")
    frames = list(FrameSource(tmp_path, times=times))
    assert [f.name for f in frames] == [f"{k:06d}.png" for k in range(4)]
    assert [f.time for f in frames] == pytest.approx([0, 0.1036223, 0.2072447, 0.310867])
    assert [f.time for f in FrameSource(tmp_path, fps=4.0)] == [0, 0.25, 0.5, 0.75]
    assert [f.time for f in FrameSource(tmp_path)] == [0, 1, 2, 3]
    times.write_text("0\n0.1\n")
    with pytest.raises(InputError, match=r"times\.txt: 2 times for 4 images"):
        FrameSource(tmp_path, times=times)


def test_gnss_positions_and_uncovered_frames():
    tr = Trajectory(t=[10.0, 11.0, 12.0], e=[0.0, 2.0, 4.0], n=[0.0, 1.0, 2.0],
                    frame=LocalFrame.enu(52.5, 13.4))
    pos = positions_at(tr, np.array([0.0, 0.5, 2.0, 2.5]), time_offset_s=10.0)
    assert np.allclose(pos[:3, :2], [[0, 0], [1, 0.5], [4, 2]]) and np.all(pos[:3, 2] == 0)
    assert np.all(np.isnan(pos[3]))
    msg = uncovered_warning("track.gpx", ["a", "b", "c", "d"], np.isfinite(pos[:, 0]), tr, 10.0)
    assert msg.startswith("track.gpx: the GNSS track ([0.000, 2.000] s of frame time) does not "
                          "cover 1 of 4 frames: d")


@pytest.mark.parametrize("model, dist", [
    ("brown", {"k1": -0.28, "k2": 0.09, "p1": 0.001, "p2": -0.0005}),
    ("fisheye", {"k1": -0.02, "k2": 0.004, "k3": -0.001, "k4": 0.0002}),
])
def test_undistortion_follows_the_camera_model(model, dist):
    cam = Camera(640, 480, 420.0, 322.0, 238.0, model, dist)
    und = make_undistorter(cam)
    # the map sends an undistorted pixel q to the original pixel distort(q) of tmmkit's model
    q = np.array([[100.5, 80.25], [320.0, 240.0], [600.0, 400.0], [40.0, 440.0]])
    p = cam.image_to_pixel(und.ideal.pixel_to_image(q, undistort=False))
    mx, my = und.maps
    got = np.column_stack([mx[q[:, 1].astype(int), q[:, 0].astype(int)],
                           my[q[:, 1].astype(int), q[:, 0].astype(int)]])
    p_int = cam.image_to_pixel(und.ideal.pixel_to_image(np.floor(q), undistort=False))
    assert np.max(np.abs(got - p_int)) < 0.02, (got, p_int, p)
    # a dot drawn in the original lands where the model says in the undistorted frame
    img = np.zeros((480, 640), np.uint8)
    src = cam.image_to_pixel(und.ideal.pixel_to_image(np.array([[500.0, 120.0]]),
                                                      undistort=False))[0]
    cv2.circle(img, (round(src[0] * 16), round(src[1] * 16)), 3 * 16, 255, -1, cv2.LINE_AA,
               shift=4)
    out = und(img).astype(float)
    ys, xs = np.mgrid[:480, :640]
    centre = np.array([np.sum(xs * out), np.sum(ys * out)]) / out.sum()
    assert np.allclose(centre, [500.0, 120.0], atol=0.15), centre
    assert und.ideal.has_distortion is False and und.ideal.focal_px == cam.focal_px


def test_masks_margin_and_image(tmp_path):
    cam = Camera(200, 100, 150.0, 100.0, 50.0, "brown", {"k1": 0.3})
    und = make_undistorter(cam, margin_px=10)
    assert np.all(und.mask[:10] == 0) and np.all(und.mask[:, -10:] == 0)
    assert und.mask[50, 100] == 255
    # pincushion distortion: the corners of the undistorted frame come from outside the
    # original (pixel (10, 10) from (-1.6, 4.8)), and the valid area is eroded by EDGE_PX = 2
    und = make_undistorter(cam)
    assert und.mask[12, 12] == 0 and und.mask[50, 100] == 255 and EDGE_PX == 2
    assert und.excluded_fraction == pytest.approx(0.2226, abs=0.002)  # the side bands
    m = np.full((100, 200), 255, np.uint8)
    m[60:, :] = 0  # the bonnet
    cv2.imwrite(str(tmp_path / "mask.png"), m)
    und = make_undistorter(Camera(200, 100, 150.0, 100.0, 50.0), mask_image=tmp_path / "mask.png")
    assert und.maps is None and np.all(und.mask[60:] == 0) and np.all(und.mask[:60] == 255)
    cv2.imwrite(str(tmp_path / "small.png"), m[:50])
    with pytest.raises(InputError, match=r"small\.png: the mask is 200 x 50 px, the frames 200 x 100"):
        make_undistorter(Camera(200, 100, 150.0, 100.0, 50.0), mask_image=tmp_path / "small.png")
