"""The batched Gauss-Helmert relative orientation equals tmmkit.photo.relor's on every pair."""

from __future__ import annotations

import numpy as np

from tmmkit.photo.coplanarity import Parametrisation
from tmmkit.photo.relor import adjust
from tmmkit.simulate.design import build_design
from tmmkit.simulate.propagate import noisy_pairs, run_seeds
from tmmkit.simulate.relor_batch import adjust_batch
from tmmkit.simulate.scenario import make_scenario


def test_batch_equals_photo_relor():
    sc = make_scenario({"survey": {"overlap_pct": 70, "n_tp": 25},
                        "trajectory": {"kind": "curved", "radius_m": 60.0, "length_m": 20.0,
                                       "slope_deg": 3.0}})
    d = build_design(sc)
    l = noisy_pairs(d, run_seeds(7, 1))[0][0]
    x0 = d.x_true()
    res = adjust_batch(l, d.c, d.b_rel[:, 0], x0, 0.15, iterations=12)
    assert res.converged.all()
    for k in range(d.n_pairs):
        ref = adjust(l[k], d.c, Parametrisation("asymmetric", 0, d.b_rel[k, 0]), x0[k],
                     np.full((25, 4), 0.15), tol=1e-13, max_iter=60)
        sd = np.sqrt(np.diag(ref.cofactor))
        assert np.max(np.abs(res.x[k] - ref.params) / sd) < 1e-6
        assert np.allclose(res.covariance[k], ref.cofactor, rtol=1e-6, atol=0)
    # the default iterations leave the estimate within 1 % of a sigma of the converged one
    fast = adjust_batch(l, d.c, d.b_rel[:, 0], x0, 0.15)
    sd = np.sqrt(np.diagonal(res.covariance, axis1=1, axis2=2))
    assert np.max(np.abs(fast.x - res.x) / sd) < 0.01
