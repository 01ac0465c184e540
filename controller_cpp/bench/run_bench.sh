#!/usr/bin/env bash
# Controller benchmarks (not pass/fail): ksom_train wall time for the default
# 500,000 patterns on 7x7x7, and ns per servo step ksom vs ibvs-global.
# usage: controller_cpp/bench/run_bench.sh [BUILD_DIR]   (default: build)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$root/build}
bin=$build/controller_cpp
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
for seed in 1 2 3; do
  start=$(date +%s.%N)
  "$bin/ksom_train" --seed "$seed" --out "$tmp/model_$seed.ksom" --quiet 2>&1 | sed -n 1p
  end=$(date +%s.%N)
  echo "  wall time (seed $seed, single-threaded): $(echo "$end - $start" | bc) s"
done
"$bin/controller_bench" --model "$tmp/model_1.ksom"
