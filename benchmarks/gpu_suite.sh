#!/usr/bin/env bash
# Everything LocoJump measures on a GPU machine, in one go; results land in $OUT (default ./out).
#   WARP_CACHE_PATH=/tmp/wc bash benchmarks/gpu_suite.sh
set -u
OUT=${OUT:-out}; mkdir -p "$OUT"
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/wc} PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
run() {  # name, timeout, command...
  local name=$1 limit=$2; shift 2
  local start=$(date +%s)
  timeout "$limit" "$@" > "$OUT/$name.json" 2> "$OUT/$name.log"
  echo "$name rc=$? $(( $(date +%s) - start ))s" | tee -a "$OUT/summary.txt"
}
run qp_cuda_tests 90 python -m pytest -q tests/test_qp_solver.py -k cuda -p no:cacheprovider
run sim_throughput 170 python benchmarks/sim_throughput.py --seconds 4
run stand_demo_4096 120 python -m locojump.envs.stand_demo --num_envs 4096 --seconds 10 --device cuda
run controller 140 python benchmarks/controller.py
run transition 50 python benchmarks/transition.py
