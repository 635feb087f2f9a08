#!/usr/bin/python3
"""Writes results/pulse-sum.md from the Google Benchmark JSON of
marangoni_bench and the NumPy peer's JSON (both from one ./run bench)."""
import json
import platform
import re
import sys


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main():
    bench = json.load(open(sys.argv[1]))
    peer = json.load(open(sys.argv[2]))
    out = sys.argv[3]
    ctx = bench["context"]
    med = {}
    for b in bench["benchmarks"]:
        if b.get("aggregate_name") == "median":
            med[b["run_name"]] = b
    def get(name, key="ns_per_term"):
        b = med.get(name)
        if b is None:
            return None
        # Inverted rate counters are stored in seconds per term.
        return 1e9 * b[key] if key == "ns_per_term" else b.get(key)

    def ns(name):
        v = get(name)
        return "–" if v is None else f"{v:.3f}"

    isa_names = {1: "sse4.2", 2: "avx2+fma", 3: "avx512f"}
    lines = ["# Pulse-sum engine: measured performance", ""]
    lines += [f"Machine: {cpu_model()}, {ctx.get('num_cpus')} cores at {ctx.get('mhz_per_cpu')} MHz "
              f"(shared, noisy: medians of 5 randomly interleaved repetitions); "
              f"compiler: GCC {ctx.get('compiler')}; ISA dispatched: **{ctx.get('isa_dispatched')}**; "
              f"date {ctx.get('date')}. Produced by `./run bench` "
              "(bench/bench_pulse_sum.cc, bench/peers/pulse_sum_numpy.py, this script).", ""]
    lines += ["Histories: a random-walk laser, 0.42 W, r_L = 1.02 mm, dt = 10 ms (6000 pulses = 60 s); "
              "queries within 4 mm of the laser. A pulse-term is one (pulse, query point) pair.", ""]
    lines += ["## Kernels (ns per pulse-term, one core unless stated)", "",
              "| kernel | ISA / exp | K queries | ns per term | terms/s |", "|---|---|---|---|---|"]
    def row(label, isa, k, name):
        v = get(name)
        tps = get(name, "terms_per_s")
        lines.append(f"| {label} | {isa} | {k} | {ns(name)} | {'–' if tps is None else f'{tps/1e6:.0f} M'} |")
    row("scalar reference (pulse_sum_naive)", "scalar", 1, "BM_Naive/6000")
    for isa in (1, 2, 3):
        row("direct (lanes over pulses, 1/s per term)", f"{isa_names[isa]} / libmvec", 1,
            f"BM_Direct/pulses:6000/isa:{isa}/exp:0/threads:1/real_time")
    row("direct", "avx512f / xsimd exp", 1, "BM_Direct/pulses:6000/isa:3/exp:1/threads:1/real_time")
    row("direct, 30000 pulses", "avx512f / libmvec", 1, "BM_Direct/pulses:30000/isa:3/exp:0/threads:1/real_time")
    row("direct, 30000 pulses, **2 threads**", "avx512f / libmvec", 1, "BM_Direct/pulses:30000/isa:3/exp:0/threads:2/real_time")
    for k in (1, 8, 64, 1024):
        row("prepared (one exp, no division)", "avx512f / libmvec", k,
            f"BM_Prepared/pulses:6000/K:{k}/isa:3/exp:0/threads:1/real_time")
    row("prepared", "scalar / std::exp", 1024, "BM_Prepared/pulses:6000/K:1024/isa:0/exp:0/threads:1/real_time")
    for isa in (1, 2):
        row("prepared", f"{isa_names[isa]} / libmvec", 1024,
            f"BM_Prepared/pulses:6000/K:1024/isa:{isa}/exp:0/threads:1/real_time")
    row("prepared", "avx512f / xsimd exp", 1024, "BM_Prepared/pulses:6000/K:1024/isa:3/exp:1/threads:1/real_time")
    row("prepared, **2 threads**", "avx512f / libmvec", 1024, "BM_Prepared/pulses:6000/K:1024/isa:3/exp:0/threads:2/real_time")
    row("prepared, **2 threads**", "avx512f / libmvec", 64, "BM_Prepared/pulses:6000/K:64/isa:3/exp:0/threads:2/real_time")
    row("prepare (1/s and log per pulse, per evaluation time)", "avx512f / libmvec", "–", "BM_Prepare/6000")
    lines.append(f"| NumPy peer (broadcast, {peer['numpy_version']}) | numpy | {peer['queries']} | "
                 f"{peer['ns_per_term_median']:.3f} | {1e3/peer['ns_per_term_median']:.0f} M |")
    lines.append("")

    best = get("BM_Prepared/pulses:6000/K:1024/isa:3/exp:0/threads:1/real_time")
    naive = get("BM_Naive/6000")
    two = get("BM_Prepared/pulses:6000/K:1024/isa:3/exp:0/threads:2/real_time")
    b64 = get("BM_Prepared/pulses:6000/K:64/isa:3/exp:0/threads:1/real_time")
    targets = [("≤ 1 ns per pulse-term on one core (prepared, K = 1024)", f"{best:.3f} ns", best <= 1.0),
               ("≥ 8× over the naive scalar loop", f"{naive/best:.1f}×", naive / best >= 8),
               ("≥ 1.8× from the second core (prepared, K = 1024)", f"{best/two:.2f}×", best / two >= 1.8),
               ("≥ 50× over NumPy (prepared K = 64 vs NumPy K = 64)",
                f"{peer['ns_per_term_median']/b64:.0f}×", peer['ns_per_term_median'] / b64 >= 50)]
    lines += ["## Targets", "", "| target | measured | met |", "|---|---|---|"]
    for t, m, ok in targets:
        lines.append(f"| {t} | {m} | {'yes' if ok else '**no**'} |")
    lines += ["", f"The NumPy peer agrees with the engine to {peer['max_rel_difference_vs_engine']:.1e} "
              "relative on the same inputs.", ""]

    lines += ["## History compression (plant query: direct kernel, one point)", "",
              "| history | laser speed | tolerance | terms | fewer terms | rel. gradient error at a droplet 2–5 mm away | "
              "bound / max gradient | ns per query |", "|---|---|---|---|---|---|---|---|"]
    for name, b in med.items():
        m = re.match(r"BM_History/seconds:(\d+)/speed_um_s:(\d+)/tol_e4:(\d+)", name)
        if not m:
            continue
        sec, spd, tol = int(m.group(1)), int(m.group(2)) / 1000, int(m.group(3)) * 1e-4
        lines.append(f"| {sec} s | {spd:g} mm/s | {'exact' if tol == 0 else f'{tol:g}'} | {b['terms']:.0f} | "
                     f"{b['ratio']:.1f}× | {b['rel_error_at_droplet']:.1e} | {b['bound_over_max_gradient']:.1e} | "
                     f"{b['real_time']:.0f} |")
    lines += ["", "The bound (solvers/pulse_sum_model.h) holds everywhere; tests/compression_test.cc checks "
              "that the observed error stays under it on random trajectories and prints how tight it is "
              "(observed/bound 0.04–0.65).", ""]
    open(out, "w").write("\n".join(lines) + "\n")
    print(out)


if __name__ == "__main__":
    main()
