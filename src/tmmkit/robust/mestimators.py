"""M- and GM-estimators by IRLS: Huber, Hampel, Mallows (thesis 2.1.1.1-2.1.1.3, Tab 1-2).

All four minimise sum rho(u_i) with u_i = sqrt(p_i) e_i / S (eq 2), S the robust scale (eq 3)
re-estimated at every iteration, by the IRLS engine of :mod:`tmmkit.robust.irls`, from the
weighted least-squares start, with the weights omega(u) = psi(u)/u of the norm objects of
:mod:`tmmkit.robust.norms` (:class:`~tmmkit.robust.norms.Huber`,
:class:`~tmmkit.robust.norms.Hampel`):

- Huber (Huber 1964; k = 2 after Draper & Smith): omega = min(1, k/|u|);
- Hampel three-part redescending (Hampel et al. 1986; a, b, c = 1.7, 3.4, 8.5): 1 for |u| <= a,
  a/|u| for a < |u| <= b, a (c - |u|) / ((c - b) |u|) for b < |u| <= c, 0 beyond c
  (the thesis's MATLAB codes these intervals with chained comparisons; this is the intended
  function, the same as MASS::psi.hampel);
- Mallows GM (Tab 2): omega = l_i min(1, k/|u|) with a fixed leverage weight l_i, either
  sqrt(r_i) from the redundancy numbers of the LS fit (eq 5-6) or, ``mallows_mcd``,
  min(1, sqrt(chi2_{q, 0.975}) / RD_i), RD_i the robust Mahalanobis distance of the design row
  (MCD of the q non-constant columns; Carosio 2001).

Outliers. Default ``flag="weight"``: the thesis's definition, robust weight omega(u) < 1, i.e.
|u| > k for Huber and Mallows, |u| > a for Hampel (for Mallows the leverage weight is not part of
the flag). ``flag="cutoff"``: |u| > ``cutoff`` (default 2.5). ``details.u`` holds u
(:class:`~tmmkit.robust.details.MDetails`, :class:`~tmmkit.robust.details.GMDetails` for
Mallows). Rows of a priori weight 0 are excluded
(:func:`tmmkit.robust.weights.excludes_zero_weights`).
MASS::rlm (``scale.est = "MAD"``, LS start): ``scale="mad0"`` with rlm's stopping rule
(``criterion="residuals"``, ``tol=1e-4``) matches its coefficients to 1e-4 relative;
``scale="rlm"`` (rlm's rounded 0.6745) replays its iterates to rounding, also where rlm stops
unconverged at its ``maxit`` (pass the same ``max_iter``). The defaults (tol 1e-8 on scale and
parameters) converge further: up to ~6e-4 of the largest coefficient from rlm's early stop.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from tmmkit.adjustment.gauss_markov import least_squares
from tmmkit.errors import InputError
from tmmkit.robust.details import GMDetails, MDetails
from tmmkit.robust.inference import DEFAULT_SANDWICH, SANDWICHES, gm_covariance, m_covariance
from tmmkit.robust.irls import RLM_SCALE, IRLSOutcome, check_inputs, irls
from tmmkit.robust.mcd import mcd
from tmmkit.robust.norms import Hampel, Huber, Norm
from tmmkit.robust.result import RobustResult
from tmmkit.robust.scale import SCALES
from tmmkit.robust.weights import excludes_zero_weights

HUBER_K = 2.0
HAMPEL_ABC = (Hampel.a, Hampel.b, Hampel.c)
"""Hampel's a, b, c of the thesis (Tab 1), the defaults of :class:`~tmmkit.robust.norms.Hampel`."""
DEFAULT_CUTOFF = 2.5
FLAGS = ("weight", "cutoff")


def _check_common(scale: str, flag: str, cutoff: float, cov: str = DEFAULT_SANDWICH) -> None:
    if scale not in (*SCALES, RLM_SCALE):
        raise InputError(
            f"unknown scale {scale!r}; expected one of {', '.join((*SCALES, RLM_SCALE))}"
        )
    if flag not in FLAGS:
        raise InputError(f"unknown flag rule {flag!r}; expected one of {', '.join(FLAGS)}")
    if not (np.isfinite(cutoff) and cutoff > 0):
        raise InputError(f"cutoff must be a positive number, got {cutoff!r}")
    if cov not in SANDWICHES:
        raise InputError(f"unknown covariance {cov!r}; expected one of {', '.join(SANDWICHES)}")


def _inference(A, out: IRLSOutcome, p, norm: Norm, cov: str, leverage=None):
    """Huber's sandwich ``cov`` (M) or the GM sandwich (with ``leverage``); None at scale 0."""
    if not out.scale > 0:
        return None
    if leverage is None:
        return m_covariance(A, out.residuals, out.scale, norm, p=p, kind=cov)
    return gm_covariance(A, out.residuals, out.scale, norm, leverage, p=p)


def _result(
    method: str,
    out: IRLSOutcome,
    flag: str,
    cutoff: float,
    weight_threshold: float,
    tuning: float | tuple[float, ...],
    scale: str,
    leverage: np.ndarray | None = None,
    **gm: object,
) -> RobustResult:
    """The result of an M (``leverage`` None) or GM fit; ``gm``: the other GMDetails fields."""
    if flag == "weight":
        outliers = np.abs(out.u) > weight_threshold
    else:
        outliers = np.abs(out.u) > cutoff
    common = dict(u=out.u, total_weights=out.total_weights, step_weights=out.step_weights,
                  flag=flag, tuning=tuning, scale_kind=scale)
    if leverage is None:
        details, weights = MDetails(**common), out.robust_weights
    else:
        details = GMDetails(**common, leverage=leverage, **gm)
        weights = out.robust_weights * leverage
    return RobustResult(
        method=method,
        params=out.params,
        residuals=out.residuals,
        weights=weights,
        outliers=outliers,
        scale=out.scale,
        iterations=out.iterations,
        converged=out.converged,
        details=details,
    )


@excludes_zero_weights
def huber(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    tuning: float = HUBER_K,
    scale: str = "mad",
    tol: float = 1e-8,
    max_iter: int = 500,
    flag: str = "weight",
    cutoff: float = DEFAULT_CUTOFF,
    criterion: str = "scale-params",
    cov: str = DEFAULT_SANDWICH,
) -> RobustResult[MDetails]:
    """Huber M-estimate (thesis 2.1.1.1) by IRLS with the scale re-estimated each step.

    ``tuning`` is k (default 2, Draper & Smith; 1.345 gives 95 % efficiency), ``scale`` ``"mad"``
    (eq 3) or ``"mad0"`` (MASS::rlm), ``tol`` the relative change of scale and parameters.
    ``weights`` are a priori weights p_i, multiplied into the robust weights.
    ``RobustResult.weights`` are the robust weights min(1, k/|u|); ``scale`` is S (units of y
    for unit weight); ``cov_params`` Huber's sandwich ``cov`` (``"H1"``, ``"H2"``, ``"H3"``,
    as statsmodels' RLM; :func:`tmmkit.robust.inference.m_covariance`).
    """
    A, y, p = check_inputs(A, y, weights)
    k = float(tuning)
    if not k > 0:
        raise InputError(f"Huber tuning k must be positive, got {tuning!r}")
    _check_common(scale, flag, cutoff, cov)
    norm = Huber(k)
    out = irls(A, y, norm.weights, p=p, scale=scale, tol=tol, max_iter=max_iter,
               method="huber", criterion=criterion)
    res = _result("huber", out, flag, cutoff, k, k, scale)
    return res.with_inference(_inference(A, out, p, norm, cov))


@excludes_zero_weights
def hampel(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    tuning: tuple[float, float, float] = HAMPEL_ABC,
    scale: str = "mad",
    tol: float = 1e-8,
    max_iter: int = 500,
    flag: str = "weight",
    cutoff: float = DEFAULT_CUTOFF,
    criterion: str = "scale-params",
    cov: str = DEFAULT_SANDWICH,
) -> RobustResult[MDetails]:
    """Hampel three-part redescending M-estimate (thesis 2.1.1.2, Tab 1), LS start.

    ``tuning`` = (a, b, c), 0 < a <= b < c (default 1.7, 3.4, 8.5). Observations with |u| > c get
    weight 0. Being redescending, the result depends on the (LS) start. ``cov``: the sandwich
    of ``cov_params`` as :func:`huber`.
    """
    A, y, p = check_inputs(A, y, weights)
    try:
        a, b, c = (float(t) for t in tuning)
    except (TypeError, ValueError):
        raise InputError(f"Hampel tuning must be three numbers (a, b, c), got {tuning!r}") from None
    if not 0 < a <= b < c:
        raise InputError(f"Hampel tuning needs 0 < a <= b < c, got {tuning!r}")
    _check_common(scale, flag, cutoff, cov)
    norm = Hampel(a, b, c)
    out = irls(A, y, norm.weights, p=p, scale=scale, tol=tol,
               max_iter=max_iter, method="hampel", criterion=criterion)
    res = _result("hampel", out, flag, cutoff, a, (a, b, c), scale)
    return res.with_inference(_inference(A, out, p, norm, cov))


def _mallows(
    method: str,
    A: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    leverage: np.ndarray,
    tuning: float,
    scale: str,
    tol: float,
    max_iter: int,
    flag: str,
    cutoff: float,
    criterion: str,
    **gm: object,
) -> RobustResult[GMDetails]:
    """The Mallows GM fit with ``leverage`` (fixed l_i, or l(w) recomputed at every step: then
    the final leverage and the GM covariance at it); ``gm``: the other GMDetails fields."""
    k = float(tuning)
    if not k > 0:
        raise InputError(f"Mallows tuning k must be positive, got {tuning!r}")
    _check_common(scale, flag, cutoff)
    norm = Huber(k)
    out = irls(A, y, norm.weights, p=p, scale=scale, leverage=leverage, tol=tol,
               max_iter=max_iter, method=method, criterion=criterion)
    final = leverage(out.total_weights) if callable(leverage) else leverage
    if callable(leverage):
        gm["redundancy_numbers"] = final**2
    res = _result(method, out, flag, cutoff, k, k, scale, final, **gm)
    return res.with_inference(_inference(A, out, p, norm, "H1", final))


THESIS_MALLOWS_K = 1.8
"""Huber constant of the thesis's Mallows script (Fig 94: ``ahuber = 1.8``)."""


@excludes_zero_weights
def mallows(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    tuning: float | None = None,
    variant: str = "standard",
    scale: str = "mad",
    tol: float = 1e-8,
    max_iter: int = 500,
    flag: str = "weight",
    cutoff: float = DEFAULT_CUTOFF,
    criterion: str = "scale-params",
) -> RobustResult[GMDetails]:
    """Mallows GM-estimate with leverage weights sqrt(r_i) (thesis Tab 2, eq 5-6).

    ``variant="standard"``: k = 2 (the spec's Tab 2) and r_i the redundancy numbers of the
    (a priori weighted) LS fit, fixed. ``variant="thesis"``: as the thesis's MATLAB script
    (Fig 94): k = 1.8 and the redundancy numbers recomputed at every step from the current
    weights, R = I - P A (A'PA)^-1 A' (eq 6 with P the previous step's weights). ``tuning``
    overrides k in both. ``RobustResult.weights`` is l_i min(1, k/|u|); ``details.leverage``
    the final l_i; the outlier flag uses min(1, k/|u|) only. On the levelling network's
    one-outlier case the standard variant misses observation 1 (u = 1.95 < 2 at its fixed
    point) and the thesis's finds it. ``cov_params``: the GM sandwich at the final leverage
    (:func:`tmmkit.robust.inference.gm_covariance`).
    """
    if variant not in ("standard", "thesis"):
        raise InputError(f"unknown Mallows variant {variant!r}; expected 'standard' or 'thesis'")
    A, y, p = check_inputs(A, y, weights)
    k = tuning if tuning is not None else (THESIS_MALLOWS_K if variant == "thesis" else HUBER_K)
    r = least_squares(A, y, weights=p).redundancy_numbers
    lev = np.sqrt(np.clip(r, 0.0, 1.0))
    if variant == "standard":
        return _mallows("mallows", A, y, p, lev, k, scale, tol, max_iter, flag, cutoff,
                        criterion, redundancy_numbers=r, variant=variant)

    def current_leverage(w: np.ndarray) -> np.ndarray:
        return np.sqrt(np.clip(least_squares(A, y, weights=w).redundancy_numbers, 0.0, 1.0))

    return _mallows("mallows", A, y, p, current_leverage, k, scale, tol, max_iter, flag, cutoff,
                    criterion, variant=variant)


def design_columns(A: np.ndarray) -> np.ndarray:
    """Indices of the non-constant columns of A (the intercept column is not a design variable)."""
    return np.flatnonzero(np.ptp(A, axis=0) > 0)


@excludes_zero_weights
def mallows_mcd(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    tuning: float = HUBER_K,
    scale: str = "mad",
    tol: float = 1e-8,
    max_iter: int = 500,
    flag: str = "weight",
    cutoff: float = DEFAULT_CUTOFF,
    criterion: str = "scale-params",
    quantile: float = 0.975,
    seed: int = 0,
) -> RobustResult[GMDetails]:
    """Mallows GM-estimate with robust leverage weights (Carosio 2001; thesis 2.1.1.3).

    l_i = min(1, sqrt(chi2_{q, quantile}) / RD_i), RD_i the robust Mahalanobis distance of row i
    of the q non-constant design columns, from FAST-MCD (:func:`tmmkit.robust.mcd.mcd`, seeded by
    ``seed``). With no non-constant column every l_i = 1 (plain Huber). An MCD exact fit (h rows
    on a hyperplane) raises :class:`~tmmkit.errors.SingularMatrixError`.
    """
    A, y, p = check_inputs(A, y, weights)
    if not 0 < quantile < 1:
        raise InputError(f"quantile must be in (0, 1), got {quantile!r}")
    cols = design_columns(A)
    if cols.size == 0:
        rd = np.zeros(A.shape[0])
    else:
        X = A[:, cols]
        est = mcd(X, seed=seed)
        Z = np.linalg.solve(np.linalg.cholesky(est.covariance), (X - est.location).T)
        rd = np.sqrt(np.einsum("ij,ij->j", Z, Z))
    cut = float(np.sqrt(chi2.ppf(quantile, max(cols.size, 1))))
    lev = np.minimum(1.0, cut / np.where(rd > 0, rd, np.inf))
    lev = np.where(rd > 0, lev, 1.0)
    return _mallows("mallows-mcd", A, y, p, lev, tuning, scale, tol, max_iter, flag, cutoff,
                    criterion, robust_distances=rd, distance_cutoff=cut)
