"""The tie point cleaning procedure (thesis 2.3) on synthetic pairs with wrong matches."""

import numpy as np
import pytest

from tmmkit.frames.rotations import rotation_angle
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
