#!/usr/bin/env bash
# marangoni estimate on bad input: every case exits 2, the message names the
# file and (for a CSV) the line, and no output file is created.
# Usage: check_estimate_bad.sh BIN GOOD_CSV SIM_ARCHIVE WORKDIR
set -euo pipefail
bin=$1 good=$2 archive=$3 dir=$4
rm -rf "$dir"
mkdir -p "$dir"
header="t,laser_x,laser_y,laser_on,droplet_x,droplet_y"
rows="0,0,0,1,1e-3,2e-3
0.125,0,0,1,1e-3,2e-3"
bad() {  # name, text: a CSV under $dir
  printf '%s\n' "$2" > "$dir/$1.csv"
}
bad decreasing "$header
$rows
0.1,0,0,1,1e-3,2e-3"
bad repeated "$header
$rows
0.125,0,0,1,1e-3,2e-3"
bad nan "$header
$rows
0.25,0,0,1,NaN,2e-3"
bad inf "$header
$rows
0.25,0,inf,1,1e-3,2e-3"
bad text "$header
$rows
0.25,0,0,1,1e-3,two"
bad header "t,x,y,power
$rows"
bad laser_on "$header
$rows
0.25,0,0,2,1e-3,2e-3"
bad two_frames "$header
$rows"
bad one_empty "$header
$rows
0.25,0,0,1,,2e-3"
expect() {  # fragment, command...
  local fragment=$1; shift
  rm -f "$dir/out.h5"
  set +e; "$@" -o "$dir/out.h5" > "$dir/log" 2>&1; local rc=$?; set -e
  [ $rc -eq 2 ] || { echo "expected exit 2, got $rc: $*"; cat "$dir/log"; exit 1; }
  grep -qF -- "$fragment" "$dir/log" || { echo "no '$fragment' in the output of: $*"; cat "$dir/log"; exit 1; }
  [ ! -e "$dir/out.h5" ] || { echo "an output was written by: $*"; exit 1; }
  ls "$dir" | grep -q "out.h5.partial" && { echo "a partial output was left by: $*"; exit 1; }
  return 0
}
expect "$dir/decreasing.csv:4: column 't'" "$bin" estimate "$dir/decreasing.csv"
expect "$dir/repeated.csv:4: column 't'" "$bin" estimate "$dir/repeated.csv"
expect "$dir/nan.csv:4: column 'droplet_x'" "$bin" estimate "$dir/nan.csv"
expect "$dir/inf.csv:4: column 'laser_y'" "$bin" estimate "$dir/inf.csv"
expect "$dir/text.csv:4: column 'droplet_y'" "$bin" estimate "$dir/text.csv"
expect "$dir/header.csv:1: the header must be exactly" "$bin" estimate "$dir/header.csv"
expect "$dir/laser_on.csv:4: column 'laser_on'" "$bin" estimate "$dir/laser_on.csv"
expect "$dir/two_frames.csv:3: has 2 frames" "$bin" estimate "$dir/two_frames.csv"
expect "$dir/one_empty.csv:4: column 'droplet_x'" "$bin" estimate "$dir/one_empty.csv"
expect "$dir: the CSV file is a directory" "$bin" estimate "$dir"
expect "/dev/zero: the CSV file is a device" "$bin" estimate /dev/zero
expect "$dir/missing.csv: the CSV file cannot open" "$bin" estimate "$dir/missing.csv"
# An archive whose time runs backwards, and one that is not HDF5.
/usr/bin/python3 - "$archive" "$dir/backwards.h5" <<'PY'
import shutil, sys, h5py
shutil.copy(sys.argv[1], sys.argv[2])
with h5py.File(sys.argv[2], "a") as f:
    t = f["timeseries/t"][()]
    t[5] = t[2]
    f["timeseries/t"][...] = t
PY
expect "$dir/backwards.h5: /timeseries/t does not strictly increase at row 6" "$bin" estimate "$dir/backwards.h5"
echo junk > "$dir/junk.h5"
expect "$dir/junk.h5: cannot read the archive" "$bin" estimate "$dir/junk.h5"
# Bad arguments and a rank-deficient setup (C B = 0: the input never reaches the position).
expect "--gate" "$bin" estimate "$good" --gate nan
expect "--estimator" "$bin" estimate "$good" --estimator kalman
expect "refuses this setup" "$bin" estimate "$good" --input-model free --discretisation explicit-euler
expect "needs a scenario" "$bin" estimate "$good" --estimator droplet-dual
# The gantry and liquid duals: an archive without gantry currents (the laser
# placed instantly), a CSV (no plant steps), bad modes and modes past the cap
# (exp1's 90 mm dish at 0.3 mm: 299 x 299 modes), a bad --dual-mode.
expect "$archive: /timeseries/gantry_current is zero at every step" "$bin" estimate "$archive" --estimator gantry-dual
expect "needs an archive of marangoni simulate or mpc" "$bin" estimate "$good" --estimator gantry-dual
expect "needs an archive of marangoni simulate or mpc" "$bin" estimate "$good" --estimator liquid-dual
expect "exceed the liquid filter's limit of 4096" "$bin" estimate "$archive" --estimator liquid-dual --modes 100
expect "--modes" "$bin" estimate "$archive" --estimator liquid-dual --modes 0
expect "--dual-mode" "$bin" estimate "$archive" --estimator droplet-dual --dual-mode both
expect "--prior-scale" "$bin" estimate "$archive" --estimator gantry-dual --prior-scale 0
sum_before=$(sha256sum "$good")
set +e; "$bin" estimate "$good" -o "$good" 2> "$dir/log"; rc=$?; set -e
[ $rc -eq 2 ] && grep -qF "is the input" "$dir/log" && [ "$(sha256sum "$good")" = "$sum_before" ] ||
  { echo "the input was not protected"; cat "$dir/log"; exit 1; }
# An existing output is kept without --force.
echo previous > "$dir/kept.h5"
set +e; "$bin" estimate "$good" -o "$dir/kept.h5" -q 2> "$dir/log"; rc=$?; set -e
[ $rc -eq 2 ] && grep -qF -- "--force" "$dir/log" && [ "$(cat "$dir/kept.h5")" = previous ] ||
  { echo "an existing output was not kept"; cat "$dir/log"; exit 1; }
echo "estimate bad input ok"
