"""The synthetic facade video end to end (issue 11): the stop's frames are dropped, the overlap
is as asked, the chained orientations follow the known path."""

import itertools

import numpy as np
import pytest

from tmmkit.frames.rotations import rotation_angle
from tmmkit.imagery.sequence import run_sequence
from tmmkit.io.formats import read_track

MAX_FEATURES = 1500


def _index(name: str) -> int:
    return int(name.rsplit("_", 1)[1])


@pytest.fixture(scope="module")
def result(facade_video, gnss_writer, tmp_path_factory):
    path, seq = facade_video
    gnss = gnss_writer(tmp_path_factory.mktemp("gnss") / "track.csv", seq)
    track = read_track(gnss)
    return seq, run_sequence(path, seq.camera, track=track, track_file=str(gnss), overlap=0.8,
                             max_features=MAX_FEATURES)


def test_stop_frames_are_dropped(result):
    seq, res = result
    kept = [_index(c.name) for c in res.kept]
    stop = np.flatnonzero(~seq.moving)  # frames 25-36 repeat frame 24
    assert not set(kept) & set(stop.tolist()), kept
    assert all(res.status[f"facade_{k:06d}"].startswith("stop") for k in stop)
    # the GNSS track says so before any image is matched
    assert {res.status[f"facade_{k:06d}"] for k in stop} == {"stop (track)"}


def test_overlap_is_as_asked(result):
    seq, res = result
    kept = [_index(c.name) for c in res.kept]
    est = np.array([p.link.overlap for p in res.pairs])
    true = np.array([seq.true_overlap(i, j) for i, j in itertools.pairwise(kept)])
    # the homography footprint of a plane is exact: estimated = true within 0.002
    assert np.max(np.abs(est - true)) < 0.002, (est, true)
    # every pair but the last (the end of the video) reaches the target 0.8, and one frame more
    # would fall below it: the step of 0.25 m moves the footprint by 2.1 % of the frame
    assert np.all(true[:-1] >= 0.8) and np.all(true[:-1] < 0.8 + 0.025), true
    # the last frame of the video is kept whatever its overlap
    assert len(res.pairs) >= 4 and np.diff(kept)[:-1].min() >= 5, kept


def test_chained_orientations_follow_the_path(result):
    seq, res = result
    assert all(p.ok for p in res.pairs)
    rot, pos, att = [], [], []
    for p in res.pairs:
        i, j = _index(p.frame1), _index(p.frame2)
        R_true, _ = seq.true_relative(i, j)
        rot.append(np.degrees(rotation_angle(p.cleaning.orientation.R.T @ R_true)))
    for q in res.poses:
        M, C = seq.true_model_pose(_index(q.frame))
        pos.append(np.linalg.norm(q.C - C))
        att.append(np.degrees(rotation_angle(q.M.T @ M)))
    assert {q.scale_source for q in res.poses[1:]} == {"gnss"}
    # measured: pair rotation errors 0.02-0.06 deg, chained attitude <= 0.1 deg, positions
    # within 4 cm after 13 m
    assert np.median(rot) < 0.05 and max(rot) < 0.12, rot
    assert max(att) < 0.2, att
    assert max(pos) < 0.08, pos
    lc = [t.loop_closure_deg for t in res.triplets]
    assert len(lc) == len(res.kept) - 2 and max(lc) < 0.15, lc
