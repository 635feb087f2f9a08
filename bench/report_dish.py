#!/usr/bin/python3
"""results/fe.md, section "The real dish (issue 17)": the setup, step and
forecast costs of bench/bench_dish.cc (Google Benchmark JSON; the setup run
once, the steps and forecasts as medians of repetitions, all variants in one
invocation) and what `marangoni mpc` and `marangoni budget` print on the dish
presets. Replaces the section if present, appends it otherwise.

usage: report_dish.py SETUP_JSON BENCH_JSON ACCURACY_TXT BUDGET_TXT FE_MD LABEL=MPC_TXT...
"""
import json
import platform
import re
import subprocess
import sys

MARK = "## The real dish (issue 17)"


def cpu_model():
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "x86_64"


def medians(bench):
    """name -> the median aggregate (or the single run)."""
    out = {}
    for b in bench["benchmarks"]:
        name = b.get("run_name", b["name"])
        if b.get("run_type") == "aggregate" and b.get("aggregate_name") != "median":
            continue
        if b.get("run_type") == "aggregate" or name not in out:
            out[name] = b
    return out


def grab(text, pattern, default="–"):
    m = re.search(pattern, text)
    return m.group(1) if m else default


def main():
    setup = medians(json.load(open(sys.argv[1])))
    bench = json.load(open(sys.argv[2]))
    runs = medians(bench)
    accuracy = open(sys.argv[3]).read()
    local_accuracy = open(sys.argv[4]).read()
    fe_md = sys.argv[5]
    # The rest: mpc:LABEL=FILE (a closed loop's summary) or budget:NAME=FILE.
    mpc_runs, budgets = [], []
    for a in sys.argv[6:]:
        kind, rest = a.split(":", 1)
        label, path = rest.split("=", 1)
        (mpc_runs if kind == "mpc" else budgets).append((label, open(path).read()))
    ctx = bench["context"]
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    lines = [MARK, ""]
    lines.append(
        f"Machine: {cpu_model()}, {ctx.get('num_cpus')} cores at {ctx.get('mhz_per_cpu')} MHz (shared), {gcc}; "
        f"date {ctx.get('date')}. Produced by `./run bench-dish` (bench/bench_dish.cc, bench/report_dish.py): the "
        "setup once, the steps and forecasts as medians of the repetitions, every variant in the same invocation. "
        "Meshes: Gmsh, the 90 mm dish graded to edges ≤ 0.2 mm within 4 mm of the path (scenarios/meshes/), "
        "Dirichlet wall, Tab. 3.2 water, r_L = 1.02 mm.")
    lines += ["", "### Setup (uncached)", "",
              "| mesh, modes | unknowns | read [ms] | assemble + CHOLMOD factor [ms] | L [MB] | eigenpairs [s] "
              "(Spectra restarts) | Φ [MB] | gradient rows + load table [s] | model [MB] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for name, b in sorted(setup.items()):
        if not name.startswith("BM_DishSetup"):
            continue
        lines.append(f"| {b.get('label', name)} | {b['unknowns']:.0f} | {b['read_ms']:.1f} | {b['assemble_factor_ms']:.0f} | "
                     f"{b['factor_MB']:.1f} | {b['eigen_s']:.1f} ({b['restarts']:.0f}) | {b['modes_MB']:.0f} | "
                     f"{b['tables_s']:.1f} | {b['model_MB']:.0f} |")
    lines += ["", "The eigenpairs are cached on disk (keyed by mesh, wall and count): a second run reads them in "
              "well under a second.", "", "### One plant step (a moving laser: a new load every step)", "",
              "| mesh, model | step [µs] |", "|---|---|"]
    for name, b in runs.items():
        if name.startswith("BM_DishStep") and not name.startswith("BM_DishStepStill"):
            lines.append(f"| {b.get('label', name)} | {b['real_time']:.1f} |")
    lines += ["", "The floor of a step: the laser still (its load reused, as within each T_MPC of the closed "
              "loop), the stencil multiply and the CHOLMOD solve alone. dt = 10 ms over it is the most any "
              "closed loop with this plant can run faster than real time, with a free controller:", "",
              "| mesh | step, laser still [µs] | plant-alone ceiling (10 ms / step) |", "|---|---|---|"]
    for name, b in runs.items():
        if name.startswith("BM_DishStepStill"):
            lines.append(f"| {b.get('label', name).split(' CHOLMOD')[0]} | {b['real_time']:.1f} | "
                         f"{10e3 / b['real_time']:.1f}× |")
    lines += ["", "The Gaussian load (2.65) at a new spot (the plant makes one per T_MPC), fast against its naive "
              "twin (tests/mesh_test.cc: equal to rounding):", "",
              "| mesh | fast [µs] | naive [µs] | naive / fast | entries |", "|---|---|---|---|---|"]
    loads = {}
    for name, b in runs.items():
        if name.startswith("BM_DishLoad"):
            mesh, kind = b["label"].rsplit(" ", 1)
            loads.setdefault(mesh, {})[kind] = b
    for mesh, d in loads.items():
        if "fast" in d and "naive" in d:
            lines.append(f"| {mesh} | {d['fast']['real_time']:.0f} | {d['naive']['real_time']:.0f} | "
                         f"{d['naive']['real_time'] / d['fast']['real_time']:.1f}× | {d['fast']['entries']:.0f} |")
    lines += ["", "### The MPC forecast: per candidate and horizon step (dt_int of Eq. 4.55)", "",
              "K = 8 candidates, N = 33 steps of 30 ms (T_horiz = 1 s), two probes per step (Heun). dt_int is the "
              "whole forecast (its free part, built once per forecast, included) over K N; `candidate` is what "
              "each further candidate and step costs (the batch alone). `local` is the FE model's local forecast: "
              "the FE state propagated exactly by an FFT heat window around the droplet, each candidate's own heat "
              "by the beam's closed form.", "",
              "| mesh, forecast | dt_int [µs] | candidate [µs] | free part [ms] | dt_int vs CHOLMOD | candidate vs CHOLMOD |",
              "|---|---|---|---|---|---|"]
    cholmod, cholmod_cand = {}, {}
    for name, b in runs.items():
        if name.startswith("BM_DishForecast") and "CHOLMOD" in b.get("label", ""):
            cholmod[b["label"].split(" CHOLMOD")[0]] = b["dt_int_us"]
            cholmod_cand[b["label"].split(" CHOLMOD")[0]] = b.get("candidate_us", float("nan"))
    for name, b in runs.items():
        if not name.startswith("BM_DishForecast"):
            continue
        mesh = b["label"].split(" CHOLMOD")[0].split(" modal")[0].split(" local")[0]
        ratio = cholmod.get(mesh, float("nan")) / b["dt_int_us"]
        cand = b.get("candidate_us", float("nan"))
        cratio = cholmod_cand.get(mesh, float("nan")) / cand
        lines.append(f"| {b['label']} | {b['dt_int_us']:.2f} | {cand:.2f} | {b['free_ms']:.2f} | {ratio:.0f}× faster | "
                     f"{cratio:.0f}× faster |"
                     if "CHOLMOD" not in b["label"] else
                     f"| {b['label']} | {b['dt_int_us']:.1f} | {cand:.1f} | {b['free_ms']:.2f} | 1× | 1× |")
    lines += ["", "### Closed loop on the dish presets (`marangoni mpc`, eigenpairs cached)", "",
              "| preset | solves within T_MPC = 30 ms | median / max solve [ms] | dt_int [µs] | wall time (real-time factor) | tracking |",
              "|---|---|---|---|---|---|"]
    for label, text in mpc_runs:
        within = grab(text, r"; ([0-9.]+%) within T_MPC")
        median, worst = grab(text, r"median ([0-9.]+) ms"), grab(text, r"max ([0-9.]+) ms;")
        dt_int, wall = grab(text, r"dt_int ([0-9.]+) us"), grab(text, r"wall time\s+(.+)")
        tracking = grab(text, r"tracking\s+(.+)")
        lines.append(f"| {label} | {within} | {median} / {worst} | {dt_int} | {wall} | {tracking} |")
    lines += ["", "### Accuracy of the truncated modal model on the dish (tests/dish_test.cc)", "",
              "The laser along the path at 4 mm/s, 3 mW on for 30 ms of every 90 ms, 3 s; every 0.3 s the modal "
              "field against CHOLMOD Crank-Nicolson on the same mesh (the full basis equals it to rounding: "
              "tests/mesh_test.cc), at the droplet 1.5 mm ahead of the laser, and the M-norm of the difference "
              "against the computed truncation bound:", "", "```",
              *[l for l in accuracy.splitlines() if " modes (" in l or "interpolated against" in l], "```", ""]
    lines += ["", "### The local forecast against the CHOLMOD forecast and the exact field (tests/local_forecast_test.cc)",
              "", "The dish driven 2 s (1.5 s by the wall) by a laser 1.5 mm behind a droplet moving at 2 mm/s; then "
              "24 random candidates (laser within 2.5 mm, power x0.5-1.5) whose droplets move along random lines, "
              "33 steps of 30 ms; the worst differences relative to the largest value along the horizon, and "
              "both forecasts' gradients against the pulse sum (the exact field of the unbounded layer, which "
              "the wall 40 mm away does not change):", "", "```",
              *[l for l in local_accuracy.splitlines() if "local vs CHOLMOD" in l or "orders" in l or "between knots" in l],
              "```", ""]
    for name, text in budgets:
        lines += ["", f"`marangoni budget scenarios/{name}.toml`:", "", "```",
                  *[l for l in text.splitlines() if l.startswith("|") or l.startswith("The seed") or
                    l.startswith("local forecast") or l.startswith("warm-up")], "```", ""]
    text = open(fe_md).read()
    if MARK in text:
        text = text[: text.index(MARK)].rstrip() + "\n\n"
    else:
        text = text.rstrip() + "\n\n"
    open(fe_md, "w").write(text + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
