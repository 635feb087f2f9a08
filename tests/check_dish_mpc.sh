#!/usr/bin/env bash
# The §4.5 MPC in the real dish with the FE model's local forecast (issue 17):
# dish_sec45_mpc (the path around the dish's centre) and dish_wall_mpc (3 mm
# from the Dirichlet wall) on the CHOLMOD FE plant must reach the end of their
# paths with the droplet within 0.6 mm of them (the CHOLMOD-forecast runs of
# the same presets: 0.30 and 0.98 mm, results/fe.md). No timing is asserted.
#   check_dish_mpc.sh MARANGONI SOURCE_DIR OUT_DIR
set -euo pipefail
bin=$1 src=$2 out=$3
fail() { echo "check_dish_mpc: $*" >&2; exit 1; }
for preset in dish_sec45_mpc dish_wall_mpc; do
  log=$("$bin" mpc "$src/scenarios/$preset.toml" -o "$out/e2e_$preset.h5" --force --no-progress 2>&1) ||
    fail "$preset exited $?: $log"
  echo "$log" | grep -E "tracking|mpc solves|note"
  echo "$log" | grep -q "reached the end of the path" || fail "$preset: the droplet did not reach the end of the path"
  n=$(echo "$log" | sed -n 's/.*max |n| = \([0-9.]*\) mm.*/\1/p' | head -1)
  [ -n "$n" ] || fail "$preset: no max |n| in the summary"
  awk -v n="$n" 'BEGIN { exit !(n < 0.6) }' || fail "$preset: max |n| = $n mm (allowed < 0.6 mm)"
done
echo "check_dish_mpc: both dish presets tracked"
