#!/usr/bin/python3
"""PNG figures of a marangoni archive (run by `marangoni plot`).

Needs Debian's python3-h5py and python3-matplotlib. Writes into --output-dir:
paths.png, distance.png, speed.png, thermal.png, snapshot.png (when the
archive has field snapshots) and overview.png (all panels on one page). An
MPC archive (/mpc) adds, like the seed's Figs 4.8-4.15: mpc_paths.png
(reference, laser and droplet paths), mpc_curvilinear.png (s and n over time),
mpc_hysteresis.png (laser-droplet distance against droplet speed),
mpc_target.png (the laser target, the laser and the bounds on x_L per axis),
mpc_solves.png (solve wall time against T_MPC, evaluations) and
mpc_overview.png. An estimation archive (/estimation, `marangoni estimate`)
adds (droplet filters) estimation_position.png (the position error per axis against the truth,
or the measurement residual without one, with the filter's +-2 sigma),
estimation_velocity.png (estimate +-2 sigma and truth), estimation_gradient.png
(the gradient estimate +-2 sigma against the truth) and estimation_nis.png
(the NIS with its per-frame 95 % chi-square band and the band of its mean);
gantry-dual adds estimation_gantry.png and liquid-dual estimation_liquid.png
(the parameter estimates +-2 sigma over time against the truth). A live
loop archive (/hw/loop, `marangoni gantry run`) adds live_timing.png (each
step's lateness, the gaps between retargets against T_MPC + 5 ms, each solve's
finish against its due time, misses marked) and live_estimate.png (the droplet
filter's estimate +-2 sigma per axis against the truth and the frames, and the
state predicted to each command's effect time against the truth then). An
identification archive (/identification, `marangoni identify`) adds, like the
seed's Figs 3.1-3.3, identification.png (laser, tracked and predicted droplet
paths; measured and predicted laser-droplet distance; the residuals) and,
for --validate, validation.png (the same and the prediction error over time);
--steady adds steady_state.png (the Monte Carlo's ratios and the sensitivity
map of c_D/(b_D beta) over v_ss and xi_ss, Fig. 3.5).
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
        mpc = None
        if "mpc" in f:
            mpc = {k: f["mpc"][k][()] for k in f["mpc"] if isinstance(f["mpc"][k], h5py.Dataset)}
            mpc["solves"] = {k: f["mpc/solves"][k][()] for k in f["mpc/solves"]}
            mpc["period"] = float(np.median(np.diff(mpc["solves"]["t"]))) if mpc["solves"]["t"].size > 1 else 0.0
        estimation = None
        if "estimation" in f:
            estimation = {}
            f["estimation"].visititems(
                lambda k, v: estimation.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset) else None)
            estimation["summary"] = {k: float(v) for k, v in f["summary"].attrs.items()}
        live = None
        if "hw" in f and "loop" in f["hw"]:
            live = {}
            for group in ("loop", "frames", "cycles"):
                if group in f["hw"]:
                    for k in f["hw"][group]:
                        live[group + "/" + k] = f["hw"][group][k][()]
    return ts, snaps, name, mpc, estimation, live


def load_identification(path):
    with h5py.File(path, "r") as f:
        if "identification" not in f:
            return None
        out = {}
        f["identification"].visititems(lambda k, v: out.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset) else None)
        out["summary"] = {k: float(v) for k, v in f["summary"].attrs.items()}
        return out


def panel_identification(axes, d, prefix, title):
    """Figs 3.1-3.3: paths, distance measured and predicted, residuals (/identification[/validation])."""
    g = lambda k: d[prefix + k]
    t, laser, meas, pred = g("t"), g("laser"), g("measured"), g("predicted")
    ax = axes[0]
    ax.plot(1e3 * laser[:, 0], 1e3 * laser[:, 1], color="tab:red", lw=1.2, label="laser")
    ax.plot(1e3 * meas[:, 0], 1e3 * meas[:, 1], ".", ms=2.5, color="0.4", label="tracked droplet")
    ax.plot(1e3 * pred[:, 0], 1e3 * pred[:, 1], color="tab:blue", lw=1.2, label="predicted droplet")
    pm = g("point_mass")
    ax.plot(1e3 * pm[:, 0], 1e3 * pm[:, 1], "--", color="tab:blue", lw=0.8, label="point mass (3.5)")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.set_title(title + ": paths")
    ax.grid(alpha=0.3)
    ax = axes[1]
    ax.plot(t, 1e3 * g("measured_distance"), ".", ms=2.5, color="0.4", label="measured d̂")
    ax.plot(t, 1e3 * g("distance"), color="tab:blue", label="model d + delta")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("laser-droplet distance [mm]")
    ax.legend(fontsize=8)
    ax.set_title("distance (3.3)")
    ax.grid(alpha=0.3)
    ax = axes[2]
    if prefix + "position_error" in d:
        ax.plot(t, 1e3 * g("position_error"), color="tab:orange", label="|predicted - tracked|")
        ax.axhline(1.0, color="k", ls=":", lw=0.8, label="1 mm")
        ax.set_ylabel("prediction error [mm]")
        ax.set_title(f"prediction error (horizon {d['summary'].get('identification_validation_horizon', 0):.1f} s)")
    else:
        r = g("residual")
        ax.plot(np.arange(r.size), 1e3 * r, ".", ms=2.5, color="tab:green")
        ax.set_xlabel("residual index (frame order)")
        ax.set_ylabel("residual [mm]")
        ax.set_title("residuals at the estimate")
    ax.grid(alpha=0.3)
    if prefix + "position_error" in d:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=8)


def panel_steady(axes, d):
    """Fig. 3.5: the ratio over (v_ss, xi_ss) and the Monte Carlo's non-Gaussian spread."""
    s = d["summary"]
    ax = axes[0]
    samples = d["steady/samples"]
    ax.hist(samples, bins=60, color="tab:blue", alpha=0.7)
    for key, style in (("steady_ratio", "-"), ("steady_lower", ":"), ("steady_upper", ":")):
        ax.axvline(s[key], color="k", ls=style, lw=1)
    ax.set_xlabel("c_D / (b_D beta)")
    ax.set_ylabel("replicates")
    ax.set_title(f"Monte Carlo (skewness {s['steady_skewness']:.2f}); 95 % dotted")
    ax = axes[1]
    v, xi, r = d["steady/map_speed"], d["steady/map_distance"], d["steady/map_ratio"]
    c = ax.contourf(1e3 * v, 1e3 * xi, np.log10(np.abs(r)), levels=30, cmap="viridis")
    plt.colorbar(c, ax=ax, label="log10 |c_D / (b_D beta)|")
    ax.plot(1e3 * s["steady_speed"], 1e3 * s["steady_distance"], "r+", ms=12, mew=2, label="measured")
    ax.set_xlabel("v_ss [mm/s]")
    ax.set_ylabel("xi_ss [mm]")
    ax.legend(fontsize=8)
    ax.set_title("sensitivity (Fig. 3.5)")
def load_ocp(path):
    """The /ocp group of `marangoni ocp` (README "marangoni ocp"), or None."""
    with h5py.File(path, "r") as f:
        if "ocp" not in f:
            return None
        o = {}
        f["ocp"].visititems(lambda k, v: o.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset) else None)
        o["summary"] = {k: float(v) for k, v in f["summary"].attrs.items()}
    return o


def panel_ocp_paths(ax, ts, o):
    """Seed Fig. 4.4: droplet and laser paths (OCP nodes, re-simulation, MPC guess)."""
    ax.plot(1e3 * o["guess/laser_position"][:, 0], 1e3 * o["guess/laser_position"][:, 1], ":",
            color="tab:red", alpha=0.5, label="laser, MPC guess")
    ax.plot(1e3 * o["laser_position"][:, 0], 1e3 * o["laser_position"][:, 1], ".-", color="tab:red",
            ms=3, lw=0.8, label="laser, OCP")
    ax.plot(1e3 * o["droplet_position"][:, 0], 1e3 * o["droplet_position"][:, 1], ".-", color="tab:blue",
            ms=3, label="droplet, OCP")
    ax.plot(1e3 * ts["droplet_position"][:, 0], 1e3 * ts["droplet_position"][:, 1], "--", color="black",
            lw=1, label="droplet, re-simulated")
    ax.plot(1e3 * o["target"][0], 1e3 * o["target"][1], "k*", ms=10, label="target")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title("droplet and laser paths (Fig. 4.4)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def panel_ocp_x(ax, o):
    """Seed Fig. 4.5: droplet and laser x positions."""
    ax.plot(o["time"], 1e3 * o["laser_position"][:, 0], color="tab:red", label="laser")
    ax.plot(o["time"], 1e3 * o["droplet_position"][:, 0], color="tab:blue", label="droplet")
    ax.axhline(1e3 * o["target"][0], color="gray", ls=":", label="target")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("x [mm]")
    ax.set_title("positions along x (Fig. 4.5)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def panel_ocp_speed_distance(axes, ts, o):
    """Seed Fig. 4.6: droplet velocity along x, droplet-laser distance; Eq. 31's optimum."""
    axes[0].plot(o["time"], 1e3 * o["droplet_velocity"][:, 0], color="tab:blue", label="OCP nodes")
    axes[0].plot(ts["t"], 1e3 * ts["droplet_velocity"][:, 0], "--", color="black", lw=1, label="re-simulated")
    u = o["summary"].get("ocp_steady_speed")
    if u:
        axes[0].axhline(1e3 * u, color="tab:green", ls=":", label="steady pushing optimum (31)")
    axes[0].set_ylabel("droplet v_x [mm/s]")
    axes[0].set_title("droplet velocity (Fig. 4.6a)")
    axes[0].legend(fontsize=8)
    d = np.linalg.norm(o["droplet_position"] - o["laser_position"], axis=1)
    axes[1].plot(o["time"], 1e3 * d, color="tab:purple")
    xi = o["summary"].get("ocp_steady_offset")
    if xi:
        axes[1].axhline(1e3 * xi, color="tab:green", ls=":", label="xi* of (31)")
        axes[1].legend(fontsize=8)
    axes[1].set_xlabel("t [s]")
    axes[1].set_ylabel("|x_D - x_L| [mm]")
    axes[1].set_title("droplet-laser distance (Fig. 4.6b)")
    for ax in axes:
        ax.grid(alpha=0.3)


def panel_ocp_thermal(axes, ts, o):
    """Seed Fig. 4.7: temperature rise and gradient at the droplet (re-simulated)."""
    axes[0].plot(ts["t"], ts["temperature"], color="tab:orange")
    axes[0].set_ylabel("w at the droplet [K]")
    axes[0].set_title("temperature (Fig. 4.7a)")
    axes[1].plot(ts["t"], ts["gradient"][:, 0], color="tab:orange", label="re-simulated")
    axes[1].plot(o["time"], o["gradient"][:, 0], ".", color="tab:brown", ms=3, label="OCP nodes")
    axes[1].set_xlabel("t [s]")
    axes[1].set_ylabel("dw/dx at the droplet [K/m]")
    axes[1].set_title("temperature gradient (Fig. 4.7b)")
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)


def panel_live_timing(axes, live):
    """Lateness per step, gaps between retargets, solve finish against due."""
    t = live["loop/t"]
    ax = axes[0]
    ax.plot(t, 1e3 * live["loop/lateness"], lw=0.8, color="tab:blue")
    ax.set_ylabel("step lateness [ms]")
    ax.set_title("live loop timing")
    ax.grid(alpha=0.3)
    ax = axes[1]
    re = live["loop/retargeted"]
    if re.size > 1:
        ax.plot(re[1:], 1e3 * np.diff(re), lw=0.8, color="tab:green", label="gap between retargets")
    if "cycles/launched" in live and live["cycles/launched"].size > 1:
        period = float(np.median(np.diff(live["cycles/launched"])))
        ax.axhline(1e3 * period + 5.0, color="k", ls="--", lw=0.8, label="T_MPC + 5 ms")
    ax.set_ylabel("gap [ms]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[2]
    if "cycles/launched" in live:
        lau, due, fin = live["cycles/launched"], live["cycles/due"], live["cycles/finished"]
        ok = live["cycles/in_time"] > 0.5
        done = fin > 0
        ax.plot(lau[done], 1e3 * (fin - lau)[done], ".", ms=3, color="tab:blue", label="solve finished")
        ax.plot(lau, 1e3 * (due - lau), "-", lw=0.8, color="k", label="due (budget)")
        miss = done & ~ok
        if miss.any():
            ax.plot(lau[miss], 1e3 * (fin - lau)[miss], "x", color="tab:red", label=f"missed ({miss.sum()})")
        ax.legend(fontsize=8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("after launch [ms]")
    ax.grid(alpha=0.3)


def panel_live_estimate(axes, live, ts):
    """The filter's estimate +-2 sigma per axis against the truth and the frames."""
    if "frames/estimate" not in live:
        for ax in axes:
            ax.text(0.5, 0.5, "no estimator (legacy loop)", ha="center", transform=ax.transAxes)
        return
    tc = live["frames/captured"]
    est, cov = live["frames/estimate"], live["frames/covariance"]
    meas, truth = live["frames/measured"], live["frames/truth"]
    for i, ax in enumerate(axes[:2]):
        sig = 2.0 * np.sqrt(np.maximum(cov[:, i, i], 0.0))
        ax.fill_between(tc, 1e3 * (est[:, i] - sig), 1e3 * (est[:, i] + sig), color="tab:blue", alpha=0.25,
                        label="estimate +-2 sigma")
        ax.plot(tc, 1e3 * est[:, i], color="tab:blue", lw=1)
        ax.plot(tc, 1e3 * meas[:, i], ".", color="tab:gray", ms=3, label="frames")
        if np.isfinite(truth[:, i]).any():
            ax.plot(ts["t"], 1e3 * ts["droplet_position"][:, i], color="k", lw=0.8, label="truth")
        if "cycles/predicted" in live:
            ok = live["cycles/in_time"] > 0.5
            ax.plot(live["cycles/effect"][ok], 1e3 * live["cycles/predicted"][ok, i], ".", ms=2,
                    color="tab:orange", label="predicted to the effect time")
        ax.set_ylabel(("x", "y")[i] + " [mm]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title("droplet estimate in the loop")
    ax = axes[2]
    if np.isfinite(truth).any():
        err = np.linalg.norm(est[:, :2] - truth, axis=1)
        ax.plot(tc, 1e3 * err, color="tab:blue", lw=1, label="|estimate - truth|")
        sig = 2.0 * np.sqrt(np.maximum(cov[:, 0, 0] + cov[:, 1, 1], 0.0))
        ax.plot(tc, 1e3 * sig, color="tab:blue", ls="--", lw=0.8, label="2 sigma")
        ax.legend(fontsize=7)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [mm]")
    ax.grid(alpha=0.3)


def _sigma2(cov, i):
    """2 sigma of component i from an N x 2 x 2 covariance."""
    return 2.0 * np.sqrt(np.maximum(cov[:, i, i], 0.0))


def panel_estimation_vector(axes, e, key, cov_key, truth_key, scale, unit, what):
    t = e["t"]
    for i, ax in enumerate(axes):
        est = scale * e[key][:, i]
        band = scale * _sigma2(e[cov_key], i)
        ax.fill_between(t, est - band, est + band, color="tab:blue", alpha=0.25, lw=0, label="estimate +-2 sigma")
        ax.plot(t, est, color="tab:blue", lw=1.0, label="estimate")
        if truth_key in e:
            ax.plot(t, scale * e[truth_key][:, i], color="k", lw=0.9, ls="--", label="truth")
        ax.set_ylabel(f"{what} {'xy'[i]} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")


def panel_estimation_position(axes, e):
    t = e["t"]
    truth = e.get("truth/position")
    for i, ax in enumerate(axes):
        band = 1e3 * _sigma2(e["position_covariance"], i)
        ax.fill_between(t, -band, band, color="tab:blue", alpha=0.25, lw=0, label="+-2 sigma (filter)")
        if truth is not None:
            ax.plot(t, 1e3 * (e["position"][:, i] - truth[:, i]), color="tab:blue", lw=1.0,
                    label="estimate - truth")
            ax.plot(t, 1e3 * (e["measured"][:, i] - truth[:, i]), ".", color="0.5", ms=2,
                    label="measured - truth")
        else:
            ax.plot(t, 1e3 * (e["measured"][:, i] - e["position"][:, i]), ".", color="tab:blue", ms=2,
                    label="measured - estimate")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"position error {'xy'[i]} [mm]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title("position error and the filter's 2 sigma")
    axes[-1].set_xlabel("t [s]")


def panel_estimation_nis(ax, e):
    s = e["summary"]
    t, nis = e["t"], e["nis"]
    used = np.isfinite(nis)
    gated = e["status"] == 2
    ax.semilogy(t[used], nis[used], ".", color="tab:blue", ms=3, label="NIS")
    if gated.any():
        ax.semilogy(t[gated & used], nis[gated & used], "x", color="tab:red", ms=4, label="gated")
    if "nis_band_low" in s:
        ax.axhspan(s["nis_band_low"], s["nis_band_high"], color="tab:green", alpha=0.15,
                   label=f"95% chi-square({int(s['nis_dof'])}) band")
        ax.axhline(s["mean_nis"], color="tab:orange", lw=1.2, label=f"mean {s['mean_nis']:.3g}")
        ax.axhspan(s["mean_nis_band_low"], s["mean_nis_band_high"], color="tab:orange", alpha=0.3,
                   label="95% band of the mean")
    else:
        ax.text(0.5, 0.5, "no NIS: the free-input filter leaves no innovation", transform=ax.transAxes,
                ha="center")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("NIS")
    ax.set_title("normalised innovation squared")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="best", fontsize=8)


def panel_dual_parameters(axes, e, group, labels, scales):
    """A dual's parameter estimates +-2 sigma over time against the truth (/estimation/GROUP)."""
    t = e[group + "/t"]
    p = e[group + "/parameters"]
    cov = e[group + "/parameter_covariance"]
    truth = e.get(group + "/truth/parameters")
    for i, ax in enumerate(axes):
        s = scales[i]
        ax.plot(t, s * p[:, i], color="tab:blue", label="estimate")
        ax.fill_between(t, s * (p[:, i] - _sigma2(cov, i)), s * (p[:, i] + _sigma2(cov, i)), color="tab:blue",
                        alpha=0.2, label="+-2 sigma")
        if truth is not None:
            ax.axhline(s * truth[i], color="k", ls="--", label="truth")
        ax.set_ylabel(labels[i])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")


def panel_mpc_paths(ax, ts, mpc):
    ref = 1e3 * mpc["path"]
    ax.plot(ref[:, 0], ref[:, 1], "--", color="0.4", lw=1.2, label="reference path")
    panel_paths(ax, ts)
    x = 1e3 * mpc["solves"]["laser"]
    ax.plot(x[:, 0], x[:, 1], ".", color="tab:purple", ms=2, alpha=0.5, label="MPC targets x_L*")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("reference tracking: paths")


def panel_mpc_curvilinear(ax, ts, mpc):
    ax.plot(ts["t"], 1e3 * mpc["s"], color="tab:blue", label="s (along the path)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("s [mm]", color="tab:blue")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(ts["t"], 1e3 * mpc["n"], color="tab:orange", label="n (lateral)")
    ax2.axhline(0.0, color="tab:orange", lw=0.5)
    ax2.set_ylabel("n [mm]", color="tab:orange")
    ax.set_title(f"curvilinear coordinates (max |n| = {1e3 * np.abs(mpc['n']).max():.3f} mm)")


def panel_mpc_hysteresis(ax, ts):
    d = 1e3 * np.linalg.norm(ts["laser_position"] - ts["droplet_position"], axis=1)
    v = 1e3 * np.linalg.norm(ts["droplet_velocity"], axis=1)
    sc = ax.scatter(d, v, c=ts["t"], s=4, cmap="viridis")
    plt.colorbar(sc, ax=ax, label="t [s]")
    ax.set_xlabel("laser-droplet distance [mm]")
    ax.set_ylabel("droplet speed [mm/s]")
    ax.set_title("distance-speed hysteresis (cf. Fig. 4.14)")
    ax.grid(alpha=0.3)


def panel_mpc_target(axes, ts, mpc):
    s = mpc["solves"]
    for i, (ax, axis) in enumerate(zip(axes, "xy")):
        ax.fill_between(s["t"], 1e3 * s["lower"][:, i], 1e3 * s["upper"][:, i], step="post",
                        color="tab:purple", alpha=0.12, label="bounds on x_L")
        ax.step(s["t"], 1e3 * s["laser"][:, i], where="post", color="tab:purple", lw=1, label="target x_L*")
        ax.plot(ts["t"], 1e3 * ts["laser_position"][:, i], color="k", lw=0.8, label="laser")
        ax.plot(ts["t"], 1e3 * ts["droplet_position"][:, i], color="tab:red", lw=0.8, label="droplet")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{axis} [mm]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title("laser target tracking within its bounds (cf. Fig. 4.15)")


def panel_mpc_solves(ax, mpc):
    s = mpc["solves"]
    ax.plot(s["t"], 1e3 * s["wall_time"], ".", ms=3, color="tab:green", label="solve wall time")
    if mpc["period"] > 0:
        ax.axhline(1e3 * mpc["period"], color="k", lw=1, label=f"T_MPC = {1e3 * mpc['period']:.0f} ms")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("wall time [ms]")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(s["t"], s["evaluations"], color="tab:gray", lw=0.8, label="evaluations")
    ax2.set_ylabel("evaluations per solve")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"MPC solves: {np.mean(s['fitted']) * 100:.1f}% within T_MPC")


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
    p.add_argument("--final-dir", help="where the figures end up (printed); default: --output-dir")
    a = p.parse_args()
    ts, snaps, name, mpc, estimation, live = load(a.archive)
    ident = load_identification(a.archive)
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

    if mpc is not None:
        fig, ax = plt.subplots(figsize=(6.5, 5))
        panel_mpc_paths(ax, ts, mpc)
        save(fig, "mpc_paths")
        fig, ax = plt.subplots(figsize=(7, 4.5))
        panel_mpc_curvilinear(ax, ts, mpc)
        save(fig, "mpc_curvilinear")
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        panel_mpc_hysteresis(ax, ts)
        save(fig, "mpc_hysteresis")
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        panel_mpc_target(axes, ts, mpc)
        save(fig, "mpc_target")
        fig, ax = plt.subplots(figsize=(7, 4.5))
        panel_mpc_solves(ax, mpc)
        save(fig, "mpc_solves")
        fig, axes = plt.subplots(2, 3, figsize=(17, 9.5))
        panel_mpc_paths(axes[0, 0], ts, mpc)
        panel_mpc_curvilinear(axes[0, 1], ts, mpc)
        panel_distance(axes[0, 2], ts)
        panel_mpc_hysteresis(axes[1, 0], ts)
        panel_mpc_target([axes[1, 1], axes[1, 2]], ts, mpc)
        fig.suptitle(f"marangoni MPC: {os.path.basename(a.archive)} ({name})")
        save(fig, "mpc_overview")
    if estimation is not None and "gantry/t" in estimation:
        fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        panel_dual_parameters(axes, estimation, "gantry", ["c_L/m_L [1/s]", "b_L/m_L [N/(A kg)]"], [1.0, 1.0])
        axes[0].set_title("gantry dual (Algorithm 2): parameters +-2 sigma against the truth")
        save(fig, "estimation_gantry")
    if estimation is not None and "liquid/t" in estimation:
        fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        panel_dual_parameters(axes, estimation, "liquid", ["alpha [1e-7 m^2/s]", "beta/(rho c_p) [1e-5 m^2 K/J]"],
                              [1e7, 1e5])
        axes[0].set_title("liquid dual (Algorithm 5): parameters +-2 sigma against the truth")
        save(fig, "estimation_liquid")
    if estimation is not None and "position" in estimation:
        e = estimation
        fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        panel_estimation_position(axes, e)
        save(fig, "estimation_position")
        fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        panel_estimation_vector(axes, e, "velocity", "velocity_covariance", "truth/velocity", 1e3, "mm/s", "velocity")
        axes[0].set_title("velocity")
        save(fig, "estimation_velocity")
        fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        panel_estimation_vector(axes, e, "gradient", "gradient_covariance", "truth/gradient_at_input_time", 1.0, "K/m",
                                "gradient")
        axes[0].set_title("thermal gradient at the droplet (at input_time)")
        save(fig, "estimation_gradient")
        fig, ax = plt.subplots(figsize=(8, 4.5))
        panel_estimation_nis(ax, e)
        save(fig, "estimation_nis")
    ocp = load_ocp(a.archive)
    if ocp is not None:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        panel_ocp_paths(ax, ts, ocp)
        save(fig, "ocp_paths")
        fig, ax = plt.subplots(figsize=(7, 4.5))
        panel_ocp_x(ax, ocp)
        save(fig, "ocp_x")
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        panel_ocp_speed_distance(axes, ts, ocp)
        save(fig, "ocp_speed_distance")
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        panel_ocp_thermal(axes, ts, ocp)
        save(fig, "ocp_thermal")
    if live is not None:
        fig, axes = plt.subplots(3, 1, figsize=(7.5, 8), sharex=True)
        panel_live_timing(axes, live)
        save(fig, "live_timing")
        fig, axes = plt.subplots(3, 1, figsize=(7.5, 8), sharex=True)
        panel_live_estimate(axes, live, ts)
        save(fig, "live_estimate")
    if ident is not None and "t" in ident:
        fig, axes = plt.subplots(1, 3, figsize=(17, 5))
        panel_identification(axes, ident, "", "identification")
        save(fig, "identification")
    if ident is not None and "validation/t" in ident:
        fig, axes = plt.subplots(1, 3, figsize=(17, 5))
        panel_identification(axes, ident, "validation/", "validation")
        save(fig, "validation")
    if ident is not None and "steady/samples" in ident:
        fig, axes = plt.subplots(1, 2, figsize=(13, 5))
        panel_steady(axes, ident)
        save(fig, "steady_state")
    for w in written:
        print(os.path.join(a.final_dir, os.path.basename(w)) if a.final_dir else w)


if __name__ == "__main__":
    main()
