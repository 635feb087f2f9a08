#!/usr/bin/env bash
# marangoni ocp end to end: the free-velocity preset solves (exit 0) and its
# archive passes an independent h5py check (tests/check_ocp_archive.py); bad
# input exits 2 naming the file and the key, before any archive is written;
# an IPOPT failure exits 1 with IPOPT's status.
set -euo pipefail
bin=$1 scenarios=$2 here=$(dirname "$0")
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
free="$scenarios/ocp_free_velocity.toml"
expect() {  # rc, fragment, command...
  local want=$1 fragment=$2; shift 2
  set +e; "$@" > "$dir/out" 2>&1; local rc=$?; set -e
  [ $rc -eq "$want" ] || { echo "expected exit $want, got $rc: $*"; cat "$dir/out"; exit 1; }
  grep -qF -- "$fragment" "$dir/out" || { echo "no '$fragment' in the output of: $*"; cat "$dir/out"; exit 1; }
}
edit() {  # name, sed expression: a copy of the free preset with one change
  sed -e "$2" "$free" > "$dir/$1.toml"
  echo "$dir/$1.toml"
}
# Bad input: exit 2, the file and key named, no archive.
expect 2 "ocp.target: [1, 0] m lies outside the domain" \
  "$bin" ocp "$(edit outside 's/^final_velocity = "free"/final_velocity = "free"\ntarget = [1.0, 0.0]/')" -o "$dir/a.h5"
expect 2 "ocp.max_final_time" \
  "$bin" ocp "$(edit bounds 's/^final_velocity = "free"/final_velocity = "free"\nmin_final_time = 5.0\nmax_final_time = 2.0/')" -o "$dir/a.h5"
expect 2 "bounds on T are infeasible" "$bin" ocp "$dir/bounds.toml" -o "$dir/a.h5"
expect 2 "ocp.max_final_time: = 2 s, but the MPC guess needs" \
  "$bin" ocp "$(edit unreachable 's/^final_velocity = "free"/final_velocity = "free"\nmax_final_time = 2.0/')" -o "$dir/a.h5"
expect 2 "ocp.guess_duration" \
  "$bin" ocp "$(edit slow 's/^final_velocity = "free"/final_velocity = "free"\nguess_duration = 1.0/')" -o "$dir/a.h5"
expect 2 "ocp.final_velocity" \
  "$bin" ocp "$(edit velocity 's/^final_velocity = "free"/final_velocity = "fast"/')" -o "$dir/a.h5"
expect 2 "ocp.scheme" "$bin" ocp "$(edit scheme 's/^scheme = "trapezoid"/scheme = "rk4"/')" -o "$dir/a.h5"
expect 2 "ocp.nodez: unknown key" \
  "$bin" ocp "$(edit typo 's/^final_velocity = "free"/final_velocity = "free"\nnodez = 10/')" -o "$dir/a.h5"
expect 2 "needs gantry.dynamics = true" \
  "$bin" ocp "$(edit dynamics 's/^dynamics = true/dynamics = false/; /^mass = 1.0/d; /^friction/d; /^gain/d; /^max_current/d; /^max_speed/d')" -o "$dir/a.h5"
expect 2 "has no [ocp] section" "$bin" ocp "$scenarios/sec4_4_pulse_sum_mpc.toml" -o "$dir/a.h5"
expect 2 "is a directory" "$bin" ocp "$free" -o "$dir"
[ ! -e "$dir/a.h5" ] || { echo "a refused run wrote an archive"; exit 1; }
ls "$dir" | grep -q partial && { echo "a partial archive was left"; exit 1; }
# IPOPT stopped after 2 iterations: its status, exit 1.
expect 1 "Maximum_Iterations_Exceeded" \
  "$bin" ocp "$(edit iterations 's/^final_velocity = "free"/final_velocity = "free"\nmax_iterations = 2/')" -o "$dir/failed.h5"
# The preset: converged, then the independent archive check.
expect 0 "Solve_Succeeded" "$bin" ocp "$free" -o "$dir/free.h5"
/usr/bin/python3 "$here/check_ocp_archive.py" "$dir/free.h5"
# Fig. 4.4-4.7-like panels from the /ocp group.
"$bin" plot "$dir/free.h5" -o "$dir/plots" > /dev/null
for f in ocp_paths ocp_x ocp_speed_distance ocp_thermal; do
  [ -s "$dir/plots/$f.png" ] || { echo "marangoni plot drew no $f.png"; exit 1; }
done
