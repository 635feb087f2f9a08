#!/usr/bin/env bash
# Runs each libFuzzer harness of tests/fuzz for a bounded time, reports its
# executions and classifies what it found; called by `./run fuzz [seconds]`
# and `./run sanitize`.
#   tests/fuzz/run_fuzzers.sh BUILD_DIR SECONDS [--ci]
# --ci: start from the seeds alone with a fixed seed (-seed=1) in a fresh corpus,
# so that a run is repeatable; otherwise the corpus grows across runs in
# BUILD_DIR/fuzz-corpus/<harness>.
#
# Each harness runs in libFuzzer's fork mode with crashes, leaks, timeouts and
# out-of-memory ignored, so that one finding does not hide the next. Every
# input it saved (BUILD_DIR/fuzz-artifacts/<harness>/) is then replayed and
# classified by the first frame of its report past the allocator:
#   third-party  inside libhdf5 (corrupt metadata crashes HDF5 1.10 itself):
#                listed, not a failure;
#   unreproducible  does not fail again when replayed alone (e.g. a leak that
#                depends on HDF5's global state): listed, not a failure;
#   ours         anything else (our code, or toml++ compiled into it): a failure.
# Replay one with BUILD_DIR/tests/fuzz/<harness> <file>; keep a reproducer
# under tests/fuzz/crashes/. Exits 1 when any harness found something of ours.
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/../.." && pwd)
build=$1
seconds=$2
ci=${3:-}

declare -A SEEDS=(
  [scenario_fuzzer]="$src/scenarios"
  [csv_fuzzer]="$src/scenarios $here/seeds/csv"
  [archive_fuzzer]="$here/seeds/archive"
)
declare -A OPTIONS=(
  [scenario_fuzzer]="-dict=$here/scenario.dict"
  [csv_fuzzer]=""
  [archive_fuzzer]=""
)
THIRD_PARTY='libhdf5'
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1}

# The signature of one saved input: "<kind> | <where>", where = the first stack
# frame past the allocator, the standard library and the sanitizer runtime.
signature() {  # exe input
  local report kind where
  report=$(timeout 120 "$1" "$2" 2>&1)
  kind=$(grep -m1 -oE '(AddressSanitizer|LeakSanitizer): [A-Za-z -]+|runtime error: [a-z -]+|libFuzzer: [a-z -]+|out-of-memory|Timeout' <<<"$report" | head -1 | sed 's/ *$//')
  where=$(grep -E '^    #[0-9]+ ' <<<"$report" |
          grep -vE ' in (malloc|calloc|realloc|free|operator (new|delete)|__interceptor|__sanitizer|__asan|__ubsan|__lsan|fuzzer::|std::|__gnu_cxx::|__cxa_|__cxxabiv1)' |
          grep -vE '_fuzzer\+0x[0-9a-f]+\)|/libc\.so|/libstdc\+\+\.so|/libgcc_s|nptl/|stdlib/|signal/|csu/' |
          head -1 | sed -E 's/^ *#[0-9]+ 0x[0-9a-f]+ //; s/ \(BuildId.*//; s/\(([^()]|\([^()]*\))*\) / /' | cut -c1-160)
  [ -z "$kind" ] && kind="no longer reproduces"
  echo "$kind | ${where:-?}"
}

status=0
for f in scenario_fuzzer csv_fuzzer archive_fuzzer; do
  exe=$build/tests/fuzz/$f
  [ -x "$exe" ] || { echo "run_fuzzers: $exe is missing (cmake --build $build --target fuzzers)" >&2; exit 2; }
  if [ "$ci" = "--ci" ]; then
    corpus=$(mktemp -d)
    extra="-seed=1"
  else
    corpus=$build/fuzz-corpus/$f
    extra=""
  fi
  artifacts=$build/fuzz-artifacts/$f
  rm -rf "$artifacts"
  mkdir -p "$corpus" "$artifacts"
  log=$build/fuzz-artifacts/$f.log
  # shellcheck disable=SC2086  # the option and seed lists split on spaces
  "$exe" "$corpus" ${SEEDS[$f]} ${OPTIONS[$f]} $extra -fork=1 -ignore_crashes=1 -ignore_ooms=1 \
    -ignore_timeouts=1 -max_len=65536 -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 \
    -artifact_prefix="$artifacts/" >"$log" 2>&1
  runs=$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#')
  cov=$(grep -oE 'cov: [0-9]+' "$log" | tail -1)
  ours=0 third=0 flaky=0 summary=""
  declare -A seen=()
  for a in "$artifacts"/*; do
    [ -f "$a" ] || continue
    sig=$(signature "$exe" "$a")
    if [[ $sig == *"$THIRD_PARTY"* ]]; then third=$((third + 1)); cls="third-party"
    elif [[ $sig == "no longer reproduces"* ]]; then flaky=$((flaky + 1)); cls="unreproducible"
    else ours=$((ours + 1)); cls="OURS"; fi
    if [ -z "${seen[$sig]:-}" ]; then
      seen[$sig]=1
      summary+="  $cls: $sig"$'\n'"    e.g. $a"$'\n'
    fi
  done
  unset seen
  echo "fuzz $f: ${runs:-?} executions in $seconds s, ${cov:-cov: ?}; findings: $ours ours," \
       "$third third-party, $flaky unreproducible"
  [ -n "$summary" ] && printf '%s' "$summary"
  [ $ours -gt 0 ] && status=1
  [ "$ci" = "--ci" ] && rm -rf "$corpus"
done
# Every kept reproducer must be fixed (replays clean) or be libhdf5's own.
for r in "$here"/crashes/scenario-* "$here"/crashes/csv-* "$here"/crashes/archive-*; do
  [ -f "$r" ] || continue
  base=$(basename "$r")
  exe=$build/tests/fuzz/${base%%-*}_fuzzer
  sig=$(signature "$exe" "$r")
  if [[ $sig == "no longer reproduces"* ]]; then cls="fixed"
  elif [[ $sig == *"$THIRD_PARTY"* ]]; then cls="third-party (libhdf5)"
  else cls="STILL FAILS"; status=1; fi
  echo "reproducer $base: $cls${cls:+}$([ "$cls" = fixed ] || echo ": $sig")"
done
exit $status
