# Sourced by benchmarks/gpu_suite.sh and scripts/gpu_session.sh, from the project root on a GPU machine:
# $OUT (default ./out), the environment every GPU command needs, the card's name in $OUT/gpu.txt, and
#   note TEXT                      a line of $OUT/summary.txt (and stdout) with the seconds since sourcing
#   run NAME TIMEOUT COMMAND...    COMMAND's stdout to $OUT/NAME.json, stderr to NAME.log, its rc noted
OUT=${OUT:-out}; mkdir -p "$OUT"
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/wc} PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
# proxsuite from the device wheels (cmeel layout) for the QP tests' oracle
for d in /tmp/site/cmeel.prefix/lib/python3*/site-packages; do [ -d "$d" ] && export PYTHONPATH="$PYTHONPATH:$d"; done
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
gpu_t0=$(date +%s)
note() { echo "$* (t=$(( $(date +%s) - gpu_t0 ))s)" | tee -a "$OUT/summary.txt"; }
run() {
  local name=$1 limit=$2; shift 2
  local start=$(date +%s)
  timeout "$limit" "$@" > "$OUT/$name.json" 2> "$OUT/$name.log"
  note "$name rc=$? $(( $(date +%s) - start ))s"
}
