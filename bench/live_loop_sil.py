#!/usr/bin/env python3
"""Software in the loop on the wall clock (results/hw.md): `marangoni gantry
run --emulate` on three paths and both emulated dialects, 8 fps camera with
noise and latency, the controller's model off (pulse-sum against the spectral
FE world, c_D, b_D, r_L each 20 % off, signs from the seed), with a second
CPU-bound process pinned to one core throughout; the live loop against
today's (--legacy-loop) in the same run, interleaved.

usage: live_loop_sil.py MARANGONI OUT.json [RUNS]
"""
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import h5py

from report_pulse_sum import cpu_model  # noqa: E402 (bench/ is on sys.path: the script's folder)

SCENARIOS = ["sec4_5_rig", "rig_s_curve", "rig_corner"]
DIALECTS = ["grbl", "marlin"]
LOOPS = {"live": [], "legacy": ["--legacy-loop"]}


def main():
    binary, out = sys.argv[1], sys.argv[2]
    runs = int(sys.argv[3]) if len(sys.argv) > 3 else 20
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    # The second process: a busy loop pinned to core 0.
    hog = subprocess.Popen(["taskset", "-c", "0", "/usr/bin/python3", "-c", "while True: pass"])
    rows = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            total = runs * len(SCENARIOS) * len(DIALECTS) * len(LOOPS)
            done = 0
            for seed in range(1, runs + 1):
                for scenario in SCENARIOS:
                    for dialect in DIALECTS:
                        for loop, flags in LOOPS.items():
                            archive = os.path.join(tmp, f"{scenario}_{dialect}_{loop}_{seed}.h5")
                            cmd = [binary, "gantry", "run", os.path.join(root, "scenarios", scenario + ".toml"),
                                   "--emulate", dialect, "--seed", str(seed), "-o", archive] + flags
                            t0 = time.monotonic()
                            p = subprocess.run(cmd, capture_output=True, text=True)
                            row = {"scenario": scenario, "dialect": dialect, "loop": loop, "seed": seed,
                                   "rc": p.returncode, "wall": time.monotonic() - t0}
                            if os.path.exists(archive):
                                with h5py.File(archive, "r") as f:
                                    s = dict(f["summary"].attrs)
                                row.update({k: float(v) for k, v in s.items()})
                            else:
                                row["stderr"] = p.stderr[-400:]
                            rows.append(row)
                            done += 1
                            write(out, runs, rows)  # as it goes: an interrupted run keeps what it measured
                            print(f"\r[{done}/{total}] {scenario} {dialect} {loop} seed {seed}: rc {p.returncode}",
                                  end="", file=sys.stderr, flush=True)
    finally:
        hog.kill()
        hog.wait()
    print(file=sys.stderr)
    write(out, runs, rows)


def write(out, runs, rows):
    compiler = subprocess.run(["c++", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    meta = {"machine": platform.node(), "cpu": cpu_model(), "cores": os.cpu_count(), "compiler": compiler,
            "isa": platform.machine(), "date": time.strftime("%Y-%m-%d %H:%M:%S"), "runs": runs,
            "load": "a busy loop pinned to core 0 (taskset -c 0) throughout"}
    with open(out + ".partial", "w") as f:
        json.dump({"meta": meta, "rows": rows}, f, indent=1)
    os.replace(out + ".partial", out)


if __name__ == "__main__":
    main()
