"""The compiled RTS recursion (tmmkit.filters.rts.rts_steps) against the smoother equations in
numpy (module docstring of tmmkit.filters.rts), on random well-conditioned steps whose heading
differences cross +-pi, with and without the next window's first event."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.filters.rts import rts_backward
from tmmkit.motion.angles import wrap


def _spd(rng, k, n):
    A = rng.normal(size=(k, n, n))
    return A @ np.swapaxes(A, 1, 2) + n * np.eye(n)


def _steps(seed, K=300, n=7):
    """Filtered x, P, predictions x_pred, P_pred and cross-covariances C of K random events."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(K, n)) * 10.0
    x[:, 3] = rng.uniform(-np.pi, np.pi, K)  # a heading
    x_pred = x + rng.normal(size=(K, n))
    x_pred[:, 3] = wrap(x[:, 3] + rng.normal(size=K) * 2.0)  # differences across +-pi
    P, P_pred = _spd(rng, K, n), _spd(rng, K, n) * 2.0
    C = 0.3 * _spd(rng, K, n)
    return x, P, x_pred, P_pred, C


def _reference(x, P, xp, Pp, C, angle, after):
    """x_k|N = x_k + B_k (x_k+1|N - x_k+1|k), P_k|N = P_k + B_k (P_k+1|N - P_k+1|k) B_k',
    B_k = C_k+1 P_k+1|k^-1, in numpy, one step at a time."""
    K = x.shape[0]
    xs, Ps = x.copy(), P.copy()
    nxt = after if after is not None else (x[-1], P[-1], None, None, None)
    for k in range(K - 1 if after is None else K, 0, -1):
        xn, Pn = (xs[k], Ps[k]) if k < K else nxt[:2]
        xpn, Ppn, Cn = (xp[k], Pp[k], C[k]) if k < K else nxt[2:]
        B = Cn @ np.linalg.inv(Ppn)
        d = xn - xpn
        d[angle] = wrap(d[angle])
        xs[k - 1] = x[k - 1] + B @ d
        Pk = P[k - 1] + B @ (Pn - Ppn) @ B.T
        Ps[k - 1] = 0.5 * (Pk + Pk.T)
    xs[:, angle] = wrap(xs[:, angle])
    return xs, Ps


@pytest.mark.parametrize("with_after", [False, True])
def test_compiled_recursion_equals_the_equations(with_after):
    x, P, xp, Pp, C = _steps(4)
    angle = np.array([3])
    after = None
    if with_after:
        a = _steps(5, K=1)
        after = (a[0][0], a[1][0], a[2][0], a[3][0], a[4][0])
    xs, Ps = rts_backward(x, P, xp, Pp, C, angle, after)
    xr, Pr = _reference(x, P, xp, Pp, C, angle, after)
    # the same operations up to the order of the sums in the products (and inv against solve)
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-11)
    np.testing.assert_allclose(Ps, Pr, rtol=1e-11, atol=1e-11)
    np.testing.assert_array_equal(Ps, np.swapaxes(Ps, 1, 2))  # symmetric to the bit
    assert np.all((xs[:, 3] >= -np.pi) & (xs[:, 3] < np.pi))
    # some heading differences x_k+1|N - x_k+1|k crossed +-pi (the wrap mattered)
    assert np.any(np.abs(xr[1:, 3] - xp[1:, 3]) > np.pi)
    if not with_after:
        np.testing.assert_array_equal(xs[-1], x[-1])  # the last event is its own smoothed state
