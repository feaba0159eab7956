"""Plots of a cleaned pair: both frames' tie points coloured by class (thesis Fig 19-24), and
the Forward Search monitoring plot (minimum deletion residual with its envelopes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tmmkit.io.atomic import atomic_path


def plot_cleaning(path: str | Path, uv1: np.ndarray, uv2: np.ndarray, cleaning, size: tuple[int, int],
                  title: str = "") -> None:
    """PNG with frames 1 and 2 side by side (pixels, y down): inliers, LMS outliers, outliers of
    the final stage (RANSAC/FS), and the Forward Search monitor when there is one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    inl = cleaning.inliers
    lms = cleaning.lms_outliers & ~inl
    late = ~inl & ~cleaning.lms_outliers
    ncol = 3 if cleaning.fs_monitor else 2
    fig, axes = plt.subplots(1, ncol, figsize=(6 * ncol, 4.2))
    w, h = size
    stage = cleaning.method.split("+")[-1].upper() if "+" in cleaning.method else "LMS/LTS"
    for ax, uv, name in ((axes[0], uv1, "frame 1"), (axes[1], uv2, "frame 2")):
        ax.scatter(*uv[inl].T, s=10, c="tab:green", label=f"inliers ({inl.sum()})")
        ax.scatter(*uv[lms].T, s=18, c="tab:red", marker="x",
                   label=f"{cleaning.method.split('+')[0].upper()} outliers ({lms.sum()})")
        ax.scatter(*uv[late].T, s=18, c="tab:orange", marker="^",
                   label=f"{stage} outliers ({late.sum()})")
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xlabel("u [px]")
        ax.set_ylabel("v [px]")
    axes[0].legend(loc="upper right", fontsize=7)
    if cleaning.fs_monitor:
        mon = cleaning.fs_monitor
        ax = axes[2]
        ax.plot(mon["m"], mon["min_deletion_residual"], "k-", lw=1, label="min deletion residual")
        ax.plot(mon["m"], mon["envelope_99"], "b--", lw=0.8, label="99 % envelope")
        key = next(k for k in mon if k.startswith("envelope_") and k != "envelope_99")
        ax.plot(mon["m"], mon[key], "r--", lw=0.8, label=key.replace("envelope_", "") + " envelope")
        if mon["signal_m"]:
            ax.axvline(mon["signal_m"], color="grey", lw=0.6)
        ax.set_xlabel("subset size m")
        ax.set_title("Forward Search")
        ax.legend(fontsize=7)
    fig.suptitle(title or (f"{cleaning.method}: {(~inl).sum()} outliers of {len(inl)}, RMS inliers "
                           f"{cleaning.rms_inliers_px:.2f} px, outliers {cleaning.rms_outliers_px:.2f} px"))
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
