#!/usr/bin/env bash
# marangoni plot writes non-empty PNGs (checked by their signature), and
# refuses a file that is not an archive with exit code 2.
set -euo pipefail
bin=$1 archive=$2 out=$3 kind=${4:-}
rm -rf "$out"
"$bin" plot "$archive" -o "$out"
figures="paths distance speed thermal snapshot overview"
[ "$kind" = mpc ] && figures="$figures mpc_paths mpc_curvilinear mpc_hysteresis mpc_target mpc_solves mpc_overview"
[ "$kind" = estimation ] && figures="paths distance speed thermal overview estimation_position estimation_velocity estimation_gradient estimation_nis"
[ "$kind" = gantry ] && figures="paths distance speed thermal overview estimation_gantry"
[ "$kind" = liquid ] && figures="paths distance speed thermal overview estimation_position estimation_velocity estimation_gradient estimation_nis estimation_liquid"
for f in $figures; do
  png="$out/$f.png"
  [ -s "$png" ] || { echo "missing $png"; exit 1; }
  [ "$(head -c 8 "$png" | od -An -tx1 | tr -d ' \n')" = "89504e470d0a1a0a" ] || { echo "$png is not a PNG"; exit 1; }
done
echo "not an archive" > "$out/junk.h5"
set +e
"$bin" plot "$out/junk.h5" -o "$out/junk"; rc=$?
set -e
[ $rc -eq 2 ] || { echo "expected exit 2 for a bad archive, got $rc"; exit 1; }
echo "plots ok"
