"""Relative orientation of two frames by the coplanarity condition and the Gauss-Helmert model.

Thesis 4.2.2.1, eq 78-82: the five parameters (asymmetric: by, bz, omega2, phi2, kappa2 with bx
fixed; symmetric: phi1, kappa1, omega2, phi2, kappa2) are adjusted with the implicit model
g(x, l + v) = 0 (eq 82) in its blocked form (:func:`tmmkit.adjustment.gauss_helmert`), each
coplanarity condition depending on its own 4 image coordinates, weighted by the tie points' own
sigmas.

Results are always reported in one convention: R = Rx(omega) Ry(phi) Rz(kappa) rotates image
vectors (xi, eta, -c) of frame 2 into the frame of image 1 (x right, y up, z towards the viewer),
b = (bx, by, bz) is the base in that frame, scaled so that the fixed component has the chosen
value; angles in degrees in files and dicts.

Base parametrisation: fixing bx is singular when the base is along the optical axis (a
forward-looking camera). With ``fixed_axis="auto"`` the dominant component of the approximate
base is fixed (bx for a sideways base as in the thesis, bz for a forward base), and the result
says which (``base_parametrisation``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tmmkit.adjustment import gauss_helmert
from tmmkit.errors import InputError, NumericalError, SingularMatrixError
from tmmkit.frames.rotations import opk_from_matrix, rot_x, rot_y, rot_z, rotation_angle
from tmmkit.photo.approx import eight_point, essential_candidates
from tmmkit.photo.collinearity import ray_parameters
from tmmkit.photo.coplanarity import AXES, CoplanarityModel, Parametrisation, image_vectors

OUT_KEYS = ("bx", "by", "bz", "omega", "phi", "kappa")


@dataclass
class RelativeOrientation:
    """Adjusted relative orientation with its precision (see the module docstring for frames)."""

    param: Parametrisation
    params: np.ndarray
    """The 5 adjusted unknowns of ``param`` (angles in rad, base in model units)."""
    cofactor: np.ndarray
    sigma0: float
    """A posteriori variance factor (1 when the tie point sigmas are right)."""
    sigma0_px: float
    """A posteriori standard deviation of an image coordinate of mean weight [px]."""
    R: np.ndarray
    b: np.ndarray
    values: dict[str, float]
    """bx, by, bz (model units), omega, phi, kappa [deg] in the common convention."""
    sigma: dict[str, float]
    """A posteriori standard deviations of ``values`` (0 for the fixed base component)."""
    correlation: np.ndarray
    """Correlations of the 5 free entries of ``values`` (``free_keys``)."""
    free_keys: list[str]
    covariance_values: np.ndarray
    """A posteriori covariance of the free entries of ``values`` (angles in deg)."""
    residuals: np.ndarray
    """GH residuals (r, 4) [px] of (xi1, eta1, xi2, eta2)."""
    point_residuals: np.ndarray
    """|v| per tie point [px]."""
    model_points: np.ndarray
    """Forward intersection (r, 3) in the model frame (frame 1, base b), model units."""
    in_front: np.ndarray
    """Tie points whose model point is in front of both cameras."""
    redundancy: int
    iterations: int
    converged: bool
    sigmas: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]

    @property
    def base_parametrisation(self) -> str:
        return self.param.label

    @property
    def rms_px(self) -> float:
        return float(np.sqrt(np.mean(self.point_residuals**2)))

    def covariance_apriori(self) -> np.ndarray:
        """Covariance of the free ``values`` with the a priori sigmas (variance factor 1)."""
        return self.covariance_values / self.sigma0**2

    def to_dict(self) -> dict:
        return {
            **{k: float(v) for k, v in self.values.items()},
            "sigma": {k: float(v) for k, v in self.sigma.items()},
            "correlation": {"keys": self.free_keys, "matrix": np.round(self.correlation, 6).tolist()},
            "sigma0": self.sigma0,
            "sigma0_px": self.sigma0_px,
            "n_tiepoints": len(self.point_residuals),
            "redundancy": self.redundancy,
            "iterations": self.iterations,
            "converged": self.converged,
            "model": self.param.model,
            "base_parametrisation": self.base_parametrisation,
            "fixed_base_component": f"b{AXES[self.param.fixed_axis]}",
            "parameters": {n: float(np.degrees(v)) if i >= 2 or self.param.model == "symmetric"
                           else float(v) for i, (n, v) in enumerate(zip(self.param.names,
                                                                        self.params, strict=True))},
            "rms_px": self.rms_px,
            "n_in_front": int(np.sum(self.in_front)),
        }


# ---- conversions between (R, b) and the parameters ----------------------------------------
def params_from_relative(param: Parametrisation, R: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unknowns of ``param`` that reproduce (R, b) in the common convention (base direction)."""
    k = param.fixed_axis
    if param.model == "asymmetric":
        if abs(b[k]) < 1e-12 * np.linalg.norm(b):
            raise NumericalError(f"the base has no {AXES[k]} component: cannot fix b{AXES[k]}")
        bs = b * (param.b_fixed / b[k])
        j, m = param.free_axes
        return np.array([bs[j], bs[m], *opk_from_matrix(R)])
    u = b / np.linalg.norm(b) * np.sign(param.b_fixed)
    if k == 0:  # R1 = Ry(phi1) Rz(kappa1), R1 u = e_x
        ka = -np.arctan2(u[1], u[0])
        ph = np.arctan2(u[2], np.hypot(u[0], u[1]))
        R1, a = rot_y(ph) @ rot_z(ka), (ph, ka)
    elif k == 2:  # R1 = Rx(omega1) Ry(phi1), R1 u = e_z
        ph = np.arctan2(-u[0], u[2])
        om = np.arctan2(u[1], np.hypot(u[0], u[2]))
        R1, a = rot_x(om) @ rot_y(ph), (om, ph)
    else:  # R1 = Rx(omega1) Rz(kappa1), R1 u = e_y
        ka = np.arctan2(u[0], u[1])
        om = np.arctan2(-u[2], np.hypot(u[0], u[1]))
        R1, a = rot_x(om) @ rot_z(ka), (om, ka)
    return np.array([*a, *opk_from_matrix(R1 @ R)])


def _values(param: Parametrisation, x: np.ndarray) -> np.ndarray:
    """(b_free1, b_free2, omega, phi, kappa [rad]) of the common convention at x."""
    return _values_of(param, *param.relative(x))


def _values_of(param: Parametrisation, R: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(b_free1, b_free2, omega, phi, kappa [rad]) of the relative orientation (R, b)."""
    bl = b.tolist()
    f = param.b_fixed / bl[param.fixed_axis]
    j, m = param.free_axes
    return np.array([bl[j] * f, bl[m] * f, *_opk(R)])


def _opk(R: np.ndarray) -> tuple[float, float, float]:
    """(omega, phi, kappa) [rad] of a rotation matrix built by this module (the formulas of
    :func:`tmmkit.frames.rotations.opk_from_matrix`, without its validation, on plain floats)."""
    (r00, r01, r02), (_, _, r12), (_, _, r22) = R.tolist()
    return math.atan2(-r12, r22), math.asin(min(max(r02, -1.0), 1.0)), math.atan2(-r01, r00)


def _values_jacobian(param: Parametrisation, x: np.ndarray) -> np.ndarray:
    if param.model == "asymmetric":
        return np.eye(5)
    J = np.empty((5, 5))
    h = 1e-7
    for i in range(5):
        dx = np.zeros(5)
        dx[i] = h
        J[:, i] = (_values(param, x + dx) - _values(param, x - dx)) / (2 * h)
    return J


# ---- the adjustment -----------------------------------------------------------------------
def check_tiepoints(xe1: np.ndarray, xe2: np.ndarray, sigmas) -> tuple[np.ndarray, np.ndarray]:
    """Validate tie points (shapes, >= 5, finite, not collinear, positive sigmas); returns
    l (n, 4) = (xi1, eta1, xi2, eta2) and the sigmas (n, 4) [px]."""
    xe1 = np.asarray(xe1, dtype=float)
    xe2 = np.asarray(xe2, dtype=float)
    if xe1.ndim != 2 or xe1.shape[1] != 2 or xe1.shape != xe2.shape:
        raise InputError("tie points: expected two arrays of image coordinates of shape (n, 2)")
    n = len(xe1)
    if n < 5:
        raise InputError(f"relative orientation needs at least 5 tie points, got {n}")
    l = np.concatenate((xe1, xe2), axis=1)
    if not np.isfinite(l).all():
        raise InputError("tie points: non-finite coordinates")
    d = l - l.mean(axis=0)
    cov = ((d.T @ d) / n).tolist()  # the 2 x 2 covariances of both frames on the diagonal
    for k in (1, 2):
        i = 2 * (k - 1)
        cxx, cyy, cxy = cov[i][i], cov[i + 1][i + 1], cov[i][i + 1]
        # smallest and largest variance along a direction (eigenvalues of the 2 x 2 covariance)
        half, disc = 0.5 * (cxx + cyy), math.hypot(0.5 * (cxx - cyy), cxy)
        lo, hi = half - disc, half + disc
        if lo <= 1e-18 * max(hi, 1e-300) or lo < 1e-12:
            raise InputError(f"all tie points are collinear in frame {k}: the relative orientation "
                             "is not determined")
    sig = np.ones((n, 4)) if sigmas is None else np.broadcast_to(np.asarray(sigmas, float), (n, 4))
    if not (sig > 0).all():
        raise InputError("tie point sigmas must be positive")
    return l, np.array(sig, dtype=float)


def adjust(
    l: np.ndarray,
    c: float,
    param: Parametrisation,
    x0: np.ndarray,
    sig: np.ndarray,
    *,
    tol: float = 1e-6,
    max_iter: int = 30,
) -> RelativeOrientation:
    """One Gauss-Helmert adjustment of the coplanarity model from the start x0 (eq 82)."""
    model = CoplanarityModel(param, c)
    try:
        gh = gauss_helmert(model.conditions, model.jacobians, x0, l, sig**2, tol=tol,
                           max_iter=max_iter)
    except SingularMatrixError as e:
        raise SingularMatrixError(
            f"relative orientation ({param.label}) is singular: {e}; the tie points may lie on a "
            "critical configuration or the base may have no component along the fixed axis"
        ) from None
    x = gh.params
    R, b_rel = param.relative(x)
    vals = _values_of(param, R, b_rel).tolist()
    sigma0 = gh.sigma0 if math.isfinite(gh.sigma0) else 1.0
    if param.model == "asymmetric":  # the unknowns are the values: J = I
        Cv = sigma0**2 * gh.cofactor
    else:
        J = _values_jacobian(param, x)
        Cv = sigma0**2 * (J @ gh.cofactor @ J.T)
    Cv = _TO_DEG[:, None] * Cv * _TO_DEG  # angles in degrees
    k = param.fixed_axis
    free = [f"b{AXES[i]}" for i in param.free_axes] + ["omega", "phi", "kappa"]
    values = {f"b{AXES[k]}": float(param.b_fixed)}
    for i, (name, v) in enumerate(zip(free, vals, strict=True)):
        values[name] = math.degrees(v) if i >= 2 else v
    sd = np.sqrt(np.diag(Cv))
    sigma = {f"b{AXES[k]}": 0.0, **dict(zip(free, sd.tolist(), strict=True))}
    b_out = np.array([values["bx"], values["by"], values["bz"]])
    lam1, lam2, X = ray_parameters(b_out, image_vectors(l[:, :2], c),
                                   image_vectors(l[:, 2:], c) @ R.T, points=True)
    vres = gh.residuals
    w_mean = np.mean(1.0 / sig**2)
    return RelativeOrientation(
        param=param, params=x, cofactor=gh.cofactor, sigma0=float(sigma0),
        sigma0_px=float(sigma0 / math.sqrt(w_mean)), R=R, b=b_out,
        values={key: values[key] for key in OUT_KEYS}, sigma={key: sigma[key] for key in OUT_KEYS},
        correlation=Cv / np.outer(sd, sd), free_keys=free, covariance_values=Cv,
        residuals=vres, point_residuals=np.sqrt(np.einsum("ij,ij->i", vres, vres)),
        model_points=X, in_front=(lam1 > 0) & (lam2 > 0), redundancy=gh.redundancy,
        iterations=gh.iterations, converged=gh.converged, sigmas=sig,
    )


_TO_DEG = np.array([1.0, 1.0, np.degrees(1.0), np.degrees(1.0), np.degrees(1.0)])
"""Scale of the free values (base components, angles) from radians to degrees."""


def parametrisation_for(
    model: str, fixed_axis: int | str, b: np.ndarray, base_length: float
) -> Parametrisation:
    """The parametrisation fixing ``fixed_axis`` ("auto": the dominant component of the base b)
    at +-base_length, the sign of b's component."""
    if not (np.isfinite(base_length) and base_length != 0):
        raise InputError(f"the fixed base component must be finite and non-zero, got {base_length}")
    k = int(np.argmax(np.abs(b))) if fixed_axis == "auto" else _axis(fixed_axis)
    sgn = 1.0 if b[k] >= 0 else -1.0
    return Parametrisation(model, k, sgn * abs(base_length))


def _axis(a: int | str) -> int:
    if isinstance(a, str):
        a = a.lower().lstrip("b")
        if a not in AXES:
            raise InputError(f"fixed base component must be auto, bx, by or bz, got {a!r}")
        return AXES.index(a)
    return int(a)


def _flip(res: RelativeOrientation, l, c, sig, tol, max_iter) -> RelativeOrientation:
    """The same solution with the opposite base (for points behind the cameras)."""
    p = res.param
    q = Parametrisation(p.model, p.fixed_axis, -p.b_fixed)
    x0 = params_from_relative(q, res.R, -res.b)
    return adjust(l, c, q, x0, sig, tol=tol, max_iter=max_iter)


def relative_orientation(
    xe1: np.ndarray,
    xe2: np.ndarray,
    c: float,
    *,
    sigmas: np.ndarray | float | None = None,
    model: str = "asymmetric",
    fixed_axis: int | str = "auto",
    base_length: float = 1.0,
    start: str | tuple[np.ndarray, np.ndarray] = "auto",
    extra_starts: list[tuple[np.ndarray, np.ndarray]] | None = None,
    tol: float = 1e-6,
    max_iter: int = 30,
) -> RelativeOrientation:
    """Relative orientation of two frames from tie points (eq 78-82).

    Parameters
    ----------
    xe1, xe2 : image coordinates (xi, eta) [px] of the tie points in frames 1 and 2, from the
        principal point, x right, y up, distortion-free (:meth:`Camera.pixel_to_image`).
    c : principal distance [px].
    sigmas : standard deviations [px] of (xi1, eta1, xi2, eta2), shape (n, 4), (4,) or scalar.
    model : "asymmetric" (R1 = I, a base component fixed) or "symmetric".
    fixed_axis : "auto" (dominant component of the approximate base), "bx", "by" or "bz".
    base_length : value given to the fixed base component (model scale).
    start : "auto" (zero rotations; essential-matrix candidates if that fails), "zero",
        "essential" (all candidates, the solution closest to zero rotation among the
        statistically equivalent ones: the planar-facade twin is rejected), or an (R, b) pair.
    extra_starts : further (R, b) candidates, always solved and compared with the others (e.g.
        the solution of a robust stage).
    """
    l, sig = check_tiepoints(xe1, xe2, sigmas)
    v1, v2 = image_vectors(l[:, :2], c), image_vectors(l[:, 2:], c)
    solve = lambda cands: _solve_candidates(  # noqa: E731
        l, c, sig, cands, model, fixed_axis, base_length, tol, max_iter)
    if isinstance(start, tuple):
        sols = solve([start])
    elif start == "auto":
        sols = []
        lin, ratio = eight_point(v1, v2)
        if ratio > EIGHT_POINT_RATIO:
            sols = solve([best_in_front(lin, v1, v2)])
        if not any(_acceptable(s) for s in sols):
            sols += solve([*zero_rotation_starts(), *lin,
                           *essential_candidates(l[:, :2], l[:, 2:], c)])
    elif start == "zero":
        sols = solve(zero_rotation_starts())
    elif start == "essential":
        sols = solve([*zero_rotation_starts(), *eight_point(v1, v2)[0],
                      *essential_candidates(l[:, :2], l[:, 2:], c)])
    else:
        raise InputError(f"start must be auto, zero or essential, got {start!r}")
    if extra_starts:
        sols += solve(list(extra_starts))
    if not sols:
        raise NumericalError("relative orientation: no start converged (too few or degenerate "
                             "tie points, or too many wrong matches: try --clean)")
    return select_solution(sols)


EIGHT_POINT_RATIO = 5.0
"""The linear (8-point) start is used alone when its two smallest singular values differ by this
factor; below it (planar or critical scenes) every start is tried and the solutions compared."""


def _acceptable(s: RelativeOrientation) -> bool:
    return s.converged and float(np.mean(s.in_front)) >= 0.95


def zero_rotation_starts() -> list[tuple[np.ndarray, np.ndarray]]:
    """R = I with the base along x, y and z: the classical start of photogrammetry."""
    return [(np.eye(3), e) for e in np.eye(3)]


def in_front(R: np.ndarray, b: np.ndarray, v1: np.ndarray, v2: np.ndarray) -> np.ndarray:
    """Cheirality: the tie points whose rays meet in front of both cameras.

    v1, v2 : image vectors (n, 3) (xi, eta, -c) of frames 1 and 2; (R, b) the relative
    orientation in the common convention (module docstring). True where the closest points of
    the rays X = lambda1 v1 and X = b + lambda2 R v2 have lambda1 > 0 and lambda2 > 0.
    """
    l1, l2 = ray_parameters(b, v1, v2 @ R.T)
    return (l1 > 0) & (l2 > 0)


def best_in_front(cands, v1: np.ndarray, v2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (R, +-b) of the candidates with most tie points in front of both cameras."""
    m = len(cands)
    Rt = np.concatenate([R.T for R, _ in cands], axis=1)  # (3, 3 m)
    d2 = (v2 @ Rt).reshape(len(v2), m, 3)  # the rays of frame 2 under each candidate
    l1, l2 = ray_parameters(np.array([b for _, b in cands]), v1[:, None, :], d2)
    front = np.sum((l1 > 0) & (l2 > 0), axis=0).tolist()
    behind = np.sum((l1 < 0) & (l2 < 0), axis=0).tolist()
    best, score = cands[0], -1
    for (R, b), kf, kb in zip(cands, front, behind, strict=True):
        for sb, k in ((b, kf), (-b, kb)):
            if k > score:
                best, score = (R, sb), int(k)
    return best


def _solve_candidates(l, c, sig, cands, model, fixed_axis, base_length, tol, max_iter):
    sols = []
    for R0, b0 in cands:
        try:
            param = parametrisation_for(model, fixed_axis, b0, base_length)
            res = adjust(l, c, param, params_from_relative(param, R0, b0), sig, tol=tol,
                         max_iter=max_iter)
            if np.mean(res.in_front) < 0.5:
                res = _flip(res, l, c, sig, tol, max_iter)
            for _ in range(2):  # re-parametrise on the dominant component of the solution
                if fixed_axis != "auto" or int(np.argmax(np.abs(res.b))) == res.param.fixed_axis:
                    break
                q = parametrisation_for(model, "auto", res.b, base_length)
                res = adjust(l, c, q, params_from_relative(q, res.R, res.b), sig, tol=tol,
                             max_iter=max_iter)
        except NumericalError:
            continue
        if np.all(np.isfinite(res.params)):
            sols.append(res)
    return sols


def select_solution(sols: list[RelativeOrientation]) -> RelativeOrientation:
    """Among converged solutions with the points in front of both cameras and a variance factor
    statistically equivalent to the best (sigma0^2 within 1 + 3 sqrt(2/f)), the one with the
    smallest rotation (ties within ``TWIN_MIN_DEG`` decided by sigma0): on a planar facade the
    twin solution fits as well and rotates markedly more, and is rejected."""
    if len(sols) == 1:
        return sols[0]
    fronts = [float(np.mean(s.in_front)) for s in sols]
    front = max(fronts)
    good = [s for s, fr in zip(sols, fronts, strict=True) if fr >= front - 0.05]
    conv = [s for s in good if s.converged] or good
    best = min(s.sigma0 for s in conv)
    f = max(min(s.redundancy for s in conv), 1)
    eq = [s for s in conv if s.sigma0**2 <= best**2 * (1.0 + 3.0 * math.sqrt(2.0 / f))]
    angles = [rotation_angle(s.R) for s in eq]
    least = min(angles)
    near = [s for s, a in zip(eq, angles, strict=True) if a <= least + math.radians(TWIN_MIN_DEG)]
    return min(near, key=lambda s: s.sigma0)


TWIN_MIN_DEG = 1.0
"""Statistically equivalent solutions whose rotations differ by less than this [deg] are decided
by sigma0, larger differences by the smaller rotation (consecutive frames of a survey)."""
