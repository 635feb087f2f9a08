#!/usr/bin/env bash
# The command line under hostile arguments (issue 11): every refused output
# target exits 2 before any work and is left exactly as it was; unknown
# commands and NaN options are named; plot of an inconsistent archive exits 2
# and writes no figure.
set -euo pipefail
bin=$1 scenarios=$2
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cp "$scenarios/exp3_fixed_spot.toml" "$dir/s.toml"
expect() {  # rc, fragment, command...
  local want=$1 fragment=$2; shift 2
  set +e; "$@" > "$dir/out" 2>&1; local rc=$?; set -e
  [ $rc -eq "$want" ] || { echo "expected exit $want, got $rc: $*"; cat "$dir/out"; exit 1; }
  grep -qF -- "$fragment" "$dir/out" || { echo "no '$fragment' in the output of: $*"; cat "$dir/out"; exit 1; }
}
sum_before=$(sha256sum "$dir/s.toml")
mkfifo "$dir/fifo.h5"
echo previous > "$dir/target.h5"
ln -s "$dir/target.h5" "$dir/link.h5"
# "before any work": the refusal comes at once, with no progress bar or summary.
expect 2 "is a device" "$bin" simulate "$dir/s.toml" -o /dev/null
expect 2 "is a FIFO" "$bin" simulate "$dir/s.toml" -o "$dir/fifo.h5"
expect 2 "is a symbolic link" "$bin" simulate "$dir/s.toml" -o "$dir/link.h5"
expect 2 "is the input" "$bin" simulate "$dir/s.toml" -o "$dir/s.toml"
expect 2 "is a directory" "$bin" simulate "$dir/s.toml" -o "$dir"
expect 2 "does not exist" "$bin" simulate "$dir/s.toml" -o "$dir/no/such.h5"
[ -c /dev/null ] || { echo "/dev/null is no longer a character device"; exit 1; }
[ -p "$dir/fifo.h5" ] || { echo "the FIFO was replaced"; exit 1; }
[ -L "$dir/link.h5" ] && [ "$(cat "$dir/target.h5")" = previous ] || { echo "the symlink or its target changed"; exit 1; }
[ "$(sha256sum "$dir/s.toml")" = "$sum_before" ] || { echo "the scenario was overwritten"; exit 1; }
if [ "$(id -u)" -ne 0 ]; then  # root may write anywhere
  chmod a-w "$dir/target.h5"
  expect 2 "not writable" "$bin" simulate "$dir/s.toml" -o "$dir/target.h5"
  chmod u+w "$dir/target.h5"
fi
# A stale partial of a dead process is removed by the next write; a live one's kept.
sh -c 'exit 0' & dead=$!; wait $dead
touch "$dir/ok.h5.partial-$dead" "$dir/ok.h5.partial-$$"
"$bin" simulate "$dir/s.toml" -o "$dir/ok.h5" -q
[ ! -e "$dir/ok.h5.partial-$dead" ] || { echo "the stale partial survived"; exit 1; }
[ -e "$dir/ok.h5.partial-$$" ] || { echo "a live process's partial was removed"; exit 1; }
# marangoni ocp refuses a bad output before its guess and IPOPT run.
expect 2 "is a device" "$bin" ocp "$scenarios/ocp_free_velocity.toml" -o /dev/null
expect 2 "is the input" "$bin" ocp "$scenarios/ocp_free_velocity.toml" -o "$scenarios/ocp_free_velocity.toml"
# Commands and options.
expect 2 "'bogus' is not a command" "$bin" bogus
expect 2 "not a finite number" "$bin" budget "$scenarios/sec4_4_pulse_sum_mpc.toml" --warmup nan
expect 2 "not a finite number" "$bin" gantry laser 0.1 --for nan --emulate grbl
expect 2 "not a finite number" "$bin" gantry move nan nan --emulate grbl
expect 2 "not a finite number" "$bin" gantry move 1 1 --feed inf --emulate grbl
# The live loop's options (gantry run): refused before anything connects.
rig="$scenarios/sec4_5_rig.toml"
expect 2 "out of range" "$bin" gantry run "$rig" --emulate grbl --frame-rate 0
expect 2 "not a finite number" "$bin" gantry run "$rig" --emulate grbl --camera-noise nan
expect 2 "out of range" "$bin" gantry run "$rig" --emulate grbl --solve-budget 2
expect 2 "out of range" "$bin" gantry run "$rig" --emulate grbl --mismatch -1
expect 2 "not in" "$bin" gantry run "$rig" --emulate grbl --controller-model foo
expect 2 "give --emulate" "$bin" gantry run "$rig" --simulated-time
# An archive that claims the format but whose series disagree: exit 2, no figures.
/usr/bin/python3 - "$dir/ok.h5" "$dir/bad.h5" <<'PY'
import shutil, sys, h5py
shutil.copy(sys.argv[1], sys.argv[2])
with h5py.File(sys.argv[2], "a") as f:
    del f["timeseries/droplet_position"]
    f["timeseries/droplet_position"] = [[0.0, 0.0]]
PY
expect 2 "/timeseries/droplet_position" "$bin" plot "$dir/bad.h5" -o "$dir/plots"
[ ! -e "$dir/plots" ] || { echo "plot wrote into $dir/plots"; exit 1; }
ls "$dir" | grep -q "plots.partial" && { echo "plot left its staging folder"; exit 1; }
echo "hostile cli ok"
