#!/usr/bin/env bash
# Set up (first run only) and run the main job with its embedded default configuration.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
. scripts/bootstrap.sh
formation-env reproduce --json out/reproduce/table1.json --out out/reproduce
formation-env benchmark --json out/benchmark/benchmark.json --out out/benchmark
formation-env benchmark --suite obstacles --json out/benchmark/benchmark_obstacles.json --out out/benchmark
