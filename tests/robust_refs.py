"""The classic robust regression sets with their R robustbase / MASS reference results
(../shared/data/robust/NAME.csv and NAME.json; see the data README)."""

from __future__ import annotations

import json

import numpy as np

from tmmkit.io.tables import read_table

DATASETS = ["stackloss", "hbk", "starsCYG", "wood", "salinity", "coleman", "delivery", "aircraft",
            "NOxEmissions"]


def load(shared_data, name):
    """Design with the intercept column, response, and the R reference results of ``name``."""
    d = read_table(shared_data / "robust" / f"{name}.csv").data
    ref = json.loads((shared_data / "robust" / f"{name}.json").read_text())
    return np.column_stack([np.ones(len(d)), d[:, :-1]]), d[:, -1], ref
