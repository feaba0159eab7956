"""Line numbers of io.tables.read_table: lines end at a newline only (\\n, \\r\\n or \\r), as an
editor and numpy's reader of plain files count them, not at the other characters that
str.splitlines breaks at (form feed, file/group/record separators, NEL, U+2028/9)."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.io.tables import _read_lines, _read_plain, read_table


@pytest.mark.parametrize(("odd", "line"), [("\x0c", 3), ("\x85", 3), ("\u2028", 3),
                                         ("\u2029", 3), ("\x1c", 2), ("\x1e", 2)])
def test_a_bad_cell_is_named_at_its_line(tmp_path, odd, line):
    # float() takes the first four as white space around 2 (the bad cell is x, line 3), not the
    # separators (then 2<sep> on line 2 is the bad cell); either way the line is the editor's
    p = tmp_path / "t.csv"
    p.write_text(f"a,b\n1,2{odd}\n3,x\n", encoding="utf-8")
    with pytest.raises(InputError, match=rf"t\.csv, line {line}, column 'b': .* is not a number"):
        read_table(p)


def test_both_readers_number_the_lines_alike(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("a,b\n1,2\x0c\n3,4\n", encoding="utf-8")
    plain, lines = _read_plain(p, None), _read_lines(p, None, False)
    assert plain is not None
    assert plain.lines.tolist() == lines.lines.tolist() == [2, 3]
    np.testing.assert_array_equal(plain.data, lines.data)
    p.write_text("a,b\r\n1,2\r\n\r\n3,4\r5,6\r\n", encoding="utf-8")  # CRLF, a blank line, a CR
    assert _read_lines(p, None, False).lines.tolist() == [2, 4, 5]
