"""The windowed filter and smoother (tmmkit.filters.windowed) equal the single run and the single
RTS smoother, on a simulated drive small enough to do both (2 min, 10 Hz fixes, 100 Hz speed
and yaw rate: ~48 000 events, windows of 5 000 and of 777 events)."""

from __future__ import annotations

import numpy as np
import pytest

from tmmkit.filters import MeasurementSequence
from tmmkit.filters.windowed import run_windowed
from tmmkit.fusion.config import make_config
from tmmkit.fusion.pipeline import last_of_time, run_fusion
from tmmkit.simulate.drive import DriveSpec, simulate_drive


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    d = tmp_path_factory.mktemp("windowed")
    spec = DriveSpec(duration=120.0, gnss_white=2.0, gnss_correlated=0.0,
                     speed_scale_error=0.02, seed=3)
    return simulate_drive(spec).write(d)


def _cfg(paths, **kw):
    return make_config(gnss=paths["gnss"], odometer=paths["odometer"],
                       reference=paths["reference"], batch=False, noise_estimation="none", **kw)


@pytest.mark.parametrize("filt", ["ukf", "ekf"])
def test_windowed_equals_single_run(drive, filt):
    full = run_fusion(_cfg(drive, filter=filt))
    assert full.info["filter_windows"] == 1
    res = full.result  # the single run, smoothed in memory
    seq_len = res.t.size
    for window in (5000, 777):
        w = run_fusion(_cfg(drive, filter=filt, filter_window=window))
        rw = w.result
        assert w.info["filter_windows"] == -(-seq_len // window)
        assert rw.P is None and rw.P_smooth is None  # the covariance stores stayed on disk
        # the pipeline keeps the states of the trajectories' epochs only, and the innovations
        # standardised only
        rows = rw.rows
        np.testing.assert_array_equal(rows, np.flatnonzero(last_of_time(res.t)))
        assert rows.size < 0.6 * seq_len and rw.innovation is None and rw.S is None
        # forward: the same loop from the same states, to the last bit
        np.testing.assert_array_equal(rw.x, res.x[rows])
        np.testing.assert_array_equal(rw.variances, np.diagonal(res.P, axis1=1, axis2=2)[rows])
        np.testing.assert_array_equal(rw.nis, res.nis)
        np.testing.assert_array_equal(rw.status, res.status)
        np.testing.assert_array_equal(rw.standardized_innovations(), res.innovation / np.sqrt(
            np.diagonal(res.S, axis1=1, axis2=2)))
        assert w.info["consistency"] == full.info["consistency"]
        # backward: the same RTS steps, to rounding
        np.testing.assert_allclose(rw.x_smooth, res.x_smooth[rows], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(rw.state_variances(True), res.state_variances(True)[rows],
                                   rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(rw.last_covariance(True), res.P_smooth[-1], rtol=1e-12)
        for key in ("filtered", "smoothed", "gnss"):
            a, b = w.evaluation.metrics[key], full.evaluation.metrics[key]
            assert a["delta2d_rmse"] == pytest.approx(b["delta2d_rmse"], rel=1e-10)
        assert w.info["self_calibration"]["odometer_scale"] == pytest.approx(
            full.info["self_calibration"]["odometer_scale"], rel=1e-12)



def _sequence(seconds: float = 30.0, seed: int = 5):
    """A CTRV run: position fixes at 10 Hz and speeds at 100 Hz (every fix shares its time
    stamp with a speed, so some events are not the last of their time)."""
    from tmmkit import motion
    from tmmkit.filters import UKF

    rng = np.random.default_rng(seed)
    m = motion.model("ctrv")
    ts = np.arange(1, int(seconds * 100) + 1) / 100.0
    tg = ts[9::10]
    pos = motion.position(m, name="gnss")
    spd = motion.speed(m, name="speed")
    zg = np.column_stack([3.0 * tg, 0.5 * tg]) + rng.normal(0.0, 1.0, (tg.size, 2))
    zs = np.full(ts.size, np.hypot(3.0, 0.5)) + rng.normal(0.0, 0.05, ts.size)
    seq = MeasurementSequence.from_streams([
        (pos, tg, zg, np.broadcast_to(np.eye(2), (tg.size, 2, 2)).copy()),
        (spd, ts, zs, np.full((ts.size, 1, 1), 0.05**2)),
    ])
    x0 = m.from_common(np.array([0.0, 0.0, 0.1, 3.0, 0.0, 0.0]))
    P0 = np.diag(np.full(m.dim, 1.0))
    return UKF(m, m.noise(**{k: 0.5 for k in m.density_names})), seq, x0, P0


def test_compact_windowed_run_keeps_the_same_numbers():
    """rows / innovations="standardized" keep a subset of what the full windowed run keeps,
    bit for bit (filtered and smoothed states and variances at the rows, NIS, statuses, the
    standardised innovations, the last covariances)."""
    filt, seq, x0, P0 = _sequence()
    rows = np.flatnonzero(last_of_time(seq.t))
    assert 0 < rows.size < len(seq)  # some events share their time stamp
    full = run_windowed(filt, seq, x0, P0, 0.0, window=211)
    comp = run_windowed(filt, seq, x0, P0, 0.0, window=211, rows=rows,
                        innovations="standardized")
    assert comp.rows is rows or np.array_equal(comp.rows, rows)
    for name in ("x", "variances", "x_smooth", "variances_smooth"):
        np.testing.assert_array_equal(getattr(comp, name), getattr(full, name)[rows])
    for name in ("nis", "status", "t", "kind", "P_last", "P_smooth_last"):
        np.testing.assert_array_equal(getattr(comp, name), getattr(full, name))
    np.testing.assert_array_equal(comp.standardized_innovations(),
                                  full.standardized_innovations())
    sel = np.isfinite(full.nis)
    np.testing.assert_array_equal(comp.standardized_innovations(sel, 2),
                                  full.standardized_innovations(sel, 2))
    assert comp.innovation is None and comp.S is None
