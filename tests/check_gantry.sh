#!/usr/bin/env bash
# marangoni gantry on the emulators: bad input exits 2 and sends nothing; the
# live loop moves the droplet along the path and leaves the laser off.
set -euo pipefail
bin=$1 dialect=$2 scenario=$3 archive=$4
expect_rc() {  # rc, command...
  local want=$1; shift
  set +e; "$@" > /dev/null 2>&1; local rc=$?; set -e
  [ $rc -eq "$want" ] || { echo "expected exit $want, got $rc: $*"; exit 1; }
}
expect_rc 2 "$bin" gantry move 200 10 --emulate "$dialect"          # outside the work area
expect_rc 2 "$bin" gantry probe --dialect teletype --emulate "$dialect"
expect_rc 2 "$bin" gantry probe --port /nonexistent/ttyUSB9
expect_rc 2 "$bin" gantry run "$scenario"                           # no camera in this build
"$bin" gantry probe --emulate "$dialect" | grep -q "dialect         $dialect"
"$bin" gantry laser 0.1 --for 0.2 --emulate "$dialect" | grep -q "laser           off"
rm -f "$archive"
"$bin" gantry run "$scenario" --emulate "$dialect" -o "$archive" | tee /dev/stderr | grep -q "laser           off at the end"
/usr/bin/python3 - "$archive" <<'PY'
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "r") as f:
    s = dict(f["summary"].attrs)
    assert s["laser_off_at_end"] == 1.0, "laser on at the end"
    assert s["faults"] == 0, f"{s['faults']} faults"
    # The droplet moved along the path, past the corner (at s = 6.5 mm).
    assert s["mpc_final_s"] > 7e-3, f"s = {s['mpc_final_s'] * 1e3:.3f} mm"
    cmds = f["hw/commands/target"][()]
    lo, hi = np.array([0, 0]), np.array([16e-3, 12e-3])
    assert ((cmds >= lo - 1e-12) & (cmds <= hi + 1e-12)).all(), "a command left the work area"
    assert f["hw/commands/t"].size > 10
print("gantry ok")
PY
