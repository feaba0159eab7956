"""Simulations with known truth: GNSS + odometer drives (:mod:`tmmkit.simulate.drive`)."""
