"""Fly `optimal` and `paper` and plot the estimate converging on the true
centre-of-mass offset: each axis's error (estimate minus truth) with its
1-sigma band, on a log time axis.

    python3 converge.py                      # each scenario's own duration
    python3 converge.py --duration 600 --out converge.png
"""

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import comcal  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated seconds (default: each scenario's own)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="converge.png")
    a = ap.parse_args()

    names = ["optimal", "paper"]
    fig, axes = plt.subplots(1, len(names), figsize=(11, 4), sharey=False)
    for ax, name in zip(axes, names):
        r = comcal.run(name, seed=a.seed, duration_s=a.duration)
        ts = r.timeseries
        t = ts["t_s"]
        for k, axis in enumerate("xyz"):
            err = ts[f"fused_estimate_{axis}_um"] - r.truth_um[k]
            sigma = ts[f"fused_sigma_{axis}_um"]
            (line,) = ax.plot(t, err, lw=1, label=f"{axis} error")
            ax.fill_between(t, -sigma, sigma, color=line.get_color(), alpha=0.15)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xscale("log")
        # Wide enough for the final 3-sigma band of every axis.
        lim = max(50.0, 3.5 * max(r.sigma_um))
        ax.set_ylim(-lim, lim)
        ax.set_xlabel("time, s")
        ax.set_ylabel("estimate - truth, um (band: 1-sigma)")
        ax.set_title(f"{name}: RMS error {r.rms_error_um:.2f} um after {r.sim_s:.0f} s")
        ax.legend(loc="upper right", fontsize=8)
        print(f"{name}: estimate {r.estimate_um} um, 1-sigma {r.sigma_um} um, "
              f"RMS error {r.rms_error_um:.2f} um, CR bound RMS {r.bound_rms_um:.2f} um")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"figure: {a.out}")


if __name__ == "__main__":
    main()
