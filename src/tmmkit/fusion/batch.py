"""Robust batch adjustment of GNSS fixes and odometry: the loosely coupled sibling of
:mod:`tmmkit.fusion.tight`, for users who have positions (NMEA, GPX, CSV) and no pseudoranges.

Unknowns per GNSS epoch k (time t_k): the vehicle's reference point (e_k, n_k) [m] in the
fixes' local frame and its heading theta_k [rad, from east, counter-clockwise]; for the whole
drive the odometer scale s [-] and the yaw-rate bias beta [rad/s] (self-calibration: free
unknowns from the start values 1 and 0, with weak priors). Observation equations:

- fix k: (E_k, N_k) = (e_k, n_k) + R(theta_k) l + v_k, l the antenna lever arm (forward,
  left) [m], sigmas sigma_E,k, sigma_N,k (the fixes' own, else ``fix_sigma``) times the
  variance factor c_fix;
- odometry between k and k+1, the tight adjustment's chord rule (D_k = int v dt, W_k =
  int omega dt over T_k): (e, n)_k+1 - (e, n)_k = s D_k (cos, sin)(theta_k + (W_k - beta T_k)/2),
  theta_k+1 - theta_k = W_k - beta T_k, sigmas c_v sigma_speed T_k and c_w sigma_yaw_rate T_k;
  intervals the odometer does not cover (gaps, no yaw rate) get the loose gap sigmas.

Noise from the data: variance factors (by default c_fix^2 of the fixes and that of the
correlated part; c_v^2, c_w^2 of the odometer on request) are estimated by Helmert's variance
component estimation in Foerstner's iterative form, c_g^2 <- c_g^2
(v_g' P_g v_g) / r_g, r_g the sum of the redundancy numbers of group g (exact, from the selected
inverse of the block-tridiagonal normal matrix: :meth:`BorderedBanded.leverages`), alternated
with the Gauss-Newton iterations until every factor changes by less than ``vce_tol``.

Robustness: the fixes are reweighted by their whitened 2D residual d_k (chi with 2 degrees of
freedom for a good fix): Huber's weight with k = sqrt(chi2_2(0.95)) = 2.448, then, in a second
stage, fixes with d_k > sqrt(chi2_2(1 - REJECT_ALPHA)) get weight 0 (multipath, jumps).

Time-correlated fix errors (a receiver's own filter, NLOS): where :func:`fix_error_structure`
finds a significant first-order Gauss-Markov part, the adjustment is repeated with it as states,
and kept only if that adjustment confirms the structure function's white part (its Helmert
factor c_fix >= WHITE_FACTOR_MIN). Where the fix errors are not white + Gauss-Markov (urban NLOS:
bursty, heavy-tailed, not zero-mean), the states absorb the bursts, the robust weights on the
white residual no longer see them, the alternation of those weights with the variance components
drives c_fix to collapse, and the white model with its robust weights is kept, with the sigmas
of the adjustment with the states (:func:`_sigmas_from`; its own take the fixes as independent).

Solved by Gauss-Newton on block-tridiagonal normal equations with a border of two
(:class:`tmmkit.fusion.graph.BorderedBanded`), like the tight adjustment.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.stats import chi2

from tmmkit.errors import InputError, NumericalError
from tmmkit.frames.rotations import lever_offset
from tmmkit.fusion.calibration import OdometerCorrection
from tmmkit.fusion.config import (
    DEFAULT_FIX_SIGMA,
    DEFAULT_SIGMA_SPEED,
    DEFAULT_SIGMA_YAW_RATE,
    FusionConfig,
)
from tmmkit.fusion.consistency import lag1_correlation, variance_inflation
from tmmkit.fusion.graph import HEADING_PRIOR, BorderedBanded, Rows
from tmmkit.fusion.inputs import FusionInputs
from tmmkit.fusion.tight import (
    TightSettings,
    calibration_and_levers,
    odometer_increments,
    odometer_sigma,
)
from tmmkit.io.odometer import OdometerSeries
from tmmkit.io.trajectory import Trajectory
from tmmkit.motion.angles import wrap

_TIGHT = TightSettings()
HUBER_2D = float(np.sqrt(chi2.ppf(0.95, 2)))
"""Huber's constant for a whitened 2D fix residual: the 95 % point of chi with 2 dof."""
REJECT_ALPHA = 1e-4
"""Fixes beyond the (1 - REJECT_ALPHA) point of chi with 2 dof get weight 0 in the last stage."""
VCE_MIN_FACTOR = 1e-3
"""Smallest variance factor c_g (an exact fit -- noise-free data -- would drive it to 0 and the
weights to infinity): 1e-3 of the a priori sigma, 1.5 mm for a 1.5 m fix."""
GROUPS = ("fixes", "speed", "yaw_rate", "correlated")
"""The variance components, in the order of :attr:`BatchResult.variance_factors`."""


@dataclass
class BatchSettings:
    """Noise model and options of :func:`batch_adjustment` (SI units). The odometer sigmas
    and gap sigmas are the tight adjustment's (:class:`tmmkit.fusion.tight.TightSettings`)."""

    sigma_speed: float = _TIGHT.sigma_speed
    """A priori odometer speed noise [m/s] (scaled by the estimated factor c_v)."""
    sigma_yaw_rate: float = _TIGHT.sigma_yaw_rate
    """A priori yaw-rate noise [rad/s] (scaled by c_w)."""
    sigma_scale: float = _TIGHT.sigma_scale
    """Prior sigma of the odometer scale about its start value."""
    sigma_bias: float = _TIGHT.sigma_bias
    """Prior sigma of the yaw-rate bias [rad/s] about its start value."""
    fix_sigma: float | None = None
    """Per-axis fix sigma [m] for every fix; None: the fixes' own (DEFAULT_FIX_SIGMA if none)."""
    estimator: str = "robust"
    """'robust' (Huber, then rejection) or 'ls'."""
    variance_components: tuple[str, ...] = ("fixes", "correlated")
    """The groups whose variance factors are estimated from the data (Helmert VCE); the
    others keep factor 1 (their a priori sigmas); () estimates none. The odometer's own
    factors are left out by default: on simulated drives estimating them gave 0.54-0.74 of the
    fixes' RMSE against 0.37-0.57 without (an odometer that absorbs correlated fix errors
    looks noisy), and on the Berlin drive they diverged (docs/fusion.md)."""
    use_speed: bool = True
    use_yaw_rate: bool = True
    max_gap: float = _TIGHT.max_gap
    gap_speed: float = _TIGHT.gap_speed
    gap_yaw_rate: float = _TIGHT.gap_yaw_rate
    max_iter: int = 50
    """Gauss-Newton iterations per stage."""
    tol: float = 1e-4
    """[m] convergence: largest position step of an iteration."""
    vce_tol: float = 1e-3
    """Relative change of every variance factor at which the estimation stops."""
    max_vce: int = 30
    """Variance component rounds per stage."""
    correlated: bool = True
    """Estimate the fix error's time-correlated part (:func:`fix_error_structure`) and, where it
    is significant, carry it as Gauss-Markov states (c_e, c_n) per epoch."""


@dataclass
class BatchResult:
    """The adjusted drive; arrays per GNSS epoch (E,)."""

    trajectory: Trajectory
    weights: np.ndarray
    """Robust weight of each fix in [0, 1]."""
    residuals: np.ndarray
    """(E, 2) standardised fix residuals (model - fix) / (c_fix sigma) in e, n: the white
    part where the correlated states are carried."""
    scale: float
    scale_std: float
    yaw_rate_bias: float
    bias_std: float
    variance_factors: dict[str, float]
    """c_g (not squared) of each group of :data:`GROUPS` (1: the a priori sigma was right)."""
    redundancy: dict[str, float]
    iterations: int
    converged: bool
    extras: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Facts for metrics.json (JSON-ready)."""
        return {
            "iterations": self.iterations,
            "converged": self.converged,
            "odometer_scale": self.scale,
            "odometer_scale_std": self.scale_std,
            "yaw_rate_bias_rad_s": self.yaw_rate_bias,
            "yaw_rate_bias_std_rad_s": self.bias_std,
            "variance_factors": self.variance_factors,
            "redundancy": self.redundancy,
            "share_downweighted": float(np.mean(self.weights < 0.5)),
            "correlated_states": self.correlated_states,
            "sigmas_from_correlated_states": bool(self.extras.get("sigmas_from_states")),
            "variance_inflation": self.variance_inflation(),
            "fix_error_structure": {
                k: v for k, v in (self.extras.get("fix_error_structure") or {}).items()
                if k in ("sigma_white", "sigma_correlated", "tau", "significant",
                         "white_factor", "consistent")
            },
        }

    def variance_inflation(self) -> float:
        """The AR(1) variance factor of the standardised fix residuals (outliers left out):
        how much the solution's own variances understate its error if its residuals are
        correlated (:func:`tmmkit.fusion.consistency.variance_inflation`); 1 where the sigmas
        are those of the adjustment with the correlated states (:func:`_sigmas_from`), which
        carry the correlation already."""
        if self.extras.get("sigmas_from_states"):
            return 1.0
        r = np.where((self.weights >= 0.5)[:, None], self.residuals, np.nan)
        return variance_inflation(lag1_correlation(r))

    @property
    def correlated_states(self) -> bool:
        """Whether the fixes' time-correlated error was carried as Gauss-Markov states: found
        significant by the structure function and confirmed by the adjustment with the states
        (its white variance factor at least :data:`WHITE_FACTOR_MIN`)."""
        st = self.extras.get("fix_error_structure") or {}
        return bool(st.get("significant") and st.get("consistent"))


class _Graph:
    """Observation equations of the batch adjustment at unknowns x = (e, n, theta[, c_e,
    c_n])_k, s, beta (c: the time-correlated part of the fix error, when ``gm`` is given)."""

    def __init__(self, fixes, D, W, cov_v, cov_w, lever, cfg, scale0, bias0, heading0,
                 gm: tuple[float, float] | None = None):
        self.gm = gm
        self.q = 5 if gm is not None else 3
        self.E = fixes.t.size
        self.n = self.E * self.q + 2
        self.iscale, self.ibias = self.E * self.q, self.E * self.q + 1
        self.z = np.column_stack([fixes.e, fixes.n])
        se = fixes.sigma_e if fixes.sigma_e is not None else np.full(self.E, DEFAULT_FIX_SIGMA)
        sn = fixes.sigma_n if fixes.sigma_n is not None else np.full(self.E, DEFAULT_FIX_SIGMA)
        if cfg.fix_sigma is not None:
            se = sn = np.full(self.E, float(cfg.fix_sigma))
        self.sig_fix = np.column_stack([np.nan_to_num(se, nan=DEFAULT_FIX_SIGMA),
                                        np.nan_to_num(sn, nan=DEFAULT_FIX_SIGMA)])
        self.T = np.diff(fixes.t)
        self.D, self.W, self.cov_v, self.cov_w = D, W, cov_v, cov_w
        self.sig_pos = np.where(cov_v, cfg.sigma_speed, cfg.gap_speed) * self.T
        self.sig_th = np.where(cov_w, cfg.sigma_yaw_rate, cfg.gap_yaw_rate) * self.T
        self.lever = lever
        self.cfg = cfg
        self.scale0, self.bias0 = scale0, bias0
        self.heading0 = heading0

    def col(self, j: int, ep=None):
        ep = np.arange(self.E) if ep is None else ep
        return ep * self.q + j

    def linearise(self, x, wf, c):
        """Whitened Jacobian, whitened residuals and the row ranges of the three groups."""
        rows, E = Rows(), self.E
        th = x[self.col(2)]
        de, dn = lever_offset(th, self.lever)
        groups = {}
        m0 = rows.m
        for j, off, doff in ((0, de, -dn), (1, dn, de)):
            cols, vals, f = [self.col(j), self.col(2)], [1.0, doff], x[self.col(j)] + off
            if self.gm is not None:
                cols.append(self.col(3 + j))
                vals.append(1.0)
                f = f + x[self.col(3 + j)]
            rows.block(cols, vals, f - self.z[:, j],
                       np.sqrt(wf) / (c["fixes"] * self.sig_fix[:, j]))
        groups["fixes"] = np.arange(m0, rows.m)
        if self.gm is not None:
            tau, sig_c = self.gm
            phi = np.exp(-self.T / tau)
            m0 = rows.m
            for j in (3, 4):
                ce = x[self.col(j)]
                rows.block([self.col(j, np.arange(1, E)), self.col(j, np.arange(E - 1))],
                           [1.0, -phi], ce[1:] - phi * ce[:-1],
                           1.0 / (c["correlated"] * sig_c * np.sqrt(1.0 - phi**2)))
            groups["correlated"] = np.arange(m0, rows.m)
            for j in (3, 4):
                rows.block([self.col(j, np.array([0]))], [1.0], x[self.col(j, np.array([0]))],
                           1.0 / sig_c)
        k0, k1 = np.arange(E - 1), np.arange(1, E)
        sc, b, D, W, T = x[self.iscale], x[self.ibias], self.D, self.W, self.T
        phi = th[:-1] + 0.5 * (W - b * T)
        cp, sp_ = np.cos(phi), np.sin(phi)
        f_v = np.where(self.cov_v, c["speed"], 1.0) * self.sig_pos
        m0 = rows.m
        for j, u, du in ((0, cp, -sp_), (1, sp_, cp)):
            rows.block(
                [self.col(j, k1), self.col(j, k0), self.col(2, k0), self.iscale, self.ibias],
                [1.0, -1.0, -sc * D * du, -D * u, 0.5 * sc * D * du * T],
                x[self.col(j, k1)] - x[self.col(j, k0)] - sc * D * u,
                1.0 / f_v,
            )
        speed_rows = np.arange(m0, rows.m)
        groups["speed"] = speed_rows[np.tile(self.cov_v, 2)]
        m0 = rows.m
        f_w = np.where(self.cov_w, c["yaw_rate"], 1.0) * self.sig_th
        rows.block([self.col(2, k1), self.col(2, k0), self.ibias], [1.0, -1.0, T],
                   wrap(th[1:] - th[:-1] - W + b * T), 1.0 / f_w)
        groups["yaw_rate"] = np.arange(m0, rows.m)[self.cov_w]
        rows.block([self.col(2)], [1.0], wrap(th - self.heading0), 1.0 / HEADING_PRIOR)
        rows.block([self.iscale], [1.0], np.array([sc - self.scale0]), 1.0 / self.cfg.sigma_scale)
        rows.block([self.ibias], [1.0], np.array([b - self.bias0]), 1.0 / self.cfg.sigma_bias)
        J, fw = rows.system(self.n)
        return J, fw, groups

    def fix_distances(self, x, c):
        """Whitened 2D residuals d_k of the fixes (chi with 2 dof for a good fix)."""
        return np.hypot(*self.fix_residuals(x, c).T)

    def fix_residuals(self, x, c) -> np.ndarray:
        """(E, 2) standardised fix residuals (model - fix) / (c_fix sigma_fix)."""
        th = x[self.col(2)]
        de, dn = lever_offset(th, self.lever)
        r = np.column_stack([x[self.col(0)] + de, x[self.col(1)] + dn]) - self.z
        if self.gm is not None:
            r = r + np.column_stack([x[self.col(3)], x[self.col(4)]])
        return r / (c["fixes"] * self.sig_fix)


WHITE_FACTOR_MIN = 0.5
"""Smallest variance factor c_fix of the white part with the Gauss-Markov states at which they
are kept. The structure function measured sigma_w, so the states' adjustment should find
c_fix ~ 1; a collapse (the states absorb the white part too: the two parts are not separated,
the data are not a white + first-order Gauss-Markov error) falls back to the white model. Chosen
on the 16 cells of the quick guarantee grid (c_fix 0.92-1.02 in the 15 that find the states),
the Berlin drive (0.087) and the bursty NLOS-like drive of tests/fusion/test_batch.py (0.001;
docs/fusion.md)."""

START_WINDOW = 10.0
"""[m] half-length of the along-track window of the start headings (plus 3 fix sigmas)."""
START_ODOMETER_FACTOR = 30.0
"""The odometer sigmas are inflated by this factor in a first Gauss-Newton run, so that the
fixes place the trajectory (and its headings) before the odometer shapes it (continuation)."""


def _start_heading(fixes: Trajectory, along: np.ndarray, sigma: float) -> np.ndarray:
    """Start headings [rad]: the direction between the fixes ``START_WINDOW`` + 3 sigma behind
    and ahead along the track coordinate ``along`` [m] (the odometer distance where there is
    one: the noisy fixes' own path length grows with their noise)."""
    e, n = fixes.e, fixes.n
    half = START_WINDOW + 3.0 * sigma
    ahead = np.clip(np.searchsorted(along, along + half), 0, e.size - 1)
    behind = np.clip(np.searchsorted(along, along - half) - 1, 0, e.size - 1)
    h = np.arctan2(n[ahead] - n[behind], e[ahead] - e[behind])
    return np.where(ahead > behind, h, 0.0)


def batch_adjustment(
    fixes: Trajectory,
    odo: OdometerSeries | None,
    *,
    settings: BatchSettings | None = None,
    scale0: float = 1.0,
    bias0: float = 0.0,
    lever_gnss: tuple[float, float] = (0.0, 0.0),
    lever_odometer: tuple[float, float] = (0.0, 0.0),
    heading0: np.ndarray | None = None,
    start: Trajectory | None = None,
) -> BatchResult:
    """Adjust the fixes and the odometer of a whole drive together (module docstring).

    ``fixes``: positions (with sigma_e, sigma_n where the receiver gives them) at the GNSS
    epochs, in a local or projected frame; ``odo``: raw odometer (speed [m/s], optional yaw rate
    [rad/s]) or None; ``scale0``, ``bias0``: start values of the odometer scale and the yaw-rate
    bias; ``heading0``: start headings (E,) [rad] (default: from the fixes' track);
    ``start``: a trajectory in the fixes' frame with heading (e.g. the smoothed filter
    solution) giving start positions and headings at the fixes' epochs instead.
    The result's trajectory is in ``fixes.frame``, at the epochs of the fixes.
    """
    cfg = settings or BatchSettings()
    if cfg.estimator not in ("robust", "ls"):
        raise InputError(f"batch adjustment: unknown estimator {cfg.estimator!r}; expected "
                         "'robust' or 'ls'")
    t = fixes.t
    if t.size < 3:
        raise InputError("batch adjustment: needs at least 3 GNSS fixes")
    if odo is not None:
        D, W, cov_v, cov_w = odometer_increments(odo, t, lever_odometer, cfg.max_gap)
        cov_v &= cfg.use_speed
        cov_w &= cfg.use_yaw_rate
    else:
        D = W = np.zeros(t.size - 1)
        cov_v = cov_w = np.zeros(t.size - 1, dtype=bool)
    if not cov_w.any():
        # no yaw rate: the bias is not observable, and a start value from elsewhere (a dead-
        # reckoning calibration without a yaw rate) would turn every heading by bias0 T
        bias0 = 0.0
    if start is not None:
        if start.heading is None:
            raise InputError("batch adjustment: the start trajectory needs a heading")
        heading0 = wrap(np.interp(t, start.t, np.unwrap(start.heading)))
    if heading0 is None:
        if cov_v.any():
            along = np.concatenate([[0.0], np.cumsum(np.where(cov_v, np.abs(D), 0.0))])
        else:  # no odometer: the path length of the fixes smoothed over ~1 s
            k = max(1, round(1.0 / max(float(np.median(np.diff(t))), 1e-3)))
            ker = np.ones(k) / k
            es, ns = (np.convolve(v, ker, mode="same") for v in (fixes.e, fixes.n))
            along = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(es), np.diff(ns)))])
        sig = float(np.nanmedian(fixes.sigma_e)) if fixes.sigma_e is not None else DEFAULT_FIX_SIGMA
        h0 = _start_heading(fixes, along, sig if cfg.fix_sigma is None else cfg.fix_sigma)
    else:
        h0 = np.asarray(heading0, dtype=float)
    g = _Graph(fixes, np.where(cov_v, D, 0.0), np.where(cov_w, W, 0.0), cov_v, cov_w,
               tuple(float(v) for v in lever_gnss), cfg, float(scale0), float(bias0), h0)
    x = np.zeros(g.n)
    x[g.col(0)], x[g.col(1)], x[g.col(2)] = fixes.e, fixes.n, h0
    if start is not None:
        x[g.col(0)], x[g.col(1)] = np.interp(t, start.t, start.e), np.interp(t, start.t, start.n)
    x[g.iscale], x[g.ibias] = scale0, bias0
    # continuation: the fixes place the trajectory (odometer loose), then every group starts
    # from its a priori sigma, so that the robust weights judge the fixes against the odometer
    loose = {"fixes": 1.0, "speed": START_ODOMETER_FACTOR, "yaw_rate": START_ODOMETER_FACTOR,
             "correlated": 1.0}
    x, it0, _ = _gauss_newton(g, x, np.ones(g.E), loose, cfg)
    c = dict.fromkeys(GROUPS, 1.0)
    x, c, wf, it, converged, redundancy = _adjust(g, x, c, np.ones(g.E), cfg)
    it += it0
    structure = with_states = None
    if cfg.correlated and cov_v.sum() >= 10:
        structure = fix_error_structure(g, x, wf)
        if structure["significant"]:
            white = max(structure["sigma_white"], VCE_MIN_FACTOR * float(np.median(g.sig_fix)))
            g2 = _Graph(fixes, g.D, g.W, cov_v, cov_w, g.lever, cfg, g.scale0, g.bias0, h0,
                        gm=(structure["tau"], structure["sigma_correlated"]))
            g2.sig_fix = g.sig_fix * white / float(np.median(g.sig_fix))
            x2 = np.zeros(g2.n)
            for j in range(3):
                x2[g2.col(j)] = x[g.col(j)]
            x2[g2.iscale], x2[g2.ibias] = x[g.iscale], x[g.ibias]
            c2 = {**c, "fixes": 1.0, "correlated": 1.0}
            x2, c2, wf2, it2, conv2, red2 = _adjust(g2, x2, c2, wf, cfg)
            it += it2
            structure["white_factor"] = float(c2["fixes"])
            structure["consistent"] = bool(c2["fixes"] >= WHITE_FACTOR_MIN)
            if structure["consistent"]:
                g, x, c, wf, converged, redundancy = g2, x2, c2, wf2, conv2, red2
            else:
                with_states = _result(g2, x2, wf2, c2, red2, fixes, it, conv2)
    res = _result(g, x, wf, c, redundancy, fixes, it, converged)
    res.extras["fix_error_structure"] = structure
    if with_states is not None:
        _sigmas_from(res, with_states)
    return res


def _sigmas_from(res: BatchResult, with_states: BatchResult) -> None:
    """Give the white model's result ``res`` the sigmas of the adjustment with the correlated
    states (positions, headings, scale, bias), where the check left the states out.

    The white model's own covariance takes the fix errors as independent; the structure function
    found them correlated. Under that error model the adjustment with the states is the best
    linear unbiased estimate (Gauss-Markov theorem), so no estimate from the same data -- the
    white model's included -- has a smaller covariance: its covariance is the less optimistic
    one (Berlin: mean 2D NEES of the white trajectory 1.3 with it, 189 with its own; the bursty
    drives of docs/fusion.md: 0.2-4.5, one 22, against 52-865)."""
    tr, ts = res.trajectory, with_states.trajectory
    tr.sigma_e, tr.sigma_n = ts.sigma_e.copy(), ts.sigma_n.copy()
    tr.attrs["heading_std"] = ts.attrs["heading_std"].copy()
    res.scale_std, res.bias_std = with_states.scale_std, with_states.bias_std
    res.extras["sigmas_from_states"] = True


def _adjust(g: _Graph, x, c, wf, cfg) -> tuple:
    """Gauss-Newton alternated with the variance components and the robust weights, in the
    stages of the module docstring; returns (x, c, wf, iterations, converged, redundancy)."""
    # robust stages first with the variance factors held (as the tight adjustment holds its
    # calibration): a burst of bad fixes must not teach the odometer to be loose
    if cfg.estimator == "ls":
        stages = [("ls", True)]
    else:
        stages = [("huber", False), ("reject", False), ("reject", True)]
    it, converged, redundancy = 0, False, {}
    names = [n for n in GROUPS if n != "correlated" or g.gm is not None]
    for stage, vce in stages:
        for _ in range(cfg.max_vce):
            x, n_it, converged = _gauss_newton(g, x, wf, c, cfg)
            it += n_it
            J, fw, groups = g.linearise(x, wf, c)
            solver = BorderedBanded((J.T @ J).tocsr(), g.q, 2, "batch adjustment")
            r = 1.0 - solver.leverages(J)
            change = 0.0
            for name in names:
                rows = groups[name]
                redundancy[name] = float(r[rows].sum())
                if not vce or name not in cfg.variance_components or redundancy[name] < 1.0:
                    continue
                ratio = float(fw[rows] @ fw[rows]) / redundancy[name]
                c_new = max(c[name] * np.sqrt(ratio), VCE_MIN_FACTOR)
                change = max(change, abs(c_new / c[name] - 1.0))
                c[name] = c_new
            d = g.fix_distances(x, c)
            huber = np.minimum(1.0, HUBER_2D / np.maximum(d, 1e-12))
            if stage == "huber":
                wf_new = huber
            elif stage == "reject":
                wf_new = np.where(d > np.sqrt(chi2.ppf(1 - REJECT_ALPHA, 2)), 0.0, huber)
            else:
                wf_new = wf
            change = max(change, float(np.max(np.abs(wf_new - wf))))
            wf = wf_new
            if change < cfg.vce_tol:
                break
    return x, c, wf, it, converged, redundancy


STRUCTURE_MAX_LAG = 120.0
"""[s] longest lag of the fix-error structure function."""
STRUCTURE_TAUS = np.geomspace(0.5, 600.0, 49)
"""[s] candidate correlation times of the Gauss-Markov part of the fix error."""


def fix_error_structure(g: _Graph, x: np.ndarray, wf: np.ndarray) -> dict:
    """White and time-correlated parts of the fix error from the data (no reference).

    Over L epochs the fixes' displacement minus the odometer's (s D u(phi), the headings
    integrated from the yaw rate from the adjusted heading at the window's start -- or the
    adjusted headings where there is no yaw rate --, plus the change of the lever offset)
    has, per axis, the variance
    V(Delta) = 2 sigma_w^2 + 2 sigma_c^2 (1 - exp(-Delta / tau)) + a Delta + b Delta^2
    + c Delta^3 for a white error sigma_w, a first-order Gauss-Markov error (sigma_c, tau) and
    the odometer's speed random walk, start-heading error and heading random walk
    (a, b, c >= 0). V is measured robustly (MAD of both axes) at
    geometrically spaced lags up to STRUCTURE_MAX_LAG and fitted by non-negative least squares
    (relative residuals) for every tau of STRUCTURE_TAUS; the best tau wins. The correlated
    part is ``significant`` when sigma_c > 0.3 sigma_w and tau is above twice the fix interval.
    """
    from scipy.optimize import nnls

    th = x[g.col(2)]
    de, dn = lever_offset(th, g.lever)
    lever = np.column_stack([de, dn])
    s_ = x[g.iscale]
    if g.cov_w.all():
        # headings inside a window from the odometer's yaw rate, from the adjusted heading at
        # its start: the adjusted headings elsewhere follow the fixes' errors and would hide
        # part of them. Delta_k0,k1 = R(theta_k0 - Theta_k0) (C_k1 - C_k0), Theta the
        # integrated yaw rate, C the cumulated s D u(Theta + dTheta / 2).
        dth = g.W - x[g.ibias] * g.T
        Theta = np.r_[0.0, np.cumsum(dth)]
        mid = Theta[:-1] + 0.5 * dth
        C = np.vstack([[0.0, 0.0], np.cumsum(s_ * g.D[:, None] * np.column_stack(
            [np.cos(mid), np.sin(mid)]), axis=0)])
        alpha = th - Theta

        def odo_disp(k0, k1):
            d = C[k1] - C[k0]
            ca, sa = np.cos(alpha[k0]), np.sin(alpha[k0])
            rot = np.column_stack([ca * d[:, 0] - sa * d[:, 1], sa * d[:, 0] + ca * d[:, 1]])
            return rot + lever[k1] - lever[k0]
    else:  # no yaw rate: the adjusted headings
        phi = th[:-1] + 0.5 * (g.W - x[g.ibias] * g.T)
        step = s_ * g.D[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])
        P = np.vstack([[0.0, 0.0], np.cumsum(step, axis=0)]) + lever

        def odo_disp(k0, k1):
            return P[k1] - P[k0]

    t = np.r_[0.0, np.cumsum(g.T)]
    bad = np.r_[0, np.cumsum(~g.cov_v)]  # intervals without odometer before each epoch
    good = wf >= 0.5
    dt = float(np.median(g.T))
    lags = np.unique(np.round(np.geomspace(1, max(2, min(g.E // 4, STRUCTURE_MAX_LAG / dt)),
                                           25)).astype(int))
    L_used, V, D_s = [], [], []
    for L in lags:
        k0, k1 = np.arange(g.E - L), np.arange(L, g.E)
        ok = (bad[k1] == bad[k0]) & good[k0] & good[k1]
        if ok.sum() < 20:
            continue
        d = (g.z[k1] - g.z[k0]) - odo_disp(k0, k1)
        d = d[ok].ravel()
        V.append((1.4826 * np.median(np.abs(d - np.median(d)))) ** 2)
        D_s.append(float(np.median(t[k1] - t[k0])))
        L_used.append(int(L))
    V, D_s = np.array(V), np.array(D_s)
    out = {"lags_s": D_s.tolist(), "variance": V.tolist(), "significant": False}
    if V.size < 5 or not np.all(V > 0):
        return {**out, "sigma_white": float(np.sqrt(max(V.min(), 0) / 2)) if V.size else 0.0,
                "sigma_correlated": 0.0, "tau": float("nan")}
    best = None
    for tau in STRUCTURE_TAUS:
        M = np.column_stack([2 * np.ones_like(D_s), 2 * (1 - np.exp(-D_s / tau)), D_s, D_s**2,
                             D_s**3])
        coef, res = nnls(M / V[:, None], np.ones_like(V))
        if best is None or res < best[0]:
            best = (res, tau, coef)
    _, tau, coef = best
    sw, sc = float(np.sqrt(coef[0])), float(np.sqrt(coef[1]))
    return {**out, "sigma_white": sw, "sigma_correlated": sc, "tau": float(tau),
            "odometer_walk": float(coef[2]), "heading_offset": float(coef[3]),
            "heading_walk": float(coef[4]),
            "significant": bool(sc > 0.3 * sw and tau > 2 * dt)}


def _gauss_newton(g: _Graph, x, wf, c, cfg) -> tuple[np.ndarray, int, bool]:
    for k in range(1, cfg.max_iter + 1):
        J, fw, _ = g.linearise(x, wf, c)
        dx = BorderedBanded((J.T @ J).tocsr(), g.q, 2, "batch adjustment").solve(-(J.T @ fw))
        if not np.isfinite(dx).all():
            raise NumericalError("batch adjustment: the normal equations gave a non-finite step")
        x = x + dx
        x[g.col(2)] = wrap(x[g.col(2)])
        if float(np.max(np.abs(dx[: g.E * g.q]))) < cfg.tol:
            return x, k, True
    return x, cfg.max_iter, False


def _result(g: _Graph, x, wf, c, redundancy, fixes: Trajectory, it, converged) -> BatchResult:
    J, _, _ = g.linearise(x, wf, c)
    solver = BorderedBanded((J.T @ J).tocsr(), g.q, 2, "batch adjustment")
    cov = solver.block_covariances([0, 1, 2])
    border = solver.Sinv
    th = x[g.col(2)]
    T = g.T
    speed = np.zeros(g.E)
    v = np.where(g.cov_v, x[g.iscale] * g.D / np.where(T > 0, T, 1.0), np.nan)
    speed[:-1] = v
    speed[-1] = v[-1] if v.size else np.nan
    if np.isnan(speed).any():  # intervals without odometer: speed from the positions
        dp = np.hypot(np.diff(x[g.col(0)]), np.diff(x[g.col(1)])) / np.where(T > 0, T, 1.0)
        alt = np.r_[dp, dp[-1:]]
        speed = np.where(np.isnan(speed), alt, speed)
    tr = Trajectory(
        t=fixes.t.copy(),
        e=x[g.col(0)],
        n=x[g.col(1)],
        frame=fixes.frame,
        sigma_e=np.sqrt(cov[:, 0, 0]),
        sigma_n=np.sqrt(cov[:, 1, 1]),
        speed=speed,
        heading=wrap(th),
        name="batch",
    )
    tr.attrs["heading_std"] = np.sqrt(cov[:, 2, 2])
    return BatchResult(
        trajectory=tr,
        weights=wf,
        residuals=g.fix_residuals(x, c),
        scale=float(x[g.iscale]),
        scale_std=float(np.sqrt(border[0, 0])),
        yaw_rate_bias=float(x[g.ibias]),
        bias_std=float(np.sqrt(border[1, 1])),
        variance_factors={k: float(v) for k, v in c.items()},
        redundancy=redundancy,
        iterations=it,
        converged=converged,
    )


def batch_from_config(
    cfg: FusionConfig,
    inputs: FusionInputs,
    cal: OdometerCorrection,
    keep: np.ndarray | None = None,
    start: Trajectory | None = None,
    **overrides,
) -> BatchResult:
    """:func:`batch_adjustment` with the settings of a fusion run: the fixes the filter used
    (the robust ones where computed; ``keep`` masks the outages), the odometer sigmas as the
    filters use them, ``cfg.gnss_sigma`` as the fixes' sigma where given, the calibration
    ``cal`` as start, ``cfg.batch_correlated`` for the Gauss-Markov fix-error states;
    ``overrides``: further :class:`BatchSettings` fields.

    The start comes from the fixes themselves (``start`` None, the pipeline's choice), not
    from the filter: on simulated drives where the smoother had diverged (30 m fixes, no yaw
    rate: 126 m) a start from it left the batch at 87.5 m against 29.5 m from the fixes
    (fixes 36.2 m), and nowhere was it better (Berlin 9.16 / 9.17 m; docs/fusion.md)."""
    odo = inputs.odometer
    fixes = inputs.fixes if keep is None else inputs.fixes.take(keep)
    settings = BatchSettings(
        sigma_speed=odometer_sigma(cfg.sigma_speed, None if odo is None else odo.speed_var,
                                   DEFAULT_SIGMA_SPEED),
        sigma_yaw_rate=odometer_sigma(cfg.sigma_yaw_rate,
                                      None if odo is None else odo.yaw_rate_var,
                                      DEFAULT_SIGMA_YAW_RATE),
        fix_sigma=cfg.gnss_sigma,
        use_speed=cfg.use_speed,
        use_yaw_rate=cfg.use_yaw_rate,
        correlated=cfg.batch_correlated,
    )
    settings = replace(settings, **overrides)
    return batch_adjustment(fixes, odo, settings=settings, **calibration_and_levers(cfg, cal),
                            start=start)
