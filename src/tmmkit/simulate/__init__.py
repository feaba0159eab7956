"""Simulations with known truth.

- survey design by simulation (thesis 4.3, 4.6.1): :mod:`~tmmkit.simulate.scenario` (the TOML
  scenario), :mod:`~tmmkit.simulate.trajectory` and :mod:`~tmmkit.simulate.objects` (frames and
  object points), :mod:`~tmmkit.simulate.design` (tie points by collinearity),
  :mod:`~tmmkit.simulate.relor_batch` (the pairs' relative orientations),
  :mod:`~tmmkit.simulate.propagate` (chaining, Monte Carlo and linear propagation),
  :mod:`~tmmkit.simulate.sweep` and :mod:`~tmmkit.simulate.outputs` (design sweeps),
  :mod:`~tmmkit.simulate.thesis` (the thesis's four simulations),
  :mod:`~tmmkit.simulate.cleaning_bench` (the tie point cleaning scored);
- GNSS + odometer drives: :mod:`~tmmkit.simulate.drive`.
"""
