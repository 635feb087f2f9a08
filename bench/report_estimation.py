#!/usr/bin/python3
"""results/estimation.md: the droplet filters' thermal-gradient estimate against
the FE truth, beside differentiating the camera's positions twice, and the
estimators' per-step cost.

usage: report_estimation.py MARANGONI ARCHIVE BENCH_JSON LIQUID_MD OUT_MD [--seeds N]

ARCHIVE is `marangoni mpc scenarios/estimate_fe_track.toml` (FE model). For each
camera seed the archive is filmed at 8 fps with 1 px noise (0.1875 mm) by
`marangoni estimate`, and each filter's gradient is compared with the FE
truth at its input time. The double difference is computed here, from the
same frames, independently of the engine:
  a_k = (x_{k+1} - 2 x_k + x_{k-1}) / dt^2,  v_k = (x_{k+1} - x_{k-1}) / (2 dt),
  grad w_k = (a_k + (c/m) |v_k| v_k) / (b/m)      (2.88 solved for the gradient)
against the truth at t_k.
"""
import json
import platform
import subprocess
import sys
import tempfile
import tomllib

import h5py
import numpy as np


def run_estimate(marangoni, archive, out, seed, extra):
    subprocess.run([marangoni, "estimate", archive, "-o", out, "--force", "-q", "--seed", str(seed)]
                   + extra, check=True)
    with h5py.File(out, "r") as f:
        e = f["estimation"]
        return {k: e[k][()] for k in ("t", "measured", "gradient", "gradient_covariance", "nis", "dof")} | {
            "truth": e["truth/gradient_at_input_time"][()],
            "truth_frame": e["truth/gradient"][()],
            "input_time": e["input_time"][()],
        }


def stats(error, truth):
    """RMS of |error| (K/m), bias per component, RMS of |truth|."""
    return (float(np.sqrt(np.mean(np.sum(error**2, axis=1)))), error.mean(axis=0),
            float(np.sqrt(np.mean(np.sum(truth**2, axis=1)))))


def main():
    args = sys.argv[1:]
    seeds = 30
    if "--seeds" in args:
        i = args.index("--seeds")
        seeds = int(args[i + 1])
        del args[i:i + 2]
    marangoni, archive, bench_json, liquid_md, out_md = args
    with h5py.File(archive, "r") as f:
        scenario = tomllib.loads(f["scenario/text"][()].decode())
    d = scenario["droplet"]
    c_over_m, b_over_m = d["drag"] / d["mass"], d["thermal_gain"] / d["mass"]
    burn_in = 1.0  # s: the priors' transient
    variants = [("random walk, q_d = 0.1 (K/m)^2/s", ["--input-noise", "0.1"]),
                ("random walk, q_d = 1 (default)", []),
                ("random walk, q_d = 10", ["--input-noise", "10"]),
                ("free input (Algorithm 3, Gillijns-De Moor)", ["--input-model", "free"])]
    rows = {name: [] for name, _ in variants}
    double_diff, zero, nis_means, nees_means = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(1, seeds + 1):
            for name, extra in variants:
                r = run_estimate(marangoni, archive, f"{tmp}/e.h5", seed, extra)
                keep = (r["input_time"] >= burn_in) & np.all(np.isfinite(r["gradient"]), axis=1)
                err = r["gradient"][keep] - r["truth"][keep]
                rows[name].append(stats(err, r["truth"][keep]))
                if extra == []:
                    ok = (r["dof"] > 0) & (r["t"] >= burn_in)
                    nis_means.append(float(np.mean(r["nis"][ok])))
                    # NEES of the gradient against the truth at its input time.
                    P = r["gradient_covariance"][keep]
                    nees_means.append(float(np.mean([e @ np.linalg.solve(p, e) for e, p in zip(err, P)])))
                if name.startswith("free"):
                    # The double difference, from the same frames.
                    t, x = r["t"], r["measured"]
                    dt = np.diff(t)
                    k = np.arange(1, len(t) - 1)
                    finite = np.all(np.isfinite(x), axis=1)
                    k = k[(t[k] >= burn_in) & finite[k - 1] & finite[k] & finite[k + 1]]
                    h = 0.5 * (dt[k - 1] + dt[k])
                    a = (x[k + 1] - 2 * x[k] + x[k - 1]) / (h**2)[:, None]
                    v = (x[k + 1] - x[k - 1]) / (2 * h)[:, None]
                    g = (a + c_over_m * np.linalg.norm(v, axis=1)[:, None] * v) / b_over_m
                    truth = r["truth_frame"][k]
                    double_diff.append(stats(g - truth, truth))
                    zero.append(stats(-truth, truth))

    def line(name, values):
        rms = np.median([v[0] for v in values])
        bias = np.median([v[1] for v in values], axis=0)
        return f"| {name} | {rms:.3f} | ({bias[0]:+.3f}, {bias[1]:+.3f}) |"

    with open(bench_json) as f:
        bench = json.load(f)
    context = bench["context"]
    medians = {b["run_name"]: b for b in bench["benchmarks"] if b.get("aggregate_name") == "median"}
    cpu = "unknown"
    try:
        cpu = next(l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    compiler = subprocess.run(["c++", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    flags = set()
    try:
        flags = set(next(l.split(":", 1)[1].split() for l in open("/proc/cpuinfo") if l.startswith("flags")))
    except (OSError, StopIteration):
        pass
    isa = ", ".join(f for f in ("avx512f", "avx2", "fma", "sse4_2") if f in flags) or "unknown"
    lines = [
        "# Estimation: the thermal gradient and the per-step cost",
        "",
        "Made by `./run bench-estimation` (`bench/report_estimation.py`); numbers are medians.",
        f"Machine: {cpu}, {context.get('num_cpus')} cores, {platform.machine()}; {compiler}; "
        f"Release (`-O3`, the project's flags), run {context.get('date', '')}. The CPU has {isa};",
        "the estimators are compiled for the baseline x86-64 ISA (SSE2: Eigen's small dense",
        "products, no dispatch): the same instructions on Intel and AMD; not measured on Intel.",
        "",
        "## The gradient at the droplet against the FE truth",
        "",
        f"Truth: `marangoni mpc scenarios/estimate_fe_track.toml` (the path-following MPC on the FE",
        f"model, CHOLMOD, Tab. 4.5 mesh; {len(r['t'])} frames, the droplet pushed along a 42 mm",
        "serpentine). Camera: 8 fps, 1 px = 0.1875 mm noise per axis (90 mm dish on 480 px),",
        f"{seeds} noise seeds; frames before t = {burn_in:g} s left out. Each filter's gradient is",
        "compared with the FE gradient at its input time; the double difference with the FE",
        "gradient at the frame (computed by this script from the same frames, not by the engine).",
        "",
        "| estimate | RMS error, K/m | bias (x, y), K/m |",
        "|---|---|---|",
    ]
    for name, _ in variants:
        lines.append(line(name, rows[name]))
    lines.append(line("positions differentiated twice (three-point, with the drag term)", double_diff))
    lines.append(line("zero (no estimate: the RMS of the truth itself)", zero))
    lines += [
        "",
        f"Default random-walk filter: mean NIS {np.median(nis_means):.2f} (2 degrees of freedom),",
        f"mean gradient NEES {np.median(nees_means):.2f} (2 degrees of freedom; the truth is not a",
        "random walk, so this says how honest the reported P^d is on an FE truth).",
        "",
        "The free-input filter is unbiased for any gradient but spends each frame's two",
        "positions on the two gradient components: it is the double difference with the",
        "model's drag, and as noisy. The random walk trades a lag for the noise; at 8 fps and",
        "1 px only it is informative at these gradients. The gradient is small at the",
        "droplet (~1 K/m at 3 mW): the accelerations it causes (b/m g ~ 5e-3 m/s^2, i.e.",
        "0.08 mm per frame^2) are below the camera noise in any single frame.",
        "",
        "## Per-step cost (Google Benchmark, one core)",
        "",
        "| benchmark | median per step | share of a 30 ms MPC period |",
        "|---|---|---|",
    ]
    for name, b in medians.items():
        ns = b["real_time"] * {"ns": 1, "us": 1e3, "ms": 1e6}[b["time_unit"]]
        lines.append(f"| `{name.replace('_median', '')}` | {ns / 1e3:.2f} us | {ns / 30e6 * 100:.4f} % |")
    lines += ["", "The liquid filter (Algorithm 5) on the modal basis: see", "",
              f"[estimation_liquid.md](estimation_liquid.md).", ""]
    with open(out_md, "w") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
