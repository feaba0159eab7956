"""Statistical consistency of a filter run from its own innovations (no reference needed).

For a consistent filter the normalised innovation squared of an m-dimensional measurement,
NIS_k = nu_k' S_k^-1 nu_k, is chi-square distributed with m degrees of freedom (Bar-Shalom,
Li & Kirubarajan 2001, 5.4.2): its mean is m and 5 % of the epochs fall outside the two-sided
95 % band [chi2_m(0.025), chi2_m(0.975)]. Per stream this module reports the NIS mean (and its
ratio to m), the fraction outside the band and the fraction above it (too large: the filter is
overconfident about that stream or the stream has outliers; too small: the stream's sigmas
are pessimistic).

A consistent filter's innovations are also white (Bar-Shalom et al. 5.4.2, the whiteness
test). Time-correlated measurement errors taken as white (a receiver's own filter, urban
multipath) show as a lag-one correlation rho of the standardised innovations; over a memory of
many correlation times the filter then counts (1 + rho) / (1 - rho) times too many independent
measurements (the effective sample size of an AR(1) sequence), and its variances are too small
by about that factor: :func:`variance_inflation`.
"""

from __future__ import annotations

import numpy as np

from tmmkit.filters.result import FilterResult

BAND = 0.95
"""Two-sided probability of the NIS band."""
RHO_MAX = 0.999
"""Largest lag-one correlation used in :func:`variance_inflation` (a factor of 1999)."""


def lag1_correlation(z: np.ndarray) -> float:
    """Pooled lag-one correlation of the rows of ``z`` (K, m) (NaN: missing): sum z_k z_k+1 /
    sqrt(sum z_k^2 sum z_k+1^2) over the consecutive pairs where both are finite, every column
    pooled (no centring: a bias is the strongest correlation); NaN without pairs."""
    z = np.asarray(z, dtype=float).reshape(len(z), -1)
    a, b = z[:-1], z[1:]
    ok = np.isfinite(a) & np.isfinite(b)
    if not ok.any():
        return float("nan")
    a, b = a[ok], b[ok]
    den = np.sqrt(np.sum(a * a) * np.sum(b * b))
    return float(np.sum(a * b) / den) if den > 0 else 0.0


def variance_inflation(rho: float) -> float:
    """(1 + rho) / (1 - rho), rho clipped to [0, RHO_MAX] (1 for NaN): the factor by which a
    solution that took AR(1) errors of lag-one correlation rho as white understates its
    variances (module docstring)."""
    if not np.isfinite(rho):
        return 1.0
    r = min(max(rho, 0.0), RHO_MAX)
    return (1.0 + r) / (1.0 - r)


def chi2_band(m: int, prob: float = BAND) -> tuple[float, float]:
    """(lower, upper) quantiles of chi-square with m degrees of freedom around ``prob``."""
    from scipy.stats import chi2

    a = 0.5 * (1.0 - prob)
    return float(chi2.ppf(a, m)), float(chi2.ppf(1.0 - a, m))


def nis_consistency(res: FilterResult, models) -> dict[str, dict]:
    """Per stream (by measurement model name): epochs, NIS mean, mean / m, fraction outside and
    above the 95 % band, the lag-one correlation of the standardised innovations (nu_i /
    sqrt(S_ii), consecutive updates of the stream) and its :func:`variance_inflation`. ``models`` are the run's measurement models, indexed by ``res.kind``;
    streams of the same name are pooled. Events without an update (NaN NIS) are left out."""
    out: dict[str, dict] = {}
    names = [mm.name for mm in models]
    dims = [mm.dim for mm in models]
    for name in dict.fromkeys(names):
        kinds = [j for j, nm in enumerate(names) if nm == name]
        sel = np.isin(res.kind, kinds) & np.isfinite(res.nis)
        if not sel.any():
            continue
        m = dims[kinds[0]]
        nis = res.nis[sel]
        lo, hi = chi2_band(m)
        rho = lag1_correlation(res.standardized_innovations(sel, m))
        out[name] = {
            "n": int(sel.sum()),
            "dim": m,
            "nis_mean": float(nis.mean()),
            "nis_mean_ratio": float(nis.mean() / m),
            "outside_95": float(np.mean((nis < lo) | (nis > hi))),
            "above_95": float(np.mean(nis > hi)),
            "innovation_lag1": rho,
            "variance_inflation": variance_inflation(rho),
        }
    return out
