#!/bin/bash
# Tracking failure is loud (issue 12): the seed's controller (one x_L started
# at the droplet, no global stage, no speed reference) on an S-curve loses the
# droplet; `marangoni mpc` warns on stderr and flags the archive, exits 0
# without --require-tracking and 1 with it (the archive still written). The
# path-following base scenario on the same path passes both ways.
set -u
bin=$1; src=$2; dir=$3
mkdir -p "$dir"
fail() { echo "FAIL: $*"; exit 1; }
path='points = [[2e-3, 6e-3], [5e-3, 6e-3], [7e-3, 9e-3], [9e-3, 3e-3], [11e-3, 6e-3], [14e-3, 6e-3]]\nfillet_radius = 1e-3'
# The seed's controller: sec4_4's MPC keys on the S-curve, from its first point.
sed -e '/^points = \[\[2.0e-3, 2.5e-3\]/d' -e 's/^fillet_radius = 1.0e-3/'"$path"'/' \
    -e 's/^position = \[2.5e-3, 2.8e-3\]/position = [2e-3, 6e-3]/' -e 's/^position = \[1.5e-3, 2.6e-3\]/position = [1e-3, 6e-3]/' \
    -e 's/^duration = 6.0/duration = 12.0/' -e 's/^snapshot_interval = 2.0/snapshot_interval = 0.0/' \
    "$src/scenarios/sec4_4_pulse_sum_mpc.toml" > "$dir/lost.toml"
"$bin" mpc "$dir/lost.toml" -o "$dir/lost.h5" --no-progress -q 2> "$dir/lost.err"; rc=$?
[ $rc -eq 0 ] || fail "without --require-tracking: exit $rc"
grep -q "tracking failed" "$dir/lost.err" || fail "no warning on stderr: $(cat "$dir/lost.err")"
rm -f "$dir/lost.h5"
"$bin" mpc "$dir/lost.toml" -o "$dir/lost.h5" --no-progress -q --require-tracking 2> "$dir/lost.err"; rc=$?
[ $rc -eq 1 ] || fail "with --require-tracking: exit $rc, want 1"
[ -f "$dir/lost.h5" ] || fail "the archive was not written"
/usr/bin/python3 - "$dir/lost.h5" <<'PY' || fail "archive flags"
import sys, h5py
a = h5py.File(sys.argv[1])['summary'].attrs
assert a['tracking_failed'] == 1.0, dict(a)
assert a['left_domain'] == 1.0 or a['tracking_lost'] == 1.0, dict(a)
PY
# The path-following controller on the same path: no warning, exit 0 with the flag.
sed -e '/^points = \[\[2.0e-3, 6.0e-3\], \[14.0e-3, 6.0e-3\]\]/c\'"$(printf '%b' "$path" | head -1)" \
    -e 's/^\[path\].*/[path]\nfillet_radius = 1e-3/' -e 's/^deadline = 0.8 .*/deadline = 0.0/' -e 's/^\[mpc\]$/[mpc]\nthreads = 1/' \
    "$src/scenarios/track_pulse_sum.toml" > "$dir/kept.toml"
"$bin" mpc "$dir/kept.toml" -o "$dir/kept.h5" --no-progress -q --require-tracking 2> "$dir/kept.err"; rc=$?
[ $rc -eq 0 ] || fail "path following: exit $rc: $(cat "$dir/kept.err")"
! grep -q "tracking failed" "$dir/kept.err" || fail "path following warned: $(cat "$dir/kept.err")"
/usr/bin/python3 -c "import sys,h5py; a=h5py.File(sys.argv[1])['summary'].attrs; assert a['tracking_failed']==0 and a['reached_path_end']==1, dict(a)" "$dir/kept.h5" \
  || fail "path following archive flags"
echo "ok: the lost run warned and exited 1 with --require-tracking; the followed run exited 0"
