#!/usr/bin/python3
"""Writes results/mpc.md from marangoni_bench_mpc's Google Benchmark JSON and
the `marangoni budget` outputs of the presets (all from one ./run bench)."""
import json
import platform
import re
import sys

NAMES = {0: "pulse sum", 1: "FE (CHOLMOD multi-RHS)", 2: "FE (spectral)"}


def main():
    bench = json.load(open(sys.argv[1]))
    budgets = sys.argv[2:-1]
    out = sys.argv[-1]
    ctx = bench["context"]
    med = {b["run_name"]: b for b in bench["benchmarks"] if b.get("aggregate_name") == "median"}
    runs = {b["run_name"]: b for b in bench["benchmarks"] if b.get("run_type") == "iteration"}
    isa = "AVX-512F" if "avx512f" in open("/proc/cpuinfo").read() else "AVX2"
    L = ["# MPC: measured performance", "",
         f"Machine: {platform.processor() or 'x86_64'} ({isa}), {ctx.get('num_cpus')} cores at "
         f"{ctx.get('mhz_per_cpu')} MHz (shared; solve times are medians of 5 randomly interleaved "
         f"repetitions), GCC 12.2, date {ctx.get('date')}. Produced by `./run bench` "
         "(bench/bench_mpc.cc, `marangoni budget`, this script).", "",
         "The Tab. 4.6/4.7 setup of `scenarios/sec4_5_*.toml`: T_horiz = 1 s, dt_MPC = T_MPC = 30 ms "
         "(N_MPC = 33), pattern search with complete poll, MaxFunEvals = 200, Heun prediction "
         "(two probes per step), state after 1 s of closed loop. *preset*: TolX = 0.05 mm as in "
         "Tab. 4.7; *worst*: TolX = TolMesh = 0, the search runs until MaxFunEvals (or until the "
         "mesh falls below the spacing of doubles).", "",
         "## One MPC solve", "",
         "| backend | threads | search | evaluations | solve [ms] | T_MPC [ms] | within T_MPC |",
         "|---|---|---|---|---|---|---|"]
    for b in (0, 2, 1):
        for worst in (0, 1):
            for th in (1, 2):
                r = med.get(f"BM_MpcSolve/{b}/{th}/{worst}/real_time")
                if not r:
                    continue
                t = r["real_time"]
                L.append(f"| {NAMES[b]} | {th} | {'worst' if worst else 'preset'} | {r['evaluations']:.0f} | "
                         f"{t:.2f} | 30 | {'**yes**' if t <= 30 else 'no'} |")
    L += ["", "## Closed loop (the whole preset run, until the droplet reaches the path's end)", "",
          "| backend | threads | simulated [s] / wall [s] | target 20× |", "|---|---|---|---|"]
    for b in (0, 2, 1):
        for th in (1, 2):
            r = runs.get(f"BM_ClosedLoop/{b}/{th}/iterations:1/real_time")
            if r:
                f = r["real_time_factor"]
                L.append(f"| {NAMES[b]} | {th} | {f:.1f}× | {'met' if f >= 20 else 'not met'} |")
    L += ["", "## Eq. 4.55 budget (`marangoni budget`, after 1 s of closed loop)", ""]
    for path in budgets:
        text = open(path).read()
        m = re.search(r"scenario\s+(\S+)", text)
        L += [f"### {m.group(1) if m else path}", "", "```"]
        L += [l for l in text.splitlines() if l.startswith(("thermal", "warm-up", "threads"))]
        L += ["```", ""]
        L += [l for l in text.splitlines() if l.startswith("|")]
        L += [""] + [l for l in text.splitlines() if l.startswith("The seed")] + [""]
    open(out, "w").write("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
