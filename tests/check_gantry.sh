#!/usr/bin/env bash
# marangoni gantry on the emulators: bad input exits 2 and sends nothing; a
# fault or an unverified laser-off exits non-zero; home and unlock report the
# firmware's answer; the live loop moves the droplet along the path, sends no
# G-code during a jog (0 error:9) and leaves the laser verified off.
set -euo pipefail
bin=$1 dialect=$2 scenario=$3 archive=$4
expect_rc() {  # rc, command...
  local want=$1; shift
  set +e; "$@" > /tmp/check_gantry_$$.out 2>&1; local rc=$?; set -e
  [ $rc -eq "$want" ] || { echo "expected exit $want, got $rc: $*"; cat /tmp/check_gantry_$$.out; exit 1; }
}
expect_rc 2 "$bin" gantry move 200 10 --emulate "$dialect"          # outside the work area: refused before connecting
expect_rc 2 "$bin" gantry probe --dialect teletype --emulate "$dialect"
expect_rc 2 "$bin" gantry probe --port /nonexistent/ttyUSB9
expect_rc 2 "$bin" gantry laser 5 --for 0.1 --emulate "$dialect"    # above the laser's 0.42 W
expect_rc 2 "$bin" gantry run "$scenario"                           # no camera in this build
"$bin" gantry probe --emulate "$dialect" | grep -q "dialect         $dialect"
out=$("$bin" gantry laser 0.21 --for 0.5 --emulate "$dialect")
echo "$out" | grep -q "laser           off (verified"
if [ "$dialect" = grbl ]; then
  echo "$out" | grep -q "fired           S500 (GRBL FS) for 0\.[45]"   # FS:...,500 for the 0.5 s
  expect_rc 1 "$bin" gantry home --emulate grbl                       # $22=0: error:5, exit 1
  grep -q "error:5" /tmp/check_gantry_$$.out
  expect_rc 0 "$bin" gantry home --emulate grbl --emulate-setting 22=1
  expect_rc 1 "$bin" gantry probe --emulate grbl --emulate-setting 22=1   # Alarm at connect: no crash, exit 1
  grep -q "Alarm" /tmp/check_gantry_$$.out
  expect_rc 1 "$bin" gantry laser 0.1 --for 0.2 --emulate grbl --emulate-setting 22=1
  expect_rc 0 "$bin" gantry unlock --emulate grbl --emulate-setting 22=1
  grep -q "unlocked        the controller is Idle" /tmp/check_gantry_$$.out
  expect_rc 2 "$bin" gantry probe --emulate grbl --emulate-setting 22
fi
"$bin" gantry move 10 5 --emulate "$dialect" | grep -q "position        (10.000, 5.000) mm"
# SIGINT in the middle of a stream with the laser on: exit 1, the laser verified off.
"$bin" gantry stream 0.2 --for 30 --emulate "$dialect" > /tmp/check_gantry_int_$$.out 2>&1 &
pid=$!
sleep 1.5
kill -INT $pid
set +e; wait $pid; rc=$?; set -e
[ $rc -eq 1 ] || { echo "SIGINT: expected exit 1, got $rc"; cat /tmp/check_gantry_int_$$.out; exit 1; }
grep -q "laser           off (verified" /tmp/check_gantry_int_$$.out || { cat /tmp/check_gantry_int_$$.out; exit 1; }
rm -f /tmp/check_gantry_int_$$.out
rm -f "$archive" /tmp/check_gantry_$$.out
"$bin" gantry run "$scenario" --emulate "$dialect" -o "$archive" | tee /dev/stderr | grep -q "laser           off at the end (.*)"
/usr/bin/python3 - "$archive" "$dialect" <<'PY'
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "r") as f:
    s = dict(f["summary"].attrs)
    assert s["laser_off_verified"] == 1.0, "laser not verified off at the end"
    assert s["laser_off_at_end"] == 1.0, "laser on at the end"
    assert s["faults"] == 0, f"{s['faults']} faults"
    # The droplet moved along the path, past the corner (at s = 6.5 mm).
    assert s["mpc_final_s"] > 7e-3, f"s = {s['mpc_final_s'] * 1e3:.3f} mm"
    cmds = f["hw/commands/target"][()]
    lo, hi = np.array([0, 0]), np.array([16e-3, 12e-3])
    assert ((cmds >= lo - 1e-12) & (cmds <= hi + 1e-12)).all(), "a command left the work area"
    assert f["hw/commands/t"].size > 10
    # Every line is in the archive: count the protocol errors from it.
    text = [t.decode() for t in f["hw/log/text"][()]]
    sent = f["hw/log/sent"][()]
    assert len(text) == sent.size > 100
    received = [t for t, d in zip(text, sent) if d == 0]
    assert not any(t.startswith("error:9") for t in received), "error:9 in the log"
    assert s["error9_replies"] == 0
    if sys.argv[2] == "grbl":
        assert any(t.startswith("<") for t in received), "no status reports logged"
        assert any(t.startswith("$J=") for t, d in zip(text, sent) if d == 1)
print("gantry ok")
PY
