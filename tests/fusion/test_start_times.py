"""Streams that start at different times (issue: an odometer starting 65 ms before the first fix
failed the run): measurements before the first state are skipped and counted, the reference is
compared where it exists."""

from __future__ import annotations

import numpy as np
import pytest

from simdrive import LEVER_GNSS, LEVER_REF, write_drive
from tmmkit.fusion.config import make_config
from tmmkit.fusion.pipeline import run_fusion


def _cut(src, dst, t_from: float) -> int:
    lines = src.read_text().splitlines()
    keep = [ln for ln in lines[1:] if float(ln.split(",", 1)[0]) >= t_from]
    dst.write_text("\n".join([lines[0], *keep]) + "\n")
    return len(lines) - 1 - len(keep)


@pytest.fixture(scope="module")
def staggered(tmp_path_factory):
    d, _ = write_drive(tmp_path_factory.mktemp("drive"))
    _cut(d / "gnss_ll.csv", d / "gnss_late.csv", 3.0)  # fixes from t = 3 s
    _cut(d / "reference.csv", d / "reference_late.csv", 7.5)  # reference from 7.5 s
    return d


def test_odometer_before_the_first_fix_is_skipped_and_counted(staggered):
    d = staggered
    odo_t = np.loadtxt(d / "odometer.csv", delimiter=",", skiprows=1)[:, 0]
    t_fix0 = float(np.loadtxt(d / "gnss_late.csv", delimiter=",", skiprows=1)[0, 0])
    r = run_fusion(make_config(
        gnss=d / "gnss_late.csv", odometer=d / "odometer.csv",
        reference=d / "reference_late.csv", model="ctrv", filter="ekf",
        lever_gnss=tuple(LEVER_GNSS), lever_reference=tuple(LEVER_REF),
    ))
    skipped = r.info["skipped_before_start"]
    early = int((odo_t < t_fix0).sum())  # 50 Hz odometer from t = 0: 150 samples before 3 s
    assert early == 150
    # speed or zero-velocity events and yaw-rate events: each odometer sample once per stream
    assert sum(v for k, v in skipped.items() if k != "odometer yaw rate") == early
    assert skipped["odometer yaw rate"] == early
    assert any("before the first state" in n for n in r.info["notes"])
    m = r.evaluation.metrics
    # compared over the reference's span only (from 7.5 s), centimetres as on the full drive
    assert r.evaluation.comparisons["smoothed"].t[0] >= 7.5
    assert m["smoothed"]["delta2d_rmse"] < 0.10
    assert m["filtered"]["delta2d_rmse"] < 0.15


def test_every_configurable_filter_has_a_factory():
    """One list of filter names (fusion.config.FILTERS, the CLI's choices) and one factory each
    (fusion.pipeline.FILTER_FACTORIES), in the same order."""
    from tmmkit.fusion.config import FILTERS
    from tmmkit.fusion.pipeline import FILTER_FACTORIES

    assert tuple(FILTER_FACTORIES) == FILTERS


def test_the_factories_build_the_named_filters():
    from tmmkit import motion
    from tmmkit.filters import EKF, UKF
    from tmmkit.filters.augmented import AugmentedUKF
    from tmmkit.filters.imm import IMM
    from tmmkit.filters.particle import ParticleFilter
    from tmmkit.filters.srukf import SquareRootUKF
    from tmmkit.filters.upf import UnscentedParticleFilter
    from tmmkit.fusion.config import make_config
    from tmmkit.fusion.pipeline import make_filter

    want = {"ekf": EKF, "ukf": UKF, "aukf": AugmentedUKF, "srukf": SquareRootUKF,
            "pf": ParticleFilter, "upf": UnscentedParticleFilter, "imm": IMM}
    m = motion.model("ctra")
    for name, cls in want.items():
        f = make_filter(make_config(filter=name, robust_update="huber+gate"), m)
        assert type(f) is cls, name
        if hasattr(f, "robust"):
            assert f.robust.huber_k == 1.5 and f.robust.gate is not None, name
            assert f.robust_kinds == ("position",), name
