#!/usr/bin/env bash
# Runs each libFuzzer harness of tests/fuzz for a bounded time and reports its
# executions; called by `./run fuzz [seconds]` and `./run sanitize`.
#   tests/fuzz/run_fuzzers.sh BUILD_DIR SECONDS [--ci]
# --ci: start from the seeds alone with a fixed seed (-seed=1) in a fresh corpus,
# so that a run is repeatable; otherwise the corpus grows across runs in
# BUILD_DIR/fuzz-corpus/<harness>. Crash inputs land in BUILD_DIR/fuzz-artifacts/;
# keep a reproducer under tests/fuzz/crashes/ and replay it with
#   BUILD_DIR/tests/fuzz/<harness> tests/fuzz/crashes/<file>
# Exits 1 when any harness found a crash, a leak, a timeout or an out-of-memory.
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
  [scenario_fuzzer]="-dict=$here/scenario.dict -max_len=65536"
  [csv_fuzzer]="-max_len=65536"
  [archive_fuzzer]="-max_len=131072"
)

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
  mkdir -p "$corpus" "$artifacts"
  log=$build/fuzz-artifacts/$f.log
  # shellcheck disable=SC2086  # the option and seed lists split on spaces
  ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1} UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1} \
    "$exe" "$corpus" ${SEEDS[$f]} ${OPTIONS[$f]} $extra -max_total_time="$seconds" -rss_limit_mb=2048 \
    -timeout=10 -print_final_stats=1 -artifact_prefix="$artifacts/" >"$log" 2>&1
  rc=$?
  runs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | awk '{print $2}' | tail -1)
  if [ -z "$runs" ]; then  # stopped by a finding before the final stats
    runs=$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#')
  fi
  cov=$(grep -oE 'cov: [0-9]+' "$log" | tail -1)
  if [ $rc -eq 0 ]; then
    echo "fuzz $f: ${runs:-?} executions in ${seconds} s, ${cov:-cov: ?}, no finding"
  else
    status=1
    what=$(grep -m1 -E '^==[0-9]+==ERROR|^SUMMARY|deadly signal|ERROR: libFuzzer|runtime error' "$log" || true)
    echo "fuzz $f: FINDING after ${runs:-?} executions: ${what:-exit $rc}"
    grep -E '^artifact_prefix|Test unit written to' "$log" | sed 's/^/  /'
    echo "  log: $log"
  fi
  [ "$ci" = "--ci" ] && rm -rf "$corpus"
done
exit $status
