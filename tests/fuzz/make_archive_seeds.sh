#!/usr/bin/env bash
# Writes the archive fuzzer's seeds: small real archives of `marangoni
# simulate` / `marangoni mpc` on shipped scenarios cut to a few steps, with a
# coarse snapshot grid (the seeds must stay under the fuzzer's -max_len).
#   tests/fuzz/make_archive_seeds.sh [MARANGONI]   (default: build/app/marangoni)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/../.." && pwd)
marangoni=$(realpath "${1:-$src/build/app/marangoni}")
out=$here/seeds/archive
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$out"
seed() {  # command scenario duration
  local name=$2
  /usr/bin/python3 - "$src/scenarios/$name.toml" "$3" > "$tmp/$name.toml" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
text = re.sub(r"(?m)^duration = .*$", f"duration = {sys.argv[2]}", text)
text = re.sub(r"(?m)^snapshot_grid = .*$", "snapshot_grid = [5, 4]", text)
print(text)
PY
  cp "$src"/scenarios/*.csv "$tmp/"
  (cd "$tmp" && "$marangoni" "$1" "$name.toml" -o "$out/$name.h5" -q)
}
seed simulate exp3_fixed_spot 0.03
seed simulate tab4_1_gantry_corner 0.03
seed simulate exp1_tracked 0.03
seed mpc sec4_4_pulse_sum_mpc 0.08
ls -l "$out"
