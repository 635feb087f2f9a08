#!/usr/bin/env bash
# The dish presets on the command line (issue 17): a malformed mesh, an
# inverted element, a droplet or laser outside the mesh: exit 2 with the file,
# the line and the reason, nothing written; the open-loop dish preset runs and
# its archive reads back; the MPC dish preset's mesh resolves the beam.
set -u
BIN=$1
SRC=$2
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
fail=0
expect2() {  # name, scenario, pattern... ($CMD: the subcommand, default simulate)
  local name=$1 scen=$2; shift 2
  "$BIN" "${CMD:-simulate}" "$scen" -o "$WORK/out.h5" --no-progress >"$WORK/log" 2>&1
  local rc=$?
  if [ $rc -ne 2 ]; then echo "FAIL $name: exit $rc, wanted 2"; cat "$WORK/log"; fail=1; fi
  for p in "$@"; do
    grep -qF -- "$p" "$WORK/log" || { echo "FAIL $name: no \"$p\" in:"; cat "$WORK/log"; fail=1; }
  done
  [ -e "$WORK/out.h5" ] && { echo "FAIL $name: an archive was written"; fail=1; rm -f "$WORK/out.h5"; }
  return 0
}
mkdir -p "$WORK/meshes"
cp "$SRC"/tests/data/meshes/*.msh "$WORK/meshes/"
base() {  # mesh file, droplet position, laser position
  sed -e '/^\[domain\]/,/^\[time\]/c\[domain]\nshape = "mesh"\nfile = "meshes/'"$1"'"\nscale = 1e-3\n\n[time]' \
      -e "s/^position = \[0.0, 1.0e-3\].*/position = $2/" \
      -e "s/^position = \[0.0, 0.0\]    # m/position = $3/" \
      -e 's/^model = "pulse_sum"/model = "fe"/' -e '/^quadrature/d' \
      -e 's/^duration = 60.0/duration = 0.5/' "$SRC/scenarios/exp3_fixed_spot.toml"
}
base bad_inverted.msh "[0.0, 1.0e-3]" "[0.0, 0.0]" > "$WORK/inverted.toml"
expect2 inverted "$WORK/inverted.toml" "bad_inverted.msh:177:" "element 75" "inverted" "domain.file"
base bad_truncated.msh "[0.0, 1.0e-3]" "[0.0, 0.0]" > "$WORK/truncated.toml"
expect2 truncated "$WORK/truncated.toml" "bad_truncated.msh:206:" "file ends"
base bad_text.msh "[0.0, 1.0e-3]" "[0.0, 0.0]" > "$WORK/text.toml"
expect2 text "$WORK/text.toml" "bad_text.msh:69:"
base no_such.msh "[0.0, 1.0e-3]" "[0.0, 0.0]" > "$WORK/missing.toml"
expect2 missing "$WORK/missing.toml" "no such mesh file"
# disc_r2: radius 2 mm. A droplet at (1.9, 1.9) mm is inside the bounding box, outside the disc.
base disc_r2.msh "[1.9e-3, 1.9e-3]" "[0.0, 0.0]" > "$WORK/droplet_out.toml"
expect2 droplet_outside "$WORK/droplet_out.toml" "droplet.position" "outside the domain"
base disc_r2.msh "[0.0, 1.0e-3]" "[1.9e-3, -1.9e-3]" > "$WORK/laser_out.toml"
expect2 laser_outside "$WORK/laser_out.toml" "program.position" "outside the domain"
# The good mesh runs, and the open-loop dish preset too.
base disc_r2.msh "[0.0, 1.0e-3]" "[0.0, 0.0]" > "$WORK/good.toml"
"$BIN" simulate "$WORK/good.toml" -o "$WORK/good.h5" >"$WORK/log" 2>&1 || { echo "FAIL good mesh"; cat "$WORK/log"; fail=1; }
sed 's/^duration = 5.0 .*/duration = 0.5/' "$SRC/scenarios/dish_open_loop.toml" > "$WORK/dish.toml"
"$BIN" simulate "$WORK/dish.toml" -o "$WORK/dish.h5" >"$WORK/log" 2>&1 || { echo "FAIL dish_open_loop"; cat "$WORK/log"; fail=1; }
/usr/bin/python3 - "$WORK/dish.h5" <<'PY' || fail=1
import sys, h5py, numpy as np
h = h5py.File(sys.argv[1], "r")
t = h["timeseries/temperature"][:]
assert np.all(np.isfinite(t)), "non-finite temperature"
T = h["snapshots/temperature"][:]
assert np.all(np.isfinite(T)) and T.max() > 0.5, f"dish snapshot peak {T.max()}"
print(f"dish_open_loop: peak snapshot rise {T.max():.3f} K at 0.5 s")
PY
# The FE model's local forecast: its keys refused where they do not apply or
# would not resolve the beam or would take absurd memory (marangoni mpc).
cp "$SRC"/scenarios/meshes/dish_sec45.msh "$WORK/meshes/"
expect2mpc() { CMD=mpc expect2 "$@"; }
local_case() {  # sed expression applied to dish_sec45_mpc.toml
  sed -e "$1" "$SRC/scenarios/dish_sec45_mpc.toml"
}
local_case 's/^profile = "gaussian"/profile = "point"/; /^radius = 1.02e-3/d' > "$WORK/l_point.toml"
expect2mpc local_point "$WORK/l_point.toml" "thermal.forecast" "laser.profile = \"gaussian\""
local_case 's/^forecast = "local".*/forecast = "local"\nforecast_spacing = 0.5e-3/' > "$WORK/l_coarse.toml"
expect2mpc local_coarse "$WORK/l_coarse.toml" "thermal.forecast_spacing" "r_L / 4"
local_case 's/^horizon = 1.0 .*/horizon = 30.0/' > "$WORK/l_long.toml"
expect2mpc local_long_horizon "$WORK/l_long.toml" "thermal.forecast_spacing" "GB" "shorter horizon"
local_case 's/^forecast = "local".*/forecast = "cholmod"\nforecast_window = 5e-3/' > "$WORK/l_window.toml"
expect2mpc local_window_without_local "$WORK/l_window.toml" "thermal.forecast_window" "forecast = \"local\""
local_case 's/^forecast = "local".*/forecast = "exact"/' > "$WORK/l_bad.toml"
expect2mpc local_bad_choice "$WORK/l_bad.toml" "thermal.forecast" "cholmod" "local"
sed -e 's/^\[thermal\]/[thermal]\nforecast = "local"/' "$SRC/scenarios/sec4_5_spectral_mpc.toml" > "$WORK/l_rect.toml"
expect2mpc local_on_the_rectangle "$WORK/l_rect.toml" "thermal.forecast" "disc or mesh"
[ $fail -eq 0 ] && echo "dish CLI checks passed"
exit $fail
