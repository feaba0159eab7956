"""The tie point file (Tab 20): reading, writing, the filters of Fig 77 and bad lines."""

import numpy as np
import pytest

from tmmkit.errors import InputError
from tmmkit.photo.tiepoints import centred, filter_sigma, read_tiepoints, subsample, write_tiepoints


def test_read_the_thesis_example_line(tmp_path):
    p = tmp_path / "t.txt"
    p.write_text("# header\n7 859.688 546.063 5 1129.776 548.442 10.933 10.933 10.933 10.933\n\n"
                 "8 100 200 6 110 205 1 1 2 2\n")
    tp = read_tiepoints(p)
    assert len(tp) == 2 and tp.name1 == ["7", "8"] and tp.name2 == ["5", "6"]
    assert np.allclose(tp.uv1[0], [859.688, 546.063]) and np.allclose(tp.uv2[0], [1129.776, 548.442])
    assert np.allclose(tp.sigmas[1], [1, 1, 2, 2])
    assert tp.file_lines.tolist() == [2, 4] and tp.lines.tolist() == [0, 1]
    q = tmp_path / "u.txt"
    write_tiepoints(q, tp)
    tq = read_tiepoints(q)
    assert np.allclose(tq.uv1, tp.uv1) and np.allclose(tq.sigmas, tp.sigmas)


@pytest.mark.parametrize(("line", "msg"), [
    ("7 859.688 546.063 5 1129.776 548.442 10.933 10.933 10.933", "line 2: expected 10 columns"),
    ("7 859.688 abc 5 1129.776 548.442 10.933 10.933 10.933 10.933", "line 2: a coordinate"),
    ("7 859.688 546.0 5 1129.776 548.442 0 10.933 10.933 10.933", "line 2: sigmas must be positive"),
])
def test_malformed_line_reports_its_number(tmp_path, line, msg):
    p = tmp_path / "t.txt"
    p.write_text("1 1 1 1 1 1 1 1 1 1\n" + line + "\n")
    with pytest.raises(InputError, match=msg):
        read_tiepoints(p)


def test_filters(tmp_path):
    p = tmp_path / "t.txt"
    rows = [f"{i} {i} {2 * i} {i} {i + 1} {2 * i} {s} {s} {s} {s}"
            for i, s in enumerate([1.0, 5.0, 2.0, 3.9, 4.1] * 20)]
    p.write_text("\n".join(rows) + "\n")
    tp = read_tiepoints(p)
    f = filter_sigma(tp, 4.0)
    assert len(f) == 60 and np.all(f.sigmas <= 4.0)
    s = subsample(f, 25, seed=1)
    assert len(s) == 25 and np.all(np.diff(s.lines) > 0) and set(s.lines) <= set(f.lines)
    assert subsample(s, 40) is s
    uv = centred(np.array([[960.0, 540.0], [0.0, 0.0]]), 1920, 1080)
    assert np.allclose(uv, [[0, 0], [-960, 540]])
