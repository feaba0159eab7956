"""Least-squares adjustment: the Gauss-Markov model with reliability and the Gauss-Helmert model."""

from tmmkit.adjustment.gauss_helmert import GaussHelmertResult, gauss_helmert
from tmmkit.adjustment.gauss_markov import LSResult, least_squares, solve_normal
from tmmkit.adjustment.reliability import delta0, mdb, w_test_critical

__all__ = [
    "GaussHelmertResult",
    "LSResult",
    "delta0",
    "gauss_helmert",
    "least_squares",
    "mdb",
    "solve_normal",
    "w_test_critical",
]
