"""Redraws the paper's trade-off figure (Section IV: average rate per user and tracking NMSE of
ISNC against omega at lambda = 0.5, L = 5) from isnc.reproduce, with matplotlib.

    python isnc-py/examples/tradeoff.py [--seeds 2] [--out tradeoff.png]

The runs come from (and go into) the CLI's cache, out/reproduce/cache: after an
`isnc reproduce`, nothing runs again.
"""

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import isnc  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--cache", default=isnc.DEFAULT_CACHE)
    ap.add_argument("--out", default="tradeoff.png")
    a = ap.parse_args()
    runs = isnc.reproduce("paper", seeds=a.seeds, cache=a.cache, as_frame=False)["runs"]
    pick = (runs["variant"] == "paper") & (runs["scheme"] == "ISNC") & (runs["L"] == 5) & (
        np.abs(runs["lambda"] - 0.5) < 1e-12
    )
    omegas = np.unique(runs["omega"][pick])
    rate = [runs["avg_rate"][pick & (runs["omega"] == w)] for w in omegas]
    nmse = [runs["mean_nmse_lin"][pick & (runs["omega"] == w)] for w in omegas]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.errorbar(omegas, [r.mean() for r in rate], yerr=[r.std() for r in rate], marker="o",
                label="average rate per user (± sd over the seeds)")
    ax.set_xlabel("omega")
    ax.set_ylabel("rate (bit/s/Hz)")
    ax2 = ax.twinx()
    ax2.semilogy(omegas, [x.mean() for x in nmse], "s--", color="C1", label="tracking NMSE")
    ax2.set_ylabel("NMSE Tr C_e / MSE_max")
    ax.set_title(f"ISNC trade-off, lambda = 0.5, L = 5 ({a.seeds} seeds)")
    fig.legend(loc="upper center", bbox_to_anchor=(0.5, 0.88))
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}: omega {omegas.tolist()}")


if __name__ == "__main__":
    main()
