#!/usr/bin/env python3
"""results/hw.md's software-in-the-loop table from live_loop_sil.py's JSON.

usage: report_live_loop.py RUNS.json > results/hw_live.md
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
