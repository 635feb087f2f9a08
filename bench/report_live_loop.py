#!/usr/bin/env python3
"""results/hw.md's software-in-the-loop table from live_loop_sil.py's JSON.

usage: report_live_loop.py RUNS.json > results/hw_live.md (included in results/hw.md)
"""
import json
import statistics
import sys


def passed(r):
    return (r.get("reached_path_end") == 1.0 and r.get("mpc_max_abs_n", 1.0) <= 1e-3 and r.get("faults", 1) == 0
            and r.get("laser_off_at_end") == 1.0)


def main():
    data = json.load(open(sys.argv[1]))
    meta, rows = data["meta"], data["rows"]
    print("## Software in the loop on the wall clock, under load (`./run bench-live`)\n")
    print("`marangoni gantry run --emulate grbl|marlin` in real time: the emulated controller on a pseudo-terminal, "
          "the world the spectral FE model of the scenario, the controller the pulse-sum model with c_D, b_D and r_L "
          "each 20 % off (signs drawn from the seed), the camera at 8 fps with 30 ms latency and 1 px of noise "
          "(a 640 x 480 view of the 16 x 12 mm domain), one seed per run; `live` is the loop of live/ (UI-EKF, the "
          "solver on its own thread, planned ahead to the command's effect time), `legacy` the loop before it "
          "(`--legacy-loop`: the solve inline, velocity by differences), interleaved in one run "
          "(`bench/live_loop_sil.py`, `results/bench/live_loop.json`). Pass: the path's end reached with max |n| "
          "<= 1 mm, no fault, the emulator's laser dark at the end. Retarget gap: between consecutive retargets "
          "(the requirement: <= T_MPC + 5 ms = 35 ms).\n")
    print(f"Machine `{meta['machine']}`, {meta['cpu']}, {meta['cores']} cores, {meta['isa']}, {meta['compiler']}; "
          f"{meta['date']}; load: {meta['load']}.\n")
    print("| path | dialect | loop | pass (reach end, max abs n <= 1 mm, 0 faults, laser off) | median max abs n, mm "
          "| worst max abs n, mm | faults | median / worst retarget gap, ms | worst lateness, ms | missed solves |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    keys = []
    for r in rows:
        k = (r["scenario"], r["dialect"], r["loop"])
        if k not in keys:
            keys.append(k)
    for k in keys:
        rs = [r for r in rows if (r["scenario"], r["dialect"], r["loop"]) == k]
        n = [1e3 * r.get("mpc_max_abs_n", float("nan")) for r in rs]
        gaps = [1e3 * r.get("max_retarget_gap", float("nan")) for r in rs]
        late = [1e3 * r.get("max_lateness", float("nan")) for r in rs]
        missed = sum(int(r.get("solves_missed", 0)) for r in rs)
        faults = sum(int(r.get("faults", 0)) for r in rs)
        print(f"| {k[0]} | {k[1]} | {k[2]} | {sum(passed(r) for r in rs)} / {len(rs)} | {statistics.median(n):.3f} "
              f"| {max(n):.3f} | {faults} | {statistics.median(gaps):.1f} / {max(gaps):.1f} | {max(late):.1f} "
              f"| {missed} |")


if __name__ == "__main__":
    main()
