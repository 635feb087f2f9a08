#!/usr/bin/python3
"""Figures of `marangoni verify` (Appendix A, T1): profiles like Fig. A.1 and
the convergence of the pulse sum to Lemma 3. Reads the CSVs in the folder."""
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main():
    out = sys.argv[1]
    with open(os.path.join(out, "t1_profiles.csv")) as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(os.path.join(out, "t1_profiles.csv"), delimiter=",", skiprows=1)
    xi = 1e3 * data[:, 0]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
    for ax, want in ((axes[0], "point"), (axes[1], "gauss")):
        ax.plot(xi, data[:, 1], "k-", lw=2, label="M1 Lemma 3 (point, continuous)")
        for i, n in enumerate(names[2:], start=2):
            if want in n and "40ms" not in n:
                ax.plot(xi, data[:, i], lw=1.2, label=n)
        ax.set_xlabel("xi = x - x_L [mm] (laser moving towards +xi)")
        ax.set_title("(a) point source" if want == "point" else "(b) Gaussian source")
        ax.set_ylim(0, 1.2 * np.max(data[np.abs(xi) > 0.3, 1]))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("temperature rise [K]")
    fig.suptitle("App. A T1: moving laser, u = 5 mm/s, p_L = 0.5 W, beta = 100 1/m (Tab. A.1)")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "t1_profiles.png"), dpi=120)

    c = np.loadtxt(os.path.join(out, "t1_convergence.csv"), delimiter=",", skiprows=1)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.loglog(1e3 * c[:, 0], c[:, 1], "o-", label="left rule (2.46)")
    ax.loglog(1e3 * c[:, 0], c[:, 2], "s-", label="midpoint rule")
    ax.loglog(1e3 * c[:, 0], c[-1, 1] * (c[:, 0] / c[-1, 0]), "k:", label="order 1")
    ax.loglog(1e3 * c[:, 0], c[-1, 2] * (c[:, 0] / c[-1, 0]) ** 2, "k--", label="order 2")
    ax.set_xlabel("pulse step dt [ms]")
    ax.set_ylabel("max relative error vs Lemma 3")
    ax.set_title("M2 (point pulses) -> M1 as dt -> 0")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "t1_convergence.png"), dpi=120)
    print(os.path.join(out, "t1_profiles.png"))
    print(os.path.join(out, "t1_convergence.png"))


def fe_figures(out):
    path = os.path.join(out, "t234_profiles.csv")
    if not os.path.exists(path):
        return
    with open(path) as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    xi = 1e3 * data[:, 0]
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8), sharey=True)
    panels = (("T2: M3 Gaussian, dt 10/60 ms", lambda n: n.startswith("M3 gauss") and "40ms" not in n),
              ("T3: point source, dt = 40 ms", lambda n: "point" in n),
              ("T4: Gaussian, dt = 40 ms", lambda n: "gauss" in n and "40ms" in n))
    for ax, (title, keep) in zip(axes, panels):
        if "point" in title:
            ax.plot(xi, data[:, 1], "k-", lw=2, label="M1 Lemma 3")
        for i, n in enumerate(names[2:], start=2):
            if keep(n):
                ax.plot(xi, data[:, i], "--" if n.startswith("M2") else "-", lw=1.3, label=n)
        ax.set_title(title)
        ax.set_xlabel("xi = x - x_L [mm]")
        ax.set_ylim(0, 1.2 * np.max(data[np.abs(xi) > 0.3, 2:]))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("temperature rise [K]")
    fig.suptitle("App. A T2-T4: FE (M3, 0.2 mm mesh, load with l_z) against pulse sums (M2) and Lemma 3 (M1)")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "t234_profiles.png"), dpi=120)
    c = np.loadtxt(os.path.join(out, "fe_convergence.csv"), delimiter=",", skiprows=1)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    axes[0].loglog(1e3 * c[:, 0], c[:, 1], "o-", label="FE vs Lemma 2")
    axes[0].loglog(1e3 * c[:, 0], c[-1, 1] * (c[:, 0] / c[-1, 0]) ** 2, "k--", label="order 2")
    axes[0].set_xlabel("element size h [mm]")
    axes[1].loglog(1e3 * c[:, 2], c[:, 3], "s-", label="Crank-Nicolson vs exact in time")
    axes[1].loglog(1e3 * c[:, 2], c[-1, 3] * (c[:, 2] / c[-1, 2]) ** 2, "k--", label="order 2")
    axes[1].set_xlabel("time step dt [ms]")
    for ax in axes:
        ax.set_ylabel("max relative error")
        ax.grid(alpha=0.3, which="both")
        ax.legend()
    fig.suptitle("FE convergence against the exact Gaussian pulse (Lemma 2, corrected)")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fe_convergence.png"), dpi=120)
    print(os.path.join(out, "t234_profiles.png"))
    print(os.path.join(out, "fe_convergence.png"))


if __name__ == "__main__":
    main()
    fe_figures(sys.argv[1])
