"""A rank-deficient design is bad input (exit 2, as docs/robust.md lists it), not numerical
trouble: the message names the rank."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit import data
from tmmkit.cli.main import main
from tmmkit.errors import InputError, RankDeficientError, SingularMatrixError
from tmmkit.robust import fit


def test_levelling_network_without_a_datum_is_exit_2(tmp_path, capsys):
    A, cases = data.levelling_network()
    # heights only from differences: drop the four rows that tie each point to the datum
    A2 = np.vstack([A[4:], -A[4:]])[:, :4]
    pa, py = tmp_path / "A.csv", tmp_path / "y.csv"
    np.savetxt(pa, A2, delimiter=",", header="H1,H2,H3,H4", comments="")
    np.savetxt(py, np.r_[cases["no_outlier"][4:], -cases["no_outlier"][4:]], header="dh",
               comments="")
    for method in ("ls", "huber", "lts"):
        code = main(["robust", "fit", "--design", str(pa), "--obs", str(py), "--method", method])
        err = capsys.readouterr().err
        assert code == 2, method
        assert "rank-deficient (rank 3 < 4 unknowns" in err and len(err.strip().splitlines()) == 1


def test_rank_deficient_error_is_both_kinds():
    A = np.column_stack([np.ones(6), np.arange(6.0), 2 * np.arange(6.0)])
    with pytest.raises(RankDeficientError) as info:
        fit(A, np.arange(6.0), "huber")
    assert isinstance(info.value, InputError) and isinstance(info.value, SingularMatrixError)
