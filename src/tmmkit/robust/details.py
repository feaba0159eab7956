"""What each family of robust estimators reports beyond the common fields of a RobustResult.

One frozen dataclass per family, held by ``RobustResult.details`` (``res.details.objective``):

- :class:`LSDetails` (``ls``): the reliability of the least-squares fit;
- :class:`MDetails` (``huber``, ``hampel``) and :class:`GMDetails` (``mallows``,
  ``mallows-mcd``): the IRLS weights and standardised residuals, the leverage weights;
- :class:`SDetails` (``s``), :class:`MMDetails` (``mm``): the bisquare constants, the S start;
- :class:`RankDetails` (``rank``): Jaeckel's dispersion and its certificate;
- :class:`LXSDetails` (``lms``, ``lts``): h, the trimmed objective, the raw fit;
- :class:`ForwardSearchDetails` (``forward-search``): the monitoring and its envelopes;
- :class:`RansacDetails` (``ransac``): trials, threshold, consensus.

Fields that refer to observations are of two kinds, marked in their metadata: per-observation
values (arrays of length m, ``PER_OBSERVATION``, ``WEIGHT_PER_OBSERVATION``) and
observation indices (0-based, ``OBSERVATION_INDICES``). :meth:`Details.on_rows`
re-expresses the details of a fit of some of the observations (those of non-zero a priori
weight, :mod:`tmmkit.robust.weights`) over all of them; :meth:`Details.to_dict` is their JSON
form, part of
:meth:`tmmkit.robust.result.RobustResult.to_dict`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType
from typing import Any, ClassVar, Self

import numpy as np

ROWS = "rows"
"""Metadata key of a field that refers to observations: ``"values"`` or ``"indices"``."""


PER_OBSERVATION = MappingProxyType({ROWS: "values", "fill": np.nan})
"""Field metadata: one value per observation (m,), NaN for an observation left out."""

WEIGHT_PER_OBSERVATION = MappingProxyType({ROWS: "values", "fill": 0.0})
"""Field metadata: one weight per observation (m,), 0 for an observation left out."""

OBSERVATION_INDICES = MappingProxyType({ROWS: "indices"})
"""Field metadata: 0-based observation indices (an array, or a dict of arrays)."""


def plain(v: Any) -> Any:
    """``v`` in JSON-ready form: numpy arrays and scalars as lists and Python numbers, recursively
    through dicts, lists and tuples."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, dict):
        return {k: plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [plain(x) for x in v]
    return v


def _spread(values: Any, rows: np.ndarray, m: int, fill: float) -> Any:
    if values is None or np.ndim(values) == 0:
        return values
    v = np.asarray(values)
    out = np.full((m, *v.shape[1:]), fill, dtype=np.result_type(v.dtype, type(fill)))
    out[rows] = v
    return out


def _renumber(indices: Any, rows: np.ndarray) -> Any:
    if indices is None:
        return None
    if isinstance(indices, dict):
        return {k: rows[np.asarray(v, dtype=np.intp)] for k, v in indices.items()}
    return rows[np.asarray(indices, dtype=np.intp)]


@dataclass(frozen=True, eq=False, kw_only=True)
class Details:
    """Base of the per-family details: JSON form and re-expression over all observations."""

    family: ClassVar[str] = ""
    """The family's name, the ``"family"`` entry of :meth:`to_dict`."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary: ``family`` and every field (arrays as lists)."""
        out = {f.name: plain(getattr(self, f.name)) for f in fields(self)}
        return {"family": self.family, **out}

    def on_rows(self, rows: np.ndarray, m: int) -> Self:
        """These details of a fit of the observations ``rows`` (sorted 0-based indices into m
        observations) over all m: indices renumbered into 0 ... m - 1, per-observation values
        spread to length m with the field's fill value (NaN unless stated) for the others."""
        change = {}
        for f in fields(self):
            kind = f.metadata.get(ROWS)
            if kind == "values":
                change[f.name] = _spread(getattr(self, f.name), rows, m, f.metadata["fill"])
            elif kind == "indices":
                change[f.name] = _renumber(getattr(self, f.name), rows)
        return replace(self, **change)


@dataclass(frozen=True, eq=False, kw_only=True)
class LSDetails(Details):
    """Least squares with Baarda's data snooping (:func:`tmmkit.robust.ls.ls`): the reliability of
    the fit on all observations (units of y and of the unknowns; w dimensionless)."""

    family: ClassVar[str] = "ls"
    std_params: np.ndarray
    """a posteriori standard deviations of the parameters (n,)."""
    cofactor: np.ndarray
    """Cofactor matrix Qxx of the parameters (n, n)."""
    redundancy: int
    """Degrees of freedom f = m - n."""
    redundancy_numbers: np.ndarray = field(metadata=PER_OBSERVATION)
    """r_i, diagonal of R = I - A Qxx A' P (eq 6), in [0, 1]."""
    w: np.ndarray = field(metadata=PER_OBSERVATION)
    """Standardised residuals (w-test, or tau-test without an a priori sigma0)."""
    w_critical: float
    """Critical value of |w|."""
    test: str
    """``"w"`` (Baarda) or ``"tau"`` (Pope)."""
    mdb: np.ndarray = field(metadata=PER_OBSERVATION)
    """Minimal detectable bias of each observation, units of y."""
    delta0: float
    """Non-centrality of the test from alpha and the power."""
    rejection_order: np.ndarray = field(metadata=OBSERVATION_INDICES)
    """The observations rejected by data snooping, in the order of rejection."""
    params_cleaned: np.ndarray
    """The parameters re-estimated without the rejected observations (n,)."""
    sigma0_cleaned: float
    """sigma0 of that re-estimate."""


@dataclass(frozen=True, eq=False, kw_only=True)
class MDetails(Details):
    """M-estimates by IRLS (:mod:`tmmkit.robust.mestimators`: Huber, Hampel)."""

    family: ClassVar[str] = "m"
    u: np.ndarray = field(metadata=PER_OBSERVATION)
    """Robust standardised residuals sqrt(p) e / S of the final fit (eq 2), dimensionless."""
    total_weights: np.ndarray = field(metadata=WEIGHT_PER_OBSERVATION)
    """p l omega(u) recomputed at the final fit (a priori x leverage x robust weight)."""
    step_weights: np.ndarray = field(metadata=WEIGHT_PER_OBSERVATION)
    """omega(u) of the last WLS step (MASS::rlm's ``w``)."""
    flag: str
    """Outlier rule: ``"weight"`` (omega(u) < 1) or ``"cutoff"`` (|u| > cutoff)."""
    tuning: float | tuple[float, ...]
    """The norm's constants: Huber k, or Hampel's (a, b, c)."""
    scale_kind: str
    """The robust scale re-estimated at each step (``"mad"``, ``"mad0"``, ``"rlm"``)."""


@dataclass(frozen=True, eq=False, kw_only=True)
class GMDetails(MDetails):
    """Mallows GM-estimates (:func:`~tmmkit.robust.mestimators.mallows`,
    :func:`~tmmkit.robust.mestimators.mallows_mcd`): M details plus the leverage weights."""

    family: ClassVar[str] = "gm"
    leverage: np.ndarray = field(metadata=PER_OBSERVATION)
    """Leverage weights l_i in [0, 1] of the final fit."""
    variant: str | None = None
    """``mallows``: ``"standard"`` or ``"thesis"``; None for ``mallows-mcd``."""
    redundancy_numbers: np.ndarray | None = field(default=None, metadata=PER_OBSERVATION)
    """``mallows``: r_i = l_i^2 (the LS fit's, or the last step's for the thesis variant)."""
    robust_distances: np.ndarray | None = field(default=None, metadata=PER_OBSERVATION)
    """``mallows-mcd``: robust Mahalanobis distances RD_i of the design rows (MCD)."""
    distance_cutoff: float | None = None
    """``mallows-mcd``: sqrt(chi2_{q, quantile}), the distance beyond which l_i < 1."""


@dataclass(frozen=True, eq=False, kw_only=True)
class BisquareDetails(Details):
    """What the S- and MM-estimates (:mod:`tmmkit.robust.s_mm`, bisquare rho) share."""

    u: np.ndarray = field(metadata=PER_OBSERVATION)
    """Standardised residuals sqrt(p) e / s, dimensionless."""
    cutoff: float
    """Outliers: |u| > cutoff."""
    c: float
    """Bisquare constant: S, of the scale equation (1.54764); MM, of the M-step (4.685061, 95 %
    efficiency)."""
    variant: str
    """``"standard"`` (robustbase; MM at the fixed S scale) or ``"thesis"`` (MM re-estimates the
    scale)."""


@dataclass(frozen=True, eq=False, kw_only=True)
class SDetails(BisquareDetails):
    """The S-estimate (:func:`tmmkit.robust.s_mm.s_estimator`)."""

    family: ClassVar[str] = "s"
    b: float
    """K / rho(inf) (0.5: 50 % breakdown)."""
    d: float
    """Divisor of the scale equation (m - n, or m for the thesis variant)."""
    candidate_scales: np.ndarray
    """M-scales of the fully refined best candidates of FAST-S (units of y)."""


@dataclass(frozen=True, eq=False, kw_only=True)
class MMDetails(BisquareDetails):
    """The MM-estimate (:func:`tmmkit.robust.s_mm.mm_estimator`) and its S start."""

    family: ClassVar[str] = "mm"
    s_params: np.ndarray
    """The S-estimate x_S (n,), start of the M-step."""
    s_scale: float
    """The S scale s_S (units of y for unit weight)."""
    s_iterations: int
    """I-steps of the S refinement."""


@dataclass(frozen=True, eq=False, kw_only=True)
class RankDetails(Details):
    """Jaeckel's R-estimate (:func:`tmmkit.robust.rank.rank`)."""

    family: ClassVar[str] = "rank"
    dispersion: float
    """Jaeckel's dispersion D at the estimate (units of y)."""
    u: np.ndarray = field(metadata=PER_OBSERVATION)
    """(e - med(e)) / scale, dimensionless."""
    exact: bool
    """True when the optimum is certified (LP, or a cutting-plane gap <= 1e-10 D)."""
    gap: float
    """D minus the cutting planes' lower bound (0 when solved by LP)."""
    scores: str
    """``"wilcoxon"`` or ``"sign"``."""
    intercept_shift: float | None
    """Median shift applied along the intercept direction; None without one."""
    cutoff: float
    """Outliers: |u| > cutoff."""


@dataclass(frozen=True, eq=False, kw_only=True)
class LXSDetails(Details):
    """LMS and LTS (:mod:`tmmkit.robust.lxs`): the raw trimmed fit and its reweighting."""

    family: ClassVar[str] = "lxs"
    h: int
    """Observations kept by the trimmed criterion (among those fitted)."""
    objective: float
    """LTS: sum of the h smallest squared raw residuals; LMS: the h-th smallest (units of y^2)."""
    raw_params: np.ndarray
    """The raw (unreweighted) fit (n,)."""
    raw_scale: float
    """LMS: S0 (eq 12); LTS: sqrt(objective / h / c), robustbase's raw scale (units of y)."""
    reweight_scale: float
    """S of the reweighting iteration (eq 13-14), units of y."""
    n_subsets: int
    """Elemental fits of the first stage."""
    exhaustive: bool
    """True when every elemental subset was tried."""
    cutoff: float
    """Reweighting: weight 0 when |e / S| >= cutoff."""
    best_subset: np.ndarray | None = field(default=None, metadata=OBSERVATION_INDICES)
    """LMS: the best elemental subset of the first stage (the Forward Search's start); None for
    LTS."""


@dataclass(frozen=True, eq=False, kw_only=True)
class ForwardSearchDetails(Details):
    """The Forward Search (:mod:`tmmkit.robust.forward_search`). Subset sizes k count the
    observations searched (those with non-zero weight and, with ``unit_valid``, admissible)."""

    family: ClassVar[str] = "forward-search"
    monitoring: np.ndarray
    """Rows (k, r_min(k)) for k = init ... m - 1: the minimum deletion residual (eq 15)."""
    envelopes: dict[float, np.ndarray]
    """{quantile: envelope of r_min over k = init ... m - 1} (FSR's exact envelopes)."""
    entry_order: np.ndarray = field(metadata=OBSERVATION_INDICES)
    """Observations in the order in which they last entered the subset."""
    coef_trajectory: np.ndarray
    """Rows (k, b_k) of the LS estimates on the subsets."""
    scale_trajectory: np.ndarray
    """Rows (k, s_k), units of y."""
    signal_m: int | None
    """Subset size of the signal; None without one."""
    stop_m: int
    """Size of the subset judged homogeneous."""
    init: int
    """First monitored subset size."""
    reason: str
    """Why the search stopped where it did (the rule that fired)."""
    rule: str
    """``"fsr"`` (FSR's envelopes) or ``"t"`` (Student t)."""
    start: str
    """``"lms"``, ``"lts"`` or ``"given"``."""
    start_subset: np.ndarray = field(metadata=OBSERVATION_INDICES)
    """The initial subset."""
    subsets: dict[int, np.ndarray] = field(metadata=OBSERVATION_INDICES)
    """{k: the subset of size k} for the sizes of ``subset_steps``."""
    inadmissible: np.ndarray | None = field(default=None, metadata=OBSERVATION_INDICES)
    """With ``unit_valid``: the units inadmissible under the start or the final estimate."""


@dataclass(frozen=True, eq=False, kw_only=True)
class RansacDetails(Details):
    """RANSAC (:mod:`tmmkit.robust.ransac`)."""

    family: ClassVar[str] = "ransac"
    n_trials: int
    """Fits scored (random samples, or the reference fit)."""
    n_refits: int
    """Refits on the consensus set (``max_refits``)."""
    threshold: float
    """Inlier threshold, in the units of the distance."""
    inlier_ratio: float
    """Size of the best consensus set / number of observations fitted."""
    distance: str
    """``"residual"``, ``"orthogonal"`` or ``"mahalanobis"``."""
    start: str
    """``"random"``, ``"lms"``, ``"lts"`` or ``"given"``."""
    scale_used: float
    """Robust scale behind the threshold (units of y)."""
    reference_subset: np.ndarray = field(metadata=OBSERVATION_INDICES)
    """The units of the best reference fit."""


RobustDetails = (
    LSDetails | MDetails | GMDetails | SDetails | MMDetails | RankDetails | LXSDetails
    | ForwardSearchDetails | RansacDetails
)
"""Any family's details (the type of ``RobustResult.details``)."""

__all__ = [
    "Details",
    "ForwardSearchDetails",
    "GMDetails",
    "LSDetails",
    "LXSDetails",
    "MDetails",
    "MMDetails",
    "RankDetails",
    "RansacDetails",
    "RobustDetails",
    "SDetails",
    "plain",
]
