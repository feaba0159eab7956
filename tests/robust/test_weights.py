"""The one check of the a priori weights (tmmkit.robust.weights) and its two meanings."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.robust import fit
from tmmkit.robust.weights import check_weights


def test_check_weights_meanings():
    np.testing.assert_array_equal(check_weights(None, 3, zero_allowed=False), np.ones(3))
    np.testing.assert_array_equal(check_weights([1, 0, 2], 3, zero_allowed=True), [1, 0, 2])
    with pytest.raises(InputError, match="3 finite positive numbers"):
        check_weights([1, 0, 2], 3, zero_allowed=False)
    for bad in ([1, -1, 2], [1, np.nan, 2], [1, 2]):
        with pytest.raises(InputError, match="weights must be 3"):
            check_weights(bad, 3, zero_allowed=True)


@pytest.mark.parametrize("method,zero_ok", [("huber", True), ("mm", True), ("rank", True),
                                            ("lts", False), ("lms", False),
                                            ("forward-search", False), ("ransac", False)])
def test_every_family_uses_its_meaning(method, zero_ok):
    rng = np.random.default_rng(2)
    A = np.column_stack([np.ones(30), rng.normal(size=30)])
    y = A @ [1.0, 2.0] + 0.1 * rng.normal(size=30)
    w = np.ones(30)
    w[3] = 0.0
    if zero_ok:
        r = fit(A, y, method, weights=w)
        assert r.weights[3] == 0.0 and not r.outliers[3]
    else:
        with pytest.raises(InputError, match="finite positive numbers"):
            fit(A, y, method, weights=w)
