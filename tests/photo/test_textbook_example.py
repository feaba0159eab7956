"""A textbook relative orientation: the sample stereopair of Bon A. Dewitt's public-domain
relative orientation program (relor.c, 1998/2000), which accompanies Wolf, Dewitt & Wilkinson,
"Elements of Photogrammetry with Applications in GIS" (McGraw-Hill): focal length 152.113 mm,
six pass points a-f with photo coordinates in mm (near-vertical aerial photos, base along x).

The program solves the relative orientation by collinearity (object points as unknowns), with the
left photo at (0, 0, f) without rotation and XL of the right photo fixed to the mean x parallax
(6 points: 92.73 mm). The book's printed output could not be found, so the published numbers are
not asserted; instead the same datum is solved by an independent route - the collinearity
equations (Wolf's M = M_kappa M_phi M_omega, which is R' of tmmkit's convention) adjusted with
scipy.optimize.least_squares - and tmmkit's coplanarity / Gauss-Helmert result must agree, as
the two rigorous least-squares formulations have the same minimum (unit weights).
"""

import numpy as np
import pytest
from scipy.optimize import least_squares

from tmmkit.frames.rotations import matrix_from_opk
from tmmkit.photo.collinearity import project
from tmmkit.photo.relor import relative_orientation

F = 152.113
DATA = np.array([
    # x_left  y_left   x_right  y_right  [mm]
    [-4.878, 1.974, -97.920, -2.923],   # a
    [89.307, 2.709, -1.507, -1.856],    # b
    [0.261, 84.144, -90.917, 78.970],   # c
    [90.334, 83.843, -1.571, 79.470],   # d
    [-4.668, -86.821, -100.060, -95.748],  # e
    [88.599, -85.274, -0.965, -94.319],  # f
])
XL = float(np.mean(DATA[:, 0] - DATA[:, 2]))


def _collinearity_solution():
    n = len(DATA)

    def res(p):
        om, ph, ka, yl, zl = p[:5]
        X = p[5:].reshape(n, 3)
        R2 = matrix_from_opk(om, ph, ka)
        left = project(X, [0, 0, F], np.eye(3), F)
        right = project(X, [XL, yl, zl], R2, F)
        return np.concatenate([(left - DATA[:, :2]).ravel(), (right - DATA[:, 2:]).ravel()])

    X0 = np.column_stack([DATA[:, 0], DATA[:, 1], np.zeros(n)])
    sol = least_squares(res, np.r_[0, 0, 0, 0, F, X0.ravel()], x_scale="jac", xtol=1e-15,
                        ftol=1e-15, gtol=1e-15)
    dof = 4 * n - (5 + 3 * n)
    s0 = np.sqrt(np.sum(sol.fun**2) / dof)
    J = sol.jac
    cov = s0**2 * np.linalg.inv(J.T @ J)[:5, :5]
    return sol.x[:5], np.sqrt(np.diag(cov)), s0, sol.fun


def test_dewitt_sample_pair_matches_collinearity_adjustment():
    p, sd, s0, v = _collinearity_solution()
    r = relative_orientation(DATA[:, :2], DATA[:, 2:], F, sigmas=1.0, model="asymmetric",
                             fixed_axis="bx", base_length=XL)
    assert r.base_parametrisation == f"asymmetric, bx fixed = {XL:g}"
    assert r.values["omega"] == pytest.approx(np.degrees(p[0]), abs=1e-7)
    assert r.values["phi"] == pytest.approx(np.degrees(p[1]), abs=1e-7)
    assert r.values["kappa"] == pytest.approx(np.degrees(p[2]), abs=1e-7)
    assert r.values["by"] == pytest.approx(p[3], abs=1e-6)
    assert r.values["bz"] == pytest.approx(p[4] - F, abs=1e-6)  # left photo at Z = f
    assert r.sigma0 == pytest.approx(s0, rel=1e-5)
    # Standard deviations (same a posteriori sigma0, same normal matrix at the minimum).
    for k, s in zip(("omega", "phi", "kappa"), np.degrees(sd[:3]), strict=True):
        assert r.sigma[k] == pytest.approx(s, rel=1e-3)
    assert r.sigma["by"] == pytest.approx(sd[3], rel=1e-3)
    assert r.sigma["bz"] == pytest.approx(sd[4], rel=1e-3)
    # The residuals of the image coordinates are the same too.
    v_ours = r.residuals.ravel()
    v_col = np.column_stack([v[:12].reshape(6, 2), v[12:].reshape(6, 2)]).ravel()
    assert np.allclose(v_ours, v_col, atol=1e-6)
    # The classic result: a near-vertical pair with small rotations.
    assert all(abs(r.values[k]) < 5 for k in ("omega", "phi", "kappa"))
