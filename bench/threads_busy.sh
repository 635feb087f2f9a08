#!/bin/sh
# bench_threads beside a busy process (results/threads.md):
#   bench/threads_busy.sh [build dir] [benchmark args...]
# runs marangoni_bench_threads three times: as the host is, with a CPU-bound
# loop pinned to core 0 (taskset -c 0), and with the loop left to the scheduler.
# Each loop is started here, killed by its own pid and bounded by timeout 120.
set -eu
build=${1:-build}
[ $# -gt 0 ] && shift
bench="$build/bench/marangoni_bench_threads"
grep -m1 "model name" /proc/cpuinfo
echo "cores: $(nproc), $(${CXX:-c++} --version | head -1), $(date -u +%F)"
run() {
  echo "== $1 (load average $(cut -d' ' -f1 /proc/loadavg))"
  shift
  "$bench" --benchmark_counters_tabular=true "$@"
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
