#!/usr/bin/env bash
# The path suite on the real dish (scenarios/dish_suite_track.toml: the FE
# plant on the Gmsh dish, the MPC's local forecast, the suite's own MPC of
# track_spectral.toml; the paths in the box [-8, 8] x [-6, 6] mm): the first
# case of the random_smooth, corner and circle classes in the suite's order
# (chosen by that rule, not for passing), nominal, no deadline (reproducible:
# the evaluation budget bounds each solve), must pass: reach the end of the
# path, never leave the dish, max |n| <= 1 mm after the approach
# (io::TrackingCaseResult::passed, README "Path following"). A suite run
# without the box must be refused (exit 2). Solve times are printed, never
# asserted. (dish_suite_mpc.toml, the seed's direct x_L, fails most of the
# suite: results/tracking_dish.md.)
#   check_dish_suite.sh BENCH_TRACKING SOURCE_DIR
set -uo pipefail
bin=$1 src=$2
scen="$src/scenarios/dish_suite_track.toml"
box=-8,-6,8,6
fail=0

# Without --box a mesh domain is refused, naming the file and the fix.
log=$("$bin" --conditions nominal "$scen" 2>&1)
rc=$?
if [ $rc -ne 2 ]; then echo "FAIL no --box: exit $rc, wanted 2: $log"; fail=1; fi
echo "$log" | grep -qF -- "dish_suite_track.toml: a mesh domain needs the path suite's box (e.g. --box" ||
  { echo "FAIL no --box: message: $log"; fail=1; }

# The cases: the first of each class in the suite's order (--list).
list=$("$bin" --box "$box" --list "$scen") || { echo "FAIL --list exited $?"; exit 1; }
cases=()
for cls in random_smooth corner circle; do
  c=$(echo "$list" | awk -v cls="$cls" '$2 == cls { print $1; exit }')
  [ -n "$c" ] || { echo "FAIL no $cls case in the suite: $list"; exit 1; }
  cases+=(--case "$c")
done
echo "cases: ${cases[*]}"

out=$("$bin" --box "$box" --conditions nominal --deadline 0 "${cases[@]}" "$scen") || { echo "FAIL the suite exited $?"; exit 1; }
echo "$out"
n=$(echo "$out" | grep -c '^{')
[ "$n" -eq 3 ] || { echo "FAIL $n runs, wanted 3"; fail=1; }
while IFS= read -r line; do
  /usr/bin/python3 - "$line" <<'PY' || fail=1
import json, sys
r = json.loads(sys.argv[1])
print('%-40s passed %-5s reached_end %-5s left_dish %-5s lost %-5s max|n| %.3f mm  solves %d, %.1f %% within T_MPC, '
      'median %.1f ms, max %.1f ms, wall %.1f s' % (
          r['case'], r['passed'], r['reached_end'], r['left_dish'], r['lost'], 1e3 * r['max_abs_n'], r['solves'],
          100 * r['fitted_fraction'], 1e3 * r['median_solve'], 1e3 * r['max_solve'], r['wall_time']))
ok = r['model'] == 'fe (local forecast)' and r['passed'] and r['reached_end'] and not r['left_dish'] \
    and not r['lost'] and r['max_abs_n'] <= 1e-3 and r['solves'] > 0
if r['model'] != 'fe (local forecast)':
    print('FAIL %s: model "%s", wanted "fe (local forecast)"' % (r['case'], r['model']))
elif not ok:
    print('FAIL %s did not pass' % r['case'])
sys.exit(0 if ok else 1)
PY
done < <(echo "$out" | grep '^{')
[ $fail -eq 0 ] && echo "check_dish_suite: 3 dish suite cases passed"
exit $fail
