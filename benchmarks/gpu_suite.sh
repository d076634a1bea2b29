#!/usr/bin/env bash
# Everything LocoJump measures on a GPU machine, in one go; results land in $OUT (default ./out).
#   WARP_CACHE_PATH=/tmp/wc bash benchmarks/gpu_suite.sh
set -u
OUT=${OUT:-out}; mkdir -p "$OUT"
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/wc} PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
# The GPU image has no proxsuite; a cp312 wheel carried in .devwheels/px (pip download --no-deps
# --python-version 3.12 proxsuite==0.8.0 -d .devwheels/px) lets the controller benchmark time it there.
if ls .devwheels/px/*.whl >/dev/null 2>&1; then
  # a cmeel wheel puts the package under cmeel.prefix/lib/pythonX.Y/site-packages, not at the top
  pip install -q --no-deps --no-index --target /tmp/px .devwheels/px/*.whl &&
    export PYTHONPATH="$(echo /tmp/px/cmeel.prefix/lib/python3*/site-packages):$PYTHONPATH"
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
run() {  # name, timeout, command...
  local name=$1 limit=$2; shift 2
  local start=$(date +%s)
  timeout "$limit" "$@" > "$OUT/$name.json" 2> "$OUT/$name.log"
  echo "$name rc=$? $(( $(date +%s) - start ))s" | tee -a "$OUT/summary.txt"
}
# pure torch first (no MuJoCo needed): graph capture of the QP and of a whole controller step
run qp_cuda_tests 90 python -m pytest -q tests/test_qp_solver.py tests/test_controller.py -p no:cacheprovider
run controller 200 python benchmarks/controller.py --cpu-repeats 2
run sim_throughput 170 python benchmarks/sim_throughput.py --seconds 4
run stand_demo_4096 120 python -m locojump.envs.stand_demo --num_envs 4096 --seconds 10 --device cuda
run transition 50 python benchmarks/transition.py
