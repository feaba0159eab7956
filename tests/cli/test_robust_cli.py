"""`tmmkit robust ...` end to end: outputs, JSON keys, and one-line errors for bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tmmkit import data
from tmmkit.cli.main import main


@pytest.fixture
def network(tmp_path):
    A, cases = data.levelling_network()
    pa, py, ps = tmp_path / "A.csv", tmp_path / "y.csv", tmp_path / "s.csv"
    np.savetxt(pa, A, delimiter=",", header="H1,H2,H3,H4", comments="")
    np.savetxt(py, cases["one_outlier"], header="dh", comments="")
    np.savetxt(ps, np.full(9, 0.01), header="sigma", comments="")
    return pa, py, ps


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_ls_on_a_network_prints_reliability_and_writes_json(capsys, network, tmp_path):
    pa, py, ps = network
    out_json = tmp_path / "ls.json"
    code, out, err = run(
        capsys,
        "robust",
        "fit",
        "--design",
        pa,
        "--obs",
        py,
        "--sigma",
        ps,
        "--method",
        "ls",
        "--json",
        out_json,
    )
    assert code == 0, err
    assert "reliability" in out and "MDB" in out and "r_i" in out
    d = json.loads(out_json.read_text())
    for key in ("method", "params", "scale", "weights", "residuals", "outliers"):
        assert key in d
    assert d["method"] == "ls" and len(d["params"]) == 4
    assert d["outliers"][0] == 0  # the gross error in observation 1 (0-based 0)
    assert sum(d["details"]["redundancy_numbers"]) == pytest.approx(5.0)


def test_regression_csv_adds_intercept_and_picks_response(capsys, tmp_path):
    src = data.path("robust", "stackloss.csv")
    out_json = tmp_path / "o.json"
    code, _, err = run(capsys, "robust", "fit", src, "--method", "ls", "--json", out_json)
    assert code == 0, err
    d = json.loads(out_json.read_text())
    # Least squares on stackloss (R lm): intercept first.
    np.testing.assert_allclose(
        d["params"], [-39.9196744, 0.7156402, 1.2952861, -0.1521225], rtol=1e-6
    )
    assert d["param_names"][0] == "(Intercept)"
    code, _, err = run(
        capsys, "robust", "fit", src, "--method", "ls", "--response", "Air.Flow", "--json", out_json
    )
    assert code == 0, err
    assert json.loads(out_json.read_text())["param_names"] == [
        "(Intercept)",
        "Water.Temp",
        "Acid.Conc.",
        "y",
    ]


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("a,b,y\n1,2,3\n4,x,6\n7,8,9\n", "line 3, column 'b': 'x' is not a number"),
        ("a,b,y\n1,2,3\n4,nan,6\n7,8,9\n", "line 3, column 'b': 'nan' is not finite"),
        ("a,b,y\n1,2,3\n4,5\n", "line 3: 2 values, expected 3"),
        ("a,y\n1,3\n", "fewer observations (1) than unknowns (2)"),
        ("a,b,y\n1,2,3\n2,4,5\n3,6,7\n4,8,9\n", "rank-deficient (rank 2 < 3 unknowns"),
    ],
)
def test_bad_csv_gets_one_line_error(capsys, tmp_path, content, expected):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    code, out, err = run(capsys, "robust", "fit", f, "--method", "ls")
    assert code == 2
    assert expected in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err + out


def test_unknown_method_and_missing_file(capsys, tmp_path):
    code, _, err = run(
        capsys, "robust", "fit", data.path("robust", "stackloss.csv"), "--method", "nope"
    )
    assert code == 2 and "unknown method 'nope'" in err and len(err.strip().splitlines()) == 1
    code, _, err = run(capsys, "robust", "fit", tmp_path / "missing.csv")
    assert code == 2 and "missing.csv" in err


def test_option_the_method_does_not_take(capsys):
    code, _, err = run(
        capsys,
        "robust",
        "fit",
        data.path("robust", "stackloss.csv"),
        "--method",
        "ls",
        "--tuning",
        "2",
    )
    assert code == 2 and "has no option 'tuning'" in err


def test_help_has_examples(capsys):
    for cmd in (
        ["--help"],
        ["robust", "--help"],
        ["robust", "fit", "--help"],
        ["robust", "compare", "--help"],
        ["robust", "forward-search", "--help"],
        ["demo", "--help"],
    ):
        code, out, _ = run(capsys, *cmd)
        assert code == 0
        assert "Example" in out, cmd


def test_h_outside_its_bounds_and_scale_kind_mismatch(capsys):
    src = data.path("robust", "stackloss.csv")
    code, _, err = run(capsys, "robust", "fit", src, "--method", "lts", "--h", "5")
    assert code == 2 and "h = 5 is outside the bounds" in err and len(err.strip().splitlines()) == 1
    code, _, err = run(capsys, "robust", "fit", src, "--method", "ransac", "--scale", "mad")
    assert code == 2 and "takes scale as a number" in err


def test_lts_json_has_h_and_objective(capsys, tmp_path):
    out = tmp_path / "lts.json"
    code, _, err = run(
        capsys,
        "robust",
        "fit",
        data.path("robust", "stackloss.csv"),
        "--method",
        "lts",
        "--json",
        out,
    )
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["details"]["h"] == 13
    r = np.array(d["residuals"])
    # objective = sum of the h smallest squared residuals of the raw fit (<= that of the final fit)
    assert d["details"]["objective"] <= np.sort(r**2)[:13].sum() + 1e-9


def test_forward_search_plot_and_compare(capsys, tmp_path, shared_data):
    wool = np.loadtxt(shared_data / "fsda" / "wool.txt")
    f = tmp_path / "wool.csv"
    np.savetxt(f, wool, delimiter=",", header="x1,x2,x3,y", comments="")
    png, js = tmp_path / "fs.png", tmp_path / "fs.json"
    code, out, err = run(capsys, "robust", "forward-search", f, "--plot", png, "--json", js)
    assert code == 0, err
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert [i + 1 for i in json.loads(js.read_text())["outliers"]] == [
        10,
        11,
        13,
        19,
        20,
        21,
        22,
        23,
        25,
    ]
    code, out, err = run(capsys, "robust", "compare", f, "--methods", "ls,huber,lts,forward-search")
    assert code == 0, err
    assert "forward-search" in out and "huber" in out


def test_ls_rejected_observations_have_weight_zero(capsys, network, tmp_path):
    pa, py, _ = network
    out = tmp_path / "ls.json"
    code, _, err = run(
        capsys, "robust", "fit", "--design", pa, "--obs", py, "--method", "ls", "--json", out
    )
    assert code == 0, err
    d = json.loads(out.read_text())
    assert all(d["weights"][i] == 0.0 for i in d["outliers"])
    assert sum(w == 1.0 for w in d["weights"]) == 9 - len(d["outliers"])


def test_fit_prints_the_coefficient_table_and_writes_cov_params_bse(capsys, tmp_path):
    """MM on stackloss: se as R robustbase lmrob (tests/robust/data/r_inference.json, 1e-4)."""
    src = data.path("robust", "stackloss.csv")
    out_json = tmp_path / "mm.json"
    code, out, err = run(capsys, "robust", "fit", src, "--method", "mm", "--json", out_json)
    assert code == 0, err
    assert "se" in out and "ci low" in out and "ci high" in out and "lmrob-avar1" in out
    d = json.loads(out_json.read_text())
    np.testing.assert_allclose(d["bse"], [5.29779752, 0.117429193, 0.262963497, 0.0698898571],
                               rtol=1e-4)
    assert np.asarray(d["cov_params"]).shape == (4, 4) and np.asarray(d["conf_int"]).shape == (4, 2)
    assert d["cov_kind"] == "lmrob-avar1"
    # Huber's sandwich chosen with --option cov=H2; a wrong one is a one-line error
    code, out, err = run(capsys, "robust", "fit", src, "--method", "huber", "--option", "cov=H2")
    assert code == 0 and "huber-H2" in out, err
    code, out, err = run(capsys, "robust", "fit", src, "--method", "huber", "--option", "cov=H9")
    assert code == 2 and "unknown covariance 'H9'" in err and len(err.strip().splitlines()) == 1
