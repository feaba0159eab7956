"""tmmkit: integrated Terrestrial Mobile Mapping surveys.

Areas (lower layers never import upper ones):

- :mod:`tmmkit.adjustment` — least squares (Gauss-Markov with reliability, Gauss-Helmert);
- :mod:`tmmkit.robust` — robust estimation and outlier detection;
- :mod:`tmmkit.io` — readers and writers;
- :mod:`tmmkit.cli` — the ``tmmkit`` command line tool.
"""

__version__ = "0.1.0"
