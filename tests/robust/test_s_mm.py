"""S- and MM-estimators against robustbase's lmrob (R 4.2, robustbase 0.95) and closed forms.

Tolerances. The S objective is non-convex and both sides optimise it by random search (FAST-S),
so what must hold is the objective: our S scale <= lmrob's * (1 + 1e-3). Where the two searches
end in the same local minimum (every dataset here, measured: scales equal to 1.3e-5 relative or
better, lmrob solving its scale equation less tightly), the S and MM coefficients must agree to
1e-3 of the largest coefficient (measured: <= 1e-6).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from robust_refs import DATASETS, load
from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.robust.norms import Bisquare
from tmmkit.robust.s_mm import (
    C_MM,
    C_S,
    K_THESIS,
    m_scale,
    mm_estimator,
    s_estimator,
)


def test_bisquare_constants():
    # K = E_Phi[rho] = rho(inf) / 2 defines c = 1.54764 (50 % breakdown, consistency)
    e_rho = integrate.quad(lambda u: Bisquare(C_S).rho(u) * stats.norm.pdf(u), -10, 10)[0]
    assert e_rho == pytest.approx(C_S**2 / 12, rel=1e-5)
    # the thesis's K = 0.199 is the same with c = 1.547 rounded
    assert 1.547**2 / 12 == pytest.approx(K_THESIS, abs=5e-4)
    # 95 % efficiency of the MM step: E[psi']^2 / E[psi^2] at c = 4.685061
    psi, dpsi = Bisquare(C_MM).psi, Bisquare(C_MM).psi_deriv
    num = integrate.quad(lambda u: dpsi(u) * stats.norm.pdf(u), -C_MM, C_MM)[0] ** 2
    den = integrate.quad(lambda u: psi(u) ** 2 * stats.norm.pdf(u), -C_MM, C_MM)[0]
    assert num / den == pytest.approx(0.95, abs=2e-4)


def test_m_scale_solves_its_equation_and_is_consistent():
    rng = np.random.default_rng(0)
    r = rng.normal(size=200) * 3.0
    s = m_scale(r, d=190)
    assert np.sum(Bisquare(C_S).rho(r / s)) / 190 == pytest.approx(0.5 * C_S**2 / 6, rel=1e-12)
    big = rng.normal(size=200_000) * 2.5
    assert m_scale(big) == pytest.approx(2.5, rel=0.01)
    # exact fit: more than half the residuals zero -> scale 0
    assert m_scale(np.r_[np.zeros(11), np.ones(9)]) == 0.0


@pytest.mark.parametrize("name", DATASETS)
def test_against_lmrob(shared_data, name):
    A, y, ref = load(shared_data, name)
    m, n = A.shape
    L = ref["lmrob_mm"]
    mm = mm_estimator(A, y)
    s_scale, s_coef = mm.details.s_scale, mm.details.s_params
    # the S objective: ours no larger than lmrob's; lmrob's S coefficients evaluated with our
    # exact M-scale equation give lmrob's scale (same definition: c = 1.54764, b = 1/2, d = m - n)
    assert s_scale <= L["init_S_scale"] * (1 + 1e-3)
    assert m_scale(y - A @ np.array(L["init_S_coef"]), d=m - n) == pytest.approx(
        L["init_S_scale"], rel=2e-5)
    big = np.abs(L["init_S_coef"]).max()
    assert np.abs(s_coef - L["init_S_coef"]).max() <= 1e-3 * big
    big = np.abs(L["coef"]).max()
    assert np.abs(mm.params - L["coef"]).max() <= 1e-3 * big
    assert mm.scale == s_scale  # MM keeps the S scale fixed
    np.testing.assert_allclose(mm.weights, L["rweights"], atol=1e-4)
    assert mm.converged


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_s_objective_is_reached_from_other_seeds(shared_data, seed):
    for name in ("stackloss", "hbk", "wood"):
        A, y, ref = load(shared_data, name)
        s = s_estimator(A, y, seed=seed)
        assert s.scale <= ref["lmrob_mm"]["init_S_scale"] * (1 + 1e-3)


def test_fixed_points_and_outliers(shared_data):
    A, y, _ = load(shared_data, "stackloss")
    mm = mm_estimator(A, y)
    # weighted normal equations at the fixed scale: A' W e = 0
    u = mm.residuals / mm.scale
    g = A.T @ (Bisquare(C_MM).weights(u) * mm.residuals)
    assert np.abs(g).max() <= 1e-8 * np.abs(A.T @ np.abs(mm.residuals)).max()
    np.testing.assert_array_equal(mm.outliers, np.abs(u) > 2.5)
    s = s_estimator(A, y)
    assert s.scale == pytest.approx(m_scale(s.residuals, d=21 - 4), rel=1e-12)
    np.testing.assert_array_equal(s.outliers, np.abs(s.details.u) > 2.5)
    # stackloss's classic outliers 0, 2, 3, 20 (Rousseeuw & Leroy 1987) are flagged by S
    assert {0, 2, 3, 20} <= set(s.outlier_indices.tolist())


def test_thesis_variant(shared_data):
    A, y, _ = load(shared_data, "stackloss")
    s = s_estimator(A, y, variant="thesis")
    assert s.details.c == 1.547 and s.details.d == 21
    assert s.details.b * 1.547**2 / 6 == pytest.approx(0.199)
    assert s.details.cutoff == 6.0
    mm = mm_estimator(A, y, variant="thesis")
    assert mm.details.cutoff == 1.0
    # the scale is re-estimated: at convergence it is the thesis M-scale of the final residuals
    assert mm.scale == pytest.approx(m_scale(mm.residuals, 1.547, s.details.b, 21), rel=1e-8)
    assert mm.scale != pytest.approx(mm.details.s_scale, rel=1e-6)


def test_a_priori_weights_and_exact_fit():
    rng = np.random.default_rng(4)
    m = 30
    A = np.column_stack([np.ones(m), rng.normal(size=m)])
    p = rng.uniform(0.5, 2.0, m)
    y = A @ [1.0, -1.0] + rng.normal(size=m) / np.sqrt(p)
    r = mm_estimator(A, y, weights=p)
    ref = mm_estimator(A * np.sqrt(p)[:, None], y * np.sqrt(p))
    np.testing.assert_allclose(r.params, ref.params, rtol=1e-9)
    # 20 of 30 points exactly on a line: S is an exact fit with scale 0, the others are outliers
    y2 = A @ [2.0, 3.0]
    y2[20:] += rng.uniform(1, 5, 10)
    s = s_estimator(A, y2)
    assert s.scale == 0.0
    np.testing.assert_allclose(s.params, [2.0, 3.0], rtol=1e-10)
    assert s.outlier_indices.tolist() == list(range(20, 30))


def test_bad_input():
    A = np.column_stack([np.ones(8), np.arange(8.0), np.arange(8.0)])
    y = np.arange(8.0)
    with pytest.raises(SingularMatrixError):
        s_estimator(A, y)
    with pytest.raises(InputError):
        mm_estimator(A[:2], y[:2])
    y[1] = np.nan
    with pytest.raises(InputError):
        s_estimator(A[:, :2], y)
    with pytest.raises(InputError):
        s_estimator(A[:, :2], np.arange(8.0), variant="x")
    with pytest.raises(InputError):
        mm_estimator(A[:, :2], np.arange(8.0), tuning=0)
