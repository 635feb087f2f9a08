#!/usr/bin/env bash
# marangoni gantry run --simulated-time: the live loop on the emulated gantry,
# the simulated world and camera, all on one simulated clock. The same seed
# gives the same archive (every dataset and summary value, bit for bit);
# another seed another; the droplet reaches the path's end in the corridor
# with the controller's model off (pulse-sum against the spectral FE world);
# no fault; the laser off at the end; the plots of the loop come out.
set -euo pipefail
bin=$1 dialect=$2 scenario=$3 dir=$4
mkdir -p "$dir"
set +e; "$bin" gantry run "$scenario" --simulated-time > "$dir/bad.out" 2>&1; rc=$?; set -e
[ $rc -eq 2 ] || { echo "--simulated-time without --emulate: expected exit 2, got $rc"; cat "$dir/bad.out"; exit 1; }
grep -q "give --emulate" "$dir/bad.out"
for run in a b; do
  "$bin" gantry run "$scenario" --emulate "$dialect" --simulated-time --seed 5 --drop-probability 0.1 \
    -o "$dir/$run.h5" > "$dir/$run.out"
done
"$bin" gantry run "$scenario" --emulate "$dialect" --simulated-time --seed 6 --drop-probability 0.1 \
  -o "$dir/c.h5" > "$dir/c.out"
grep -q "simulated time" "$dir/a.out"
"$bin" plot "$dir/a.h5" -o "$dir/plots" > "$dir/plot.out"
grep -q live_timing.png "$dir/plot.out"
test -s "$dir/plots/live_estimate.png"
/usr/bin/python3 - "$dir" <<'PY'
import sys, h5py, numpy as np
d = sys.argv[1]
def load(name):
    out = {}
    with h5py.File(f"{d}/{name}.h5", "r") as f:
        f.visititems(lambda k, v: out.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset) and
                     not k.startswith("provenance") and not k.startswith("scenario") else None)
        out["summary"] = dict(f["summary"].attrs)
    return out
a, b, c = load("a"), load("b"), load("c")
assert a.keys() == b.keys(), set(a) ^ set(b)
for k in a:
    if k == "summary":
        assert a[k] == b[k], "summaries differ"
    else:
        x, y = a[k], b[k]
        same = np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else np.array_equal(x, y)
        assert same, f"{k} differs between two runs of one seed"
assert not np.array_equal(a["hw/frames/measured"], c["hw/frames/measured"], equal_nan=True), "the seed is not used"
s = a["summary"]
assert s["reached_path_end"] == 1.0, s
assert s["mpc_max_abs_n"] <= 1e-3, s["mpc_max_abs_n"]
assert s["faults"] == 0 and s["laser_off_verified"] == 1.0 and s["laser_off_at_end"] == 1.0, s
assert s["frames_dropped"] > 0 and s["solves_applied"] > 30, s
assert np.all(np.diff(a["hw/loop/retargeted"][1:]) > 0)
print(f"simulated gantry run ok: {len(a) - 1} datasets equal; max |n| {1e3 * s['mpc_max_abs_n']:.3f} mm")
PY
