"""Write the small example inputs of the README's "Command line, in one minute" (run from the
repo root: ``.venv/bin/python examples/make_examples.py``; the files are committed, so this only
documents how they were made and remakes them).

- ``network/A.csv``, ``y.csv``, ``s.csv``: the levelling network of the thesis's appendix 2
  (design of 9 height differences between 4 points, the one-outlier case, sigma 1 mm each);
- ``photo/camera.toml`` and ``photo/tiepoints.txt``: a synthetic stereo pair made by
  :mod:`tmmkit.photo.synthetic` (150 tie points of a facade with 0.4 m relief seen from 15 m,
  a 1.5 m base sideways, 0.15 px noise, 30 % wrong matches; seeds 31 and 32) in the tie point
  format of the thesis's Tab 20, pixels of a 1920 x 1080 camera with c = 1400 px. Its truth is
  in the file's header;
- ``fuse/drives/``: a survey for ``tmmkit fuse batch``: two simulated drives of 60 s
  (:mod:`tmmkit.simulate.drive`; fixes at 2 Hz, 1 m white + 1 m correlated over 10 s, odometer
  at 10 Hz reading 2 % high, seeds 21 and 22), each a folder with ``gnss.csv``,
  ``odometer.csv`` and ``reference.csv`` (the truth), and ``broken/``, a drive whose GNSS file
  has a bad latitude on its first line: the batch lists it with its error and fuses the others;
- ``imagery/facade.avi``, ``camera.toml``, ``calib.txt``: a short synthetic video (14 frames,
  Motion-JPEG, quality 80) of a textured facade filmed sideways from 10 m with a 3-frame stop
  (:mod:`tmmkit.imagery.synthetic`, seed 0), its camera file, and the same camera written in
  KITTI's calib.txt layout (made-up rows, not KITTI data) for ``tmmkit imagery
  camera-from-kitti``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tmmkit.data import levelling_network
from tmmkit.photo.synthetic import add_wrong_matches, synthetic_pair
from tmmkit.photo.tiepoints import TiePoints, write_tiepoints
from tmmkit.simulate.drive import DriveSpec, simulate_drive

HERE = Path(__file__).resolve().parent
CAMERA = """# A 1920 x 1080 camera, c = 1400 px, principal point at the centre, no distortion.
[camera]
width = 1920
height = 1080
focal_px = 1400.0
cx = 960.0
cy = 540.0
model = "brown"
"""


def network(folder: Path) -> None:
    A, cases = levelling_network()
    folder.mkdir(parents=True, exist_ok=True)
    np.savetxt(folder / "A.csv", A, delimiter=",", header="H1,H2,H3,H4", comments="", fmt="%g")
    np.savetxt(folder / "y.csv", cases["one_outlier"], header="dh", comments="", fmt="%.3f")
    np.savetxt(folder / "s.csv", np.full(9, 0.001), header="sigma", comments="", fmt="%g")


def photo(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "camera.toml").write_text(CAMERA)
    pair = synthetic_pair(150, scene="relief", base="sideways", noise_px=0.15, seed=31)
    xe1, xe2, wrong = add_wrong_matches(pair, 0.3, seed=32)
    n = len(xe1)

    def px(xe: np.ndarray) -> np.ndarray:
        return np.column_stack([xe[:, 0] + 960.0, 540.0 - xe[:, 1]])

    tp = TiePoints([str(i) for i in range(n)], [str(i) for i in range(n)], px(xe1), px(xe2),
                   np.full((n, 4), 0.15), np.arange(n), np.arange(n) + 1)
    omega, phi, kappa = pair.opk_deg
    b = pair.b / np.linalg.norm(pair.b)
    header = (
        "synthetic pair (tmmkit.photo.synthetic, scene relief, base sideways, seeds 31/32)\n"
        f"truth: omega {omega:.4f} phi {phi:.4f} kappa {kappa:.4f} deg, base direction "
        f"{b[0]:.5f} {b[1]:.5f} {b[2]:.5f}\n"
        f"wrong matches (0-based lines): {' '.join(map(str, np.flatnonzero(wrong)))}\n"
        "name1 xi1 eta1 name2 xi2 eta2 sigma_xi1 sigma_eta1 sigma_xi2 sigma_eta2 [px]"
    )
    write_tiepoints(folder / "tiepoints.txt", tp, header=header)


def drives(folder: Path) -> None:
    for name, seed in (("drive_1", 21), ("drive_2", 22)):
        spec = DriveSpec(duration=60.0, gnss_rate=2.0, gnss_white=1.0, gnss_correlated=1.0,
                         gnss_tau=10.0, odometer_rate=10.0, speed_scale_error=0.02,
                         reference_rate=2.0, seed=seed)
        simulate_drive(spec).write(folder / name)
    (folder / "broken").mkdir(parents=True, exist_ok=True)
    (folder / "broken" / "gnss.csv").write_text("time,lat,lon,h\n0.0,north,7.6784,240.0\n")


def imagery(folder: Path) -> None:
    from tmmkit.imagery.synthetic import facade_sequence, write_video
    from tmmkit.photo.camera import camera_toml

    folder.mkdir(parents=True, exist_ok=True)
    seq = facade_sequence(14, step_m=0.5, stop=(6, 3))
    write_video(folder / "facade.avi", seq, seed=0, quality=80)
    (folder / "camera.toml").write_text(camera_toml(
        seq.camera, "the synthetic facade video (tmmkit.imagery.synthetic): no distortion"))
    c = seq.camera
    rows = [f"P{k}: {c.focal_px:.6e} 0 {c.cx:.6e} {-0.5 * k * c.focal_px:.6e} 0 "
            f"{c.focal_px:.6e} {c.cy:.6e} 0 0 0 1 0" for k in range(4)]
    (folder / "calib.txt").write_text("\n".join(rows) + "\n")


if __name__ == "__main__":
    network(HERE / "network")
    photo(HERE / "photo")
    drives(HERE / "fuse" / "drives")
    imagery(HERE / "imagery")
    print(f"wrote {HERE / 'network'}, {HERE / 'photo'}, {HERE / 'fuse' / 'drives'} and "
          f"{HERE / 'imagery'}")
