"""Relative orientation by coplanarity + Gauss-Helmert: Monte Carlo against the truth and the
formal covariance, both models, forward bases, approximate values, planar facades, bad input."""

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.frames.rotations import opk_from_matrix, rotation_angle
from tmmkit.photo.relor import relative_orientation
from tmmkit.photo.synthetic import synthetic_pair

NOISE = 0.15


def _truth(res, pair):
    """True values of the free keys in the result's own parametrisation."""
    k = res.param.fixed_axis
    b = pair.b * (res.param.b_fixed / pair.b[k])
    full = dict(zip(("bx", "by", "bz"), b, strict=True))
    full.update(zip(("omega", "phi", "kappa"), np.degrees(opk_from_matrix(pair.R)), strict=True))
    return np.array([full[key] for key in res.free_keys])


def _monte_carlo(n, scene, base, trials, seed, model="asymmetric"):
    pair = synthetic_pair(n, scene=scene, base=base, noise_px=NOISE, seed=seed)
    rng = np.random.default_rng(seed + 1000)
    est, sd, inside = [], [], []
    ref = None
    for _ in range(trials):
        e = rng.normal(0.0, NOISE, (n, 4))
        # The first trial finds its own approximate values; the others start from it (a warm
        # start as in a sequence of frames) to keep the test fast.
        start = "auto" if ref is None else (ref.R, ref.b)
        r = relative_orientation(pair.xe1_true + e[:, :2], pair.xe2_true + e[:, 2:], pair.c,
                                 sigmas=NOISE, model=model, start=start)
        if ref is None:
            ref = r
        assert r.free_keys == ref.free_keys  # same parametrisation every trial
        v = np.array([r.values[k] for k in r.free_keys])
        s = np.sqrt(np.diag(r.covariance_apriori()))
        t = _truth(r, pair)
        est.append(v)
        sd.append(s)
        inside.append(np.abs(v - t) <= 3 * s)
    est, sd, inside = np.array(est), np.array(sd), np.array(inside)
    return est, sd, inside, ref


@pytest.mark.parametrize(
    ("n", "scene", "base", "seed"),
    [(150, "random", "sideways", 11), (150, "relief", "forward", 12), (25, "relief", "sideways", 13),
     (150, "planar", "sideways", 14)],
)
def test_monte_carlo_truth_and_formal_precision(n, scene, base, seed):
    est, sd, inside, ref = _monte_carlo(n, scene, base, 400, seed)
    # >= 99 % of the estimates within 3 formal sigma of the truth, for every parameter.
    assert np.all(inside.mean(axis=0) >= 0.99), inside.mean(axis=0)
    # The Monte Carlo spread matches the formal standard deviation.
    ratio = est.std(axis=0, ddof=1) / np.sqrt(np.mean(sd**2, axis=0))
    assert np.all((ratio > 0.9) & (ratio < 1.1)), ratio
    expected = "bz" if base == "forward" else "bx"
    assert ref.base_parametrisation.startswith(f"asymmetric, {expected} fixed")


@pytest.mark.slow
@pytest.mark.parametrize(("n", "scene", "base"), [(1000, "random", "forward"),
                                                  (25, "random", "forward"),
                                                  (300, "planar", "forward")])
def test_monte_carlo_more_configurations(n, scene, base):
    est, sd, inside, _ = _monte_carlo(n, scene, base, 400, 21)
    assert np.all(inside.mean(axis=0) >= 0.99)
    ratio = est.std(axis=0, ddof=1) / np.sqrt(np.mean(sd**2, axis=0))
    assert np.all((ratio > 0.9) & (ratio < 1.1)), ratio


@pytest.mark.parametrize("base", ["sideways", "forward"])
def test_symmetric_equals_asymmetric(base):
    p = synthetic_pair(120, scene="relief", base=base, seed=5)
    a = relative_orientation(p.xe1, p.xe2, p.c, sigmas=NOISE, model="asymmetric")
    s = relative_orientation(p.xe1, p.xe2, p.c, sigmas=NOISE, model="symmetric")
    # The same 5-parameter model: the same minimum, residuals and propagated covariance.
    assert s.param.model == "symmetric"
    for k in a.values:
        assert s.values[k] == pytest.approx(a.values[k], abs=1e-7)
        assert s.sigma[k] == pytest.approx(a.sigma[k], rel=1e-4, abs=1e-12)
    assert s.sigma0 == pytest.approx(a.sigma0, rel=1e-8)
    assert np.allclose(s.point_residuals, a.point_residuals, atol=1e-7)


def test_forced_bx_on_forward_base_is_reported_singular_or_poor():
    from tmmkit.errors import NumericalError

    p = synthetic_pair(150, scene="random", base="forward", seed=6)
    r = relative_orientation(p.xe1, p.xe2, p.c, sigmas=NOISE)
    assert r.base_parametrisation.startswith("asymmetric, bz fixed")
    # Fixing bx when the base is along the optical axis (b_x ~ 0) is ill-posed: the other
    # components blow up (b / bx) or the normal matrix is singular.
    try:
        rx = relative_orientation(p.xe1, p.xe2, p.c, sigmas=NOISE, fixed_axis="bx")
    except NumericalError:
        return
    assert max(rx.sigma["by"], rx.sigma["bz"]) > 100 * max(r.sigma["bx"], r.sigma["by"])


def test_planar_facade_not_the_mirror_solution():
    errs = []
    for seed in range(6):
        p = synthetic_pair(150, scene="planar", base="sideways", seed=100 + seed)
        r = relative_orientation(p.xe1, p.xe2, p.c, sigmas=NOISE)
        errs.append(np.degrees(rotation_angle(r.R.T @ p.R)))
    assert max(errs) < 0.1, errs


@pytest.mark.parametrize("start", ["zero", "essential"])
def test_other_starts_converge_to_the_same_solution(start):
    p = synthetic_pair(150, scene="random", base="sideways", seed=8)
    a = relative_orientation(p.xe1, p.xe2, p.c, sigmas=NOISE)
    b = relative_orientation(p.xe1, p.xe2, p.c, sigmas=NOISE, start=start)
    for k in a.values:
        assert b.values[k] == pytest.approx(a.values[k], abs=1e-7)


def test_outputs_residuals_model_points():
    p = synthetic_pair(80, scene="random", base="sideways", seed=9, base_length=1.5)
    r = relative_orientation(p.xe1, p.xe2, p.c, sigmas=NOISE, base_length=1.5)
    assert r.residuals.shape == (80, 4)
    # sigma0 is the Gauss-Helmert one: v'Pv / f with P = 1 / 0.15^2 and f = 80 conditions - 5
    # unknowns (its definition); the point residuals are the rows' norms
    assert r.sigma0 == pytest.approx(np.sqrt(np.sum(r.residuals**2) / NOISE**2 / 75), rel=1e-10)
    np.testing.assert_allclose(r.point_residuals, np.linalg.norm(r.residuals, axis=1), rtol=1e-12)
    assert r.sigma0_px == pytest.approx(r.sigma0 * NOISE)
    assert r.sigma0 == pytest.approx(1.0, abs=0.25)
    assert np.all(r.in_front)
    # Model coordinates: bx fixed = the true bx, so the scale is that of the truth (~1 %).
    scale = p.b[0] / 1.5
    err = np.linalg.norm(r.model_points * scale - p.X, axis=1) / np.linalg.norm(p.X, axis=1)
    assert np.median(err) < 0.01
    d = r.to_dict()
    for k in ("by", "bz", "omega", "phi", "kappa", "sigma", "sigma0_px", "base_parametrisation"):
        assert k in d


def test_bad_input():
    p = synthetic_pair(20, seed=1)
    with pytest.raises(InputError, match="at least 5"):
        relative_orientation(p.xe1[:4], p.xe2[:4], p.c)
    line = np.column_stack([np.linspace(-500, 500, 20), np.linspace(-100, 100, 20)])
    with pytest.raises(InputError, match="collinear"):
        relative_orientation(line, line + 3.0, p.c)
    with pytest.raises(InputError, match="shape"):
        relative_orientation(p.xe1, p.xe2[:10], p.c)


def test_parametrisation_geometry_closed_forms():
    import dataclasses

    from tmmkit.photo.coplanarity import Parametrisation, opk_rows

    x = [0.3, -0.2, 0.01, 0.02, 0.03]
    # asymmetric, bx fixed = 1: R1 = I, b = (1, by, bz), db/d(by, bz) the unit rows
    R1, b, db, R2 = Parametrisation().geometry(x)
    np.testing.assert_array_equal(R1, np.eye(3))
    np.testing.assert_array_equal(b, [1.0, 0.3, -0.2])
    np.testing.assert_array_equal(db, [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(R2, opk_rows(0.01, 0.02, 0.03), rtol=0, atol=1e-15)
    # symmetric, base along y = 2: image 1 turns about x and z only (phi1 = 0), R = R1' R2
    p = Parametrisation("symmetric", fixed_axis=1, b_fixed=2.0)
    R1, b, db, R2 = p.geometry(x)
    np.testing.assert_allclose(R1, opk_rows(0.3, 0.0, -0.2), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(b, [0.0, 2.0, 0.0])
    assert db.shape == (0, 3)
    R, bb = p.relative(x)
    np.testing.assert_allclose(R, R1.T @ R2, atol=1e-15)
    np.testing.assert_allclose(bb, R1.T @ b, atol=1e-15)
    assert np.linalg.norm(bb) == pytest.approx(2.0, rel=1e-15)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.model = "asymmetric"
