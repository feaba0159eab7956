"""
Stack loss and wool: the Forward Search monitoring plot
=======================================================

The Forward Search (thesis 2.1.4; spec ``10-robust.md``; Atkinson & Riani 2000, Riani, Atkinson
& Cerioli 2009) grows a clean subset one unit at a time and monitors the minimum deletion
residual r_min(k) of the units outside it. The thesis runs the search on its tie points
against a Student t threshold (2.1.4, 2.3); here it is drawn for the two classic regressions the
literature uses, with FSDA's pointwise envelopes and its FSR signal rule (tmmkit's default).
Wool shows the textbook lesson: on the raw response the search signals a group of outliers
(the nine that FSDA's FSR finds, observations 10 11 13 19 20 21 22 23 25, 1-based, with the
signal at m = 17), on the
log response none -- the "outliers" were a wrong scale of the response, not bad data.

Departures from the thesis: the threshold is the envelope of r_min (order statistics of
truncated samples), not a t quantile (``rule="t"`` gives the thesis's); the data are the
published stack loss (Brownlee 1965) and wool (Box & Cox 1964, log response) sets, not the
thesis's unpublished Dortmund tie points.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from tmmkit.data import path
from tmmkit.io.tables import read_table
from tmmkit.robust import fit


def design(name):
    t = read_table(path("robust", f"{name}.csv"))
    X = np.column_stack([np.ones(t.data.shape[0]), t.data[:, :-1]])
    return X, t.data[:, -1]


fig, axes = plt.subplots(1, 3, figsize=(13, 4))
for ax, name in zip(axes, ("stackloss", "wool", "log wool"), strict=True):
    X, y = design(name.split()[-1])
    if name == "log wool":
        y = np.log(y)  # the transformation of Box & Cox (1964), Atkinson & Riani (2000, ch. 4)
    res = fit(X, y, "forward-search")
    fs = res.details  # ForwardSearchDetails
    mon = fs.monitoring
    for q, env in fs.envelopes.items():
        ax.plot(mon[:, 0], env, "--", lw=1, label=f"{100 * q:g} % envelope")
    ax.plot(mon[:, 0], mon[:, 1], "k-", lw=1.5, label="r_min(k)")
    if fs.signal_m is not None:
        ax.axvline(fs.signal_m, color="r", lw=0.8, label="signal")
    ax.set_title(f"{name}: outliers (0-based) {res.outlier_indices.tolist()}", fontsize=9)
    ax.set_xlabel("subset size k")
    ax.set_ylabel("minimum deletion residual")
    print(f"{name}: m = {y.size}, signal at k = {fs.signal_m}, "
          f"outliers {res.outlier_indices.tolist()}, scale {res.scale:.4g}")
axes[0].legend(fontsize=7)
fig.tight_layout()
plt.show()

# %%
# Stack loss with the other high-breakdown methods, for comparison: the FSR rule (built to keep
# false signals rare over the whole search) gives no signal on these 21 observations, while the
# fixed cut-off of LMS/LTS flags the classic observations 1, 3, 4, 21 (0-based 0, 2, 3, 20)
# and also 2.
X, y = design("stackloss")
for method in ("lts", "lms", "mm", "s", "forward-search"):
    r = fit(X, y, method)
    print(f"{method:15s} outliers {r.outlier_indices.tolist()}  coefficients {np.round(r.params, 3)}")
