"""smartLoc reader: content, and errors that name the file and the line."""

from __future__ import annotations

import pytest

from tmmkit.errors import InputError
from tmmkit.io.smartloc import is_smartloc, read_smartloc


def test_reads_the_berlin_input(shared_data):
    f = shared_data / "smartloc-berlin-potsdamer-platz" / "Berlin_Potsdamer_Platz_Input.txt"
    assert is_smartloc(f)
    d = read_smartloc(f)
    assert len(d.pseudoranges) == 11193 + 8845
    assert set(d.pseudoranges.system.tolist()) == {1, 4}
    assert d.odometry.t.size == 1372
    assert d.odometry.velocity[0, 0] == pytest.approx(5.85)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("odom3 0 1 0 0 0 0 0 1 1 1 1 1 1\nfoo 1 2\n", "line 2: unknown record 'foo'"),
        ("pseudorange3 0 1 2 3\n", "line 1: pseudorange3 needs 10 values, found 4"),
        ("odom3 0 1 0 0 0 0 x 1 1 1 1 1 1\n", "line 1:"),
        ("odom3 1 1 0 0 0 0 0 1 1 1 1 1 1\nodom3 0.5 1 0 0 0 0 0 1 1 1 1 1 1\n", "must increase"),
    ],
)
def test_bad_lines_are_named(tmp_path, text, message):
    f = tmp_path / "bad.txt"
    f.write_text(text)
    with pytest.raises(InputError, match=message):
        read_smartloc(f)


def test_a_non_positive_pseudorange_variance_is_named(tmp_path):
    f = tmp_path / "bad.txt"
    f.write_text("pseudorange3 0 2e7 0 1 2 3 5 1 45 40\n")
    with pytest.raises(InputError, match="line 1: the pseudorange variance must be positive"):
        read_smartloc(f)
