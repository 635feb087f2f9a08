#!/usr/bin/python3
"""PNG figures of a marangoni archive (run by `marangoni plot`).

Needs Debian's python3-h5py and python3-matplotlib. Writes into --output-dir:
paths.png, distance.png, speed.png, thermal.png, snapshot.png (when the
archive has field snapshots) and overview.png (all panels on one page).
"""
import argparse
import os
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def load(path):
    with h5py.File(path, "r") as f:
        if f.attrs.get("format", b"") not in (b"marangoni-archive", "marangoni-archive"):
            sys.exit(f"{path}: not a marangoni archive")
        ts = {k: f["timeseries"][k][()] for k in f["timeseries"]}
        snaps = {k: f["snapshots"][k][()] for k in f["snapshots"]}
        name = f["scenario"].attrs["path"]
        name = name.decode() if isinstance(name, bytes) else name
    return ts, snaps, name


def panel_paths(ax, ts):
    lp, dp = 1e3 * ts["laser_position"], 1e3 * ts["droplet_position"]
    ax.plot(lp[:, 0], lp[:, 1], color="tab:purple", lw=1.5, label="laser")
    ax.plot(dp[:, 0], dp[:, 1], color="tab:red", lw=1.5, label="droplet")
    ax.plot(dp[0, 0], dp[0, 1], "o", color="tab:red", ms=5)
    ax.plot(dp[-1, 0], dp[-1, 1], "s", color="tab:red", ms=5)
    ax.plot(lp[0, 0], lp[0, 1], "o", color="tab:purple", ms=5)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("laser and droplet paths (o start, s end)")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)


def panel_distance(ax, ts):
    d = 1e3 * np.linalg.norm(ts["laser_position"] - ts["droplet_position"], axis=1)
    ax.plot(ts["t"], d, color="k")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("laser-droplet distance [mm]")
    ax.set_title("laser-droplet distance")
    ax.grid(alpha=0.3)


def panel_speed(ax, ts):
    ax.plot(ts["t"], 1e3 * np.linalg.norm(ts["droplet_velocity"], axis=1), color="tab:red")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("droplet speed [mm/s]")
    ax.set_title("droplet speed")
    ax.grid(alpha=0.3)


def panel_thermal(ax, ts):
    ax.plot(ts["t"], ts["temperature"], color="tab:orange", label="temperature rise")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("temperature rise at droplet [K]", color="tab:orange")
    ax2 = ax.twinx()
    ax2.plot(ts["t"], np.linalg.norm(ts["gradient"], axis=1), color="tab:blue")
    ax2.set_ylabel("|grad w| at droplet [K/m]", color="tab:blue")
    ax.set_title("temperature and gradient at the droplet")
    ax.grid(alpha=0.3)


def panel_snapshot(ax, ts, snaps, fig):
    x, y, t, w = 1e3 * snaps["x"], 1e3 * snaps["y"], snaps["t"], snaps["temperature"]
    k = len(t) - 1
    im = ax.imshow(w[k], origin="lower", extent=[x[0], x[-1], y[0], y[-1]], cmap="inferno",
                   aspect="equal")
    fig.colorbar(im, ax=ax, label="temperature rise [K]")
    i = int(np.argmin(np.abs(ts["t"] - t[k])))
    dp, lp = 1e3 * ts["droplet_position"], 1e3 * ts["laser_position"]
    ax.plot(dp[: i + 1, 0], dp[: i + 1, 1], color="w", lw=1)
    ax.plot(dp[i, 0], dp[i, 1], "o", mfc="none", mec="w", ms=8, label="droplet")
    ax.plot(lp[i, 0], lp[i, 1], "+", color="c", ms=10, label="laser")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"temperature field at t = {t[k]:.2f} s")
    ax.legend(loc="upper right", fontsize=8)


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("archive")
    p.add_argument("--output-dir", required=True)
    a = p.parse_args()
    ts, snaps, name = load(a.archive)
    os.makedirs(a.output_dir, exist_ok=True)
    has_snap = snaps["t"].size > 0
    written = []

    def save(fig, stem):
        path = os.path.join(a.output_dir, stem + ".png")
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)

    for stem, fn in (("paths", panel_paths), ("distance", panel_distance),
                     ("speed", panel_speed), ("thermal", panel_thermal)):
        fig, ax = plt.subplots(figsize=(6, 4.5))
        fn(ax, ts)
        save(fig, stem)
    if has_snap:
        fig, ax = plt.subplots(figsize=(6.5, 5))
        panel_snapshot(ax, ts, snaps, fig)
        save(fig, "snapshot")

    fig, axes = plt.subplots(2, 3, figsize=(16, 9))
    panel_paths(axes[0, 0], ts)
    panel_distance(axes[0, 1], ts)
    panel_speed(axes[0, 2], ts)
    panel_thermal(axes[1, 0], ts)
    if has_snap:
        panel_snapshot(axes[1, 1], ts, snaps, fig)
    else:
        axes[1, 1].axis("off")
    ax = axes[1, 2]
    ax.plot(ts["t"], 1e3 * ts["laser_power"], color="tab:purple")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("laser power [mW]")
    ax.set_title("laser power")
    ax.grid(alpha=0.3)
    fig.suptitle(f"marangoni: {os.path.basename(a.archive)} ({name})")
    save(fig, "overview")
    for w in written:
        print(w)


if __name__ == "__main__":
    main()
