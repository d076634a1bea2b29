# Sourced by benchmarks/gpu_suite.sh and scripts/gpu_session.sh, from the project root on a GPU machine:
# $OUT (default ./out), the environment every GPU command needs, the card's name first in $OUT/summary.txt, and
#   note TEXT                      a line of $OUT/summary.txt (and stdout) with the seconds since sourcing
#   run NAME TIMEOUT COMMAND...    COMMAND's stdout to $OUT/NAME.json, stderr to $LOGS/NAME.log, its rc noted
# The device tool brings back at most 8 files from $OUT, so logs go to $LOGS (outside $OUT) and every
# note repacks them as the one file $OUT/logs.tar: a command cut off mid-way still returns the logs so far.
OUT=${OUT:-out}; mkdir -p "$OUT"
LOGS=${LOGS:-/tmp/gpu_logs}; mkdir -p "$LOGS"
pack_logs() { tar -cf "$OUT/logs.tar.tmp" -C "$LOGS" . && mv "$OUT/logs.tar.tmp" "$OUT/logs.tar"; }
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/wc} PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
# proxsuite from the device wheels (cmeel layout) for the QP tests' oracle
for d in /tmp/site/cmeel.prefix/lib/python3*/site-packages; do [ -d "$d" ] && export PYTHONPATH="$PYTHONPATH:$d"; done
gpu_t0=$(date +%s)
note() { echo "$* (t=$(( $(date +%s) - gpu_t0 ))s)" | tee -a "$OUT/summary.txt"; pack_logs; }
# in the summary, not a file of its own: a sweep returns two files per variant, of the 8 that come back
note "gpu: $(nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>&1 | head -1)"
run() {
  local name=$1 limit=$2; shift 2
  local start=$(date +%s)
  timeout "$limit" "$@" > "$OUT/$name.json" 2> "$LOGS/$name.log"
  note "$name rc=$? $(( $(date +%s) - start ))s"
}
