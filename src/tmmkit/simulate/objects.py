"""Object points on the facades, in the ground frame (thesis 4.3.1, Fig 65-71).

A facade point is given by (u, z, e): u the arc length along the facade's mean surface [m],
z the height above the road [m], e the offset from the mean surface towards the camera's far
side [m] (relief: windows, sills, balconies; |e| <= relief_m / 2, so points differ by up to
relief_m). The mean surface runs beside the trajectory at the distance
d(s) = H + (s - L/2) tan(divergence) (H at the middle: the trajectory diverges from the facade
plane by divergence_deg), on the camera's side:

    X(s, z, e) = p(s) + side n(s) (d(s) + e) + z e_Z,    s = u / (1 - k side H).

Distributions, each point with a priority (lower: chosen first as a tie point, so consecutive
pairs share their best points as a feature matcher's strongest responses would):

- ``grid``: a regular lattice of grid_step_m along and up, the offset cycling over
  (-relief/2, 0, +relief/2) (Fig 65, the most optimistic case); priority random;
- ``halton``: a scrambled Halton sequence (Halton 1964; scipy.stats.qmc) over (u, z, e) at
  density_per_m2; priority the sequence index, so the points chosen in any overlap are the
  first of a low-discrepancy sequence (Fig 68);
- ``bands``: buildings of modules (Fig 69-71): buildings alternate the module width base_width_m
  and its half, each of modules_per_building modules; their number of floors is drawn (seeded)
  between 2 x mean - max and max height so the mean height is mean_height_m; each module has
  windows_per_module windows per floor (a door in place of the first window on the ground
  floor); points at the window and door corners (recessed by relief/2), the ends of the sills
  (protruding by relief/2) and the building corners, plus points_per_vertex points scattered
  within vertex_radius_m of each vertex; priority random.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from tmmkit.simulate.scenario import Bands, Scenario
from tmmkit.simulate.trajectory import arc_factor, path_of


@dataclass(frozen=True)
class ObjectPoints:
    X: np.ndarray
    """(m, 3) ground coordinates [m]."""
    s: np.ndarray
    """(m,) trajectory arc length each point stands beside [m] (sorted ascending)."""
    priority: np.ndarray
    """(m,) order of choice as a tie point (lower first)."""


def facade_points(sc: Scenario, u: np.ndarray, z: np.ndarray, e: np.ndarray,
                  u0: float) -> tuple[np.ndarray, np.ndarray]:
    """Ground coordinates (m, 3) and trajectory arc lengths of facade points (u from u0)."""
    path = path_of(sc)
    H = sc.facade.distance_m
    s = u0 + u / arc_factor(path, H)
    L = sc.trajectory.length_m
    d = H + (s - L / 2) * math.tan(math.radians(sc.trajectory.divergence_deg))
    _, n, _ = path.axes(s)
    X = path.position(s) + path.side * n * (d + e)[:, None]
    X[:, 2] += z
    return X, s


def object_points(sc: Scenario, margin: float) -> ObjectPoints:
    """The object points of the scenario's distribution over the trajectory +- margin [m]."""
    path = path_of(sc)
    f = arc_factor(path, sc.facade.distance_m)
    length = (sc.trajectory.length_m + 2 * margin) * f
    rng = np.random.default_rng(np.random.SeedSequence([sc.seed, 0x0B]))
    kind = sc.distribution.kind
    if kind == "halton":
        u, z, e, prio = _halton(sc, length)
    elif kind == "grid":
        u, z, e = _grid(sc, length)
        prio = rng.permutation(len(u))
    else:
        u, z, e = _bands(sc.distribution.bands, sc.facade.relief_m, length, rng)
        prio = rng.permutation(len(u))
    X, s = facade_points(sc, u, z, e, -margin)
    order = np.argsort(s, kind="stable")
    return ObjectPoints(X[order], s[order], np.asarray(prio)[order])


def _halton(sc: Scenario, length: float):
    height, relief = sc.facade.height_m, sc.facade.relief_m
    n = max(1, round(sc.distribution.density_per_m2 * length * height))
    h = qmc.Halton(d=3, scramble=True, seed=np.random.default_rng(sc.seed)).random(n)
    return h[:, 0] * length, h[:, 1] * height, (h[:, 2] - 0.5) * relief, np.arange(n)


def _grid(sc: Scenario, length: float):
    step, relief = sc.distribution.grid_step_m, sc.facade.relief_m
    iu = np.arange(int(length / step) + 1)
    iz = np.arange(int(sc.facade.height_m / step)) + 0.5
    U, Z = np.meshgrid(iu, iz, indexing="ij")
    layer = (U + np.floor(Z)).astype(int) % 3 - 1
    return U.ravel() * step, Z.ravel() * step, layer.ravel() * relief / 2


def building_heights(b: Bands, n: int, rng: np.random.Generator) -> np.ndarray:
    """Numbers of floors of n buildings: uniform between 2 mean - max and max (in floors)."""
    hi = max(1, int(b.max_height_m // b.floor_height_m))
    lo = min(hi, max(1, round(2 * b.mean_height_m / b.floor_height_m - hi)))
    return rng.integers(lo, hi + 1, n)


def _bands(b: Bands, relief: float, length: float, rng: np.random.Generator):
    verts: list[tuple[float, float, float]] = []
    u0, k = 0.0, 0
    floors = building_heights(b, int(length / (b.base_width_m / 2)) + 2, rng)
    while u0 < length:
        w = b.base_width_m if k % 2 == 0 else b.base_width_m / 2
        nf = int(floors[k])
        top = nf * b.floor_height_m
        verts += [(u0, 0.0, 0.0), (u0, top, 0.0)]
        for m in range(b.modules_per_building):
            m0 = u0 + m * w
            for fl in range(nf):
                z0 = fl * b.floor_height_m
                n_open = b.windows_per_module
                for j in range(n_open):
                    c = m0 + (j + 0.5) * w / n_open if n_open else m0 + w / 2
                    if fl == 0 and j == 0:  # the door
                        hw, zb, zt = b.door_width_m / 2, z0, z0 + b.door_height_m
                        verts += [(c - hw, zb, -relief / 2), (c + hw, zb, -relief / 2),
                                  (c - hw, zt, -relief / 2), (c + hw, zt, -relief / 2)]
                        continue
                    hw = b.window_width_m / 2
                    zb, zt = z0 + b.sill_height_m, z0 + b.sill_height_m + b.window_height_m
                    verts += [(c - hw, zb, -relief / 2), (c + hw, zb, -relief / 2),
                              (c - hw, zt, -relief / 2), (c + hw, zt, -relief / 2),
                              (c - hw - 0.1, zb - 0.05, relief / 2),
                              (c + hw + 0.1, zb - 0.05, relief / 2)]
        u0 += b.modules_per_building * w
        k += 1
    V = np.array(verts)
    V = V[V[:, 0] <= length]
    extra = b.points_per_vertex
    if extra and b.vertex_radius_m > 0:
        r = b.vertex_radius_m * np.sqrt(rng.uniform(0, 1, (len(V), extra)))
        a = rng.uniform(0, 2 * np.pi, (len(V), extra))
        E = np.repeat(V[:, None, :], extra, axis=1)
        E[..., 0] += r * np.cos(a)
        E[..., 1] = np.maximum(E[..., 1] + r * np.sin(a), 0.0)
        V = np.vstack([V, E.reshape(-1, 3)])
    return V[:, 0], V[:, 1], V[:, 2]
