"""The one meaning of the a priori weights (tmmkit.robust.weights): 0 excludes the observation.

For every method, a fit with some zero weights is the fit of the data without those rows, exactly
(seeded: the random subsets are drawn among the rows kept), and reports the excluded rows back:
weight 0, never outliers, their residuals those of the final fit. Negative, NaN and infinite
weights are bad input everywhere.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tmmkit.cli.main import main
from tmmkit.errors import InputError
from tmmkit.robust import METHODS, fit
from tmmkit.robust.hooks import ModelHooks
from tmmkit.robust.ransac import ransac
from tmmkit.robust.weights import check_weights

M = 40
EXCLUDED = [3, 17, 31]  # 31 carries a gross error: excluded, it is not an outlier


def _problem(seed: int = 2):
    rng = np.random.default_rng(seed)
    A = np.column_stack([np.ones(M), rng.normal(size=M), rng.uniform(-1, 1, size=M)])
    y = A @ [1.0, 2.0, -0.5] + 0.1 * rng.normal(size=M)
    y[[5, 12, 31]] += [3.0, -4.0, 5.0]
    w = rng.uniform(0.5, 2.0, size=M)
    w[EXCLUDED] = 0.0
    return A, y, w


def test_check_weights():
    np.testing.assert_array_equal(check_weights(None, 3), np.ones(3))
    np.testing.assert_array_equal(check_weights([1, 0, 2], 3), [1, 0, 2])
    for bad in ([1, -1, 2], [1, np.nan, 2], [1, np.inf, 2], [1, 2]):
        with pytest.raises(ValueError, match="weights must be 3 finite non-negative numbers"):
            check_weights(bad, 3)
    with pytest.raises(InputError, match="every observation has weight 0"):
        check_weights([0, 0, 0], 3)


def _index_fields(details):
    return [f.name for f in details.__dataclass_fields__.values()
            if f.metadata.get("rows") == "indices"]


@pytest.mark.parametrize("method", list(METHODS))
def test_zero_weight_is_the_fit_without_the_row(method):
    A, y, w = _problem()
    keep = np.flatnonzero(w > 0)
    r = fit(A, y, method, weights=w)
    ref = fit(A[keep], y[keep], method, weights=w[keep])
    np.testing.assert_array_equal(r.params, ref.params)  # bit for bit
    assert r.scale == ref.scale and r.iterations == ref.iterations
    np.testing.assert_array_equal(r.residuals[keep], ref.residuals)
    np.testing.assert_array_equal(r.weights[keep], ref.weights)
    np.testing.assert_array_equal(r.outliers[keep], ref.outliers)
    if ref.cov_params is not None:
        np.testing.assert_array_equal(r.cov_params, ref.cov_params)
    # the excluded rows: weight 0, not outliers, residual of the final fit
    assert r.excluded.tolist() == [i in EXCLUDED for i in range(M)]
    assert np.all(r.weights[EXCLUDED] == 0.0) and not r.outliers[EXCLUDED].any()
    assert not r.inliers[EXCLUDED].any()
    np.testing.assert_allclose(r.residuals[EXCLUDED], y[EXCLUDED] - A[EXCLUDED] @ r.params,
                               rtol=0, atol=1e-12)
    assert abs(r.residuals[31]) > 4.0  # the gross error is still visible in its residual
    # indices in the details are those of the full data
    for name in _index_fields(r.details):
        got, want = getattr(r.details, name), getattr(ref.details, name)
        if isinstance(want, dict):
            assert {k: keep[v].tolist() for k, v in want.items()} == {
                k: v.tolist() for k, v in got.items()}
        elif want is not None:
            np.testing.assert_array_equal(got, keep[np.asarray(want, dtype=int)])
    d = r.to_dict()
    assert d["excluded"] == EXCLUDED and d["details"]["family"] == r.details.family
    json.dumps(d)


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("bad", [-1.0, np.nan, np.inf])
def test_negative_nan_infinite_weights_are_bad_input(method, bad):
    A, y, w = _problem()
    w[7] = bad
    with pytest.raises(InputError, match="weights must be"):
        fit(A, y, method, weights=w)


@pytest.mark.parametrize("method", ["forward-search", "ransac"])
def test_a_start_subset_is_numbered_in_the_full_data(method):
    A, y, w = _problem()
    keep = np.flatnonzero(w > 0)
    start = np.array([0, 1, 2, 4, 6])
    r = fit(A, y, method, weights=w, start=start)
    ref = fit(A[keep], y[keep], method, weights=w[keep], start=np.searchsorted(keep, start))
    np.testing.assert_array_equal(r.params, ref.params)
    with pytest.raises(InputError, match="start subset holds observations of weight 0"):
        fit(A, y, method, weights=w, start=[0, 1, 3])


def test_hooks_see_only_the_rows_kept():
    """RANSAC with hooks written for all m rows (a fit on a mask, distances of all units) gives,
    with zero weights, the fit of the rows kept with the hooks of those rows."""
    A, y, w = _problem()
    keep = np.flatnonzero(w > 0)

    def hooks_of(Ah, yh):
        return ModelHooks(fit=lambda mask: np.linalg.lstsq(Ah[mask], yh[mask], rcond=None)[0],
                          distances=lambda x: np.abs(yh - Ah @ x),
                          unit_valid=lambda x: np.ones(yh.size, dtype=bool))

    ones = np.ones(M)
    w01 = np.where(w > 0, 1.0, 0.0)
    start = np.array([0, 1, 2, 4, 6, 8])
    r = ransac(A, y, weights=w01, start=start, hooks=hooks_of(A, y), threshold=0.5, max_refits=5)
    ref = ransac(A[keep], y[keep], weights=ones[keep], start=np.searchsorted(keep, start),
                 hooks=hooks_of(A[keep], y[keep]), threshold=0.5, max_refits=5)
    np.testing.assert_array_equal(r.params, ref.params)
    np.testing.assert_array_equal(r.outliers[keep], ref.outliers)
    assert r.details.n_refits == ref.details.n_refits >= 1


def test_cli_rejects_bad_sigmas(capsys, tmp_path):
    A = np.column_stack([np.ones(9), np.arange(9.0)])
    pa, py, ps = tmp_path / "A.csv", tmp_path / "y.csv", tmp_path / "s.csv"
    np.savetxt(pa, A, delimiter=",", header="a,b", comments="")
    np.savetxt(py, np.arange(9.0) * 2, header="y", comments="")
    for bad in ("-0.01", "0", "nan"):
        ps.write_text("sigma\n" + "0.01\n" * 8 + bad + "\n")
        code = main(["robust", "fit", "--design", str(pa), "--obs", str(py), "--sigma", str(ps),
                     "--method", "lts"])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1, (bad, err)
