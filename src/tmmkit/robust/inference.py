"""Covariance of the estimated unknowns of every robust estimator (issue 13, item 4).

Model y = A x + e with a priori weights p_i: every formula works on the whitened rows
X = sqrt(p) A, r = sqrt(p) e of the m observations with p_i > 0 (n unknowns, u = r / s the
standardised residuals at the method's scale s). ``cov_params`` is in the units of x squared.

- M-estimators (Huber, Hampel): Huber's sandwich as statsmodels' RLM (Huber 1981, sec 7.6,
  eq 6.5-6.7), with K = 1 + (n/m) var(psi'(u)) / mean(psi'(u))^2, W = X' diag(psi'(u)) X:

    H1: K^2 [sum psi^2 / (m - n)] s^2 / [mean psi']^2 (X'X)^-1
    H2: K [sum psi^2 / (m - n)] s^2 / mean psi' W^-1
    H3: K^-1 [sum psi^2 / (m - n)] s^2 W^-1 (X'X) W^-1

- Mallows GM (leverage weights l_i): the GM sandwich (Hampel et al. 1986, sec 6.3; Maronna,
  Martin & Yohai 2006, sec 5.11) s^2 m/(m - n) M^-1 Q M^-1 with M = X' diag(l psi'(u)) X and
  Q = X' diag(l^2 psi(u)^2) X.
- S: robustbase's ``.vcov.w`` (lmrob's covariance of an S fit, its defaults: Huber's correction,
  empirical factor, "mn.vc" degrees of freedom) with the bisquare psi of the S-scale
  (c = 1.54764) and w = psi(u)/u, the S fit's robustness weights:

    V = s^2 mean(w) m/(m - n) [mean psi^2 / (mean psi')^2] K^2 (X' diag(w) X)^-1,

  K as above (the asymptotic form of Rousseeuw & Yohai 1984 with small-sample corrections).
- MM: robustbase's ``.vcov.avar1`` (lmrob's default; Croux, Dhaene & Hoorelbeke 2003), which
  accounts for the S scale: with u = r/s, u0 = r0/s (r0 the S residuals), psi of the MM bisquare
  (c = 4.685061), chi = rho_S / rho_S(inf) (c = 1.54764) and b = 1/2,

    B = s (X' diag(psi'(u)) X)^-1,   a = B X' (psi'(u) u) / mean(chi'(u0) u0),
    V = [m B X' diag(psi^2) X B - a (X' psi chi)' B - B (X' psi chi) a'
         + mean(chi^2 - b^2) a a'] / m,

  with negative eigenvalues set to 0 and the diagonal kept (robustbase's "posdefify").
- LTS, LMS, Forward Search, RANSAC: least squares on the inliers (weight 1), as summary.lts of
  robustbase on ltsReg's reweighted step: s^2 (X_in' X_in)^-1, s^2 = RSS_in / (m_in - n);
  intervals with Student t, m_in - n degrees of freedom.
- Rank (Jaeckel, Wilcoxon scores): as R's Rfit (Hettmansperger & McKean 2011, sec 3.5):
  V = A^+ (tau_s^2 P1 + tau^2 (H - P1)) A^+', A^+ = (X'X)^-1 X', H the hat matrix, P1 = 1 1'/m
  when the constant is in the column space (else 0). tau is the Koul, Sievers & McKean (1987)
  estimate of 1 / (sqrt(12) int f^2) from the pairwise differences of the residuals (Rfit's
  ``gettau``, delta = 0.8, with its degrees-of-freedom and Huber corrections), tau_s the
  confidence-interval estimate of 1 / (2 f(0)) of the intercept (Rfit's ``taustar``).

Normal quantiles for the confidence intervals of the M-type and rank estimates (asymptotic, as
statsmodels' RLM), Student t for least squares on the inliers.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tmmkit.errors import InputError
from tmmkit.robust.norms import Bisquare, Norm
from tmmkit.robust.scale import mad

SANDWICHES = ("H1", "H2", "H3")
DEFAULT_SANDWICH = "H1"
"""statsmodels RLM's default ``cov``."""
RANK_DELTA = 0.8
"""Quantile of the absolute pairwise residual differences that sets the bandwidth (Rfit)."""
RANK_HUBER_CUT = 2.0
"""|e - med| / MAD below which a residual counts in Rfit's Huber correction of tau."""
LMROB_B = 0.5
"""The S-scale's b (50 % breakdown), robustbase's ``bb``."""


@dataclass(frozen=True)
class Inference:
    """Covariance of the unknowns and how it was made."""

    cov_params: np.ndarray
    """(n, n) covariance of x, in the units of x squared."""
    kind: str
    """Formula (``"huber-H1"``, ``"lmrob-avar1"``, ``"ls-inliers"``, ``"rank-tau"``, ...)."""
    df: int | None = None
    """Degrees of freedom of Student t for the intervals; None: normal quantiles."""

    def __post_init__(self) -> None:
        # exactly symmetric: the products of the sandwiches leave rounding asymmetry
        c = np.asarray(self.cov_params, dtype=float)
        object.__setattr__(self, "cov_params", 0.5 * (c + c.T))


def _undefined_as_nan(kind: str) -> Callable:
    """A covariance that the fit leaves undefined (every psi' = 0, a singular weighted normal
    matrix, no degree of freedom left) is a matrix of NaN (printed "-", JSON null), never an
    exception; bad options (:class:`InputError`) still raise."""

    def wrap(func: Callable[..., Inference]) -> Callable[..., Inference]:
        @functools.wraps(func)
        def inner(A: np.ndarray, *args, **kwargs) -> Inference:
            try:
                with np.errstate(divide="raise", invalid="raise"):
                    return func(A, *args, **kwargs)
            except InputError:
                raise
            except (ZeroDivisionError, FloatingPointError, ValueError, np.linalg.LinAlgError):
                n = np.asarray(A).shape[1]
                return Inference(np.full((n, n), np.nan), kind)

        return inner

    return wrap


def _used(A: np.ndarray, e: np.ndarray, p: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Whitened rows with p > 0: (X, r)."""
    if p is None:
        return A, e
    used = p > 0
    sp = np.sqrt(p[used])
    return A[used] * sp[:, None], e[used] * sp


@_undefined_as_nan("m-undefined")
def m_covariance(
    A: np.ndarray,
    e: np.ndarray,
    scale: float,
    norm: Norm,
    *,
    p: np.ndarray | None = None,
    kind: str = DEFAULT_SANDWICH,
) -> Inference:
    """Huber's sandwich H1, H2 or H3 of an M-estimate (statsmodels RLM's ``bcov_scaled``)."""
    if kind not in SANDWICHES:
        raise InputError(f"unknown covariance {kind!r}; expected one of {', '.join(SANDWICHES)}")
    X, r = _used(A, e, p)
    m, n = X.shape
    u = r / scale
    d, psi = norm.psi_deriv(u), norm.psi(u)
    md = float(np.mean(d))
    K = 1.0 + n / m * float(np.var(d)) / md**2
    ss = float(np.sum(psi**2)) / (m - n) * scale**2
    if kind == "H1":
        cov = K**2 * ss / md**2 * np.linalg.inv(X.T @ X)
    else:
        W_inv = np.linalg.inv((X * d[:, None]).T @ X)
        if kind == "H2":
            cov = K * ss / md * W_inv
        else:
            cov = ss / K * W_inv @ (X.T @ X) @ W_inv
    return Inference(cov, f"{norm.name}-{kind}")


@_undefined_as_nan("lmrob-vcov-w")
def vcov_w(
    A: np.ndarray, e: np.ndarray, scale: float, norm: Norm, *, p: np.ndarray | None = None
) -> Inference:
    """robustbase's ``.vcov.w`` with lmrob's defaults for an S fit (module docstring)."""
    X, r = _used(A, e, p)
    m, n = X.shape
    u = r / scale
    w, psi, d = norm.weights(u), norm.psi(u), norm.psi_deriv(u)
    md2 = float(np.mean(d)) ** 2
    K = 1.0 + n / m * float(np.var(d)) / md2
    factor = float(np.mean(w)) * m / (m - n) * float(np.mean(psi**2)) / md2 * K**2
    return Inference(scale**2 * factor * np.linalg.inv((X * w[:, None]).T @ X), "lmrob-vcov-w")


@_undefined_as_nan("mallows-GM")
def gm_covariance(
    A: np.ndarray,
    e: np.ndarray,
    scale: float,
    norm: Norm,
    leverage: np.ndarray,
    *,
    p: np.ndarray | None = None,
) -> Inference:
    """The Mallows GM sandwich s^2 m/(m - n) M^-1 Q M^-1 (module docstring)."""
    X, r = _used(A, e, p)
    lev = np.broadcast_to(np.asarray(leverage, dtype=float), e.shape)
    if p is not None:
        lev = lev[p > 0]
    m, n = X.shape
    u = r / scale
    M_inv = np.linalg.inv((X * (lev * norm.psi_deriv(u))[:, None]).T @ X)
    Q = (X * ((lev * norm.psi(u)) ** 2)[:, None]).T @ X
    return Inference(scale**2 * m / (m - n) * M_inv @ Q @ M_inv, "mallows-GM")


def _posdefify(V: np.ndarray) -> np.ndarray:
    """Negative eigenvalues to 0, the diagonal kept (robustbase's ``posdefify``)."""
    lam, Q = np.linalg.eigh(V)
    if not np.any(lam < 0):
        return V
    diag = np.diag(V).copy()
    W = (Q * np.maximum(lam, 0.0)) @ Q.T
    D = np.sqrt(np.maximum(diag, 0.0) / np.diag(W))
    return D[:, None] * W * D[None, :]


@_undefined_as_nan("lmrob-avar1")
def mm_covariance(
    A: np.ndarray,
    e: np.ndarray,
    e0: np.ndarray,
    scale: float,
    c_psi: float,
    c_chi: float,
    *,
    p: np.ndarray | None = None,
) -> Inference:
    """robustbase's ``.vcov.avar1`` of an MM-estimate (module docstring): residuals ``e`` of the
    MM fit, ``e0`` of its S start, ``scale`` the S scale."""
    X, r = _used(A, e, p)
    _, r0 = _used(A, e0, p)
    m = X.shape[0]
    u, u0 = r / scale, r0 / scale
    psi_n, chi_n = Bisquare(c_psi), Bisquare(c_chi)
    d = psi_n.psi_deriv(u)
    B = np.linalg.inv((X * d[:, None]).T @ X) * scale
    a = B @ (X.T @ (d * u)) / float(np.mean(chi_n.psi(u0) / chi_n.rho_inf * u0))
    psi, chi = psi_n.psi(u), chi_n.chi(u0)
    xww = X.T @ (psi * chi)
    u1 = B @ ((X * (psi**2)[:, None]).T @ X) @ (m * B)
    u2 = np.outer(a, xww @ B)
    u3 = np.outer(B @ xww, a)
    u4 = float(np.mean(chi**2 - LMROB_B**2)) * np.outer(a, a)
    return Inference(_posdefify((u1 - u2 - u3 + u4) / m), "lmrob-avar1")


def inlier_covariance(
    A: np.ndarray, y: np.ndarray, params: np.ndarray, inliers: np.ndarray,
    *, p: np.ndarray | None = None,
) -> Inference:
    """Least squares on the inliers: s^2 (X_in' X_in)^-1 with s^2 = RSS_in / (m_in - n)."""
    sp = np.ones(y.size) if p is None else np.sqrt(np.asarray(p, dtype=float))
    keep = np.asarray(inliers, dtype=bool) & (sp > 0)
    X = A[keep] * sp[keep, None]
    r = (y[keep] - A[keep] @ params) * sp[keep]
    dof = int(keep.sum()) - A.shape[1]
    if dof <= 0:
        return Inference(np.full((A.shape[1],) * 2, np.nan), "ls-inliers", None)
    s2 = float(r @ r) / dof
    return Inference(s2 * np.linalg.pinv(X.T @ X), "ls-inliers", dof)


def _pair_count(z: np.ndarray, t: float) -> int:
    """Number of pairs i < j of the sorted values z with z_j <= z_i + t."""
    return int(np.maximum(np.searchsorted(z, z + t, side="right") - np.arange(1, z.size + 1),
                          0).sum())


def _pair_order_statistic(z: np.ndarray, k: int) -> tuple[float, int]:
    """The k-th smallest (1-based) of the m(m-1)/2 differences z_j - z_i, i < j, of the sorted z,
    without forming the pairs: bisection on the value (O(m log m) a step) to a threshold t with
    count(t) >= k > count(t') for the next float t' below; returns (t, count(t')), the latter the
    number of differences below the k-th (its block of ties). Every count uses the same
    predicate z_j <= z_i + t, so the walks of :func:`rank_tau` are strictly monotone."""
    lo, hi = 0.0, float(z[-1] - z[0])
    if _pair_count(z, lo) >= k:
        return lo, 0
    c_lo = 0
    while True:
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            return hi, c_lo
        c = _pair_count(z, mid)
        if c >= k:
            hi = mid
        else:
            lo, c_lo = mid, c


def rank_tau(e: np.ndarray, n_slopes: int) -> float:
    """Koul-Sievers-McKean estimate of tau = 1 / (sqrt(12) int f^2) for Wilcoxon scores, as
    Rfit's ``gettau`` (module docstring); ``n_slopes`` = unknowns besides the intercept.

    With H(t) the share of pairs with |e_i - e_j| <= t and d_(k) the ordered |differences|:
    k from round(delta P) (P pairs), lowered while H(d_(k)) > delta or raised while
    H(d_(k)) < delta (Rfit's ``looptau``, a block of tied differences at a time);
    t_m = d_(k) / sqrt(m), tau = sqrt(m / (m - q)) 2 t_m / ((a(m) - a(1)) H(t_m))
    (1 + (q/m)(1 - h)/h), q = n_slopes, h the share of |e - med(e)| < 2 MAD."""
    z = np.sort(np.asarray(e, dtype=float))
    m = z.size
    pairs = m * (m - 1) // 2
    d, below = _pair_order_statistic(z, max(round(RANK_DELTA * pairs), 1))
    share = _pair_count(z, d) / pairs
    if share > RANK_DELTA:
        while share > RANK_DELTA and below >= 1:
            d, below = _pair_order_statistic(z, below)
            share = _pair_count(z, d) / pairs
    else:
        while share < RANK_DELTA and share < 1.0:
            d, below = _pair_order_statistic(z, _pair_count(z, d) + 1)
            share = _pair_count(z, d) / pairs
    tn = d / math.sqrt(m)
    pn = _pair_count(z, tn) / pairs
    spread = math.sqrt(12.0) * (m - 1) / (m + 1)  # a(m) - a(1) of the Wilcoxon scores
    tau = math.sqrt(m / (m - n_slopes)) * 2.0 * tn / (spread * pn)
    s = mad(z)
    hub = float(np.mean(np.abs(z - np.median(z)) < RANK_HUBER_CUT * s)) if s > 0 else 1.0
    hub = max(hub, 1e-6)
    return tau * (1.0 + n_slopes / m * (1.0 - hub) / hub)


def rank_tau_star(e: np.ndarray, rank: int, conf: float = 0.95) -> float:
    """Rfit's ``taustar``: sqrt(m) (e_(m-k) - e_(k+1)) / (2 z) sqrt(m / (m - rank - 1)), with
    k = floor(m/2 - sqrt(m) z / 2 - 1/2), z = Phi^-1((1 + conf)/2)."""
    z = np.sort(np.asarray(e, dtype=float))
    m = z.size
    from scipy import stats  # imported when used: ~0.9 s (the command line's start-up)

    zc = float(stats.norm.ppf((1.0 + conf) / 2.0))
    k = max(math.floor(m / 2 - math.sqrt(m) * zc / 2 - 0.5), 0)
    df = math.sqrt(m) / math.sqrt(m - rank - 1)
    return df * math.sqrt(m) * float(z[m - k - 1] - z[k]) / (2.0 * zc)


@_undefined_as_nan("rank-tau")
def rank_covariance(
    A: np.ndarray, e: np.ndarray, intercept: bool, *, p: np.ndarray | None = None
) -> Inference:
    """Rfit's covariance of the Wilcoxon R-estimate (module docstring); ``intercept``: the
    constant is in the column space. A^+ H A^+' = (X'X)^-1 and A^+ P1 A^+' = g g' / m with
    g = (X'X)^-1 X' 1, so V = tau^2 (X'X)^-1 + (tau_s^2 - tau^2) g g' / m (no m x m matrix)."""
    X, r = _used(A, e, p)
    m, n = X.shape
    N_inv = np.linalg.inv(X.T @ X)
    tau = rank_tau(r, n - 1 if intercept else n)
    cov = tau**2 * N_inv
    if intercept:
        g = N_inv @ X.sum(axis=0)
        cov = cov + (rank_tau_star(r, n) ** 2 - tau**2) / m * np.outer(g, g)
    return Inference(cov, "rank-tau")


@_undefined_as_nan("sign-tau")
def sign_covariance(A: np.ndarray, e: np.ndarray, *, p: np.ndarray | None = None) -> Inference:
    """L1 (sign scores): tau_s^2 (X'X)^-1, tau_s = 1 / (2 f(0)) by Rfit's ``taustar``
    (Hettmansperger & McKean 2011, sec 3.11)."""
    X, r = _used(A, e, p)
    return Inference(rank_tau_star(r, X.shape[1]) ** 2 * np.linalg.inv(X.T @ X), "sign-tau")


def standard_errors(cov: np.ndarray) -> np.ndarray:
    """sqrt of the diagonal (NaN where it is negative or undefined)."""
    d = np.diag(cov)
    return np.sqrt(np.where(d >= 0, d, np.nan))


def confidence_intervals(
    params: np.ndarray, cov: np.ndarray, df: int | None, level: float = 0.95
) -> np.ndarray:
    """(n, 2) two-sided intervals x +- q se at ``level``: Student t with ``df``, or normal."""
    if not 0 < level < 1:
        raise InputError(f"confidence level must be in (0, 1), got {level!r}")
    from scipy import stats  # imported when used: ~0.9 s (the command line's start-up)

    q = stats.t.ppf(0.5 + level / 2, df) if df else stats.norm.ppf(0.5 + level / 2)
    se = standard_errors(cov)
    return np.column_stack([params - q * se, params + q * se])
