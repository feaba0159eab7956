"""The factor graph of a drive for the tight adjustment (:mod:`tmmkit.fusion.tight`): unknowns,
observation equations with their Jacobians, and the solver of the normal equations.

Unknowns per GNSS epoch k (block of q = 5 + k unknowns): e, n, u [m] in a local ENU frame,
heading theta [rad, from east, counter-clockwise], one clock bias per constellation [m], the
clock drift [m/s]; then the border: odometer scale s and yaw-rate bias beta [rad/s]. Residuals
are model - observation, whitened by the sigmas (module docstring of :mod:`tmmkit.fusion.tight`
for the equations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_solve_banded, cholesky_banded

from tmmkit._jit import jit
from tmmkit.errors import NumericalError
from tmmkit.filters.kernels import all_finite, copy2, inverse_into, matmul_into
from tmmkit.frames.rotations import lever_offset
from tmmkit.gnss.spp import Epochs, sat_geometry
from tmmkit.motion.angles import wrap

HEADING_PRIOR = 10.0
"""[rad] sigma of the weak prior on every heading about its start value: fixes the heading
where nothing else does (no odometer), negligible elsewhere."""
ABSENT_CLOCK_PRIOR = 1e3
"""[m] sigma of the prior that fixes the clock of a constellation with no pseudorange at all."""


class Layout:
    """Column indices: per epoch (e, n, u, theta, b_0 .. b_k-1, d), then scale, bias."""

    def __init__(self, E: int, k: int):
        self.E, self.k = E, k
        self.q = 5 + k
        self.n = E * self.q + 2
        self.scale = E * self.q
        self.bias = self.scale + 1
        self.drift = 4 + k

    def col(self, j: int, epochs: np.ndarray | None = None) -> np.ndarray:
        """Column of unknown ``j`` of the block in every epoch (or in ``epochs``)."""
        ep = np.arange(self.E) if epochs is None else epochs
        return ep * self.q + j

    def clock_cols(self) -> np.ndarray:
        """(E, k) columns of the clock biases."""
        return (np.arange(self.E) * self.q)[:, None] + 4 + np.arange(self.k)


def antenna_offset(th: np.ndarray, lever) -> tuple[np.ndarray, np.ndarray]:
    """ENU offset (E, 3) of the lever arm (forward, left) [m] at headings ``th`` and its
    derivative with respect to the heading."""
    de, dn = lever_offset(th, lever)
    z = np.zeros_like(th)
    return np.column_stack([de, dn, z]), np.column_stack([-dn, de, z])


class Rows:
    """COO triplets of a whitened Jacobian and its whitened residual vector."""

    def __init__(self):
        self.i: list[np.ndarray] = []
        self.j: list[np.ndarray] = []
        self.v: list[np.ndarray] = []
        self.f: list[np.ndarray] = []
        self.m = 0

    def block(self, cols: list[np.ndarray], vals: list, f: np.ndarray, sw) -> None:
        """Rows with residuals ``f``, sqrt-weights ``sw`` and the derivatives ``vals`` in the
        columns ``cols`` (one array or scalar per column, broadcast over the rows)."""
        r = self.m + np.arange(f.size)
        sw = np.broadcast_to(sw, r.shape)
        for c, v in zip(cols, vals, strict=True):
            self.i.append(r)
            self.j.append(np.broadcast_to(c, r.shape))
            self.v.append(np.broadcast_to(v, r.shape) * sw)
        self.f.append(f * sw)
        self.m += f.size

    def system(self, n: int) -> tuple[sp.csr_matrix, np.ndarray]:
        J = sp.csr_matrix(
            (np.concatenate(self.v), (np.concatenate(self.i), np.concatenate(self.j))),
            shape=(self.m, n),
        )
        return J, np.concatenate(self.f)


@jit
def _block_tridiagonal_inverse(D, U):
    """Diagonal (K, q, q) and first off-diagonal (K - 1, q, q) blocks of the inverse of the
    symmetric block-tridiagonal matrix with diagonal blocks D and upper blocks U: forward
    Schur complements S_k = D_k - U_k-1' S_k-1^-1 U_k-1, then backward Sigma_k,k+1 = -S_k^-1
    U_k Sigma_k+1,k+1, Sigma_k,k = S_k^-1 - Sigma_k,k+1 (S_k^-1 U_k)' (compiled: a loop over
    the epochs of small q x q products by loops, not BLAS, whose shape-error paths cost
    seconds of first-use compilation); ok False when an S_k is singular or not finite."""
    K, q = D.shape[0], D.shape[1]
    Sinv = np.empty_like(D)
    diag = np.empty_like(D)
    off = np.empty((max(K - 1, 0), q, q))
    Sk = np.empty((q, q))
    G = np.empty((q, q))
    T = np.empty((q, q))
    copy2(D[0], Sk)
    for k in range(K):
        if k:
            matmul_into(Sinv[k - 1], U[k - 1], G)  # S_k-1^-1 U_k-1
            matmul_into(U[k - 1].T, G, T)
            for i in range(q):
                for j in range(q):
                    Sk[i, j] = D[k, i, j] - T[i, j]
        if not (all_finite(Sk) and inverse_into(Sk, Sinv[k])):
            return Sinv, np.empty((0, q, q)), False
    copy2(Sinv[K - 1], diag[K - 1])
    for k in range(K - 2, -1, -1):
        matmul_into(Sinv[k], U[k], G)
        matmul_into(G, diag[k + 1], T)
        for i in range(q):
            for j in range(q):
                off[k, i, j] = -T[i, j]
        matmul_into(off[k], G.T, T)
        for i in range(q):
            for j in range(q):
                diag[k, i, j] = Sinv[k, i, j] - T[i, j]
    return diag, off, True


def _summed(flat: np.ndarray, values: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """An array of ``shape`` holding at each flat index of ``flat`` the sum of its ``values``,
    zero elsewhere: ``np.add.at(np.zeros(shape), unravelled flat, values)``, summed in the same
    order from 0 (the same bits), by ``np.bincount`` (about 10 x cheaper)."""
    size = int(np.prod(shape))
    return np.bincount(flat, weights=values, minlength=size)[:size].reshape(shape)


class BorderedBanded:
    """Solver of N dx = r for the drive: block tridiagonal in the epochs (blocks of q unknowns)
    with a border of g global unknowns. A = N[:m, :m] by banded Cholesky (LAPACK pbtrf, half
    bandwidth 2q - 1), the border by its Schur complement S = C - B' A^-1 B."""

    def __init__(self, N: sp.spmatrix, q: int, g: int, name: str = "adjustment"):
        m = N.shape[0] - g
        self.q, self.m = q, m
        kd = 2 * q - 1
        coo = sp.triu(N[:m, :m]).tocoo()
        if np.any(coo.col - coo.row > kd):
            raise NumericalError(f"{name}: normal matrix wider than its band")
        ab = np.zeros((kd + 1, m))
        ab[kd + coo.row - coo.col, coo.col] = coo.data
        self.A = N[:m, :m].tocsr()
        try:
            self.cb = cholesky_banded(ab)
        except np.linalg.LinAlgError:
            raise NumericalError(
                f"{name}: normal matrix not positive definite (an epoch, a clock or a "
                "calibration unknown that no observation or prior determines)"
            ) from None
        self.B = N[:m, m:].toarray()
        self.Y = cho_solve_banded((self.cb, False), self.B)
        self.S = N[m:, m:].toarray() - self.B.T @ self.Y
        self.Sinv = np.linalg.inv(self.S)

    def solve(self, r: np.ndarray) -> np.ndarray:
        m = self.m
        y1 = cho_solve_banded((self.cb, False), r[:m])
        x2 = self.Sinv @ (r[m:] - self.B.T @ y1)
        return np.concatenate([y1 - self.Y @ x2, x2])

    def _blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal (K, q, q) and upper off-diagonal (K - 1, q, q) blocks of A, in one pass
        over its non-zeros."""
        q, K = self.q, self.m // self.q
        coo = self.A.tocoo()
        row, col = coo.row.astype(np.int64), coo.col.astype(np.int64)
        bi, bj = row // q, col // q
        flat = (bi * q + row % q) * q + col % q  # (block, row, column) in a block
        on = bi == bj
        D = _summed(flat[on], coo.data[on], (K, q, q))
        up = bj == bi + 1
        U = _summed(flat[up], coo.data[up], (max(K - 1, 0), q, q))
        return D, U

    def inverse_blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The blocks of N^-1 that a row touching epochs k, k+1 and the border needs:
        diagonal (K, q, q), first off-diagonal Sigma_k,k+1 (K - 1, q, q), epoch-border
        (K, q, g) and border (g, g). Backward recursion of the block tridiagonal inverse
        (Sigma_k,k+1 = -S_k^-1 U_k Sigma_k+1,k+1), plus the border's share Y Sinv Y'."""
        q, K = self.q, self.m // self.q
        D, U = self._blocks()
        diag, off, ok = _block_tridiagonal_inverse(D, U)
        if not ok:
            raise NumericalError("selected inverse: a Schur complement block is singular")
        Yk = self.Y.reshape(K, q, -1)
        YS = Yk @ self.Sinv
        diag += np.einsum("kig,kjg->kij", YS, Yk)
        if K > 1:
            off += np.einsum("kig,kjg->kij", YS[:-1], Yk[1:])
        return diag, off, -YS, self.Sinv

    def leverages(self, J: sp.spmatrix) -> np.ndarray:
        """diag(J N^-1 J') for rows touching at most two consecutive epochs and the border
        (the hat-matrix diagonal of a whitened Jacobian J: 1 - redundancy number)."""
        q, K, g = self.q, self.m // self.q, self.S.shape[0]
        diag, off, cross, border = self.inverse_blocks()
        # local covariance of (epoch k, epoch k + 1, border) for every base epoch k
        kb = max(K - 1, 1)
        n_loc = 2 * q + g
        Sig = np.zeros((kb, n_loc, n_loc))
        Sig[:, :q, :q] = diag[:kb]
        Sig[:, -g:, -g:] = border
        Sig[:, :q, -g:] = cross[:kb]
        Sig[:, -g:, :q] = np.swapaxes(cross[:kb], 1, 2)
        if K > 1:
            Sig[:, q : 2 * q, q : 2 * q] = diag[1:]
            Sig[:, :q, q : 2 * q] = off
            Sig[:, q : 2 * q, :q] = np.swapaxes(off, 1, 2)
            Sig[:, q : 2 * q, -g:] = cross[1:]
            Sig[:, -g:, q : 2 * q] = np.swapaxes(cross[1:], 1, 2)
        J = J.tocoo()
        epoch_cols = J.col < self.m
        base = np.full(J.shape[0], K)
        np.minimum.at(base, J.row[epoch_cols], J.col[epoch_cols] // q)
        base = np.clip(np.where(base == K, 0, base), 0, kb - 1)
        local = np.where(J.col < self.m, J.col - base[J.row] * q, 2 * q + (J.col - self.m))
        if np.any((local < 0) | (local >= n_loc)):
            raise NumericalError("leverages: a row spans more than two consecutive epochs")
        Jl = _summed(J.row.astype(np.int64) * n_loc + local, J.data, (J.shape[0], n_loc))
        return np.einsum("ri,rij,rj->r", Jl, Sig[base], Jl)

    def block_covariances(self, idx: list[int]) -> np.ndarray:
        """Blocks (K, len(idx), len(idx)) of N^-1 for the unknowns ``idx`` of every epoch (the
        diagonal blocks of :meth:`inverse_blocks`, border share included)."""
        diag = self.inverse_blocks()[0]
        return diag[:, idx][:, :, idx]


@dataclass
class DriveGraph:
    """The observation equations of one drive (all arrays per epoch or per interval)."""

    ep: Epochs
    p: np.ndarray
    """(E, S) a priori weights of the pseudoranges [1/m^2]."""
    layout: Layout
    R: np.ndarray
    """ECEF-from-ENU rotation of the frame."""
    origin: np.ndarray
    """ECEF of the frame origin [m]."""
    lever: tuple[float, float]
    covered: np.ndarray
    """(E - 1,) intervals whose speed the odometer gives."""
    D: np.ndarray
    W: np.ndarray
    T: np.ndarray
    sig_pos: np.ndarray
    sig_th: np.ndarray
    sig_up: np.ndarray
    sig_clock: np.ndarray
    sig_drift: np.ndarray
    heading0: np.ndarray
    scale0: float
    bias0: float

    def __post_init__(self) -> None:
        self.vk, self.vs = np.nonzero(self.ep.valid)
        systems = self.ep.clock_col[self.ep.valid]
        self.absent = [j for j in range(self.layout.k) if not (systems == j).any()]

    def antenna_ecef(self, x: np.ndarray) -> np.ndarray:
        """(E, 3 + k) antenna ECEF positions and clocks at the unknowns ``x``."""
        L = self.layout
        off, _ = antenna_offset(x[L.col(3)], self.lever)
        pos = np.column_stack([x[L.col(0)], x[L.col(1)], x[L.col(2)]]) + off
        xs = np.empty((L.E, 3 + L.k))
        xs[:, :3] = self.origin + pos @ self.R.T
        xs[:, 3:] = x[L.clock_cols()]
        return xs

    def pseudorange_residuals(self, x: np.ndarray) -> np.ndarray:
        """Modelled - observed pseudoranges [m] of the valid ranges."""
        pred, _ = sat_geometry(self.ep, self.antenna_ecef(x))
        return (pred - self.ep.rho)[self.vk, self.vs]

    def linearise(self, x, wf, sig_scale: float, sig_bias: float, shift=0.0):
        """Whitened Jacobian J, whitened residuals and the raw pseudorange residuals at ``x``
        (pseudorange weight factors ``wf``, offsets ``shift`` [m] subtracted from the errors;
        the calibration priors with sigmas ``sig_scale``, ``sig_bias``)."""
        L, ep, vk, vs = self.layout, self.ep, self.vk, self.vs
        E = L.E
        rows = Rows()
        th = x[L.col(3)]
        _, doff = antenna_offset(th, self.lever)
        pred, A = sat_geometry(ep, self.antenna_ecef(x))
        a = (A[..., :3] @ self.R)[vk, vs]  # d rho / d (e, n, u)
        f = (pred - ep.rho)[vk, vs]
        rows.block(
            [*(L.col(j, vk) for j in range(4)), vk * L.q + 4 + ep.clock_col[vk, vs]],
            [a[:, 0], a[:, 1], a[:, 2], np.einsum("ri,ri->r", a, doff[vk]), 1.0],
            f + shift,
            np.sqrt(self.p[vk, vs] * wf),
        )
        k0, k1 = np.arange(E - 1), np.arange(1, E)
        sc, b, D, W, T = x[L.scale], x[L.bias], self.D, self.W, self.T
        phi = th[:-1] + 0.5 * (W - b * T)
        cp, sp_ = np.cos(phi), np.sin(phi)
        cal_cols = [L.scale, L.bias]
        # east and north: model s D u(phi), u = (cos, sin), du/dphi = (-sin, cos)
        for j, u, du in ((0, cp, -sp_), (1, sp_, cp)):
            rows.block(
                [L.col(j, k1), L.col(j, k0), L.col(3, k0), *cal_cols],
                [1.0, -1.0, -sc * D * du, -D * u, 0.5 * sc * D * du * T],
                x[L.col(j, k1)] - x[L.col(j, k0)] - sc * D * u,
                1.0 / self.sig_pos,
            )
        rows.block(
            [L.col(3, k1), L.col(3, k0), L.bias],
            [1.0, -1.0, T],
            wrap(th[1:] - th[:-1] - W + b * T),
            1.0 / self.sig_th,
        )
        rows.block(
            [L.col(2, k1), L.col(2, k0)],
            [1.0, -1.0],
            x[L.col(2, k1)] - x[L.col(2, k0)],
            1.0 / self.sig_up,
        )
        d0 = x[L.col(L.drift, k0)]
        for j in range(L.k):
            cj = 4 + j
            rows.block(
                [L.col(cj, k1), L.col(cj, k0), L.col(L.drift, k0)],
                [1.0, -1.0, -T],
                x[L.col(cj, k1)] - x[L.col(cj, k0)] - d0 * T,
                1.0 / self.sig_clock,
            )
        rows.block(
            [L.col(L.drift, k1), L.col(L.drift, k0)],
            [1.0, -1.0],
            x[L.col(L.drift, k1)] - d0,
            1.0 / self.sig_drift,
        )
        rows.block([L.col(3)], [1.0], wrap(th - self.heading0), 1.0 / HEADING_PRIOR)
        for j in self.absent:
            rows.block([L.col(4 + j)], [1.0], x[L.col(4 + j)], 1.0 / ABSENT_CLOCK_PRIOR)
        rows.block([L.scale], [1.0], np.array([sc - self.scale0]), 1.0 / sig_scale)
        rows.block([L.bias], [1.0], np.array([b - self.bias0]), 1.0 / sig_bias)
        J, fw = rows.system(L.n)
        return J, fw, f

    def start_clocks(self, x: np.ndarray) -> None:
        """Clock start values into ``x``: per epoch and system the median of rho - range at the
        start positions, interpolated where a system has no satellite; the drift from a
        straight-line fit of the clocks over time."""
        L, ep = self.layout, self.ep
        xs = self.antenna_ecef(x)
        xs[:, 3:] = 0.0
        pred, _ = sat_geometry(ep, xs)
        r = np.where(ep.valid, ep.rho - pred, np.nan)
        slopes = []
        for j in range(L.k):
            rj = np.where(ep.clock_col == j, r, np.nan)
            have = np.isfinite(rj).any(axis=1)
            if not have.any():
                continue
            med = np.nanmedian(rj[have], axis=1)
            x[L.col(4 + j)] = np.interp(ep.t, ep.t[have], med)
            if have.sum() >= 2:
                slopes.append(np.polyfit(ep.t[have], med, 1)[0])
        x[L.col(L.drift)] = float(np.median(slopes)) if slopes else 0.0
