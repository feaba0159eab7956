"""Noise from the data: the GNSS and process noise levels of a run by maximum likelihood of the
filter's own innovations (no reference needed).

Two factors scale the configured noise: s_R the GNSS fixes' covariances (R_k -> s_R R_k, the
declared or default sigmas after the floor) and s_Q the process-noise densities of the motion
(every density of the base model: q -> s_Q q; the calibration states' random walks are left as
configured). For a Gaussian filter the innovations nu_k ~ N(0, S_k(s_R, s_Q)) give the
negative log-likelihood (prediction error decomposition; Harvey 1989, 3.4; Bar-Shalom, Li &
Kirubarajan 2001, 5.4)

    L(s_R, s_Q) = 1/2 sum_k (log det S_k + nu_k' S_k^-1 nu_k)   (constants dropped),

minimised over (log s_R, log s_Q) in [-LOG_LIMIT, LOG_LIMIT]^2 by Nelder-Mead from the better
of (0, 0) and (log(NIS_gnss / 2), 0), NIS_gnss the mean GNSS NIS of the pass at (0, 0) (a first
guess of s_R: exact when the innovations are the fixes' own errors), with initial steps of 1
in each log, at most ``MAX_EVALUATIONS`` filter passes (the two starts included),
stopping when the simplex is within ``LOG_TOL`` in both logs, on the first ``TUNE_EVENTS``
events of the run.
Time-correlated receiver errors are not white: the likelihood then widens R and Q to what the
filter's innovations actually show, which keeps the filter consistent without a state for them.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass

import numpy as np

from tmmkit.errors import NumericalError, SingularMatrixError
from tmmkit.filters import MeasurementSequence

TUNE_EVENTS = 20000
"""Events (from the start) over which the factors are estimated: 95 s of 10 Hz fixes with a
100 Hz odometer and yaw rate, 11 minutes of 10 Hz fixes with a 10 Hz odometer, 1.9 hours of
1 Hz fixes with a 1 Hz odometer. Shorter windows lose the slow receiver errors (a 120 s
drive, 30 m fixes correlated over 30 s, no yaw rate: 0.90 x the fixes' RMSE tuned on the whole
drive, 2.5 x on its first 8000 events); thinning a 100 Hz odometer to cover more time does not
work either (the factors of the thinned filter are not the full-rate one's: 1.5 m fixes, 3 %
scale error, no yaw rate went from 0.91 to 4.2 x)."""
MAX_EVALUATIONS = 30
"""At most this many filter passes."""
LOG_TOL = 0.1
"""Simplex size [natural log] at which the search stops (factors known to ~10 %)."""
LOG_LIMIT = 12.0
"""|log s| bound: factors within e^-12 .. e^12 (6e-6 .. 1.6e5; centimetre fixes declared at the
3 m floor need s_R ~ 4e-5)."""


@dataclass
class NoiseTuning:
    """The factors found and how: s_R (``gnss_factor``), s_Q (``process_factor``)."""

    gnss_factor: float
    process_factor: float
    neg_log_likelihood: float
    evaluations: int
    events: int
    seconds: float

    def to_dict(self) -> dict:
        return {
            "method": "maximum likelihood of the innovations",
            "gnss_factor": self.gnss_factor,
            "gnss_sigma_factor": math.sqrt(self.gnss_factor),
            "process_factor": self.process_factor,
            "neg_log_likelihood": self.neg_log_likelihood,
            "evaluations": self.evaluations,
            "events": self.events,
            "seconds": self.seconds,
        }


def neg_log_likelihood(res, dims: np.ndarray) -> float:
    """1/2 sum (log det S_k + NIS_k) over the updated events of a filter result."""
    ok = np.isfinite(res.nis)
    total = 0.0
    for m in np.unique(dims[res.kind[ok]]):
        sel = ok & (dims[res.kind] == m)
        S = res.S[sel, :m, :m]
        sign, logdet = np.linalg.slogdet(S)
        if not np.all(sign > 0):
            return math.inf
        total += float(np.sum(logdet) + np.sum(res.nis[sel]))
    return 0.5 * total


def scaled_streams(streams: list[tuple], gnss_name: str, s_r: float) -> list[tuple]:
    """The streams with the GNSS stream's covariances multiplied by s_r."""
    return [(mm, t, z, R * s_r if mm.name == gnss_name else R) for mm, t, z, R in streams]


def tune_noise(make_filter, streams: list[tuple], x0, P0, t0: float, gnss_name: str,
               tune_events: int = TUNE_EVENTS) -> NoiseTuning:
    """Maximum-likelihood (s_R, s_Q) of the module docstring.

    ``make_filter(s_q)`` returns a fresh filter with the process-noise densities scaled by s_q;
    ``streams`` are (model, t, z, R) with the GNSS stream named ``gnss_name``; (x0, P0) the prior
    at t0.
    """
    from scipy.optimize import minimize

    t_start = time.perf_counter()
    all_t = np.sort(np.concatenate([np.asarray(s[1]) for s in streams]))
    t_end = all_t[min(tune_events, all_t.size) - 1]
    window = []
    for mm, t, z, R in streams:
        keep = np.asarray(t) <= t_end
        if keep.any():
            window.append((mm, t[keep], z[keep], R[keep]))
    n_events = int(sum(w[1].size for w in window))
    cache: dict[tuple, float] = {}
    first: dict = {}
    # the window's sequence merged once; each pass scales its GNSS events' R (the same numbers
    # as merging the scaled streams: R * s_r, the padding zeros stay zeros)
    base = MeasurementSequence.from_streams(window)
    dims = np.array([mm.dim for mm in base.models])
    g = [j for j, mm in enumerate(base.models) if mm.name == gnss_name]
    is_gnss = np.isin(base.kind, g)

    def nll(theta: np.ndarray) -> float:
        key = tuple(np.round(theta, 6))
        if key in cache:
            return cache[key]
        if np.any(np.abs(theta) > LOG_LIMIT):
            return math.inf
        s_r, s_q = math.exp(theta[0]), math.exp(theta[1])
        seq = copy.copy(base)
        seq.R = base.R.copy()
        seq.R[is_gnss] *= s_r
        try:
            res = make_filter(s_q).run(seq, x0, P0, t0)
            value = neg_log_likelihood(res, dims)
        except (NumericalError, SingularMatrixError):
            value = math.inf
        else:
            if not first:
                nis = res.nis[is_gnss & np.isfinite(res.nis)]
                first["nis"] = float(nis.mean()) if nis.size else math.nan
        cache[key] = value
        return value

    start = np.zeros(2)
    f0 = nll(start)
    guess = first.get("nis", math.nan) / 2.0
    if guess > 0:
        g = np.array([float(np.clip(math.log(guess), -LOG_LIMIT + 1, LOG_LIMIT - 1)), 0.0])
        if nll(g) < f0:
            start = g
    simplex = start + np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    opt = minimize(
        nll,
        start,
        method="Nelder-Mead",
        options={"initial_simplex": simplex, "xatol": LOG_TOL, "fatol": 1e-3,
                 "maxfev": MAX_EVALUATIONS - 2},
    )
    theta = opt.x
    return NoiseTuning(
        gnss_factor=float(math.exp(theta[0])),
        process_factor=float(math.exp(theta[1])),
        neg_log_likelihood=float(opt.fun),
        evaluations=len(cache),
        events=n_events,
        seconds=time.perf_counter() - t_start,
    )
