"""Reliability measures of the Gauss-Markov model (Baarda 1968; thesis ch. 2, eq 6).

- the non-centrality ``delta0`` of the w-test from the significance level alpha and the power;
- critical values of Baarda's w-test (a priori sigma0, standard normal) and of Pope's tau-test
  (a posteriori sigma0, tau distribution);
- the minimal detectable bias (MDB) of each observation.
"""

from __future__ import annotations

import numpy as np

from tmmkit.errors import InputError

THESIS_DELTA0 = 4.75
"""The constant of the thesis's scripts, used as ``4.75 * sqrt(S) / sqrt(r_i)`` (see errata)."""


def _check_probability(name: str, value: float) -> None:
    if not 0.0 < value < 1.0:
        raise InputError(f"{name} must be in (0, 1), got {value!r}")


def delta0(alpha: float = 0.001, power: float = 0.80) -> float:
    """Non-centrality parameter of the two-sided w-test: z(1 - alpha/2) + z(power).

    ``delta0(0.001, 0.80)`` = 4.13 (Baarda's classic B-method value).
    """
    from scipy import stats  # on use: importing scipy.stats takes ~1 s

    _check_probability("alpha", alpha)
    _check_probability("power", power)
    return float(stats.norm.ppf(1.0 - alpha / 2.0) + stats.norm.ppf(power))


def w_test_critical(alpha: float = 0.001, redundancy: int | None = None) -> float:
    """Critical value of the standardised-residual test.

    With ``redundancy=None`` it is Baarda's w-test (sigma0 known a priori): the standard normal
    quantile z(1 - alpha/2). With the redundancy f it is Pope's tau-test (sigma0 estimated from the
    same residuals), tau = sqrt(f) t / sqrt(f - 1 + t^2) with t the Student quantile with f - 1
    degrees of freedom (Pope 1976).
    """
    from scipy import stats

    _check_probability("alpha", alpha)
    if redundancy is None:
        return float(stats.norm.ppf(1.0 - alpha / 2.0))
    f = int(redundancy)
    if f < 2:
        raise InputError(f"the tau-test needs a redundancy of at least 2, got {f}")
    t = stats.t.ppf(1.0 - alpha / 2.0, f - 1)
    return float(np.sqrt(f) * t / np.sqrt(f - 1 + t * t))


def mdb(
    sigma_obs: np.ndarray,
    redundancy_numbers: np.ndarray,
    *,
    alpha: float = 0.001,
    power: float = 0.80,
    variant: str = "standard",
    scale: float | None = None,
) -> np.ndarray:
    """Minimal detectable bias of each observation [units of the observations].

    ``variant="standard"``: MDB_i = delta0 * sigma_i / sqrt(r_i) (Baarda), delta0 from alpha and
    power. ``variant="thesis"``: MDB_i = 4.75 * sqrt(S) / sqrt(r_i) as in the thesis's scripts,
    with S = ``scale`` (sigma0); the square root of a standard deviation is dimensionally wrong and
    is offered only to reproduce the thesis. Observations with r_i = 0 are uncontrolled: MDB = inf.
    """
    r = np.asarray(redundancy_numbers, dtype=float)
    controlled = r > 1e-12
    inv_sqrt_r = 1.0 / np.sqrt(np.where(controlled, r, 1.0))
    # an uncontrolled observation's MDB is inf even when its sigma is 0 (no 0 * inf = NaN)
    if variant == "standard":
        out = delta0(alpha, power) * np.asarray(sigma_obs, dtype=float) * inv_sqrt_r
        return np.where(controlled, out, np.inf)
    if variant == "thesis":
        if scale is None:
            raise InputError("the thesis MDB variant needs the scale S (sigma0)")
        return np.where(controlled, THESIS_DELTA0 * np.sqrt(scale) * inv_sqrt_r, np.inf)
    raise InputError(f"unknown MDB variant {variant!r}; expected 'standard' or 'thesis'")
