"""The synthetic facade video of the imagery tests (tmmkit.imagery.synthetic), made once."""

import numpy as np
import pytest

from tmmkit.imagery.synthetic import facade_sequence, write_video
from tmmkit.io.trajectory import LocalFrame

ORIGIN = (52.5, 13.4, 40.0)


@pytest.fixture(scope="session")
def facade_video(tmp_path_factory):
    """(video path, SyntheticSequence): 56 frames at 10 fps, 0.25 m per frame, a stop of 12
    frames after frame 24, the heading swinging +-3 deg."""
    seq = facade_sequence(56, step_m=0.25, stop=(24, 12))
    path = write_video(tmp_path_factory.mktemp("video") / "facade.avi", seq, seed=0)
    return path, seq


def write_gnss_csv(path, seq, t=None):
    """A GNSS track (time, lat, lon, h) of the synthetic cameras' centres: world x east, z north,
    -y up, around ORIGIN; times of the frames unless ``t`` is given."""
    frame = LocalFrame.enu(*ORIGIN)
    t = np.arange(len(seq.C)) / seq.fps if t is None else t
    lat, lon, h = frame.to_geodetic(seq.C[:, 0], seq.C[:, 2], -seq.C[:, 1])
    rows = ["time,lat,lon,h"] + [f"{a:.3f},{b:.10f},{c:.10f},{d:.4f}"
                                 for a, b, c, d in zip(t, lat, lon, h, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.fixture(scope="session")
def gnss_writer():
    """write_gnss_csv as a fixture (the test modules here are not a package)."""
    return write_gnss_csv
