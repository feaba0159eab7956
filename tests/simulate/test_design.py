"""The noise-free design: frame spacing from the overlap, tie points by collinearity, the true
relative orientations, and the errors naming the parameter."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.photo.collinearity import project
from tmmkit.simulate.design import TooFewTiePoints, build_design, search_margin
from tmmkit.simulate.relor_batch import opk_matrices
from tmmkit.simulate.scenario import make_scenario


def _scenario(**survey):
    return make_scenario({"survey": {"overlap_pct": 80, "n_tp": 50, **survey},
                          "trajectory": {"length_m": 30.0}})


def test_spacing_follows_the_overlap():
    d = build_design(_scenario())
    p = d.poses
    # footprint at H = 5 m: 5 x 1024 / 752.69 = 6.802 m; 20 % of it between frames
    assert p.footprint == pytest.approx(6.8023, abs=1e-4)
    assert p.spacing == pytest.approx(30.0 / round(30.0 / (0.2 * 6.8023)), rel=1e-12)
    assert abs(p.overlap_pct - 80.0) < 1.0
    assert d.n_pairs == len(p.s) - 1 == 22


def test_tie_points_reproject_and_satisfy_coplanarity():
    d = build_design(_scenario())
    sc = d.scenario
    assert d.pair_obs.shape == (d.n_pairs, 50, 2)
    half = np.array([sc.camera.width_px, sc.camera.height_px]) / 2
    assert np.all(np.abs(d.obs_true) < half)
    # the images of pair 3 are the collinearity projections of its object points
    from tmmkit.simulate.objects import object_points

    pts = object_points(sc, search_margin(sc, d.poses.footprint))
    k = 3
    X = pts.X[d.pair_points[k]]
    l = d.pair_observations(d.obs_true)[k]
    assert np.allclose(project(X, d.poses.O[k], d.poses.R[k], d.c), l[:, :2], atol=1e-9)
    assert np.allclose(project(X, d.poses.O[k + 1], d.poses.R[k + 1], d.c), l[:, 2:], atol=1e-9)
    # the true relative orientation makes the coplanarity condition vanish
    x = d.x_true()
    R2 = opk_matrices(x[k:k + 1, 2:])[0]
    assert np.allclose(R2, d.R_rel[k], atol=1e-12)
    v1 = np.column_stack([l[:, :2], np.full(50, -d.c)])
    v2 = np.column_stack([l[:, 2:], np.full(50, -d.c)])
    b = d.b_rel[k]
    g = np.einsum("ni,ni->n", v1, np.cross(b, v2 @ R2.T))
    assert np.max(np.abs(g)) < 1e-6 * d.c**2 * np.linalg.norm(b)
    # consecutive pairs share the observations of their common frame
    assert np.intersect1d(d.pair_obs[k, :, 1], d.pair_obs[k + 1, :, 0]).size > 10


def test_independent_observations_when_asked():
    d = build_design(_scenario(shared_observations=False))
    assert np.intersect1d(d.pair_obs[3, :, 1], d.pair_obs[4, :, 0]).size == 0


def test_too_few_tie_points_names_the_parameter():
    with pytest.raises(TooFewTiePoints, match=r"survey\.n_tp") as e:
        build_design(make_scenario({"survey": {"overlap_pct": 10, "n_tp": 150},
                                    "distribution": {"kind": "bands"},
                                    "trajectory": {"length_m": 30.0}}))
    assert e.value.available < 150
    with pytest.raises(InputError, match=r"survey\.overlap_pct"):
        build_design(make_scenario({"survey": {"overlap_pct": 5, "n_tp": 5},
                                    "distribution": {"kind": "grid", "grid_step_m": 3.0},
                                    "trajectory": {"length_m": 30.0}}))


def test_camera_that_sees_no_facade():
    with pytest.raises(InputError, match=r"sees no facade point.*facade\.height_m"):
        build_design(make_scenario({"facade": {"height_m": 1.0, "distance_m": 2.0},
                                    "trajectory": {"camera_height_m": 20.0, "length_m": 10.0}}))


def test_looking_right_mirrors_looking_left():
    from tmmkit.simulate.propagate import linear

    base = {"survey": {"overlap_pct": 70, "n_tp": 25}, "trajectory": {"length_m": 20.0}}
    dl = build_design(make_scenario(base))
    base["trajectory"]["look"] = "right"
    dr = build_design(make_scenario(base))
    assert dr.n_pairs == dl.n_pairs
    left = linear(dl, [dl.n_pairs]).sigma[-1]
    right = linear(dr, [dr.n_pairs]).sigma[-1]
    assert np.allclose(left, right, rtol=0.02)
