"""S- and MM-estimators of regression with Tukey's bisquare (thesis 2.1.1.4-2.1.1.5, Tab 3-5).

Bisquare (:class:`tmmkit.robust.norms.Bisquare`), in the thesis's normalisation (Tab 3):
    rho(u) = u^2/2 - u^4/(2c^2) + u^6/(6c^4) for |u| <= c,  c^2/6 beyond,
    psi(u)/u = (1 - (u/c)^2)^2 for |u| <= c, 0 beyond.

S-estimate (Rousseeuw & Yohai 1984): the x minimising the M-scale s(e(x)) defined by
    (1/d) sum_i rho(e_i / s) = K,      K = b rho(inf) = b c^2/6,
with b = 1/2 (50 % breakdown; c = 1.54764 makes it consistent at the normal: K = E_Phi[rho],
the thesis's c = 1.547, K = 0.199) and d = m - n (robustbase's lmrob.S; the thesis's eq 8 and
Rousseeuw & Yohai use d = m). The scale equation is solved to machine precision (bracketed root
of a monotone function); eq 8's fixed point S^2 = (1/(d K)) sum w_i e_i^2, w_i = rho(u_i)/u_i^2,
is used for the quick approximations inside the random search.

Search: FAST-S (Salibian-Barrera & Yohai 2006, as robustbase's lmrob.S): ``n_starts`` random
elemental n-subsets (exact fits), each improved by ``n_refine`` I-steps (one bisquare IRWLS step
and a scale update), the ``n_best`` lowest scales refined fully (I-steps until the relative change
of x and of s is below ``tol``), the lowest scale wins. The plain LS fit is one more candidate.
(robustbase's defaults: 500 starts, 1 I-step, best 2 kept; here 500, 2 and 5.)
The S objective is non-convex: the result is the best local minimum found from the seeded starts.

MM-estimate (Yohai 1987): from the S-estimate x_S and its scale s_S, bisquare IRWLS with
c = 4.685061 (95 % efficiency at the normal) at the FIXED scale s_S, to convergence.

Thesis variants (``variant="thesis"``): c = 1.547, K = 0.199, d = m; MM re-estimates the scale
at every step (M-scale with c = 1.547, K = 0.199) instead of keeping s_S; outlier cut-offs 6 (S)
and 1 (MM). Defaults: ``variant="standard"`` with outliers |e_i / s| > ``cutoff`` = 2.5.

A priori weights p_i standardise the observations (rows scaled by sqrt(p_i)); rows of weight 0 are
excluded (:func:`tmmkit.robust.weights.excludes_zero_weights`). ``RobustResult.weights`` are
psi(u)/u at the final fit; ``scale`` is s (units of y for unit weight); ``details.u`` the
standardised residuals (:class:`~tmmkit.robust.details.SDetails`,
:class:`~tmmkit.robust.details.MMDetails`).
"""

from __future__ import annotations

import warnings

import numpy as np

from tmmkit.adjustment.gauss_markov import solve_normal, wls
from tmmkit.errors import InputError, SingularMatrixError
from tmmkit.robust.details import MMDetails, SDetails
from tmmkit.robust.inference import m_covariance, mm_covariance, vcov_w
from tmmkit.robust.irls import (
    ConvergenceWarning,
    check_inputs,
    check_iteration_options,
    irls,
    zero_tolerance,
)
from tmmkit.robust.norms import Bisquare
from tmmkit.robust.result import RobustResult
from tmmkit.robust.weights import excludes_zero_weights

C_S = 1.54764
"""Bisquare constant of the S-estimate: 50 % breakdown and consistency (robustbase 1.54764)."""
C_MM = 4.685061
"""Bisquare constant of the MM step: 95 % efficiency at the normal."""
C_S_THESIS = 1.547
K_THESIS = 0.199
DEFAULT_CUTOFF = 2.5
TINY = 1e-300
VARIANTS = ("standard", "thesis")


def _mean_rho01(r: np.ndarray, s: np.ndarray | float, c: float, d: float) -> np.ndarray:
    """(1/d) sum chi(r/s) = (1/d) sum rho(r/s)/rho(inf) along the last axis."""
    s = np.asarray(s, dtype=float)
    return Bisquare(c).chi(r / (s[..., None] if s.ndim else s)).sum(axis=-1) / d


def m_scale(
    r: np.ndarray,
    c: float = C_S,
    b: float = 0.5,
    d: float | None = None,
    s0: float | None = None,
    zero_tol: float = 0.0,
) -> float:
    """M-scale s of the residuals r: (1/d) sum rho(r_i/s) = b rho(inf), solved exactly.

    ``b`` is K / rho(inf) (0.5 for 50 % breakdown), ``d`` defaults to r.size. Returns 0 when at
    least d(1 - b) residuals are exactly zero (an exact fit of that many observations);
    |r_i| <= ``zero_tol`` counts as zero.
    """
    r = np.abs(np.asarray(r, dtype=float))
    d = float(r.size if d is None else d)
    nz = r[r > zero_tol]
    if nz.size == 0 or nz.size <= b * d:
        return 0.0

    def f(s: float) -> float:
        return float(_mean_rho01(nz, s, c, d)) - b

    hi = s0 if s0 is not None and s0 > 0 else float(np.median(nz)) / 0.6744897501960817
    hi = max(hi, 1e-300)
    while f(hi) > 0:
        hi *= 2.0
    lo = hi
    while f(lo) < 0:
        lo *= 0.5
        if lo < 1e-300:
            return 0.0
    if lo == hi:
        return hi
    from scipy.optimize import brentq  # imported when used (the command line's start-up)

    return float(brentq(f, lo, hi, xtol=1e-15 * hi, rtol=4 * np.finfo(float).eps, maxiter=500))


def _m_scale_batch(
    R: np.ndarray, s: np.ndarray, c: float, b: float, d: float, steps: int, newton: int = 0
) -> np.ndarray:
    """M-scales of the rows of R: ``steps`` eq 8 fixed-point iterations (monotone, linear), then
    ``newton`` safeguarded Newton steps on log s (quadratic); vectorised over the rows."""
    # s is floored at TINY so that exact fits (s -> 0) stay finite: r / s overflows to inf,
    # which rho maps to rho(inf)
    with np.errstate(over="ignore"):
        for _ in range(steps):
            s = np.maximum(s * np.sqrt(np.maximum(_mean_rho01(R, s, c, d), TINY) / b), TINY)
        for _ in range(newton):
            u = R / s[:, None] / c
            t = np.minimum(u * u, 1.0)
            g = (1.0 - (1.0 - t) ** 3).sum(axis=1) / d - b
            dg = -6.0 * (t * (1.0 - t) ** 2).sum(axis=1) / d  # d g / d log s
            step = np.where(dg < 0, -g / np.where(dg < 0, dg, -1.0), 0.0)
            s = np.maximum(s * np.exp(np.clip(step, -0.5, 0.5)), TINY)
    return s


def _batched_wls(A: np.ndarray, y: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """WLS for each row of weights W (N, m); returns (B (N, n), ok mask)."""
    N = np.einsum("km,mi,mj->kij", W, A, A)
    rhs = np.einsum("km,mi,m->ki", W, A, y)
    d = np.sqrt(np.maximum(np.einsum("kii->ki", N), 1e-300))
    Ns = N / (d[:, :, None] * d[:, None, :])
    ev = np.linalg.eigvalsh(Ns)
    ok = ev[:, 0] > 1e-12 * ev[:, -1]
    B = np.zeros((W.shape[0], A.shape[1]))
    if ok.any():
        B[ok] = np.linalg.solve(Ns[ok], (rhs[ok] / d[ok])[..., None])[..., 0] / d[ok]
    return B, ok


def _elemental_fits(
    A: np.ndarray, y: np.ndarray, n_starts: int, rng: np.random.Generator
) -> np.ndarray:
    """Exact fits through ``n_starts`` random nonsingular n-subsets (some redraws allowed)."""
    m, n = A.shape
    scale = np.maximum(np.abs(A).max(axis=0), 1e-300)
    fits: list[np.ndarray] = []
    for _ in range(10):
        need = n_starts - sum(f.shape[0] for f in fits)
        if need <= 0:
            break
        idx = np.argpartition(rng.random((need, m)), n - 1, axis=1)[:, :n]
        As = A[idx] / scale
        sv = np.linalg.svd(As, compute_uv=False)
        ok = sv[:, -1] > 1e-10 * sv[:, 0]
        if ok.any():
            fits.append(np.linalg.solve(As[ok], y[idx[ok]][..., None])[..., 0] / scale)
    if not fits:
        raise SingularMatrixError("S-estimator: no nonsingular elemental subset of the design")
    return np.concatenate(fits)[:n_starts]


def _refine(
    A: np.ndarray,
    y: np.ndarray,
    x: np.ndarray,
    c: float,
    b: float,
    d: float,
    tol: float,
    max_iter: int,
    zero_tol: float,
) -> tuple[np.ndarray, float, int, bool]:
    """I-steps (bisquare IRWLS + exact M-scale) from x to convergence: (x, s, iterations, conv)."""
    e = y - A @ x
    s = m_scale(e, c, b, d, zero_tol=zero_tol)
    for it in range(1, max_iter + 1):
        if s == 0.0:
            return x, 0.0, it, True
        w = Bisquare(c).weights(e / s)
        try:
            x_new, _ = solve_normal((A * w[:, None]).T @ A, (A * w[:, None]).T @ y)
        except SingularMatrixError:
            return x, s, it, False
        e = y - A @ x_new
        s_new = m_scale(e, c, b, d, s0=s, zero_tol=zero_tol)
        dx = np.linalg.norm(x_new - x) / max(np.linalg.norm(x_new), 1e-300)
        ds = abs(s_new - s) / s
        if s_new > s * (1 + 1e-12):  # an I-step never increases s: numerical noise, stop
            return x, s, it, True
        x, s = x_new, s_new
        if dx <= tol and ds <= tol:
            return x, s, it, True
    return x, s, max_iter, False


def _variant_settings(
    variant: str, tuning: float | None, b: float | None, m: int, n: int
) -> tuple[float, float, float]:
    """(c, b, d) of the S-estimate for ``variant``, checked."""
    if variant not in VARIANTS:
        raise InputError(f"unknown variant {variant!r}; expected one of {', '.join(VARIANTS)}")
    if variant == "thesis":
        c = C_S_THESIS if tuning is None else float(tuning)
        bb = K_THESIS / (c * c / 6.0) if b is None else float(b)
        d = float(m)
    else:
        c = C_S if tuning is None else float(tuning)
        bb = 0.5 if b is None else float(b)
        d = float(m - n)
    if not c > 0:
        raise InputError(f"bisquare tuning c must be positive, got {tuning!r}")
    if not 0 < bb < 1:
        raise InputError(f"S breakdown fraction b must be in (0, 1), got {b!r}")
    if d <= 0:
        raise InputError(f"S-estimator needs more observations ({m}) than unknowns ({n})")
    return c, bb, d


def _standardised(A: np.ndarray, y: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows scaled by sqrt(p): the unit-weight problem (rows of weight 0 are excluded before,
    :func:`tmmkit.robust.weights.excludes_zero_weights`)."""
    sp = np.sqrt(p)
    return A * sp[:, None], y * sp


def _outcome(
    method: str,
    A: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    x: np.ndarray,
    s: float,
    c_w: float,
    cutoff: float,
    iterations: int,
    converged: bool,
    details: type[SDetails] | type[MMDetails],
    **fields: object,
) -> RobustResult:
    """The common result: u = sqrt(p) e / s, weights psi(u)/u with c_w, outliers |u| > cutoff;
    ``details`` the family's class, filled with u, cutoff and ``fields``."""
    e = y - A @ x
    sp = np.sqrt(p)
    if s > 0:
        u = sp * e / s
        w = Bisquare(c_w).weights(u)
        outliers = np.abs(u) > cutoff
    else:  # exact fit of more than half the data
        nonzero = np.abs(sp * e) > zero_tolerance(y, sp)
        u = np.where(nonzero, np.copysign(np.inf, e), 0.0)
        w = np.where(nonzero, 0.0, 1.0)
        outliers = nonzero
    return RobustResult(
        method=method,
        params=x,
        residuals=e,
        weights=w,
        outliers=outliers,
        scale=float(s),
        iterations=int(iterations),
        converged=bool(converged),
        details=details(u=u, cutoff=cutoff, **fields),
    )


def _fast_s(
    As: np.ndarray,  # rows already standardised by sqrt(p)
    ys: np.ndarray,
    c: float,
    b: float,
    d: float,
    n_starts: int,
    n_refine: int,
    n_best: int,
    tol: float,
    max_iter: int,
    seed: int,
) -> tuple[np.ndarray, float, int, bool, np.ndarray]:
    rng = np.random.default_rng(seed)
    B = _elemental_fits(As, ys, n_starts, rng)
    try:
        B = np.vstack([B, wls(As, ys)])
    except SingularMatrixError:
        pass
    R = ys[None, :] - B @ As.T
    s = np.median(np.abs(R), axis=1) / 0.6744897501960817
    s = np.where(s > 0, s, np.max(np.abs(R), axis=1) + TINY)
    for _ in range(n_refine):
        s = _m_scale_batch(R, s, c, b, d, 2, newton=2)
        with np.errstate(over="ignore"):
            W = Bisquare(c).weights(R / s[:, None])
        B_new, ok = _batched_wls(As, ys, W)
        B = np.where(ok[:, None], B_new, B)
        R = ys[None, :] - B @ As.T
    s = _m_scale_batch(R, s, c, b, d, 3, newton=8)
    best = np.argsort(s, kind="stable")[: min(n_best, s.size)]
    ztol = zero_tolerance(ys)
    results = [_refine(As, ys, B[i], c, b, d, tol, max_iter, ztol) for i in best]
    k = int(np.argmin([r[1] for r in results]))
    x, s_best, it, conv = results[k]
    return x, s_best, it, conv, np.array([r[1] for r in results])


@excludes_zero_weights
def s_estimator(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    tuning: float | None = None,
    b: float | None = None,
    variant: str = "standard",
    cutoff: float | None = None,
    n_starts: int = 500,
    n_refine: int = 2,
    n_best: int = 5,
    tol: float = 1e-10,
    max_iter: int = 500,
    seed: int = 0,
) -> RobustResult[SDetails]:
    """S-estimate of y = A x by FAST-S with Tukey's bisquare (thesis 2.1.1.4, Tab 3-4).

    Parameters
    ----------
    tuning : bisquare c (default 1.54764; thesis variant 1.547).
    b : K / rho(inf) (default 0.5; thesis variant 0.199 / (1.547^2 / 6)).
    variant : ``"standard"`` (d = m - n, robustbase) or ``"thesis"`` (d = m, cut-off 6).
    cutoff : outlier if |u| = |e / s| > cutoff (default 2.5; thesis variant 6).
    n_starts, n_refine, n_best, tol, max_iter, seed : FAST-S settings (see module docstring).

    ``details`` (:class:`~tmmkit.robust.details.SDetails`): ``u``, ``candidate_scales`` (the
    fully refined best candidates), ``c``, ``b``, ``d``. ``cov_params``: robustbase's
    ``.vcov.w`` as lmrob's S fit, with the bisquare at c (:func:`tmmkit.robust.inference.vcov_w`);
    None for an exact fit. Exact fit (more than half the data on one fit): ``scale`` 0 and every
    observation with a non-zero residual flagged.
    """
    A, y, p = check_inputs(A, y, weights)
    check_iteration_options(tol, max_iter)
    As, ys = _standardised(A, y, p)
    m, n = As.shape
    c, bb, d = _variant_settings(variant, tuning, b, m, n)
    cut = (6.0 if variant == "thesis" else DEFAULT_CUTOFF) if cutoff is None else float(cutoff)
    if int(n_starts) < 1 or int(n_best) < 1 or int(n_refine) < 0:
        raise InputError("n_starts and n_best must be >= 1, n_refine >= 0")
    wls(As, ys)  # rank check of the design: SingularMatrixError on a rank-deficient A
    x, s, it, conv, cand = _fast_s(As, ys, c, bb, d, int(n_starts), int(n_refine), int(n_best),
                                   tol, int(max_iter), seed)
    if not conv:
        warnings.warn(f"s: refinement did not converge in {max_iter} iterations",
                      ConvergenceWarning, stacklevel=2)
    res = _outcome("s", A, y, p, x, s, c, cut, it, conv, SDetails,
                   candidate_scales=cand, c=c, b=bb, d=d, variant=variant)
    if s > 0:
        res.with_inference(vcov_w(A, res.residuals, s, Bisquare(c), p=p))
    return res


@excludes_zero_weights
def mm_estimator(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    tuning: float = C_MM,
    s_tuning: float | None = None,
    variant: str = "standard",
    cutoff: float | None = None,
    n_starts: int = 500,
    n_best: int = 5,
    tol: float = 1e-10,
    max_iter: int = 500,
    seed: int = 0,
) -> RobustResult[MMDetails]:
    """MM-estimate (thesis 2.1.1.5, Tab 5): S start, then bisquare IRWLS (c = ``tuning``).

    ``variant="standard"``: the scale stays the S scale (Yohai 1987, robustbase lmrob);
    ``"thesis"``: S with c = 1.547, K = 0.199, d = m, and the M-step re-estimates the scale at
    every iteration (M-scale, c = 1.547, K = 0.199), cut-off 1. ``cutoff`` default 2.5.
    ``details`` (:class:`~tmmkit.robust.details.MMDetails`): ``u``, ``s_params``, ``s_scale``,
    ``s_iterations``. ``cov_params``: robustbase
    lmrob's ``.vcov.avar1`` (:func:`tmmkit.robust.inference.mm_covariance`; the thesis variant:
    the M sandwich H1).
    """
    if not (np.isfinite(tuning) and tuning > 0):
        raise InputError(f"MM tuning c must be positive, got {tuning!r}")
    check_iteration_options(tol, max_iter)
    S = s_estimator(A, y, weights=weights, tuning=s_tuning, variant=variant, n_starts=n_starts,
                    n_best=n_best, tol=tol, max_iter=max_iter, seed=seed)
    A, y, p = check_inputs(A, y, weights)
    cut = (1.0 if variant == "thesis" else DEFAULT_CUTOFF) if cutoff is None else float(cutoff)
    start = dict(s_params=S.params, s_scale=S.scale, s_iterations=S.iterations, variant=variant,
                 c=float(tuning))
    if S.scale == 0.0:
        return _outcome("mm", A, y, p, S.params, 0.0, tuning, cut, 0, True, MMDetails, **start)
    if variant == "thesis":
        c_s, b_s, d_s = S.details.c, S.details.b, S.details.d

        def scale(r: np.ndarray) -> float:
            return m_scale(r, c_s, b_s, d_s, zero_tol=zero_tolerance(y, np.sqrt(p)))
    else:
        scale = S.scale
    out = irls(A, y, Bisquare(tuning).weights, p=p, scale=scale, x0=S.params,
               tol=tol, max_iter=max_iter, method="mm")
    res = _outcome("mm", A, y, p, out.params, out.scale, tuning, cut, out.iterations,
                   out.converged, MMDetails, **start)
    if variant == "thesis":  # the scale is re-estimated: the plain M sandwich
        inference = m_covariance(A, res.residuals, out.scale, Bisquare(tuning), p=p)
    else:
        inference = mm_covariance(A, res.residuals, S.residuals, S.scale, tuning, S.details.c,
                                  p=p)
    return res.with_inference(inference)
