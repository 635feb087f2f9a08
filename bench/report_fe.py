#!/usr/bin/python3
"""Writes results/fe.md from marangoni_bench_fe's Google Benchmark JSON and the
FreeFEM peer's outputs (both from one ./run bench)."""
import json
import sys


def main():
    bench = json.load(open(sys.argv[1]))
    peers = {}
    for path in sys.argv[2:-1]:
        vals = {}
        for line in open(path):
            parts = line.split()
            if len(parts) == 2:
                vals[parts[0]] = float(parts[1])
        peers[path] = vals
    out = sys.argv[-1]
    ctx = bench["context"]
    med = {b["run_name"]: b for b in bench["benchmarks"] if b.get("aggregate_name") == "median"}

    def t(name):  # real time, microseconds
        b = med.get(name)
        return None if b is None else b["real_time"]

    def f(v, fmt="{:.1f}"):
        return "–" if v is None else fmt.format(v)

    names = ["Tab. 4.5: 16 x 12 mm, h = 0.3 mm", "Tab. A.1: 50 x 20 mm, h = 0.2 mm",
             "45 x 45 mm, h = 0.1 mm", "90 x 90 mm dish square, h = 0.1 mm"]
    L = ["# FE thermal model: measured performance", "",
         f"Machine: AMD EPYC, {ctx.get('num_cpus')} cores at {ctx.get('mhz_per_cpu')} MHz (shared; medians "
         f"of 5 randomly interleaved repetitions), GCC 12.2, CHOLMOD (SuiteSparse 5.12, simplicial "
         f"L L^T), FFTW 3.3.10; date {ctx.get('date')}. Produced by `./run bench` "
         "(bench/bench_fe.cc, bench/peers/fe_cn_freefem.edp, this script). Times per step in µs; "
         "dt = 10 ms, Gaussian beam r_L = 1.02 mm, Tab. 3.2 water.", "",
         "| mesh | unknowns | nnz(L) | L [MB] | analyse [ms] | factorise [ms] | CHOLMOD step | bare solve | "
         "step / solve | Eigen SimplicialLLT solve | spectral step (all modes) |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for i, n in enumerate(names):
        s = med.get(f"BM_FeStep/{i}")
        step, solve = t(f"BM_FeStep/{i}"), t(f"BM_FeBareSolve/{i}")
        ratio = step / solve if step and solve else None
        spec = t(f"BM_SpectralStep/{i}/0")
        L.append(f"| {n} | {s['unknowns']:.0f} | {s['nnz_L']:.3g} | {s['factor_MB']:.1f} | "
                 f"{s['analyse_ms']:.1f} | {s['factorise_ms']:.1f} | {f(step)} | {f(solve)} | "
                 f"{f(ratio, '{:.2f}')}× | {f(t(f'BM_EigenSimplicialLLT/{i}'))} | {f(spec)} |")
    L += ["", "## Many right-hand sides (one multi-RHS solve for k candidate states)", "",
          "| mesh | k = 1 | k = 4 | k = 16 | k = 64 | per column at 16 / at 1 |", "|---|---|---|---|---|---|"]
    for i in (0, 1):
        per = {k: med.get(f"BM_FeMultiRhs/{i}/{k}", {}).get("us_per_column") for k in (1, 4, 16, 64)}
        per = {k: (None if v is None else 1e6 * v) for k, v in per.items()}
        r = per[16] / per[1] if per[1] and per[16] else None
        L.append(f"| {names[i]} | " + " | ".join(f(per[k]) for k in (1, 4, 16, 64)) + f" | {f(r, '{:.2f}')} |")
    L += ["", "µs per column.", "", "## Orderings (Tab. A.1 mesh)", "",
          "| ordering | nnz(L) | factorise [ms] | step |", "|---|---|---|---|"]
    for o in range(3):
        b = med.get(f"BM_FeOrdering/{o}")
        if b:
            L.append(f"| {b['label'].split()[-1]} | {b['nnz_L']:.3g} | {b['factorise_ms']:.1f} | {b['real_time']:.1f} |")
    L += ["", "## Spectral steps (Tab. 4.5 and A.1 meshes)", "", "| mesh | modes | step |", "|---|---|---|"]
    for i, m in ((0, 0), (0, 32), (1, 0), (1, 64)):
        b = med.get(f"BM_SpectralStep/{i}/{m}")
        if b:
            L.append(f"| {names[i]} | {b['modes']:.0f} | {b['real_time']:.1f} |")
    L += ["", "## Peer: FreeFEM (P1 on the same nodes, UMFPACK factor reused, same CN steps)", "",
          "| mesh | FreeFEM step | ours (CHOLMOD step) | ratio |", "|---|---|---|---|"]
    for i, (path, vals) in enumerate(peers.items()):
        ours = t(f"BM_FeStep/{i}")
        L.append(f"| {names[i]} | {vals['step_us']:.1f} | {f(ours)} | {vals['step_us'] / ours:.1f}× |")
    s0, b0 = t("BM_FeStep/0"), t("BM_FeBareSolve/0")
    s1, b1 = t("BM_FeStep/1"), t("BM_FeBareSolve/1")
    sp0 = t("BM_SpectralStep/0/0")
    m1 = med.get("BM_FeMultiRhs/0/1", {}).get("us_per_column")
    m16 = med.get("BM_FeMultiRhs/0/16", {}).get("us_per_column")
    peer0 = list(peers.values())[0]["step_us"] if peers else None
    L += ["", "## Targets", "", "| target | measured | met |", "|---|---|---|",
          f"| CHOLMOD step ≤ 1.2× the bare solve (Tab. 4.5) | {s0 / b0:.2f}× | {'yes' if s0 / b0 <= 1.2 else '**no**'} |",
          f"| CHOLMOD step ≤ 1.2× the bare solve (Tab. A.1) | {s1 / b1:.2f}× | {'yes' if s1 / b1 <= 1.2 else '**no**'} |",
          f"| per-column cost at k = 16 ≤ 0.5× that at k = 1 (Tab. 4.5) | {m16 / m1:.2f}× | {'yes' if m16 / m1 <= 0.5 else '**no**'} |",
          f"| spectral step ≥ 10× faster than the CHOLMOD step (Tab. 4.5) | {s0 / sp0:.1f}× | {'yes' if s0 / sp0 >= 10 else '**no**'} |",
          f"| ≥ 3× faster per step than the peer (Tab. 4.5) | {peer0 / s0:.1f}× | {'yes' if peer0 / s0 >= 3 else '**no**'} |",
          "", "The step's overhead over the bare solve is the stencil multiply (M − dt/2 K) w and, for a "
          "laser that moves, the new Gaussian load (4 r_L around the spot: 729 nodes on the Tab. 4.5 mesh) "
          "each step: a fixed ~10 µs that the small mesh's 41 µs solve cannot hide. Multi-RHS: CHOLMOD's "
          "simplicial solve passes over L once per four columns, so most of the gain is reached at k = 4; "
          "a blocked triangular solve of our own (eight columns per pass over L) was tried and measured no "
          "better (27.8 against 27.3 µs per column at k = 16): the random row accesses of L, not the "
          "flops, bound it.",
          "", "FE against the pulse sum far from the boundary (tests/fe_test.cc, App. A line, r_L = 1 mm): "
          "temperature within 1.95% at Tab. A.1's 0.2 mm mesh and 0.90% at 0.1 mm; the recovered gradient "
          "within 9.9% at 0.2 mm and 1.6% at 0.1 mm (second order), the element gradient (2.60) ~12–14% at both "
          "(first order). The mesh converged to 2% is 0.2 mm for the temperature and 0.1 mm for the gradient.", ""]
    open(out, "w").write("\n".join(L) + "\n")
    print(out)


if __name__ == "__main__":
    main()
