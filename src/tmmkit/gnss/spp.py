"""Single point positioning (SPP), vectorised over epochs.

Per epoch, unknowns: receiver ECEF position (X, Y, Z) [m] and one receiver clock bias [m] per
constellation. Observation equation of a pseudorange (atmosphere and satellite clock already
removed, as in the smartLoc data):

    rho = |X_s - X_r| + (omega_e / c) (X_s Y_r - Y_s X_r) + c dt_sys + e

with the Sagnac (Earth-rotation during signal travel) term in its first-order form
(IS-GPS-200; Kaplan & Hegarty 2006, eq 2.53). Linearised at the current estimate the design row is
(-u_s', 1 in the column of the satellite's system), u_s the unit vector to the satellite.

Epochs are padded to the largest satellite count; a missing satellite has weight 0. All epochs
iterate together (batched normal equations), so 10^3-10^4 epochs cost a few numpy calls.

Estimators (``method``):

- ``ls``: weighted Gauss-Newton least squares;
- ``huber``, ``hampel``, ``bisquare``, ``nlos``: M-estimators by IRLS on the standardised residuals
  u = sqrt(p) e / S, S the per-epoch MAD (eq 2-3 of the thesis) floored at the a priori level
  (``min_scale``, 1 = the a priori sigmas are right), started from an LTS-like clean subset
  (``start="lts"``, random elemental subsets of the linearised model per epoch) or from LS;
  ``nlos`` is one-sided: a reflected (non-line-of-sight) signal only ever arrives late, so a
  negative residual (rho shorter than modelled) keeps its full weight and a positive one gets
  Tukey's bisquare weight with the cut-off :data:`NLOS_C` -- the clock then settles on the
  earliest consistent ranges instead of absorbing the common delay of a majority of NLOS ranges;
- ``snooping``: Baarda data snooping / RAIM fault detection and exclusion, one satellite per
  round, with the w-test at ``alpha``, until no |w| exceeds the critical value or the redundancy
  would fall below 1.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from tmmkit.errors import InputError
from tmmkit.io.smartloc import SYSTEMS, Pseudoranges
from tmmkit.robust.norms import Bisquare, Hampel, Huber, Norm, OneSidedBisquare
from tmmkit.robust.scale import MAD_CONSTANT

OMEGA_E = 7.2921151467e-5
"""Earth rotation rate [rad/s] (WGS84)."""
C_LIGHT = 299792458.0
"""Speed of light [m/s]."""
EARTH_RADIUS = 6_371_000.0
"""Mean Earth radius [m] (the starting point of the iteration)."""

METHODS = ("ls", "huber", "hampel", "bisquare", "nlos", "snooping")
WEIGHTINGS = ("given", "elevation", "cn0")
"""A priori sigmas of the pseudoranges (:func:`observation_weights`)."""


@dataclass
class Epochs:
    """Pseudoranges of many epochs, padded to (E, S)."""

    t: np.ndarray
    rho: np.ndarray
    var: np.ndarray
    sat_pos: np.ndarray
    """(E, S, 3) [m]"""
    sat_id: np.ndarray
    clock_col: np.ndarray
    """Index (E, S) of the clock unknown of each satellite's system (0..k-1)."""
    elevation: np.ndarray
    cn0: np.ndarray
    valid: np.ndarray
    systems: list[str]

    @property
    def n_clocks(self) -> int:
        return len(self.systems)


def epochs_from_pseudoranges(pr: Pseudoranges, time_decimals: int = 3) -> Epochs:
    """Group pseudoranges by time stamp (rounded to ``time_decimals``) into padded arrays."""
    if len(pr) == 0:
        raise InputError("no pseudoranges")
    tr = np.round(pr.t, time_decimals)
    t, inv, counts = np.unique(tr, return_inverse=True, return_counts=True)
    E, S = t.size, int(counts.max())
    order = np.argsort(inv, kind="stable")
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.empty(len(pr), dtype=int)
    slot[order] = np.arange(len(pr)) - np.repeat(start, counts)
    codes = sorted(set(pr.system.tolist()))
    col = {c: j for j, c in enumerate(codes)}

    def pad(values, fill=0.0, dtype=float, extra=()):
        out = np.full((E, S, *extra), fill, dtype=dtype)
        out[inv, slot] = values
        return out

    valid = pad(True, False, bool)
    return Epochs(
        t=t,
        rho=pad(pr.rho),
        var=pad(pr.var, 1.0),
        sat_pos=pad(pr.sat_pos, 0.0, float, (3,)),
        sat_id=pad(pr.sat_id, -1, int),
        clock_col=pad(np.array([col[c] for c in pr.system]), 0, int),
        elevation=pad(pr.elevation),
        cn0=pad(pr.cn0),
        valid=valid,
        systems=[SYSTEMS.get(c, str(c)) for c in codes],
    )


def masked(ep: Epochs, min_cn0: float | None = None, elevation_mask: float | None = None) -> Epochs:
    """``ep`` without the satellites below ``min_cn0`` [dB-Hz] or ``elevation_mask`` [deg]."""
    if min_cn0 is None and elevation_mask is None:
        return ep
    keep = ep.valid.copy()
    if min_cn0 is not None:
        keep &= ep.cn0 >= min_cn0
    if elevation_mask is not None:
        keep &= ep.elevation >= elevation_mask
    return replace(ep, valid=keep)


def observation_weights(ep: Epochs, weighting: str = "given") -> np.ndarray:
    """Weights p = 1 / sigma^2 [1/m^2] of the pseudoranges (0 for padding).

    ``given``: the variances in the data; ``elevation``: sigma = 3 m / sin(elevation) (an
    elevation mask of 5 deg); ``cn0``: sigma^2 = 10^((45 - C/N0) / 10) * 9 m^2 (a SIGMA-epsilon
    type model, Hartinger & Brunner 1999, 3 m at 45 dB-Hz).
    """
    if weighting == "given":
        var = ep.var
    elif weighting == "elevation":
        s = 3.0 / np.sin(np.radians(np.clip(ep.elevation, 5.0, 90.0)))
        var = s * s
    elif weighting == "cn0":
        var = 9.0 * 10.0 ** ((45.0 - ep.cn0) / 10.0)
    else:
        raise InputError(f"unknown weighting {weighting!r}; expected one of {', '.join(WEIGHTINGS)}")
    return np.where(ep.valid, 1.0 / var, 0.0)


def sat_geometry(ep: Epochs, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Modelled pseudoranges (E, S) [m] and design matrices (E, S, 3 + k) at the states x
    (E, 3 + k): ECEF receiver position [m] and the clock biases [m] (the module's observation
    equation with the Sagnac term)."""
    d = ep.sat_pos - x[:, None, :3]
    r = np.linalg.norm(d, axis=-1)
    r = np.where(ep.valid, r, 1.0)
    sagnac = (
        OMEGA_E
        / C_LIGHT
        * (ep.sat_pos[..., 0] * x[:, None, 1] - ep.sat_pos[..., 1] * x[:, None, 0])
    )
    clocks = np.take_along_axis(x[:, 3:], ep.clock_col, axis=1)
    pred = r + sagnac + clocks
    E, S = ep.rho.shape
    A = np.zeros((E, S, 3 + ep.n_clocks))
    A[..., :3] = -d / r[..., None]
    # Sagnac term's derivative is ~1e-6 of the geometric one and is kept for exactness.
    A[..., 0] -= OMEGA_E / C_LIGHT * ep.sat_pos[..., 1]
    A[..., 1] += OMEGA_E / C_LIGHT * ep.sat_pos[..., 0]
    np.put_along_axis(A[..., 3:], ep.clock_col[..., None], 1.0, axis=-1)
    return pred, A


Prior = tuple[np.ndarray, np.ndarray, np.ndarray] | None
"""Pseudo-observations per epoch: rows G (E, r, u), misclosures d (E, r), weights (E, r)."""


def _priors(
    x: np.ndarray,
    height: float | None,
    sigma_height: float,
    horizontal: tuple[np.ndarray, np.ndarray] | None = None,
) -> Prior:
    """Height aiding and a horizontal position prior as pseudo-observations.

    - height: h(x) = ``height`` [m, ellipsoidal] with sigma ``sigma_height`` [m]; the row is the
      ellipsoid normal (cos lat cos lon, cos lat sin lon, sin lat);
    - horizontal: ``(ecef (E, 3), sigma (E,))``, the east and north components of the position
      equal those of a predicted position (e.g. a filtered / smoothed trajectory) with sigma [m]
      per axis; rows are the local east and north unit vectors. NaN rows are left out.
    """
    if height is None and horizontal is None:
        return None
    from tmmkit.frames.geodetic import ecef_to_geodetic

    lat, lon, h = ecef_to_geodetic(x[:, :3])
    la, lo = np.radians(lat), np.radians(lon)
    E, u = x.shape
    rows, mis, wts = [], [], []
    if height is not None:
        g = np.zeros((E, u))
        g[:, 0], g[:, 1], g[:, 2] = np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)
        rows.append(g)
        mis.append(height - h)
        wts.append(np.full(E, 1.0 / sigma_height**2))
    if horizontal is not None:
        ref, sig = horizontal
        ge = np.zeros((E, u))
        ge[:, 0], ge[:, 1] = -np.sin(lo), np.cos(lo)
        gn = np.zeros((E, u))
        gn[:, 0] = -np.sin(la) * np.cos(lo)
        gn[:, 1] = -np.sin(la) * np.sin(lo)
        gn[:, 2] = np.cos(la)
        d = ref - x[:, :3]
        for g in (ge, gn):
            rows.append(g)
            mis.append(np.einsum("ei,ei->e", g[:, :3], d))
            wts.append(1.0 / np.asarray(sig, dtype=float) ** 2)
    G = np.stack(rows, axis=1)
    dd = np.stack(mis, axis=1)
    W = np.stack(wts, axis=1)
    # a prior needs a position to be linearised at: not before the iteration left the centre
    located = np.linalg.norm(x[:, :3], axis=1) > 1e6
    bad = ~(np.isfinite(dd) & np.isfinite(W) & np.isfinite(G).all(axis=2)) | ~located[:, None]
    return np.where(bad[..., None], 0.0, G), np.where(bad, 0.0, dd), np.where(bad, 0.0, W)


def _normal_solve(
    A: np.ndarray, e: np.ndarray, w: np.ndarray, prior: Prior = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched WLS step: dx (E, u), N^-1 (E, u, u) and a mask of the solvable epochs.

    A clock column with no satellite in an epoch gets a unit pseudo-observation (clock = 0), so
    the other unknowns are still solved; an epoch with fewer satellites than unknowns is not.
    """
    Aw = A * w[..., None]
    N = np.einsum("esi,esj->eij", Aw, A)
    b = np.einsum("esi,es->ei", Aw, e)
    n_prior = 0
    if prior is not None:
        G, d, W = prior
        N = N + np.einsum("eri,er,erj->eij", G, W, G)
        b = b + np.einsum("eri,er,er->ei", G, W, d)
        n_prior = (W > 0).sum(axis=1)
    used_col = np.einsum("esi->ei", (A != 0) & (w[..., None] > 0))
    absent = used_col[:, 3:] == 0
    diag = N[:, 3:, 3:].diagonal(axis1=1, axis2=2).copy()
    diag[absent] += 1.0
    idx = np.arange(3, A.shape[-1])
    N[:, idx, idx] = diag
    n_obs = (w > 0).sum(axis=1) + n_prior
    n_unk = 3 + (~absent).sum(axis=1)
    ok = n_obs >= n_unk
    cond = np.linalg.cond(np.where(ok[:, None, None], N, np.eye(N.shape[-1])))
    ok &= np.isfinite(cond) & (cond < 1e12)
    Nsafe = np.where(ok[:, None, None], N, np.eye(N.shape[-1]))
    Ninv = np.linalg.inv(Nsafe)
    dx = np.einsum("eij,ej->ei", Ninv, np.where(ok[:, None], b, 0.0))
    return dx, Ninv, ok


def _gauss_newton(
    ep: Epochs,
    w: np.ndarray,
    x0: np.ndarray,
    max_iter: int = 15,
    tol: float = 1e-4,
    height: float | None = None,
    sigma_height: float = 1.0,
    horizontal: tuple[np.ndarray, np.ndarray] | None = None,
):
    x = x0.copy()
    ok = np.ones(x.shape[0], dtype=bool)
    for _ in range(max_iter):
        pred, A = sat_geometry(ep, x)
        prior = _priors(x, height, sigma_height, horizontal)
        dx, Ninv, ok = _normal_solve(A, np.where(ep.valid, ep.rho - pred, 0.0), w, prior)
        x += dx
        if np.all(np.abs(dx[ok]) < tol):
            break
    pred, A = sat_geometry(ep, x)
    return x, np.where(ep.valid, ep.rho - pred, 0.0), A, Ninv, ok


def _per_epoch_mad(z: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """MAD about the median of each epoch's used values (NaN for an epoch with none)."""
    zz = np.where(mask, z, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # epochs without satellites: NaN
        med = np.nanmedian(zz, axis=1, keepdims=True)
        return np.nanmedian(np.abs(zz - med), axis=1) / MAD_CONSTANT


NLOS_C = 1.5
"""Cut-off of the one-sided bisquare of ``method="nlos"`` (in robust-scale units). Chosen on the
Berlin drive (1.5: median 13.5 m, 2.0: 14.1 m, 3.0: 14.1 m; docs/fusion.md), so a tuned value."""

ROBUST_NORMS: dict[str, Norm] = {
    "huber": Huber(),  # k = 1.345
    "hampel": Hampel(),  # a, b, c = 1.7, 3.4, 8.5
    "bisquare": Bisquare(),  # c = 4.685
    "nlos": OneSidedBisquare(NLOS_C),
}
"""The norms (:mod:`tmmkit.robust.norms`) of the M-estimator methods, with their default tuning
(95 % efficiency at the normal for Huber and the bisquare); IRLS uses their ``weights``."""


def _absent_clocks(ep: Epochs, used: np.ndarray) -> np.ndarray:
    """(E, k) mask of the constellations with no used satellite in an epoch."""
    present = (used[..., None] & (ep.clock_col[..., None] == np.arange(ep.n_clocks))).any(axis=1)
    return ~present


def _n_unknowns(ep: Epochs, used: np.ndarray) -> np.ndarray:
    """Unknowns of each epoch: position + the clocks of the constellations it uses."""
    return 3 + ep.n_clocks - _absent_clocks(ep, used).sum(axis=1)


def _lts_start(
    ep: Epochs,
    x_ls: np.ndarray,
    e: np.ndarray,
    A: np.ndarray,
    p: np.ndarray,
    rng: np.random.Generator,
    n_subsets: int,
) -> np.ndarray:
    """Per-epoch LTS on the linearised model (exact over tens of metres): best of random
    elemental subsets by the sum of the h smallest weighted squared residuals, batched."""
    E, S, u = A.shape
    if S <= u:  # no epoch has more satellites than unknowns: nothing to trim
        return x_ls
    nv = ep.valid.sum(axis=1)
    key = rng.random((E, n_subsets, S)) + np.where(ep.valid, 0.0, 2.0)[:, None, :]
    pick = np.argsort(key, axis=2)[:, :, :u]  # u valid satellites per subset
    As = np.take_along_axis(A[:, None], pick[..., None], axis=2)  # (E, K, u, u)
    es = np.take_along_axis(e[:, None], pick, axis=2)
    # A constellation absent from an epoch has an all-zero clock column: its clock is fixed by a
    # pseudo-row (clock = 0) in place of the last satellites of the subset, so the epoch's
    # subsets have 3 + (present clocks) satellites and stay regular.
    absent = _absent_clocks(ep, ep.valid)
    n_abs = absent.sum(axis=1)
    order = np.cumsum(absent, axis=1) - 1
    ks = np.arange(n_subsets)
    for j in range(ep.n_clocks):
        ee = np.flatnonzero(absent[:, j])
        if ee.size:
            rows = (u - 1 - order[ee, j])[:, None]
            As[ee[:, None], ks[None, :], rows, :] = 0.0
            As[ee[:, None], ks[None, :], rows, 3 + j] = 1.0
            es[ee[:, None], ks[None, :], rows] = 0.0
    det = np.linalg.det(As)
    good = np.abs(det) > 1e-9
    sol = np.linalg.solve(
        np.where(good[..., None, None], As, np.eye(u)),
        np.where(good[..., None], es, 0.0)[..., None],
    )[..., 0]
    r = e[:, None, :] - np.einsum("esu,eku->eks", A, sol)
    r2 = np.where(ep.valid[:, None, :], r * r * p[:, None, :], np.inf)
    u_e = u - n_abs
    h = (nv + u_e + 1) // 2
    srt = np.sort(r2, axis=2)
    csum = np.cumsum(np.where(np.isfinite(srt), srt, 0.0), axis=2)
    obj = np.take_along_axis(csum, (h - 1)[:, None, None].repeat(n_subsets, 1), axis=2)[..., 0]
    obj = np.where(good, obj, np.inf)
    best = np.argmin(obj, axis=1)
    dx = sol[np.arange(E), best]
    return x_ls + np.where((nv > u_e)[:, None], dx, 0.0)


@dataclass
class SPPResult:
    """Per-epoch fixes. ``ecef`` (E, 3) [m]; NaN where ``status`` is not 'ok' (reported)."""

    t: np.ndarray
    ecef: np.ndarray
    clocks: np.ndarray
    """Receiver clock bias per constellation (E, k) [m]."""
    cov: np.ndarray
    """Covariance of the position (E, 3, 3) [m^2], ECEF."""
    used: np.ndarray
    """(E, S) satellites with non-zero final weight (or not excluded)."""
    weights: np.ndarray
    """(E, S) final robust weight factors in [0, 1] (1 for LS)."""
    residuals: np.ndarray
    sat_id: np.ndarray
    n_sats: np.ndarray
    n_used: np.ndarray
    sigma0: np.ndarray
    dop: dict[str, np.ndarray]
    status: np.ndarray
    method: str
    systems: list[str]
    extras: dict = field(default_factory=dict)

    @property
    def ok(self) -> np.ndarray:
        return self.status == "ok"

    def rejected(self, epoch: int) -> list[int]:
        """Satellite ids rejected (weight < 0.5) in one epoch."""
        v = self.sat_id[epoch] >= 0
        return [int(s) for s in self.sat_id[epoch][v & (self.weights[epoch] < 0.5)]]


def _dops(ep: Epochs, A: np.ndarray, x: np.ndarray, mask: np.ndarray) -> dict[str, np.ndarray]:
    """GDOP, PDOP, HDOP, VDOP of the used satellites, HDOP/VDOP in each epoch's own local frame;
    the clocks of absent constellations (fixed by a unit pseudo-observation) are left out."""
    from tmmkit.frames.geodetic import ecef_to_geodetic

    _dx, Q, ok = _normal_solve(A, np.zeros(mask.shape), mask.astype(float))
    n_absent = _absent_clocks(ep, mask).sum(axis=1)
    good = ok & np.isfinite(x[:, 0])
    lat, lon, _ = ecef_to_geodetic(np.where(good[:, None], x[:, :3], EARTH_RADIUS))
    la, lo = np.radians(lat), np.radians(lon)
    east = np.stack([-np.sin(lo), np.cos(lo), np.zeros_like(lo)], axis=-1)
    north = np.stack([-np.sin(la) * np.cos(lo), -np.sin(la) * np.sin(lo), np.cos(la)], axis=-1)
    up = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1)
    Qp = Q[:, :3, :3]

    def var(a, b):
        return np.einsum("ei,eij,ej->e", a, Qp, b)

    out = {
        "gdop": np.sqrt(np.clip(np.trace(Q, axis1=1, axis2=2) - n_absent, 0.0, None)),
        "pdop": np.sqrt(np.trace(Qp, axis1=1, axis2=2)),
        "hdop": np.sqrt(var(east, east) + var(north, north)),
        "vdop": np.sqrt(var(up, up)),
    }
    return {k: np.where(good, v, np.nan) for k, v in out.items()}


def single_point_positioning(
    ep: Epochs,
    *,
    method: str = "ls",
    weighting: str = "given",
    start: str = "lts",
    min_scale: float = 1.0,
    alpha: float = 0.001,
    n_subsets: int = 300,
    max_iter: int = 30,
    seed: int = 0,
    height: float | None = None,
    sigma_height: float = 2.0,
    min_cn0: float | None = None,
    elevation_mask: float | None = None,
    prior: tuple[np.ndarray, np.ndarray] | None = None,
) -> SPPResult:
    """Position fixes for all epochs with ``method`` in :data:`METHODS` (see the module doc).

    ``min_cn0`` [dB-Hz] and ``elevation_mask`` [deg] drop weak or low satellites before the fit;
    ``height`` [m, ellipsoidal] adds a height pseudo-observation with ``sigma_height`` [m]
    (height aiding, for a drive whose height is known, e.g. from a terrain model); ``prior``
    = (ECEF positions (E, 3) [m], sigma (E,) [m]) adds the east and north of a predicted
    position (filter-aided fault exclusion: satellites inconsistent with the predicted
    trajectory lose their weight); NaN rows are ignored.
    """
    ep = masked(ep, min_cn0, elevation_mask)
    if method not in METHODS:
        raise InputError(f"unknown GNSS method {method!r}; expected one of {', '.join(METHODS)}")
    if start not in ("lts", "ls"):
        raise InputError(f"unknown start {start!r}; expected lts or ls")
    p = observation_weights(ep, weighting)
    E, _S = ep.rho.shape
    x0 = np.zeros((E, 3 + ep.n_clocks))
    # start on the Earth's surface below the satellites' centroid (within ~1000 km): close
    # enough for Gauss-Newton, and a position at which height / position priors can act at once
    centroid = np.where(ep.valid[..., None], ep.sat_pos, 0.0).sum(axis=1)
    norm = np.linalg.norm(centroid, axis=1, keepdims=True)
    x0[:, :3] = np.where(norm > 0, EARTH_RADIUS * centroid / np.where(norm > 0, norm, 1.0), 0.0)
    x, e, A, Ninv, ok = _gauss_newton(
        ep, p, x0, max_iter=20, height=height, sigma_height=sigma_height, horizontal=prior
    )
    factor = np.where(ep.valid, 1.0, 0.0)
    it = 0
    if method in ROBUST_NORMS:
        wf = ROBUST_NORMS[method].weights
        if start == "lts":
            x = _lts_start(ep, x, e, A, p, np.random.default_rng(seed), n_subsets)
        for it in range(1, max_iter + 1):  # noqa: B007
            pred, A = sat_geometry(ep, x)
            e = np.where(ep.valid, ep.rho - pred, 0.0)
            z = e * np.sqrt(p)
            s = np.maximum(_per_epoch_mad(z, ep.valid), min_scale)
            factor = np.where(ep.valid, wf(z / s[:, None]), 0.0)
            pri = _priors(x, height, sigma_height, prior)
            dx, Ninv, ok = _normal_solve(A, e, p * factor, pri)
            x += dx
            if np.all(np.abs(dx[ok]) < 1e-3):
                break
        pred, A = sat_geometry(ep, x)
        e = np.where(ep.valid, ep.rho - pred, 0.0)
    elif method == "snooping":
        factor, x, e, A, Ninv, ok, it = _snooping(ep, p, x, alpha, height, sigma_height, prior)
    w_final = p * factor
    used = ep.valid & (factor > 0.5)
    n_used = used.sum(axis=1)
    n_prior = 0 if prior is None else 2 * np.isfinite(prior[0]).all(axis=1)
    f = (w_final > 0).sum(axis=1) + (height is not None) + n_prior - _n_unknowns(ep, w_final > 0)
    vpv = (w_final * e * e).sum(axis=1)
    sigma0 = np.where(f > 0, np.sqrt(vpv / np.maximum(f, 1)), np.nan)
    s0 = np.where(np.isfinite(sigma0), np.maximum(sigma0, 1.0), 1.0)
    cov = Ninv[:, :3, :3] * (s0**2)[:, None, None]
    status = np.where(ok, "ok", "too few satellites or singular geometry")
    ecef = np.where(ok[:, None], x[:, :3], np.nan)
    dop = _dops(ep, A, np.where(ok[:, None], x, np.nan), used)
    return SPPResult(
        t=ep.t,
        ecef=ecef,
        clocks=np.where(ok[:, None], x[:, 3:], np.nan),
        cov=cov,
        used=used,
        weights=factor,
        residuals=e,
        sat_id=ep.sat_id,
        n_sats=ep.valid.sum(axis=1),
        n_used=n_used,
        sigma0=sigma0,
        dop=dop,
        status=status,
        method=method,
        systems=ep.systems,
        extras={"iterations": it, "weighting": weighting},
    )


def _snooping(
    ep: Epochs,
    p: np.ndarray,
    x: np.ndarray,
    alpha: float,
    height: float | None = None,
    sigma_height: float = 1.0,
    horizontal: tuple[np.ndarray, np.ndarray] | None = None,
):
    """Iterative w-test exclusion (RAIM FDE), all epochs in parallel, one satellite per round."""
    from tmmkit.adjustment.reliability import w_test_critical

    crit = w_test_critical(alpha)
    factor = np.where(ep.valid, 1.0, 0.0)
    rounds = 0
    while True:
        x, e, A, Ninv, ok = _gauss_newton(
            ep,
            p * factor,
            x,
            max_iter=5,
            height=height,
            sigma_height=sigma_height,
            horizontal=horizontal,
        )
        w = p * factor
        h = np.einsum("esi,eij,esj->es", A, Ninv, A)
        qvv = np.where(w > 0, 1.0 / np.where(w > 0, p, 1.0) - h, 0.0)
        stat = np.where(qvv > 1e-9, np.abs(e) / np.sqrt(np.abs(qvv) + 1e-300), 0.0)
        stat = np.where(w > 0, stat, 0.0)
        f = (w > 0).sum(axis=1) - _n_unknowns(ep, w > 0)
        worst = np.argmax(stat, axis=1)
        top = stat[np.arange(stat.shape[0]), worst]
        reject = ok & (top > crit) & (f >= 2)
        if not reject.any() or rounds > ep.rho.shape[1]:
            break
        factor[np.flatnonzero(reject), worst[reject]] = 0.0
        rounds += 1
    return factor, x, e, A, Ninv, ok, rounds
