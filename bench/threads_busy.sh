#!/bin/sh
# bench_threads beside a busy process (results/threads.md):
#   bench/threads_busy.sh [build dir] [benchmark args...]
# runs marangoni_bench_threads (by default 3 randomly interleaved repetitions
# of 0.2 s, medians) three times: as the host is, with a CPU-bound
# loop pinned to core 0 (taskset -c 0), and with the loop left to the scheduler.
# Each loop is started here, killed by its own pid and bounded by timeout 120.
set -eu
build=${1:-build}
[ $# -gt 0 ] && shift
[ $# -gt 0 ] || set -- --benchmark_min_time=0.2 --benchmark_repetitions=3 \
  --benchmark_enable_random_interleaving=true --benchmark_report_aggregates_only=true
bench="$build/bench/marangoni_bench_threads"
grep -m1 "model name" /proc/cpuinfo
echo "cores: $(nproc), $(${CXX:-c++} --version | head -1), $(date -u +%F)"
run() {
  echo "== $1 (load average $(cut -d' ' -f1 /proc/loadavg))"
  shift
  "$bench" --benchmark_counters_tabular=true "$@" 2>&1 | grep -v "^\*\*\*WARNING"
}
run "as is" "$@"
taskset -c 0 timeout 120 sh -c 'while :; do :; done' &
hog=$!
run "busy loop pinned to core 0" "$@"
kill "$hog"
timeout 120 sh -c 'while :; do :; done' &
hog=$!
run "busy loop, unpinned" "$@"
kill "$hog"
