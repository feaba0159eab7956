"""``tmmkit photo relor`` and ``tmmkit photo camera`` end to end (exit codes, outputs, errors)."""

import json

import numpy as np

from tmmkit.cli.main import main
from tmmkit.frames.rotations import opk_from_matrix


def test_relor_clean_json_plot(contaminated_pair, camera_file, tmp_path, capsys):
    path, pair, out = contaminated_pair
    js, png = tmp_path / "o.json", tmp_path / "o.png"
    rc = main(["photo", "relor", str(path), "--camera", str(camera_file), "--clean", "lms+fs",
               "--json", str(js), "--plot", str(png)])
    assert rc == 0, capsys.readouterr().err
    d = json.loads(js.read_text())
    for k in ("by", "bz", "omega", "phi", "kappa", "sigma", "sigma0_px", "n_tiepoints", "inliers",
              "outliers", "rms_inliers_px", "rms_outliers_px", "base_parametrisation"):
        assert k in d
    assert set(d["sigma"]) >= {"by", "bz", "omega", "phi", "kappa"}
    truth = np.degrees(opk_from_matrix(pair.R))
    assert np.allclose([d["omega"], d["phi"], d["kappa"]], truth, atol=0.05)
    flagged = np.zeros(len(out), dtype=bool)
    flagged[d["outliers"]] = True
    assert np.sum(flagged & out) / flagged.sum() > 0.95 and np.sum(flagged & out) / out.sum() > 0.9
    # cheirality is part of the cleaning: wrong match #83, behind the cameras, is an outlier
    assert d["n_inliers"] <= d["n_in_front"] and 83 in d["outliers"]
    assert png.stat().st_size > 10_000
    assert "relative orientation" in capsys.readouterr().out


def test_relor_symmetric_no_cleaning(camera_file, tmp_path, pair_writer):
    from tmmkit.photo.synthetic import synthetic_pair

    pair = synthetic_pair(60, scene="random", base="forward", seed=51)
    p = pair_writer(tmp_path / "f.txt", pair.xe1, pair.xe2)
    js = tmp_path / "s.json"
    assert main(["photo", "relor", str(p), "--camera", str(camera_file), "--model", "symmetric",
                 "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    assert d["base_parametrisation"].startswith("symmetric, base along z")
    assert d["outliers"] == [] and d["rms_outliers_px"] is None
    assert abs(d["omega"] - np.degrees(opk_from_matrix(pair.R))[0]) < 0.05


def test_bad_inputs_are_one_line_errors(camera_file, tmp_path, capsys):
    bad = tmp_path / "bad.txt"
    bad.write_text("1 1 1 1 1 1 1 1 1 1\n2 3 4 5 6\n")
    assert main(["photo", "relor", str(bad), "--camera", str(camera_file)]) == 2
    err = capsys.readouterr().err
    assert "line 2" in err and "Traceback" not in err
    few = tmp_path / "few.txt"
    few.write_text("".join(f"{i} {100 + i} {200 + 3 * i} {i} {110 + i} {205 + i} 1 1 1 1\n"
                           for i in range(4)))
    assert main(["photo", "relor", str(few), "--camera", str(camera_file)]) == 2
    assert "at least 5" in capsys.readouterr().err
    line = tmp_path / "line.txt"
    line.write_text("".join(f"{i} {100 + 10 * i} {200 + 5 * i} {i} {120 + 10 * i} {201 + 5 * i} "
                            "1 1 1 1\n" for i in range(20)))
    assert main(["photo", "relor", str(line), "--camera", str(camera_file)]) == 2
    assert "collinear" in capsys.readouterr().err
    cam = tmp_path / "c.toml"
    cam.write_text("[camera]\nwidth = 1920\nheight = 1080\nfocal_px = 1400\ncx = 960\n")
    assert main(["photo", "relor", str(line), "--camera", str(cam)]) == 2
    assert "'cy'" in capsys.readouterr().err


def test_help_has_examples(capsys):
    for cmd in (["photo", "--help"], ["photo", "relor", "--help"], ["photo", "camera", "--help"]):
        assert main(cmd) == 0
        assert "Example: tmmkit photo" in capsys.readouterr().out


def test_camera_check(camera_file, capsys):
    assert main(["photo", "camera", str(camera_file)]) == 0
    assert "1920 x 1080" in capsys.readouterr().out
