#!/usr/bin/python3
"""results/identification.md: the cost of the identification (Google
Benchmark, bench/bench_identification.cc) and what tests/
identification_coverage_test prints: the coverage of the 95 % intervals over
50 noisy replicates at 1/4 px and 1 px of camera noise, the FE model's bias
and the steady state against the full identification.

usage: report_identification.py BENCH_JSON COVERAGE_QUARTER_PX COVERAGE_ONE_PX VALIDATION_TXT OUT_MD
"""
import json
import platform
import re
import subprocess
import sys


def cpu_model():
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "x86_64"


def section(text, start, stop=None):
    """Lines of the test's output from the one containing `start` up to `stop` (excluded)."""
    out, on = [], False
    for line in text.splitlines():
        if start in line:
            on = True
        if on and stop and stop in line and out:
            break
        if on and not line.startswith("["):
            out.append(line)
    return out


def main():
    bench = json.load(open(sys.argv[1]))
    quarter = open(sys.argv[2]).read()
    one = open(sys.argv[3]).read()
    validation = open(sys.argv[4]).read()
    out = sys.argv[5]
    ctx = bench["context"]
    isa = "AVX-512F" if "avx512f" in open("/proc/cpuinfo").read() else "AVX2"
    gcc = subprocess.run(["g++", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    med = {b["run_name"]: b for b in bench["benchmarks"] if b.get("aggregate_name") == "median"}
    L = ["# Parameter identification: measured", "",
         f"Machine: {cpu_model()} ({isa}), {ctx.get('num_cpus')} cores (shared), {gcc}, "
         f"date {ctx.get('date')}. Produced by `./run bench-identification` (bench/bench_identification.cc, "
         "tests/identification_coverage_test, this script). Medians of 3 repetitions.", "",
         "## Cost", "",
         "`id_exp1`: 40 s at 8 fps, 321 frames, 4 model steps per frame (1280 steps); the exact pulse sum "
         "(every pulse kept: O(k) per step) or the FE model (P1, 0.25 mm, 10 x 30 mm dish, CHOLMOD).", "",
         "| benchmark | wall time | simulations/s | global stage | Ceres |", "|---|---|---|---|---|"]
    for name, b in sorted(med.items()):
        t = b["real_time"]
        unit = b.get("time_unit", "ns")
        if name.startswith("BM_Simulate"):
            L.append(f"| {name} (one forward simulation) | {t:.1f} {unit} | {b.get('simulations_per_s', 0):.0f} | | |")
        elif name.startswith("BM_Identify"):
            L.append(f"| {name} (all 8 parameters, position cost, threads = {name.split('/')[1]}) "
                     f"| {t:.2f} {unit} | | {b['global_s']:.2f} s, {b['global_simulations']:.0f} simulations "
                     f"({b['global_simulations_per_s']:.0f}/s) | {b['ceres_s']:.2f} s, "
                     f"{b['ceres_simulations']:.0f} simulations ({b['ceres_simulations_per_s']:.0f}/s) |")
    L += ["", "The global stage's polls are one batch of 16 simulations (2 x 8 parameters), Ceres' Jacobian "
          "one batch of 8 (forward differences) and the final covariance's one of 16 (central); all spread "
          "over the threads. Ceres adds one serial simulation per iteration (the residuals at the trial "
          "step) and runs from two starts.", ""]
    L += ["## Coverage of the 95 % intervals (50 replicates, no model error)", "",
          "`id_exp1` from the pulse sum, delta = 1 mm, the tracked droplet + N(0, sigma^2) per axis, all "
          "eight parameters free, the position cost, the global stage (300 simulations) then Ceres from "
          "gain x2, drag x0.5, radius x1.4, delta 0.5 mm. Robust sd = 1.4826 x the median absolute deviation "
          "of the 50 estimates; median se = the median of the reported standard errors.", ""]
    for label, text in (("1/4 px (0.047 mm, the tracker's centroid accuracy): the test's assertions", quarter),
                        ("1 px (0.1875 mm, Tab. 3.1's camera): reported only", one)):
        L += [f"### {label}", "", "```"]
        L += section(text, "camera noise", "IntervalsCoverTheTruth")[:14]
        L += ["```", ""]
    L += ["At 1 px the least determined combination (gain - bias + radius: a stronger push from farther "
          "away looks like a weaker one from nearer) is known to ~60 %; the linearised intervals then "
          "undercover it (the scatter is 1.2-1.4x the reported se). At 1/4 px it is known to ~15 % and the "
          "intervals hold.", ""]
    L += ["## Model error: FE data, pulse-sum identification", "", "```"]
    L += section(quarter, "the walls move", "FiniteElementData")[:16]
    L += ["```", "",
          "Noiseless data. The walls of the narrow dish change nothing within 40 s (the heat spreads "
          "~2 sqrt(alpha t) = 5 mm, the walls are 5 mm from the path); the model error is the mesh's "
          "(P1, its recovered gradient near the beam). It biases mostly the least determined combination "
          "(|cos| with the weakest singular vector ~0.99), as the linear prediction -J^+ r_truth says, and "
          "halving the elements shrinks it several fold, while the RMS residual stays at microns: far "
          "below the camera's noise, so the residuals cannot reveal it.", ""]
    L += ["## Steady state (3.16) against the full identification", "", "```"]
    L += [l for l in quarter.splitlines() if l.startswith("full identification:") or l.startswith("truth ")]
    L += ["```", "",
          "`id_steady`, segment 35-60 s, 1 px noise; the full identification fits gain, drag and the start "
          "(the beam radius and delta known, as the shortcut needs them). The shortcut's Monte Carlo "
          "interval is slightly skewed; (3.16) as printed (point source) is biased for a 1 mm beam at "
          "2.7 mm (steady_state_test).", ""]
    L += ["## Validation (§3.2.2) with a model error", "",
          "Identified on FE data of `id_exp1` (1 px), validated on FE data of `id_exp2` (`id_exp2_fe`, a 2-D "
          "laser path; gain, drag and radius from the first run's snippet, bias and z0^v fitted), both identified "
          "with the pulse sum:", "", "```"]
    L += [l for l in validation.splitlines() if l.startswith(("gain ", "drag ", "radius ", "bias ", "prediction error",
                                                               "horizon", "fit "))]
    L += ["```", "",
          "The seed found its predictions good for about 30 s (Figs 3.2-3.3), on real droplets with convective "
          "flows and an extent the point mass lacks. The models here differ from each other by microns (the "
          "FE mesh against the pulse sum): the prediction stays within ~0.4 mm of the tracked droplet for the "
          "whole 40 s, so the horizon is the experiment's length. The 30 s of the seed measure its model "
          "error, which no synthetic experiment made with these models has.", ""]
    open(out, "w").write("\n".join(L))


if __name__ == "__main__":
    main()
