"""The typed per-family details of RobustResult (tmmkit.robust.details): every method fills its
family's dataclass, every key of the former untyped dict has a field, and to_dict carries them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tmmkit.robust import METHODS, fit
from tmmkit.robust import details as dt

M_KEYS = "u total_weights step_weights flag tuning scale_kind"
LXS_KEYS = "h objective raw_params raw_scale reweight_scale n_subsets exhaustive cutoff"

# method -> (details class, the keys its former ``extras`` dict held)
FAMILIES = {
    "ls": (dt.LSDetails, "std_params cofactor redundancy redundancy_numbers w w_critical test mdb "
                         "delta0 rejection_order params_cleaned sigma0_cleaned"),
    "huber": (dt.MDetails, M_KEYS),
    "hampel": (dt.MDetails, M_KEYS),
    "mallows": (dt.GMDetails, M_KEYS + " leverage redundancy_numbers variant"),
    "mallows-mcd": (dt.GMDetails, M_KEYS + " leverage robust_distances distance_cutoff"),
    "s": (dt.SDetails, "u cutoff candidate_scales c b d variant"),
    "mm": (dt.MMDetails, "u cutoff s_params s_scale s_iterations variant c"),
    "rank": (dt.RankDetails, "dispersion u exact gap scores intercept_shift cutoff"),
    "lms": (dt.LXSDetails, LXS_KEYS + " best_subset"),
    "lts": (dt.LXSDetails, LXS_KEYS),
    "forward-search": (dt.ForwardSearchDetails, "monitoring envelopes entry_order coef_trajectory "
                       "scale_trajectory signal_m stop_m init reason rule start start_subset "
                       "subsets"),
    "ransac": (dt.RansacDetails, "n_trials n_refits threshold inlier_ratio distance start "
                                 "scale_used reference_subset"),
}


def test_every_method_has_its_family():
    assert set(FAMILIES) == set(METHODS)


@pytest.mark.parametrize("method", list(METHODS))
def test_details_hold_every_former_key(method):
    rng = np.random.default_rng(4)
    A = np.column_stack([np.ones(30), rng.normal(size=30)])
    y = A @ [1.0, 2.0] + 0.1 * rng.normal(size=30)
    y[[2, 9]] += 3.0
    r = fit(A, y, method)
    cls, keys = FAMILIES[method]
    assert type(r.details) is cls
    d = r.to_dict()["details"]
    assert d["family"] == cls.family
    for key in keys.split():
        assert d[key] is not None, key  # a typed home, filled
    json.dumps(r.to_dict())
    with pytest.raises(AttributeError):  # frozen
        r.details.cutoff = 1.0


def test_on_rows_spreads_values_and_renumbers_indices():
    rows = np.array([1, 2, 4])
    d = dt.GMDetails(u=np.array([0.5, -1.0, 2.0]), total_weights=np.array([1.0, 0.5, 0.25]),
                     step_weights=np.ones(3), flag="weight", tuning=2.0, scale_kind="mad",
                     leverage=np.array([1.0, 0.9, 0.8])).on_rows(rows, 5)
    np.testing.assert_array_equal(d.u, [np.nan, 0.5, -1.0, np.nan, 2.0])
    np.testing.assert_array_equal(d.total_weights, [0.0, 1.0, 0.5, 0.0, 0.25])
    np.testing.assert_array_equal(d.leverage, [np.nan, 1.0, 0.9, np.nan, 0.8])
    assert d.robust_distances is None and d.tuning == 2.0
    f = dt.RansacDetails(n_trials=1, n_refits=0, threshold=1.0, inlier_ratio=1.0,
                         distance="residual", start="given", scale_used=1.0,
                         reference_subset=np.array([0, 2])).on_rows(rows, 5)
    assert f.reference_subset.tolist() == [1, 4]
