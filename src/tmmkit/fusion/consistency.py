"""Statistical consistency of a filter run from its own innovations (no reference needed).

For a consistent filter the normalised innovation squared of an m-dimensional measurement,
NIS_k = nu_k' S_k^-1 nu_k, is chi-square distributed with m degrees of freedom (Bar-Shalom,
Li & Kirubarajan 2001, 5.4.2): its mean is m and 5 % of the epochs fall outside the two-sided
95 % band [chi2_m(0.025), chi2_m(0.975)]. Per stream this module reports the NIS mean (and its
ratio to m), the fraction outside the band and the fraction above it (too large: the filter is
overconfident about that stream or the stream has outliers; too small: the stream's sigmas
are pessimistic).
"""

from __future__ import annotations

import numpy as np

from tmmkit.filters.result import FilterResult

BAND = 0.95
"""Two-sided probability of the NIS band."""


def chi2_band(m: int, prob: float = BAND) -> tuple[float, float]:
    """(lower, upper) quantiles of chi-square with m degrees of freedom around ``prob``."""
    from scipy.stats import chi2

    a = 0.5 * (1.0 - prob)
    return float(chi2.ppf(a, m)), float(chi2.ppf(1.0 - a, m))


def nis_consistency(res: FilterResult, models) -> dict[str, dict]:
    """Per stream (by measurement model name): epochs, NIS mean, mean / m, fraction outside and
    above the 95 % band. ``models`` are the run's measurement models, indexed by ``res.kind``;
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
        out[name] = {
            "n": int(sel.sum()),
            "dim": m,
            "nis_mean": float(nis.mean()),
            "nis_mean_ratio": float(nis.mean() / m),
            "outside_95": float(np.mean((nis < lo) | (nis > hi))),
            "above_95": float(np.mean(nis > hi)),
        }
    return out
