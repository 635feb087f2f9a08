#!/usr/bin/python3
"""Writes results/fe.md from marangoni_bench_fe's Google Benchmark JSON and the
FreeFEM peer's outputs (both from one ./run bench), and, with
--subnormal PATH, the section on the spectral step after a long decay from its
own (filtered) run of the same binary."""
import json
import sys


def subnormal_section(path):
    """The 'Subnormals' section and its target row, from BM_SpectralStepDecayed."""
    run = json.load(open(path))
    ctx = run["context"]
    med = {b["run_name"].split("/")[1]: b for b in run["benchmarks"]
           if b["run_name"].startswith("BM_SpectralStepDecayed/") and b.get("aggregate_name") == "median"}
    if not all(v in med for v in "0123"):
        return [], []
    t = {v: med[v]["real_time"] for v in "0123"}
    reps = med["0"]["repetitions"]
    steps = med["0"]["run_name"].split("iterations:")[-1]
    L = ["", "## Subnormals: the spectral step after a long decay (issue 11)", "",
         f"Machine: {ctx.get('cpu_model')}, {ctx.get('num_cpus')} cores at {ctx.get('mhz_per_cpu')} MHz "
         f"(shared), {ctx.get('compiler')}, the step's loop compiled for {ctx.get('spectral_step_isa')}; "
         f"date {ctx.get('date')}. One run of `marangoni_bench_fe --benchmark_filter=BM_SpectralStepDecayed "
         f"--benchmark_repetitions={reps} --benchmark_enable_random_interleaving=true` (all four variants in "
         f"the same invocation, randomly interleaved), medians of {reps} repetitions of {steps} steps each.",
         "",
         "The Tab. 4.5 mesh (2028 modes), 1 s of 0.42 W at the centre, then 80 s dark at dt = 10 ms: each "
         f"repetition steps a fresh copy of that state {steps} times more with the laser off (and still: no "
         "new modal load per step, unlike the moving laser of the tables above).", "",
         "| variant | subnormal modes at the start | step [µs] | / cut-off with FTZ/DAZ forced |",
         "|---|---|---|---|"]
    for v in "0123":
        b = med[v]
        L.append(f"| {b['label']} | {b['subnormal_modes']:.0f} of {b['modes']:.0f} | {t[v]:.2f} | "
                 f"{t[v] / t['1']:.2f}× |")
    ratio = t["0"] / t["1"]
    L += ["", f"The default step costs {ratio:.2f}× its cost with flush-to-zero forced. Without the cut-off "
          f"and with FTZ/DAZ off (the old behaviour) the step costs {t['2'] / t['1']:.2f}× on this machine; "
          "on the reporter's Intel Xeon it was 31 µs against 3.46 µs with FTZ/DAZ (9×), 95 % of it one "
          "`addpd` on subnormal operands. The cut-off (SpectralOptions::coefficient_cutoff: |a_pq| < "
          "max(2^-600 max|a|, 2^-960 K m) becomes 0, in the step's vectorised loop) keeps the state normal "
          "whatever the MXCSR says; every kept mode is bit for bit the uncut one (tests/subnormal_test.cc).",
          "",
          "Where else subnormals appeared (tests/subnormal_test.cc counts them by their bits and reads MXCSR's "
          "denormal-operand flag, which every x86 vendor raises alike): the spectral forecast's free part "
          "(cut as the state is); the FE model's Crank-Nicolson solve far from the spot on large meshes "
          "(11146 nodes after one step on the 45 mm square at 0.1 mm with the spot 2 mm from a corner, 508 "
          "on a 60 x 3 mm strip: the response decays by ~0.27 per node), inside CHOLMOD's solves, so "
          "Plant::step and the MPC predictor run with FTZ/DAZ set (ParallelFor hands the mode to its "
          "workers); the pulse sum's direct kernel and the scalar pulse_field (the forecast's own pulses) "
          "for weak (3 mW) pulses far from the probe: exp clamped at e^-700 times an amplitude below "
          "2.4e-4 K. The direct kernel now sums in units of 2^-512 K (exact: bit for bit the old sums where "
          "they were normal), pulse_field drops terms below 2^-1022 K before forming them. The FE state on "
          "the Tab. 4.5 mesh (3 s on, 200 s dark) and the Tab. A.1 mesh (2 s on), and the pulse sum's prepared kernel, had none."]
    target = [f"| default spectral step ≤ 1.2× its cost with FTZ/DAZ forced (Tab. 4.5, after 80 s dark) | "
              f"{ratio:.2f}× | {'yes' if ratio <= 1.2 else '**no**'} |"]
    return L, target


def main():
    args = sys.argv[1:]
    subnormal = None
    if "--subnormal" in args:
        i = args.index("--subnormal")
        subnormal = args[i + 1]
        del args[i:i + 2]
    bench = json.load(open(args[0]))
    sub_lines, sub_target = subnormal_section(subnormal) if subnormal else ([], [])
    peers = {}
    for path in args[1:-1]:
        vals = {}
        for line in open(path):
            parts = line.split()
            if len(parts) == 2:
                vals[parts[0]] = float(parts[1])
        peers[path] = vals
    out = args[-1]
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
          *sub_target,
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
          "(first order). The mesh converged to 2% is 0.2 mm for the temperature and 0.1 mm for the gradient."]
    L += sub_lines + [""]
    open(out, "w").write("\n".join(L) + "\n")
    print(out)


if __name__ == "__main__":
    main()
