"""Least squares with Baarda's data snooping, as a robust-suite method (thesis 2, eq 6).

The parameters are the plain (weighted) least-squares estimate on all observations, as a
geodesist reports it; the outliers are those rejected by iterative data snooping. ``details``
(:class:`~tmmkit.robust.details.LSDetails`) holds the reliability of the full fit: redundancy
numbers, standardised residuals, their critical value, MDB, and the parameters re-estimated
without the rejected observations.
"""

from __future__ import annotations

import numpy as np

from tmmkit.adjustment.gauss_markov import data_snooping, least_squares
from tmmkit.robust.details import LSDetails
from tmmkit.robust.result import RobustResult
from tmmkit.robust.weights import excludes_zero_weights


@excludes_zero_weights
def ls(
    A: np.ndarray,
    y: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    sigma0_apriori: float | None = None,
    alpha: float = 0.001,
    power: float = 0.80,
    mdb_variant: str = "standard",
) -> RobustResult[LSDetails]:
    """Weighted least squares + iterative data snooping (w-test, or tau-test without sigma0)."""
    full = least_squares(
        A,
        y,
        weights=weights,
        sigma0_apriori=sigma0_apriori,
        alpha=alpha,
        power=power,
        mdb_variant=mdb_variant,
    )
    sigma = None if weights is None else 1.0 / np.sqrt(np.asarray(weights, dtype=float))
    cleaned, rejected = data_snooping(
        A, y, sigma=sigma, sigma0_apriori=sigma0_apriori, alpha=alpha, power=power
    )
    outliers = np.zeros(full.residuals.size, dtype=bool)
    outliers[rejected] = True
    return RobustResult(
        method="ls",
        params=full.params,
        residuals=full.residuals,
        weights=(cleaned.weights > 0).astype(float),
        outliers=outliers,
        scale=full.sigma0,
        iterations=1 + rejected.size,
        details=LSDetails(
            std_params=full.std_params,
            cofactor=full.cofactor,
            redundancy=full.redundancy,
            redundancy_numbers=full.redundancy_numbers,
            w=full.w,
            w_critical=full.w_critical,
            test=full.test,
            mdb=full.mdb,
            delta0=full.delta0,
            rejection_order=rejected,
            params_cleaned=cleaned.params,
            sigma0_cleaned=cleaned.sigma0,
        ),
        cov_params=full.covariance,
        cov_kind="ls",
        ci_df=int(full.redundancy) if full.redundancy > 0 else None,
    )
