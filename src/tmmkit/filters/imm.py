"""Interacting multiple model filter and smoother (thesis 3.3.5; Blom & Bar-Shalom 1988,
Bar-Shalom, Li & Kirubarajan 2001 ch. 11; smoother after Kim 1994 / Helmick et al. 1995).

A bank of Gaussian filters (EKF, UKF, ...) with different motion models, switching by a Markov
chain with transition matrix Pi (Pi[i, j] = P(model j at k+1 | model i at k)). Per event:

1. interaction: mu_{i|j} = Pi_ij mu_i / c_j, c_j = sum_i Pi_ij mu_i; each model j starts from the
   mixture of all models' estimates converted into its own state (:func:`tmmkit.motion.convert`,
   states a model lacks taken from model j's own estimate; headings mixed by circular mean);
2. model-matched prediction and update;
3. model probabilities mu_j ~ c_j N(nu_j; 0, S_j), computed in logarithms (no underflow: FilterPy
   and others make the probabilities equal when every likelihood underflows);
4. combination into the output model (default: the model with most states).

Models may have different state vectors (CV with 4 states, CTRA with 6). The smoother (Kim
1994): smoothed model probabilities mu_i(k|N) = sum_j A_ij mu_j(k+1|N), A_ij = Pi_ij mu_i(k) /
c_j(k+1); for every pair (model i at k, model j at k+1) an RTS step with model j's dynamics from
model i's filtered estimate (converted to j's state) to model j's smoothed estimate at k+1,
converted back and mixed over j with weights ~ Pi_ij mu_j(k+1|N) / c_j(k+1); the output is the
combination with the smoothed model probabilities.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tmmkit.errors import InputError, NumericalError
from tmmkit.filters.events import MeasurementSequence
from tmmkit.filters.gaussian import GaussianFilter, check_prior
from tmmkit.filters.result import GATED, SKIPPED_NAN, FilterResult, allocate
from tmmkit.motion.angles import wrap
from tmmkit.motion.conversion import conversion_jacobian, convert

_LOG2PI = np.log(2.0 * np.pi)


def mix(xs, Ps, weights, models, dst, fill):
    """Mixture of estimates (xs[i], Ps[i]) of ``models[i]`` with ``weights``, in model ``dst``."""
    conv = [convert(x, P, mi, dst, fill) for x, P, mi in zip(xs, Ps, models, strict=True)]
    X = np.array([c[0] for c in conv])
    ang = np.array(dst.angle_indices, dtype=int)
    m = weights @ X
    if ang.size:
        m[ang] = np.arctan2(weights @ np.sin(X[:, ang]), weights @ np.cos(X[:, ang]))
    P = np.zeros((dst.dim, dst.dim))
    for wi, (xi, Pi) in zip(weights, conv, strict=True):
        d = xi - m
        if ang.size:
            d[ang] = wrap(d[ang])
        P += wi * (Pi + np.outer(d, d))
    return m, 0.5 * (P + P.T)


class IMM:
    """IMM over ``filters`` (Gaussian filters, any motion models) with transition matrix ``Pi``.

    ``mu0``: initial model probabilities (default uniform); ``output``: index of the filter whose
    model is the output state (default: the one with most states).
    """

    def __init__(
        self,
        filters: Sequence[GaussianFilter],
        Pi,
        mu0=None,
        output: int | None = None,
        smoother: str = "moment",
    ):
        if smoother not in ("moment", "kim"):
            raise InputError(f"IMM smoother: 'moment' or 'kim', got {smoother!r}")
        self.smoother = smoother
        self.filters = list(filters)
        M = len(self.filters)
        if M < 2:
            raise InputError("IMM: at least two filters are needed")
        for f in self.filters:
            if not isinstance(f, GaussianFilter):
                raise InputError(f"IMM: {f!r} is not a Gaussian filter (EKF, UKF, ...)")
        Pi = np.asarray(Pi, dtype=float)
        if Pi.shape != (M, M) or np.any(Pi < 0) or not np.allclose(Pi.sum(axis=1), 1.0):
            raise InputError(f"IMM: Pi must be a {M}x{M} row-stochastic matrix, got {Pi.tolist()}")
        self.Pi = Pi
        mu0 = np.full(M, 1.0 / M) if mu0 is None else np.asarray(mu0, dtype=float)
        if mu0.shape != (M,) or np.any(mu0 < 0) or not np.isclose(mu0.sum(), 1.0):
            raise InputError(f"IMM: mu0 must be {M} probabilities summing to 1, got {mu0}")
        self.mu0 = mu0
        self.models = [f.model for f in self.filters]
        self.output = (
            int(np.argmax([m.dim for m in self.models])) if output is None else int(output)
        )
        self.model = self.models[self.output]

    def _priors(self, x0, P0):
        if isinstance(x0, (list, tuple)):
            if len(x0) != len(self.filters) or len(P0) != len(self.filters):
                raise InputError("IMM: x0 and P0 lists need one entry per filter")
            return [check_prior(m, x, P) for m, x, P in zip(self.models, x0, P0, strict=True)]
        x0, P0 = check_prior(self.model, x0, P0)
        return [convert(x0, P0, self.model, m) for m in self.models]

    def run(
        self, measurements: MeasurementSequence, x0, P0, t0: float | None = None
    ) -> FilterResult:
        """Filter ``measurements``; x0, P0 in the output model (or one pair per filter)."""
        if not isinstance(measurements, MeasurementSequence):
            raise InputError("measurements: a MeasurementSequence is needed")
        seq = measurements
        priors = self._priors(x0, P0)
        xs = [p[0] for p in priors]
        Ps = [p[1] for p in priors]
        M, K = len(self.filters), len(seq)
        mu = self.mu0.copy()
        out = allocate(K, self.model.dim, seq.z.shape[1], cross=False)
        per = [allocate(K, m.dim, seq.z.shape[1]) for m in self.models]
        for d, m in zip(per, self.models, strict=True):
            d["x_mixed"] = np.empty((K, m.dim))
        cross_out = np.empty((K, self.model.dim, self.model.dim))
        mus = np.empty((K, M))
        cs = np.empty((K, M))
        repairs: list[tuple[int, str]] = []
        for f in self.filters:
            f.repairs = []
        bound = [[f.bind(mm) for mm in seq.models] for f in self.filters]
        t_prev = float(seq.t[0]) if t0 is None else float(t0)
        for k in range(K):
            dt = seq.t[k] - t_prev
            t_prev = seq.t[k]
            c = self.Pi.T @ mu
            c = np.maximum(c, 1e-300)
            W = (self.Pi * mu[:, None]) / c[None, :]  # W[i, j] = mu_{i|j}
            mixed = [
                mix(xs, Ps, W[:, j], self.models, self.models[j], (xs[j], Ps[j])) for j in range(M)
            ]
            loglik = np.zeros(M)
            for j, f in enumerate(self.filters):
                x0j, P0j = mixed[j]
                if dt > 0.0:
                    xp, Pp, C = f.predict(x0j, P0j, dt, k)
                else:
                    xp, Pp, C = x0j, P0j, P0j
                    f._sig = None
                d = per[j]
                d["x_pred"][k], d["P_pred"][k], d["cross"][k] = xp, Pp, C
                d["x_mixed"][k] = x0j
                if seq.valid[k]:
                    mm = bound[j][seq.kind[k]]
                    m = mm.dim
                    if f.needs_upcoming:
                        f._upcoming, f._upcoming_R = mm, seq.R[k, :m, :m]
                    x, P, nu, S, nis, st = f.update(xp, Pp, mm, seq.z[k, :m], seq.R[k, :m, :m], k)
                    sign, logdet = np.linalg.slogdet(S)
                    if sign <= 0:
                        raise NumericalError(
                            f"epoch {k}: innovation covariance of model {j} "
                            "is not positive definite"
                        )
                    loglik[j] = -0.5 * (nis + logdet + m * _LOG2PI) if st != GATED else -np.inf
                    d["innovation"][k, :m], d["S"][k, :m, :m], d["nis"][k] = nu, S, nis
                    d["status"][k] = st
                else:
                    x, P = xp, Pp
                    d["status"][k] = SKIPPED_NAN
                if f.angle.size:
                    x = x.copy()
                    x[f.angle] = wrap(x[f.angle])
                xs[j], Ps[j] = x, P
                d["x"][k], d["P"][k] = x, P
            if np.all(np.isneginf(loglik)):
                loglik[:] = 0.0
            lw = np.log(c) + loglik
            lw -= lw.max()
            mu = np.exp(lw)
            mu /= mu.sum()
            mus[k], cs[k] = mu, c
            o = self.output
            xo, Po = mix(xs, Ps, mu, self.models, self.model, (xs[o], Ps[o]))
            out["x"][k], out["P"][k] = xo, Po
            xpo, Ppo = mix(
                [d["x_pred"][k] for d in per],
                [d["P_pred"][k] for d in per],
                c,
                self.models,
                self.model,
                (per[o]["x_pred"][k], per[o]["P_pred"][k]),
            )
            out["x_pred"][k], out["P_pred"][k] = xpo, Ppo
            cross_out[k] = self._combined_cross(per, k, c, out["x"][k - 1] if k else xo, xpo)
            ko = per[o]
            out["innovation"][k], out["S"][k], out["nis"][k] = (
                ko["innovation"][k],
                ko["S"][k],
                ko["nis"][k],
            )
            out["status"][k] = ko["status"][k]
        for j, f in enumerate(self.filters):
            repairs.extend((k, f"model {j}: {what}") for k, what in f.repairs)
        out["cross"] = cross_out
        res = FilterResult(
            t=seq.t.copy(),
            kind=seq.kind.copy(),
            state_names=self.model.state_names,
            angle_mask=self.model.angle_mask,
            repairs=repairs,
            mode_probabilities=mus,
            extras={"per_model": per, "predicted_mode_probabilities": cs, "smoother": self.smooth},
            **out,
        )
        return res

    def _combined_cross(self, per, k, c, x_prev, xp_out):
        """cov(x_k-1|k-1, x_k|k-1) of the IMM mixture (moment matched, output state)."""
        ang = np.array(self.model.angle_indices, dtype=int)
        C = np.zeros((self.model.dim, self.model.dim))
        o = self.output
        for j, mj in enumerate(self.models):
            d = per[j]
            J0 = conversion_jacobian(d["x_mixed"][k], mj, self.model)
            J1 = conversion_jacobian(d["x_pred"][k], mj, self.model)
            a = (
                convert(
                    d["x_mixed"][k],
                    np.zeros((mj.dim, mj.dim)),
                    mj,
                    self.model,
                    (per[o]["x_mixed"][k], per[o]["P_pred"][k]),
                )[0]
                - x_prev
            )
            b = (
                convert(
                    d["x_pred"][k],
                    np.zeros((mj.dim, mj.dim)),
                    mj,
                    self.model,
                    (per[o]["x_pred"][k], per[o]["P_pred"][k]),
                )[0]
                - xp_out
            )
            if ang.size:
                a[ang] = wrap(a[ang])
                b[ang] = wrap(b[ang])
            C += c[j] * (J0 @ d["cross"][k] @ J1.T + np.outer(a, b))
        return C

    def smooth(self, result: FilterResult) -> FilterResult:
        """IMM smoother (``smoother`` = "moment" or "kim", see the module docstring)."""
        if self.smoother == "moment":
            return self._smooth_moment(result)
        return self._smooth_kim(result)

    def _smooth_moment(self, result: FilterResult) -> FilterResult:
        """RTS on the moment-matched IMM output; model probabilities smoothed as by Kim."""
        from tmmkit.filters.rts import rts_smooth

        rts_smooth(result)
        result.mode_probabilities_smooth = self._smooth_probabilities(result.mode_probabilities)
        return result

    def _smooth_probabilities(self, mus):
        mu_s = mus.copy()
        for k in range(mus.shape[0] - 2, -1, -1):
            c = np.maximum(self.Pi.T @ mus[k], 1e-300)
            A = (self.Pi * mus[k][:, None]) / c[None, :]
            mu_s[k] = A @ mu_s[k + 1]
            mu_s[k] /= mu_s[k].sum()
        return mu_s

    def _smooth_kim(self, result: FilterResult) -> FilterResult:
        """Kim (1994) smoother: per-model RTS passes mixed with backward probabilities."""
        per = result.extras["per_model"]
        mus = result.mode_probabilities
        M, K = len(self.filters), result.t.size
        dts = np.diff(result.t)
        xs_s = [d["x"].copy() for d in per]
        Ps_s = [d["P"].copy() for d in per]
        mu_s = mus.copy()
        for k in range(K - 2, -1, -1):
            dt = dts[k]
            mu_k = mus[k]
            c = np.maximum(self.Pi.T @ mu_k, 1e-300)
            # backward: A[i, j] = P(model i at k | model j at k+1, Z_k) = Pi_ij mu_i / c_j
            A = (self.Pi * mu_k[:, None]) / c[None, :]
            mu_s[k] = A @ mu_s[k + 1]
            mu_s[k] /= mu_s[k].sum()
            new = []
            for i in range(M):
                x, P = per[i]["x"][k], per[i]["P"][k]
                wj = A[i] * mu_s[k + 1]
                wj = wj / wj.sum() if wj.sum() > 0 else np.full(M, 1.0 / M)
                parts_x, parts_P = [], []
                for j, fj in enumerate(self.filters):
                    # the regime of the step k -> k+1 is the model at k+1 (Kim 1994)
                    xj, Pj = convert(
                        x, P, self.models[i], self.models[j], (per[j]["x"][k], per[j]["P"][k])
                    )
                    if dt > 0.0:
                        xp, Pp, C = fj.predict(xj, Pj, dt, k)
                    else:
                        xp, Pp, C = xj, Pj, Pj
                    try:
                        B = np.linalg.solve(Pp, C.T).T
                    except np.linalg.LinAlgError:
                        raise NumericalError(f"IMM smoother: singular prediction at {k}") from None
                    d = xs_s[j][k + 1] - xp
                    if fj.angle.size:
                        d[fj.angle] = wrap(d[fj.angle])
                    xn = xj + B @ d
                    Pn = Pj + B @ (Ps_s[j][k + 1] - Pp) @ B.T
                    xb, Pb = convert(xn, 0.5 * (Pn + Pn.T), self.models[j], self.models[i], (x, P))
                    parts_x.append(xb)
                    parts_P.append(Pb)
                new.append(mix(parts_x, parts_P, wj, [self.models[i]] * M, self.models[i], None))
            for i in range(M):
                xs_s[i][k], Ps_s[i][k] = new[i]
        xo = np.empty_like(result.x)
        Po = np.empty_like(result.P)
        o = self.output
        for k in range(K):
            xo[k], Po[k] = mix(
                [xs_s[j][k] for j in range(M)],
                [Ps_s[j][k] for j in range(M)],
                mu_s[k],
                self.models,
                self.model,
                (xs_s[o][k], Ps_s[o][k]),
            )
        result.x_smooth, result.P_smooth = xo, Po
        result.mode_probabilities_smooth = mu_s
        result.extras["per_model_smooth"] = (xs_s, Ps_s)
        return result
