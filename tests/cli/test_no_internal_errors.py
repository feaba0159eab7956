"""Regression tests of issue 9 item 4: inputs that once gave ``error: internal error (...)`` with
exit 1 now give one line naming the parameter and what was expected, exit 2, no file left."""

from __future__ import annotations

import pytest

from tmmkit import data
from tmmkit.cli.main import main

STACKLOSS = data.path("robust", "stackloss.csv")


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "internal error" not in err and "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--tuning", "abc"],
            "error: Invalid value for '--tuning': expected one or more numbers (K|A,B,C), "
            "comma-separated and finite, got 'abc' (see 'tmmkit robust fit --help')",
        ),
        (["--tuning", "1,2"], "error: method 'huber': --tuning expects one number, got 2"),
        (
            ["--h", "abc"],
            "error: Invalid value for '--h': expected a count (e.g. 15) or a fraction in (0, 1) "
            "(e.g. 0.75), got 'abc' (see 'tmmkit robust fit --help')",
        ),
        (
            ["--option", "h=abc"],
            "error: method 'huber' has no option 'h' (its options: tuning, scale, tol, max_iter, "
            "flag, cutoff, criterion, cov)",
        ),
        (["--option", "tuning=abc"], "error: method 'huber': --tuning expects numbers, got 'abc'"),
        (["--option", "tol=abc"], "error: method 'huber': option tol expects a number, got 'abc'"),
    ],
)
def test_bad_robust_options_are_usage_errors(capsys, args, message):
    code, _, err = run(capsys, "robust", "fit", STACKLOSS, "-m", "huber", *args)
    assert code == 2
    assert one_line(err) == message


def test_h_as_text_for_a_method_that_takes_h(capsys):
    code, _, err = run(capsys, "robust", "fit", STACKLOSS, "-m", "lts", "--option", "h=abc")
    assert code == 2
    assert one_line(err) == "error: method 'lts': option h expects a number, got 'abc'"


def test_hampel_takes_three_tuning_constants(capsys):
    code, _, err = run(capsys, "robust", "fit", STACKLOSS, "-m", "hampel", "--tuning", "2")
    assert code == 2
    assert one_line(err) == "error: method 'hampel': --tuning expects three numbers a,b,c, got 1"
    code, out, err = run(
        capsys, "robust", "fit", STACKLOSS, "-m", "hampel", "--tuning", "1.7,3.4,8.5"
    )
    assert code == 0, err
    assert "hampel on stackloss.csv: m = 21, n = 4" in out


def test_json_under_a_file_is_refused_and_nothing_is_written(capsys, tmp_path):
    blocker = tmp_path / "some_file"
    blocker.write_text("not a folder\n")
    target = blocker / "x.json"
    code, out, err = run(capsys, "robust", "fit", STACKLOSS, "-m", "huber", "--json", target)
    assert code == 2
    assert one_line(err) == (
        f"error: Invalid value for '--json': cannot write {target}: {blocker} is a file, not a "
        "folder (see 'tmmkit robust fit --help')"
    )
    assert out == ""  # refused before any work
    assert blocker.read_text() == "not a folder\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["some_file"]


def test_atomic_writer_under_a_file(tmp_path):
    from tmmkit.errors import InputError
    from tmmkit.io.atomic import write_json

    blocker = tmp_path / "some_file"
    blocker.write_text("x")
    with pytest.raises(InputError) as e:
        write_json(blocker / "sub" / "x.json", {})
    assert str(e.value) == (
        f"{blocker / 'sub' / 'x.json'}: cannot write the file: {blocker} is a file, not a folder"
    )
    with pytest.raises(InputError) as e:
        write_json(tmp_path, {})
    assert str(e.value) == f"{tmp_path}: is a folder; expected a file name to write"


def test_json_onto_a_folder_is_refused(capsys, tmp_path):
    code, _, err = run(capsys, "robust", "fit", STACKLOSS, "-m", "huber", "--json", tmp_path)
    assert code == 2
    assert "Invalid value for '--json'" in one_line(err)


def test_an_outage_that_removes_every_fix(capsys, tmp_path):
    gnss = data.path("berlin", "Berlin_Potsdamer_Platz_Input.txt")
    out = tmp_path / "out"
    code, _, err = run(capsys, "fuse", "--gnss", gnss, "--outage", "0,1000", "--out", out)
    assert code == 2
    assert one_line(err) == (
        "error: outages (--outage): the windows leave fewer than 2 of the 1369 GNSS fixes "
        "(0.000 .. 282.799 s); give windows that keep some of the drive"
    )
    assert not out.exists()


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("0", "expected 2 numbers (T0,T1), got 1 in '0'"),
        ("0,1,2", "expected 2 numbers (T0,T1), got 3 in '0,1,2'"),
        ("a,b", "expected 2 numbers (T0,T1), comma-separated and finite, got 'a,b'"),
        ("5,1", "expected T0,T1 with the end after the start, got '5,1'"),
        ("0,inf", "expected 2 numbers (T0,T1), comma-separated and finite, got '0,inf'"),
    ],
)
def test_outage_windows_are_parsed_by_the_option(capsys, tmp_path, value, expected):
    gnss = tmp_path / "g.csv"
    gnss.write_text("time,lat,lon\n0,45,7\n1,45.0001,7\n")
    code, _, err = run(capsys, "fuse", "--gnss", gnss, "--outage", value)
    assert code == 2
    assert one_line(err) == (
        f"error: Invalid value for '--outage': {expected} (see 'tmmkit fuse run --help')"
    )


@pytest.mark.parametrize("option", ["--lever-gnss", "--lever-odometer", "--lever-reference"])
def test_lever_arms_need_two_numbers(capsys, tmp_path, option):
    gnss = tmp_path / "g.csv"
    gnss.write_text("time,lat,lon\n0,45,7\n1,45.0001,7\n")
    code, _, err = run(capsys, "fuse", "--gnss", gnss, option, "0.5")
    assert code == 2
    assert one_line(err) == (
        f"error: Invalid value for '{option}': expected 2 numbers (F,L), got 1 in '0.5' "
        "(see 'tmmkit fuse run --help')"
    )
