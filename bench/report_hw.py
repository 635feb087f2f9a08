#!/usr/bin/python3
"""Writes results/hw.md from simulated_faults_test / hw_test / tracker_test
output (fault, stream and tracker lines) and marangoni_bench_hw's JSON (both from one ./run bench)."""
import datetime
import json
import re
import sys


def main():
    lines = open(sys.argv[1]).read().splitlines()
    b = json.load(open(sys.argv[2]))
    out = sys.argv[3]
    med = {x["run_name"]: x for x in b["benchmarks"] if x.get("aggregate_name") == "median"}
    faults = [l for l in lines if l.startswith("[ fault")]
    L = ["# Hardware: drivers, safety, streaming and the tracker (measured)", "",
         f"Machine: AMD EPYC, {b['context'].get('num_cpus')} cores (shared VM), GCC 12.2, OpenCV 4.6; benchmark "
         f"{b['context']['date']}, driver tests {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%dT%H:%M}Z. "
         "Produced by `./run bench`: the drivers against the project's protocol "
         "emulators, in simulated time for the faults (`tests/simulated_faults_test.cc`), on "
         "pseudo-terminals for streaming (`tests/hw_test.cc`), the tracker on synthetic frames "
         "(`tests/tracker_test.cc`, `bench/bench_hw.cc`), this script.", "",
         "## Fault injection: laser commanded off, latched", "",
         "In simulated time (SimulatedGantry: the emulator and the driver on an in-memory 8N1 line, "
         "GRBL 115200 baud, Marlin 250000, stepped by 1 ms ticks; the same figures on every run). "
         "Driver settings of the test: target deadline 150 ms, response timeout 50 ms, status poll every 10 ms. "
         "Latency from the fault's injection (for the host that stops sending targets: from the deadline's "
         "expiry; for dropped or garbled bytes, which turn into a fault at a random later moment, from the "
         "fault's detection, which must come within 500 ms) to the laser-off command written to the port (GRBL: the 0x18 soft reset; after an ALARM "
         "nothing is sent: the alarm's mc_reset() already stopped the laser). After every fault the test also "
         "checks that the driver stays halted (every later target refused), that each cause is recorded once, "
         "that nothing but status polls (and the one reset) was sent afterwards, that no error:9 came back, "
         "that nothing the driver sent lies outside the 100 × 100 mm work area, and, where the link still "
         "carries bytes intact, that the device's laser is dark (Marlin's kill() keeps its outputs: see the "
         "test `Marlin.KillLeavesTheOutputsSoTheOffLineGoesFirst`).", "",
         "| dialect | fault | detected as | laser off after | faults recorded |", "|---|---|---|---|---|"]
    worst = 0.0
    for l in faults:
        m = re.match(r'\[ fault    \] (\w+) / ([^:]+): "(.*)", laser commanded off after ([\d.]+) ms; (\d+) fault', l)
        d, f, what, ms, n = m.groups()
        worst = max(worst, float(ms))
        L.append(f"| {d} | {f} | {what} | {float(ms):.1f} ms | {n} |")
    L += ["", f"{len(faults)} faults tried, worst latency **{worst:.1f} ms** "
          "(target: 100 ms).", "", "## Streaming (GRBL, character counting)", "",
          "Targets at 30 ms intervals, the laser on, time accelerated 20× (emulator motion 20× faster, targets "
          "every 1.5 ms of wall time): ten minutes on a 20 mm circle, and three minutes of 0.05 mm hops that end "
          "before the next target (the Jog→Idle edge, where GRBL answers error:8 or strands a jog; each is "
          "absorbed by jogging again). Latency: `retarget()` to the `$J=` line arriving at the controller, wall "
          "time.", "",
          "| scheme | targets | jogs sent | protocol errors | error:8 absorbed | stranded jogs re-sent | error:9 "
          "| faults | latency median / 99 % / max |",
          "|---|---|---|---|---|---|---|---|---|"]
    for l in lines:
        m = re.search(r"\] (\w+)( \(short hops\))?: (\d+) targets.*?(\d+) jogs sent, protocol errors (\d+), "
                      r"error:8 absorbed (\d+), stranded jogs re-sent (\d+), error:9 (\d+), faults (\d+); "
                      r"retarget latency median ([\d.]+) ms, 99% ([\d.]+) ms, max ([\d.]+) ms", l)
        if l.startswith("[ stream") and m:
            s, hops, t, j, pe, e8, st, e9, fa, a, c, mx = m.groups()
            name = "stream (≤ 2 jogs queued, blended)" if s == "stream" else "cancel 0x85, then jog when idle"
            if hops:
                name += ", 0.05 mm hops"
            L.append(f"| {name} | {t} | {j} | {pe} | {e8} | {st} | {e9} | {fa} | {a} / {c} / {mx} ms |")
    tr = [l for l in lines if l.startswith("[ tracker")]
    L += ["", "## Tracker", ""]
    if tr:
        m = re.search(r"droplet ([\d.]+) px RMS, laser ([\d.]+) px RMS", tr[0])
        L.append(f"60 synthetic 640 × 480 frames (red disk r = 14 px over a violet Gaussian spot σ = 3 px, blur "
                 f"1.2 px, noise 4 grey levels, random sub-pixel positions): droplet centroid **{m.group(1)} px "
                 f"RMS**, laser spot {m.group(2)} px RMS (target ≤ 0.5 px).")
    L += ["", "| frame | tracker (droplet + laser) | frames per second | rendering a synthetic frame |",
          "|---|---|---|---|"]
    for w, h in ((640, 480), (320, 240)):
        t = med.get(f"BM_TrackFrame/{w}/{h}/real_time")
        r = med.get(f"BM_RenderScene/{w}/{h}/real_time")
        if t and r:
            L.append(f"| {w} × {h} | {t['real_time']:.2f} ms | {t['fps']:.0f} | {r['real_time']:.2f} ms |")
    L += ["", "Google Benchmark medians of 5 repetitions (`results/bench/hw.json`).", ""]
    # The run against the real firmware (by hand, outside CI: results/hw_firmware.md).
    import os
    fw = os.path.join(os.path.dirname(out), "hw_firmware.md")
    if os.path.exists(fw):
        L += open(fw).read().splitlines() + [""]
    # Software in the loop on the wall clock (./run bench-live: results/hw_live.md).
    live = os.path.join(os.path.dirname(out), "hw_live.md")
    if os.path.exists(live):
        L += open(live).read().splitlines() + [""]
    open(out, "w").write("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
