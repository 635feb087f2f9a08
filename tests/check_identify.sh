#!/usr/bin/env bash
# marangoni identify end to end (seed §3.2): identification of a filmed
# synthetic EXP1 (the archive, the snippet, an independent h5py check of the
# residuals and intervals, the figures), validation of a second experiment
# with the snippet, the steady-state shortcut, and bad input refused with exit
# 2 and nothing written.
set -euo pipefail
bin=$1 scenarios=$2 dir=$3
rm -rf "$dir"; mkdir -p "$dir"
py=/usr/bin/python3
expect() {  # rc, fragment, command...
  local want=$1 fragment=$2; shift 2
  set +e; "$@" > "$dir/out" 2>&1; local rc=$?; set -e
  [ $rc -eq "$want" ] || { echo "expected exit $want, got $rc: $*"; cat "$dir/out"; exit 1; }
  grep -qF -- "$fragment" "$dir/out" || { echo "no '$fragment' in the output of: $*"; cat "$dir/out"; exit 1; }
}
for s in id_exp1 id_exp2 id_exp3 id_steady; do
  "$bin" simulate "$scenarios/$s.toml" -o "$dir/$s.h5" -q
done

# ---- Identification: every parameter, the position residual ----
expect 0 "least determined combination" "$bin" identify "$dir/id_exp1.h5" --residual position \
  --free gain,drag,radius,bias,velocity,position -o "$dir/e1_id.h5" --toml "$dir/e1.toml" --no-progress --seed 3
cat "$dir/out"
grep -q "^\[droplet\]" "$dir/e1.toml" && grep -q "^thermal_gain = " "$dir/e1.toml" && grep -q "^radius = " "$dir/e1.toml"
$py - "$dir/e1_id.h5" "$scenarios/id_exp1.toml" <<'PY'
import sys, tomllib
import h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
g = f["identification"]
est, lo, hi, free = g["estimate"][()], g["lower"][()], g["upper"][()], g["free"][()]
meas, pred, t = g["measured"][()], g["predicted"][()], g["t"][()]
assert free.sum() == 8, free
# The residuals, recomputed from the datasets: predicted - tracked, both axes.
r = (pred - meas).ravel()
rms = np.sqrt(np.mean(r**2))
noise = f["summary"].attrs["camera_noise"]
assert abs(rms / noise - 1) < 0.15, (rms, noise)
assert np.allclose(np.sort(np.abs(r)), np.sort(np.abs(g["residual"][()])), atol=1e-12)
# The truth (the scenario that made the data; the archive's droplet is the
# point mass: bias 0) lies in the 95 % intervals of gain, drag and radius.
sc = tomllib.load(open(sys.argv[2], "rb"))
truth = [sc["droplet"]["thermal_gain"] * sc["liquid"]["absorption"], sc["droplet"]["drag"], sc["laser"]["radius"]]
for k, name in enumerate(["gain", "drag", "radius"]):
    assert lo[k] <= truth[k] <= hi[k], (name, lo[k], truth[k], hi[k])
    assert lo[k] < est[k] < hi[k]
assert f["timeseries/t"].shape == t.shape
print("h5py: residual RMS %.4g mm (camera %.4g mm); the truth inside the intervals" % (1e3 * rms, 1e3 * noise))
PY
"$bin" plot "$dir/e1_id.h5" -o "$dir/plots" > /dev/null
[ -s "$dir/plots/identification.png" ] || { echo "no identification.png"; exit 1; }

# ---- Validation (§3.2.2) with the snippet ----
expect 0 "horizon" "$bin" identify "$dir/id_exp2.h5" --validate "$dir/e1.toml" --residual position \
  -o "$dir/e2_val.h5" --no-progress --seed 4
cat "$dir/out"
grep -q "gain, drag, radius from" "$dir/out"
[ ! -e "$dir/id_exp2_identified.toml" ]
$py -c "
import h5py, sys
f = h5py.File('$dir/e2_val.h5', 'r')
v = f['identification/validation']
assert v['free'][()].tolist() == [0, 0, 0, 1, 1, 1, 0, 0], v['free'][()]
print('validation horizon %.1f s' % f['summary'].attrs['identification_validation_horizon'])
"
"$bin" plot "$dir/e2_val.h5" -o "$dir/plots_val" > /dev/null
[ -s "$dir/plots_val/validation.png" ] || { echo "no validation.png"; exit 1; }

# ---- Steady state (3.12)-(3.16) ----
expect 0 "Monte Carlo" "$bin" identify "$dir/id_steady.h5" --steady 35 60 --bias-guess 0 -o "$dir/st.h5" --no-progress
cat "$dir/out"
$py -c "
import h5py, tomllib
f = h5py.File('$dir/st.h5', 'r'); s = f['summary'].attrs
sc = tomllib.load(open('$scenarios/id_steady.toml', 'rb'))
truth = sc['droplet']['drag'] / (sc['droplet']['thermal_gain'] * sc['liquid']['absorption'])
assert s['steady_lower'] <= truth <= s['steady_upper'], (s['steady_lower'], truth, s['steady_upper'])
print('steady ratio %.5g, 95 %% [%.5g, %.5g], truth %.5g' % (s['steady_ratio'], s['steady_lower'], s['steady_upper'], truth))
"
"$bin" plot "$dir/st.h5" -o "$dir/plots_st" > /dev/null
[ -s "$dir/plots_st/steady_state.png" ] || { echo "no steady_state.png"; exit 1; }

# ---- Bad input: exit 2, nothing written ----
bad="$dir/bad"; mkdir -p "$bad"
{ echo "t,laser_x,laser_y,laser_on,droplet_x,droplet_y"
  for i in $(seq 0 20); do echo "$(awk -v i="$i" "BEGIN{print i * 0.125}"),0,0,0,0,0.00$((2 + i % 3))"; done; } > "$bad/dark.csv"
expect 2 "never switched on" "$bin" identify "$bad/dark.csv" --scenario "$scenarios/id_exp3.toml" -o "$bad/a.h5"
{ echo "t,laser_x,laser_y,laser_on,droplet_x,droplet_y"
  for i in $(seq 0 5); do echo "$(awk -v i="$i" "BEGIN{print i * 0.125}"),0,0,1,0,0.00$((2 + i % 3))"; done; } > "$bad/short.csv"
expect 2 "at least 10" "$bin" identify "$bad/short.csv" --scenario "$scenarios/id_exp3.toml" -o "$bad/a.h5"
expect 2 "pass --scenario" "$bin" identify "$bad/short.csv" -o "$bad/a.h5"
expect 2 "'speed' is not a parameter" "$bin" identify "$dir/id_exp3.h5" --free gain,speed -o "$bad/a.h5"
expect 2 "LOW < HIGH" "$bin" identify "$dir/id_exp3.h5" --bound radius=3e-3:1e-3 -o "$bad/a.h5"
expect 2 "must not include 0" "$bin" identify "$dir/id_exp3.h5" --bound gain=-1e-5:1e-5 -o "$bad/a.h5"
expect 2 "outside its bounds" "$bin" identify "$dir/id_exp3.h5" --bound radius=2e-3:3e-3 -o "$bad/a.h5"
expect 2 "--validate" "$bin" identify "$dir/id_exp2.h5" --validate "$bad/none.toml" -o "$bad/a.h5"
printf '[liquid]\nabsorption = 70.7\n[droplet]\nthermal_gain = -7.5e-8\ndrag = nan\n' > "$bad/p.toml"
expect 2 "droplet.drag" "$bin" identify "$dir/id_exp2.h5" --validate "$bad/p.toml" -o "$bad/a.h5"
expect 2 "the laser is off" "$bin" identify "$dir/id_exp3.h5" --steady 13 19 -o "$bad/a.h5"
expect 2 "exists; --force" "$bin" identify "$dir/id_exp1.h5" -o "$dir/e1_id.h5"
{ echo "t,laser_x,laser_y,laser_on,droplet_x,droplet_y"
  for i in $(seq 0 20); do echo "$(awk -v i="$i" "BEGIN{print i * 0.125}"),0,0,$([ "$i" -eq 20 ] && echo 1 || echo 0),0,0.00$((2 + i % 3))"; done; } > "$bad/last_on.csv"
expect 2 "never switched on" "$bin" identify "$bad/last_on.csv" --scenario "$scenarios/id_exp3.toml" -o "$bad/a.h5"
{ echo "t,laser_x,laser_y,laser_on,droplet_x,droplet_y"
  for i in $(seq 0 20); do echo "$(awk -v i="$i" "BEGIN{print i * 0.125}"),$([ "$i" -eq 7 ] && echo 1e3 || echo 0),0,1,0,0.00$((2 + i % 3))"; done; } > "$bad/far.csv"
expect 2 "frame 7 (t = 0.875 s): the laser at (1e+06, 0) mm is outside the domain" "$bin" identify "$bad/far.csv" \
  --scenario "$scenarios/id_exp3.toml" -o "$bad/a.h5"
expect 2 "an archive of marangoni identify" "$bin" identify "$dir/e1_id.h5" -o "$bad/a.h5"
expect 2 "an archive of marangoni identify" "$bin" estimate "$dir/e1_id.h5" -o "$bad/a.h5"
expect 2 "the same file as --output" "$bin" identify "$dir/id_exp1.h5" -o "$bad/same.h5" --toml "$bad/./same.h5"
expect 2 "--free: empty" "$bin" identify "$dir/id_exp1.h5" --free "" -o "$bad/a.h5"
expect 2 "not steady" "$bin" identify "$dir/id_steady.h5" --steady 0 1 -o "$bad/a.h5"
expect 2 "--point-source applies to --steady only" "$bin" identify "$dir/id_steady.h5" --point-source -o "$bad/a.h5"
# A singular problem: the distance cost cannot see a rotation about EXP3's fixed spot.
expect 2 "singular" "$bin" identify "$dir/id_exp3.h5" --free gain,drag,radius,bias,velocity,position --no-global \
  -o "$bad/a.h5" --toml "$bad/a.toml" --no-progress
grep -qF "position_x" "$dir/out" || { cat "$dir/out"; exit 1; }
[ -z "$(ls -A "$bad" | grep -v '\.csv$\|^p.toml$')" ] || { echo "bad input left files:"; ls "$bad"; exit 1; }
echo "check_identify: ok"
