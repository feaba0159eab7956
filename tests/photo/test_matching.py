"""Tie points from images: matched keypoints with their sizes, per-point image sigmas."""

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.frames.rotations import rotation_angle
from tmmkit.photo.matching import keypoint_sigmas, match_images, match_keypoints
from tmmkit.photo.relor import relative_orientation
from tmmkit.photo.synthetic import synthetic_pair, with_keypoint_noise


def test_keypoint_sigmas_formula_and_bad_input():
    s = keypoint_sigmas(np.array([0.0, 2.0, 40.0]), np.array([10.0, 2.0, 0.0]))
    assert s.shape == (3, 4)
    assert np.allclose(s[:, 0], s[:, 1]) and np.allclose(s[:, 2], s[:, 3])
    # sqrt(0.1^2 + (0.022 size)^2)
    assert np.allclose(s[:, 0], [0.1, 0.109252, 0.885664], atol=1e-6)
    assert np.allclose(s[:, 2], [0.241661, 0.109252, 0.1], atol=1e-6)
    with pytest.raises(InputError):
        keypoint_sigmas(np.ones(2), np.ones(2), floor_px=0.0, per_size=0.0)


def test_per_point_sigmas_weight_the_relative_orientation():
    # Tie points with the noise of their keypoint size (2-40 px: sigmas 0.11-0.89 px), 20
    # forward pairs: weighting by the per-point sigmas halves the RMS rotation error of one
    # common sigma (0.0064 vs 0.0133 deg) and the variance factor is 1 (0.93-1.11).
    e_w, e_u, s0 = [], [], []
    for seed in range(20):
        pair = synthetic_pair(150, scene="random", base="forward", noise_px=0.0, seed=300 + seed)
        rng = np.random.default_rng(400 + seed)
        size = rng.choice([2.0, 3.0, 5.0, 10.0, 20.0, 40.0], (150, 2))
        sig = keypoint_sigmas(size[:, 0], size[:, 1])
        x1 = pair.xe1_true + sig[:, :2] * rng.normal(size=(150, 2))
        x2 = pair.xe2_true + sig[:, 2:] * rng.normal(size=(150, 2))
        rw = relative_orientation(x1, x2, pair.c, sigmas=sig)
        ru = relative_orientation(x1, x2, pair.c, sigmas=float(np.sqrt(np.mean(sig**2))))
        e_w.append(np.degrees(rotation_angle(rw.R.T @ pair.R)))
        e_u.append(np.degrees(rotation_angle(ru.R.T @ pair.R)))
        s0.append(rw.sigma0)
    rms_w, rms_u = np.sqrt(np.mean(np.square(e_w))), np.sqrt(np.mean(np.square(e_u)))
    assert rms_w == pytest.approx(0.0064, abs=5e-4) and rms_u == pytest.approx(0.0133, abs=1e-3)
    assert 0.9 < min(s0) and max(s0) < 1.15


def test_synthetic_keypoint_noise_and_relief():
    # the facade of issue 11: relief 0.4 m, noise of simulated keypoint sizes 2-40 px (frame 2
    # within +-10 %: sigmas 0.108-0.97 px), normalised noise N(0, 1)
    pair = synthetic_pair(2000, scene="relief", base="sideways", relief_m=0.4, seed=5)
    noisy, sig = with_keypoint_noise(pair, seed=6)
    assert sig.min() > 0.107 and sig.max() < 0.97
    z = np.concatenate([noisy.xe1 - pair.xe1_true, noisy.xe2 - pair.xe2_true], axis=1) / sig
    assert np.std(z) == pytest.approx(1.0, abs=0.02)
    assert np.array_equal(noisy.xe1_true, pair.xe1_true) and noisy.noise_px == np.median(sig)


def test_match_keypoints_on_kitti_frames(shared_data):
    import cv2

    d = shared_data / "kitti-odometry-seq1" / "image_l"
    if not d.is_dir():
        pytest.skip(f"KITTI sample not found at {d} (shared data: set TMMKIT_SHARED_DATA)")
    a = cv2.imread(str(d / "000000.png"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(d / "000001.png"), cv2.IMREAD_GRAYSCALE)
    m = match_keypoints(a, b, max_features=1500)
    uv1, uv2 = match_images(a, b, max_features=1500)
    assert len(m) > 200 and np.array_equal(m.uv1, uv1) and np.array_equal(m.uv2, uv2)
    assert m.size1.shape == (len(m),) and np.all(m.size1 > 0) and np.all(m.size2 > 0)
    # consecutive frames: a feature keeps its scale (median size ratio 1 within 10 %)
    assert abs(np.median(m.size2 / m.size1) - 1.0) < 0.1
    assert keypoint_sigmas(m.size1, m.size2).shape == (len(m), 4)
