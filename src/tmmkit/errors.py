"""Exceptions shared by every tmmkit layer.

The command line turns a :class:`TmmkitError` into a one-line message and a non-zero exit code;
anything else is a bug.
"""


class TmmkitError(Exception):
    """Base class of the errors tmmkit reports to its users."""


class InputError(TmmkitError, ValueError):
    """Bad input: a file, a line, a column or a parameter that is not what was expected."""


class NumericalError(TmmkitError, ArithmeticError):
    """Numerical trouble that cannot be handled: a singular normal matrix, no convergence."""


class SingularMatrixError(NumericalError):
    """A normal (or covariance) matrix is singular or too ill-conditioned to invert."""


class RankDeficientError(InputError, SingularMatrixError):
    """The design itself does not determine the unknowns (a datum defect, a repeated column):
    bad input (exit 2), and a singular normal matrix for code that catches numerical errors."""
