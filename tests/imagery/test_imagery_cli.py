"""``tmmkit imagery``: the files of a run, the relative scale without GNSS, bad input (one line
naming the file, exit 2, nothing written), the KITTI camera file."""

import csv

import cv2
import numpy as np
import pytest

from tmmkit.cli.main import main
from tmmkit.photo.camera import camera_toml, read_camera_toml
from tmmkit.photo.tiepoints import read_tiepoints


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture
def camera_file(facade_video, tmp_path):
    p = tmp_path / "cam.toml"
    p.write_text(camera_toml(facade_video[1].camera))
    return p


def test_sequence_files_and_relative_scale(facade_video, camera_file, tmp_path, capsys):
    path, seq = facade_video
    out = tmp_path / "out"
    code = main(["imagery", "sequence", str(path), "--camera", str(camera_file), "--out",
                 str(out), "--max-features", "1500", "--match-images"])
    assert code == 0, capsys.readouterr().err
    ro = rows(out / "relative_orientations.csv")
    for col in ("frame1", "frame2", "omega", "phi", "kappa", "by", "bz", "base_parametrisation",
                "n_tiepoints", "n_inliers", "sigma0_px"):
        assert col in ro[0]
    idx = [int(r["frame1"].rsplit("_", 1)[1]) for r in ro] + [int(ro[-1]["frame2"][-6:])]
    stop = set(np.flatnonzero(~seq.moving).tolist())
    assert not set(idx) & stop
    status = {r["frame"]: r["status"] for r in rows(out / "frames.csv")}
    assert all(status[f"facade_{k:06d}"] == "stop (images)" for k in stop)
    for r in ro:
        i, j = int(r["frame1"][-6:]), int(r["frame2"][-6:])
        tp = read_tiepoints(out / "tiepoints" / f"{r['frame1']}_{r['frame2']}.txt")
        assert len(tp) == int(r["n_tiepoints"]) and tp.name1[0] == r["frame1"]
        assert (out / "matches" / f"{r['frame1']}_{r['frame2']}.jpg").is_file()
        # omega, phi, kappa in degrees in the core's convention: the true values within 0.12
        from tmmkit.frames.rotations import opk_from_matrix

        true = np.degrees(opk_from_matrix(seq.true_relative(i, j)[0]))
        est = [float(r[k]) for k in ("omega", "phi", "kappa")]
        assert np.allclose(est, true, atol=0.12), (est, true)
    # no GNSS: the first base is 1, the others carried through the common tie points; the path
    # is the true one up to that factor within 2 % of its length
    tr = rows(out / "trajectory.csv")
    C = np.array([[float(t[k]) for k in "xyz"] for t in tr])
    T = np.array([seq.true_model_pose(k)[1] for k in idx])
    s = np.linalg.norm(T[1]) / np.linalg.norm(C[1])
    assert np.max(np.linalg.norm(s * C - T, axis=1)) < 0.02 * np.linalg.norm(T[-1])
    assert [t["scale_source"] for t in tr[2:]] == ["images"] * (len(tr) - 2)
    trip = rows(out / "triplets.csv")
    assert len(trip) == len(idx) - 2 and list(trip[0])[:4] == [
        "frame1", "frame2", "frame3", "loop_closure_deg"]
    assert max(float(t["loop_closure_deg"]) for t in trip) < 0.15
    # the camera of the tie point files re-orients a pair with tmmkit photo relor
    assert read_camera_toml(out / "camera_undistorted.toml").focal_px == seq.camera.focal_px
    assert not list(out.glob(".staging-*"))


def test_frame_tokens_of_file_names():
    from tmmkit.imagery.output import frame_token

    assert frame_token("000001.png") == "000001" and frame_token("a b.JPG") == "a_b"
    assert frame_token("my.video_000012") == "my.video_000012"  # a video's frame: no suffix


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_bad_input_names_the_file_and_writes_nothing(facade_video, camera_file, tmp_path,
                                                     capsys):
    path, seq = facade_video
    out = tmp_path / "out"
    bad = tmp_path / "broken.avi"
    bad.write_bytes(b"not a video at all")
    assert main(["imagery", "sequence", str(bad), "--camera", str(camera_file), "--out",
                 str(out)]) == 2
    assert "broken.avi" in _err(capsys) and not out.exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("no images here")
    assert main(["imagery", "sequence", str(empty), "--camera", str(camera_file), "--out",
                 str(out)]) == 2
    assert "empty: no images" in _err(capsys) and not out.exists()
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    cv2.imwrite(str(mixed / "a.png"), np.zeros((320, 480), np.uint8))
    cv2.imwrite(str(mixed / "b.png"), np.zeros((300, 480), np.uint8))
    assert main(["imagery", "sequence", str(mixed), "--camera", str(camera_file), "--out",
                 str(out)]) == 2
    err = _err(capsys)
    assert "b.png: 480 x 300 px" in err and "same size" in err and not out.exists()
    other = tmp_path / "other.toml"
    other.write_text(camera_toml(type(seq.camera)(640, 480, 500.0, 320.0, 240.0)))
    assert main(["imagery", "sequence", str(path), "--camera", str(other), "--out",
                 str(out)]) == 2
    err = _err(capsys)
    assert "other.toml: the camera is 640 x 480 px" in err and "480 x 320" in err
    assert not out.exists()
    assert main(["imagery", "sequence", str(path), "--camera", str(camera_file),
                 "--overlap", "1.5"]) == 2
    assert "--overlap" in _err(capsys)


def test_no_pair_oriented_is_numerical_trouble(camera_file, tmp_path, capsys):
    # two textureless moving frames: no tie points, exit 3, nothing written
    folder = tmp_path / "flat"
    folder.mkdir()
    for k in range(2):
        img = np.full((320, 480), 100, np.uint8)
        cv2.circle(img, (100 + 40 * k, 160), 30, 200, -1)
        cv2.imwrite(str(folder / f"{k}.png"), img)
    out = tmp_path / "out"
    assert main(["imagery", "sequence", str(folder), "--camera", str(camera_file), "--out",
                 str(out)]) == 3
    assert "none of the 1 pairs could be oriented (0.png -> 1.png: only" in _err(capsys)
    assert not out.exists()


def test_track_not_covering_the_video_warns(facade_video, camera_file, gnss_writer, tmp_path,
                                            capsys):
    path, seq = facade_video
    # a track for the first 4 s only (the video lasts 5.5 s): a warning naming the file and the
    # uncovered frames; those bases come from the images
    n = 41
    sub = type(seq)(seq.camera, seq.R[:n], seq.C[:n], seq.fps, seq.moving[:n])
    gnss = gnss_writer(tmp_path / "short.csv", sub)
    out = tmp_path / "out"
    code = main(["imagery", "sequence", str(path), "--camera", str(camera_file), "--gnss",
                 str(gnss), "--out", str(out), "--max-features", "800", "--no-triplets"])
    assert code == 0
    err = capsys.readouterr().err
    assert "short.csv: the GNSS track" in err and "does not cover 15 of 56 frames" in err
    assert "facade_000041..facade_000055" in err
    tr = rows(out / "trajectory.csv")
    assert tr[-1]["scale_source"] == "images" and tr[1]["scale_source"] == "gnss"


def test_camera_from_kitti(tmp_path, capsys):
    calib = tmp_path / "calib.txt"
    calib.write_text("P0: 7.0e+02 0 6.0e+02 0 0 7.1e+02 1.8e+02 0 0 0 1 0\n"
                     "P1: 7.0e+02 0 6.0e+02 -3.8e+02 0 7.1e+02 1.8e+02 0 0 0 1 0\n")
    out = tmp_path / "cam.toml"
    assert main(["imagery", "camera-from-kitti", str(calib), "--out", str(out)]) == 2
    assert "no image size" in _err(capsys) and not out.exists()
    (tmp_path / "image_0").mkdir()
    cv2.imwrite(str(tmp_path / "image_0" / "000000.png"), np.zeros((376, 1241), np.uint8))
    assert main(["imagery", "camera-from-kitti", str(calib), "--out", str(out)]) == 0
    cam = read_camera_toml(out)
    assert (cam.width, cam.height, cam.focal_px, cam.focal_y_px, cam.cx, cam.cy) == (
        1241, 376, 700.0, 710.0, 600.0, 180.0)
    calib.write_text("P0: 1 2 3\n")
    assert main(["imagery", "camera-from-kitti", str(calib), "--size", "10,10", "--out",
                 str(out)]) == 2
    assert "line 1: expected 12" in _err(capsys)
