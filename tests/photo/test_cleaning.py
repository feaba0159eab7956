"""The tie point cleaning procedure (thesis 2.3) on synthetic pairs with wrong matches."""

import numpy as np
import pytest

from tmmkit.frames.rotations import opk_from_matrix, rotation_angle
from tmmkit.photo.cleaning import (
    clean_tiepoints,
    fs_envelope,
    overlap_zones,
    pick_zone_points,
    spread_combinations,
)
from tmmkit.photo.synthetic import add_wrong_matches, synthetic_pair


def test_zones_and_combinations():
    rng = np.random.default_rng(0)
    xe = rng.uniform([-900, -500], [900, 500], (300, 2))
    z = overlap_zones(xe)
    assert set(np.unique(z)) == set(range(9))
    zp = pick_zone_points(z, 2, rng)
    assert len(zp) == 18 and np.all(np.bincount(z[zp]) == 2)
    combos = spread_combinations(z[zp])
    # every point from a different zone: C(9, 5) zone sets x 2^5 choices, minus those in one
    # row or one column (impossible with 5 distinct zones of a 3 x 3 grid): 126 * 32.
    assert len(combos) == 126 * 32
    assert np.all(np.array([len(set(z[zp][c])) for c in combos[:200]]) == 5)


def test_envelope_matches_order_statistics_by_simulation():
    # Without outliers the minimum deletion residual exceeds the 99 % envelope in about 1 % of
    # samples at a given m. Simulation of the order statistic and the truncated scale: the
    # asymptotic envelope is slightly conservative (0.4 % measured at nominal 1 %).
    rng = np.random.default_rng(1)
    n, m = 100, 90
    z = np.sort(np.abs(rng.normal(size=(20000, n))), axis=1)
    s = np.sqrt(np.mean(z[:, :m] ** 2, axis=1))  # scale from the m smallest
    r = z[:, m] / s
    frac = np.mean(r > fs_envelope(np.array([m]), n, 0.99)[0])
    assert 0.002 < frac < 0.015


@pytest.mark.parametrize("method", ["lms", "lms+ransac", "lms+fs", "lts+fs"])
@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.5])
def test_cleaning_recovers_inliers(method, fraction):
    pair = synthetic_pair(150, scene="relief", base="sideways", noise_px=0.15, seed=41)
    x1, x2, out = add_wrong_matches(pair, fraction, seed=42)
    r = clean_tiepoints(x1, x2, pair.c, sigmas=0.15, method=method)
    flagged = ~r.inliers
    tp = np.sum(flagged & out)
    precision = tp / flagged.sum() if flagged.sum() else 1.0
    recall = tp / out.sum() if out.sum() else 1.0
    assert precision >= 0.95 and recall >= 0.9, (precision, recall)
    assert np.degrees(rotation_angle(r.orientation.R.T @ pair.R)) < 0.05
    assert r.rms_inliers_px < 0.25
    if fraction:
        assert r.rms_outliers_px > 5.0


def test_cluster_of_outliers_is_found():
    # A "tree in the wind": 15 points in one corner all displaced by 1.5-3 px.
    pair = synthetic_pair(150, scene="relief", base="sideways", noise_px=0.15, seed=43)
    x2 = pair.xe2.copy()
    corner = np.flatnonzero((pair.xe1[:, 0] > 450) & (pair.xe1[:, 1] > 200))[:15]
    rng = np.random.default_rng(44)
    x2[corner, 1] += rng.uniform(1.5, 3.0, len(corner))
    r = clean_tiepoints(pair.xe1, x2, pair.c, sigmas=0.15, method="lms+fs")
    assert len(r.clusters) >= 1
    biggest = set(r.clusters[0]["indices"])
    assert len(biggest & set(corner.tolist())) >= 0.7 * len(corner)
    assert 0.5 < r.clusters[0]["rms_px"] < 3.5


CLEANING_ROUTES = ["lms", "lts", "lms+ransac", "lms+fs", "lts+ransac", "lts+fs"]


@pytest.mark.parametrize("method", CLEANING_ROUTES)
def test_wrong_match_behind_the_cameras_is_an_outlier(method):
    # Issue 11's pair (150 points, 45 wrong matches; as the photo tests' contaminated_pair):
    # wrong match #83 (x parallax +1041 px) is nearly coplanar but its rays meet behind the
    # cameras. Before cheirality was part of the cleaning, lms+fs kept it (106 inliers, 105 in
    # front) and gave omega = 2.4013 +- 0.0012 deg against the truth 2.4190 (15 sigma); the true
    # inliers alone give 2.4055 +- 0.0092.
    pair = synthetic_pair(150, scene="relief", base="sideways", noise_px=0.15, seed=31)
    x1, x2, out = add_wrong_matches(pair, 0.3, seed=32)
    r = clean_tiepoints(x1, x2, pair.c, sigmas=0.15, method=method)
    d = r.to_dict()
    assert d["n_inliers"] <= d["n_in_front"]
    assert 83 in d["outliers"] and np.array_equal(r.inliers, ~out)
    truth = np.degrees(opk_from_matrix(pair.R))[0]
    assert d["omega"] == pytest.approx(2.4055, abs=5e-4)
    assert d["sigma"]["omega"] == pytest.approx(0.0092, abs=3e-4)
    assert abs(d["omega"] - truth) < 3.0 * d["sigma"]["omega"]


@pytest.mark.parametrize("method", CLEANING_ROUTES)
def test_exactly_coplanar_points_behind_a_camera_are_outliers(method):
    # 12 tie points of frame 2 replaced by the projection of a point on the ray of frame 1 but
    # behind camera 1 (X' = -X projects to the same point of frame 1): their coplanarity
    # residual is 0, their rays meet behind the cameras. Every cleaning route flags them.
    pair = synthetic_pair(150, scene="relief", base="sideways", noise_px=0.15, seed=41)
    x1, x2, out = add_wrong_matches(pair, 0.2, seed=42)
    behind = []
    for j in np.flatnonzero(~out):
        v2 = (-pair.X[j] - pair.b) @ pair.R
        xe = -pair.c * v2[:2] / v2[2]
        if abs(xe[0]) < 0.45 * pair.width and abs(xe[1]) < 0.45 * pair.height:
            x2[j] = xe
            behind.append(j)
        if len(behind) == 12:
            break
    assert len(behind) == 12
    r = clean_tiepoints(x1, x2, pair.c, sigmas=0.15, method=method)
    d = r.to_dict()
    assert d["n_inliers"] == d["n_in_front"]
    assert not r.inliers[behind].any()
    assert np.degrees(rotation_angle(r.orientation.R.T @ pair.R)) < 0.05
