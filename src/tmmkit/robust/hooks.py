"""Hooks that let RANSAC and the Forward Search work on a model other than the linear y = A x.

The engines of :mod:`tmmkit.robust.ransac` and :mod:`tmmkit.robust.forward_search` are written
for y = A x + e (A: m x n, whitened by the a priori weights). A nonlinear model (the coplanarity
condition of relative orientation, :mod:`tmmkit.photo.cleaning`) gives them the same design
through a linearisation and adds what the linear model does not know:

- ``linearise(x) -> (A, y)``: the whitened design and observations of the model linearised at
  the parameters x, written so that least squares on them gives the Gauss-Newton estimate itself
  (not an increment): for conditions g(x) with g(x') ~ g(x) + A (x' - x), y = A x - g(x). The
  Forward Search re-linearises at the current subset's estimate every ``relinearise_every`` steps
  and once more at the stop (the final classification is on the model at its final estimate).
- ``fit(units) -> x``: the estimate on a set of units (a boolean mask); RANSAC's refit on a
  consensus set (the linear default is least squares on the whitened rows).
- ``distances(x) -> d``: the distance of every unit to the model x (m,), in the units of RANSAC's
  threshold (the linear default: |y - A x| or the chosen distance).
- ``is_model_valid(x, units) -> bool``: a fit that fails it is no candidate (scikit-learn's
  ``RANSACRegressor(is_model_valid=...)``); ``units`` are the indices the fit came from.
- ``unit_valid(x) -> mask``: the units admissible under the model x (m,); a unit that is not is an
  outlier whatever its residual (cheirality: a tie point behind either camera). RANSAC removes
  such units from every consensus set; the Forward Search runs over the units admissible under
  its start and flags those no longer admissible under its final estimate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from tmmkit.errors import InputError

RELINEARISE_EVERY = 10
"""Steps of the Forward Search between two linearisations of a nonlinear model."""


@dataclass(frozen=True)
class ModelHooks:
    """The model-specific callbacks of RANSAC and the Forward Search (module docstring)."""

    linearise: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    fit: Callable[[np.ndarray], np.ndarray] | None = None
    distances: Callable[[np.ndarray], np.ndarray] | None = None
    is_model_valid: Callable[[np.ndarray, np.ndarray], bool] | None = None
    unit_valid: Callable[[np.ndarray], np.ndarray] | None = None
    relinearise_every: int = RELINEARISE_EVERY

    def valid_units(self, x: np.ndarray, m: int) -> np.ndarray:
        """``unit_valid(x)`` as a boolean mask of length m (all True without the hook)."""
        if self.unit_valid is None:
            return np.ones(m, dtype=bool)
        ok = np.asarray(self.unit_valid(x), dtype=bool)
        if ok.shape != (m,):
            raise InputError(f"unit_valid must return {m} booleans, got shape {ok.shape}")
        return ok

    def model_valid(self, x: np.ndarray, units: np.ndarray) -> bool:
        """``is_model_valid(x, units)`` (True without the hook)."""
        return True if self.is_model_valid is None else bool(self.is_model_valid(x, units))

    def on_rows(self, rows: np.ndarray, m: int) -> ModelHooks:
        """These hooks for the model restricted to the units ``rows`` (sorted 0-based indices
        into m): what they return is restricted to those units, what they are given (a mask or
        indices of units) is renumbered from them."""
        lin, fit, dist, model_ok = self.linearise, self.fit, self.distances, self.is_model_valid

        def full_mask(mask: np.ndarray) -> np.ndarray:
            out = np.zeros(m, dtype=bool)
            out[rows] = mask
            return out

        return replace(
            self,
            linearise=None if lin is None else lambda x: tuple(a[rows] for a in lin(x)),
            fit=None if fit is None else lambda mask: fit(full_mask(mask)),
            distances=None if dist is None else lambda x: np.asarray(dist(x))[rows],
            is_model_valid=None if model_ok is None else lambda x, units: model_ok(x, rows[units]),
            unit_valid=None if self.unit_valid is None else lambda x: self.valid_units(x, m)[rows],
        )


NO_HOOKS = ModelHooks()
"""The linear model y = A x: no callbacks."""
