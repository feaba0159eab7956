"""Error propagation along the trajectory by chaining the pairwise relative orientations
(thesis 4.3.2, 4.6.1; Tab 21-32).

Chaining (ground frame of :mod:`tmmkit.simulate.trajectory`): starting from the true pose of the
first frame, R_{k+1} = R_k R^_k and O_{k+1} = O_k + R_k b^_k, with R^_k, b^_k = (bx, by^, bz^)
the estimated relative orientation of pair k and bx its true value (the scale, i.e. the
along-track spacing, is taken as known, as in the thesis).

Errors at a frame, in the axes of its true camera frame, as the photogrammetric tables of the
thesis give them (Tab 21-32): the attitude error rho = log(R_true' R_est) split into roll
(omega, about camera x: the direction of travel), pitch (phi, about camera y: the vertical, so
this is the heading error of the vehicle) and yaw (kappa, about camera z: the optical axis,
horizontal across the track) [deg]; the position error R_true' (O_est - O_true) split into
along (x), DIR_Y (y: vertical) and DIR_Z (z: horizontal across the track) [m]. (The thesis's
ranking, pitch worst and yaw best, and its DIR_Z growing with its pitch, fit this reading of
its labels.) The propagated error epsilon of a component is its standard deviation.

- Monte Carlo: N runs, each with its own noise (run r seeded by SeedSequence(seed,
  spawn_key=(r,))), batched; epsilon = the sample standard deviation over the runs.
- Linear: the chaining linearised at the truth. With alpha_q = U_q d(omega, phi, kappa)_q (U_q =
  [e_x, Rx(omega) e_y, R e_z]) the rotation error of pair q in its first frame,
  eps_m = sum_{q<m} R_q alpha_q and dO_m = sum_{q<m} (R_q [e_y, e_z] d(by, bz)_q
  - [O_m - O_{q+1}]x R_q alpha_q); with dx_q = S_q dl_q (the Gauss-Helmert sensitivity) and the
  image observations shared by consecutive pairs, Sigma = sigma^2 J J'.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tmmkit.errors import NumericalError
from tmmkit.simulate.design import Design
from tmmkit.simulate.relor_batch import adjust_batch, opk_matrices, skew

COMPONENTS = ("roll", "pitch", "yaw", "along", "dir_y", "dir_z")
"""The error components (module docstring): camera-frame axes x, y, z of the attitude, then of
the position."""
UNITS = ("deg", "deg", "deg", "m", "m", "m")
CHUNK_OBSERVATIONS = 2_000_000
"""Tie point rows adjusted in one batch (memory: about 1 kB each)."""
WRONG_MATCH_PX = (8.0, 60.0)
"""[px] Range of the offset of a wrong match (near misses, as repeated windows give)."""


@dataclass
class Propagation:
    method: str
    """"monte-carlo" or "linear"."""
    s: np.ndarray
    """(N,) arc length of the frames [m]."""
    sigma: np.ndarray
    """(N, 6) propagated error of COMPONENTS at each frame (deg, m); row 0 is 0."""
    runs: int = 0
    converged: float = 1.0
    """Fraction of the pairs' adjustments that converged (Monte Carlo)."""

    @property
    def end(self) -> dict[str, float]:
        return dict(zip(COMPONENTS, self.sigma[-1].tolist(), strict=True))


def camera_axes(design: Design) -> np.ndarray:
    """(N, 3, 3) rows: the true camera axes x, y, z of each frame in the ground frame."""
    return design.poses.R.transpose(0, 2, 1)


def rotation_vectors(R: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors (axis x angle [rad]) of rotation matrices (..., 3, 3)."""
    s = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                        R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    sn = np.linalg.norm(s, axis=-1)
    cs = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(sn, cs)
    f = np.where(sn > 1e-15, theta / np.where(sn > 1e-15, sn, 1.0), 1.0)
    return s * f[..., None]


def chain(design: Design, x: np.ndarray) -> np.ndarray:
    """Errors (runs, N, 6) of the chained trajectory for estimated pairs x (runs, P, 5)."""
    runs, P, _ = x.shape
    Rrel = opk_matrices(x.reshape(-1, 5)[:, 2:]).reshape(runs, P, 3, 3)
    b = np.concatenate([np.broadcast_to(design.b_rel[:, :1], (runs, P, 1)), x[..., :2]], -1)
    Rt, Ot = design.poses.R, design.poses.O
    R = np.empty((runs, P + 1, 3, 3))
    O = np.empty((runs, P + 1, 3))
    R[:, 0], O[:, 0] = Rt[0], Ot[0]
    for k in range(P):
        O[:, k + 1] = O[:, k] + np.einsum("rij,rj->ri", R[:, k], b[:, k])
        R[:, k + 1] = R[:, k] @ Rrel[:, k]
    att = np.degrees(rotation_vectors(np.einsum("kji,rkjl->rkil", Rt, R)))  # camera frame
    pos = np.einsum("kij,rkj->rki", camera_axes(design), O - Ot)
    return np.concatenate([att, pos], axis=-1)


def run_seeds(seed: int, runs: int, first: int = 0) -> list[np.random.Generator]:
    """One generator per Monte Carlo run, independent of how runs are batched or where."""
    return [np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(r,)))
            for r in range(first, first + runs)]


def noisy_pairs(design: Design, rngs: list[np.random.Generator]) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """(runs, P, n, 4) noisy pair observations and (runs, P, n) the wrong matches: noise per
    image observation (shared by the two pairs of a frame), then the scenario's gross error
    rate of the tie points get frame-2 coordinates off by WRONG_MATCH_PX in a random direction."""
    sv = design.scenario.survey
    obs = np.stack([design.obs_true + rng.normal(0.0, sv.tp_sigma_px, design.obs_true.shape)
                    for rng in rngs])
    l = design.pair_observations(obs)
    wrong = np.zeros(l.shape[:3], dtype=bool)
    if sv.gross_error_rate > 0:
        for r, rng in enumerate(rngs):
            bad = wrong[r] = rng.random(l.shape[1:3]) < sv.gross_error_rate
            k = int(bad.sum())
            ang = rng.uniform(0, 2 * np.pi, k)
            rad = rng.uniform(*WRONG_MATCH_PX, k)
            l[r, bad, 2] += rad * np.cos(ang)
            l[r, bad, 3] += rad * np.sin(ang)
    return l, wrong


def estimate_runs(design: Design, seed: int, runs: int, first: int = 0) -> tuple[np.ndarray,
                                                                                  np.ndarray]:
    """Estimated pairs (runs, P, 5) and their convergence flags for runs first..first+runs."""
    P, n = design.pair_obs.shape[:2]
    per = max(1, CHUNK_OBSERVATIONS // (P * n))
    x0 = design.x_true()
    xs, conv = [], []
    sigma = design.scenario.survey.tp_sigma_px
    for a in range(0, runs, per):
        m = min(per, runs - a)
        l = noisy_pairs(design, run_seeds(seed, m, first + a))[0].reshape(m * P, n, 4)
        res = adjust_batch(l, design.c, np.tile(design.b_rel[:, 0], m), np.tile(x0, (m, 1)),
                           sigma)
        xs.append(res.x.reshape(m, P, 5))
        conv.append(res.converged.reshape(m, P))
    return np.concatenate(xs), np.concatenate(conv)


def monte_carlo(design: Design, runs: int, seed: int = 0) -> Propagation:
    """The propagated errors by Monte Carlo (module docstring)."""
    if runs < 2:
        raise NumericalError("Monte Carlo needs at least 2 runs")
    x, conv = estimate_runs(design, seed, runs)
    err = chain(design, x)
    ok = np.all(np.isfinite(err.reshape(runs, -1)), axis=1)
    if ok.sum() < 2:
        raise NumericalError("Monte Carlo: the relative orientations did not converge")
    return Propagation("monte-carlo", design.poses.s, np.std(err[ok], axis=0, ddof=1), runs,
                       float(conv.mean()))


def linear_jacobians(design: Design) -> tuple[np.ndarray, np.ndarray]:
    """Sensitivities S (P, 5, n, 4) = dx/dl of the pairs at the truth, and the chain blocks
    G (P, 6, 5): rows 0-2 the ground-frame rotation error R_q U_q, rows 3-5 the position error
    R_q [e_y, e_z] of the base components, per unit of x_q (the lever term of the rotation
    depends on the frame the errors are wanted at: :func:`linear` adds it)."""
    P = len(design.pair_obs)
    x0 = design.x_true()
    l = design.pair_observations(design.obs_true)
    res = adjust_batch(l, design.c, design.b_rel[:, 0], x0, design.scenario.survey.tp_sigma_px,
                       sensitivity=True)
    Rq = design.poses.R[:-1]
    om = x0[:, 2]
    Rr = opk_matrices(x0[:, 2:])
    U = np.zeros((P, 3, 3))
    U[:, 0, 0] = 1.0
    U[:, 1, 1], U[:, 2, 1] = np.cos(om), np.sin(om)
    U[:, :, 2] = Rr[:, :, 2]
    rot = np.zeros((P, 3, 5))
    rot[:, :, 2:] = Rq @ U  # ground-frame rotation error per d(omega, phi, kappa)
    base = np.zeros((P, 3, 5))
    base[:, :, 0], base[:, :, 1] = Rq[:, :, 1], Rq[:, :, 2]  # R_q e_y, R_q e_z
    return res.sensitivity, np.concatenate([rot, base], axis=1)


def linear(design: Design, frames: np.ndarray | None = None) -> Propagation:
    """The propagated errors by linear covariance propagation (module docstring), at the given
    frames (default: every frame)."""
    S, G = linear_jacobians(design)
    P = len(design.pair_obs)
    O = design.poses.O
    V = camera_axes(design)
    sigma = design.scenario.survey.tp_sigma_px
    N = P + 1
    frames = np.arange(N) if frames is None else np.asarray(frames)
    n_obs = len(design.obs_true)
    out = np.zeros((N, 6))
    cols = ((design.pair_obs[..., 0], 0), (design.pair_obs[..., 0], 1),
            (design.pair_obs[..., 1], 0), (design.pair_obs[..., 1], 1))
    for m in frames:
        if m == 0:
            continue
        q = np.arange(m)
        lever = skew(O[m] - O[q + 1])  # (m, 3, 3): position error from the rotation error
        Gm = np.concatenate([V[m] @ G[q, :3], V[m] @ (G[q, 3:] - lever @ G[q, :3])], axis=1)
        Jq = np.einsum("qik,qknc->qnci", Gm, S[q])  # (m, n, 4, 6)
        J = np.zeros((n_obs, 2, 6))
        for c, (o, xy) in enumerate(cols):
            np.add.at(J, (o[q].ravel(), xy), Jq[:, :, c].reshape(-1, 6))
        J = J.reshape(-1, 6)
        sd = sigma * np.sqrt(np.einsum("oi,oi->i", J, J))
        sd[:3] = np.degrees(sd[:3])
        out[m] = sd
    sel = np.zeros(N, dtype=bool)
    sel[frames] = True
    sel[0] = True
    return Propagation("linear", design.poses.s[sel], out[sel])
