"""The simulator as a test bench of the tie point cleaning: planted wrong matches, scored."""

from __future__ import annotations

import json

import pytest

from tmmkit.cli.main import main
from tmmkit.errors import InputError
from tmmkit.simulate.cleaning_bench import cleaning_bench
from tmmkit.simulate.design import build_design
from tmmkit.simulate.propagate import noisy_pairs, run_seeds
from tmmkit.simulate.scenario import make_scenario


@pytest.fixture(scope="module")
def design():
    return build_design(make_scenario({"survey": {"overlap_pct": 80, "n_tp": 50,
                                                  "gross_error_rate": 0.2},
                                       "trajectory": {"length_m": 20.0}}))


def test_wrong_matches_are_planted_at_the_rate(design):
    l, wrong = noisy_pairs(design, run_seeds(0, 4))
    assert wrong.mean() == pytest.approx(0.2, abs=0.03)
    clean = design.pair_observations(design.obs_true)
    d = (l[wrong] - clean[None].repeat(4, 0)[wrong])[:, 2:]
    off = (d[:, 0] ** 2 + d[:, 1] ** 2) ** 0.5
    assert off.min() > 8.0 - 1.0 and off.max() < 60.0 + 1.0  # 8-60 px, plus the noise


def test_both_procedures_find_the_wrong_matches(design):
    scores = {s.method: s for s in cleaning_bench(design, runs=2, n_pairs=4, seed=3)}
    for s in scores.values():
        assert s.pairs == 8 and s.failed == 0 and s.planted > 50
        # a wrong match displaced along the epipolar line is invisible to coplanarity: recall
        # stays a little below 1
        assert s.precision > 0.9 and s.recall > 0.9
        # most pairs end with their 0.15 px points only; a pair whose wrong matches mask each
        # other keeps some (seed 3: the last pair of the first run, for both methods)
        assert s.clean >= 6
    with pytest.raises(InputError, match="cleaning method 'magic'"):
        cleaning_bench(design, ("magic",))


def test_clean_command(tmp_path, capsys):
    sc = tmp_path / "s.toml"
    sc.write_text("[survey]\nn_tp = 40\n[trajectory]\nlength_m = 15.0\n")
    js = tmp_path / "b.json"
    assert main(["simulate", "clean", str(sc), "--rate", "0.25", "--runs", "1", "--pairs", "2",
                 "--json", str(js)]) == 0
    assert "lms+fs" in capsys.readouterr().out
    assert [d["method"] for d in json.loads(js.read_text())] == ["lms+ransac", "lms+fs"]
    assert main(["simulate", "clean", str(sc)]) == 2
    assert "survey.gross_error_rate is 0" in capsys.readouterr().err
