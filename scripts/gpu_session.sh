#!/usr/bin/env bash
# One GPU session of this project, as a chain of device commands (each <= 10 minutes; the machine goes
# back after 30 s idle, so the calls run back to back). Results land in $OUT as they come.
#   first:  the CUDA checks, the 4096-env throughput, then training for the rest of the command
#   bench:  the CUDA checks, then the fast-loop benchmarks (every env count, the PPO iterations, the QP)
#   quick:  the CUDA checks, then 4096 envs only (policy steps/s, one PPO iteration), then the QP
#   train:  one more training chunk (resumes the newest run)
#   eval:   paired evaluation of the newest run (zero residual beside the policy) on the GPU
# LIMIT: seconds this command may take in all (default 580).
set -u
stage=${1:?stage: first | train | eval}
limit=${LIMIT:-580}
t0=$(date +%s)
left() { echo $(( limit - ($(date +%s) - t0) )); }
OUT=${OUT:-out}; mkdir -p "$OUT"
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/wc} PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
for d in /tmp/site/cmeel.prefix/lib/python3*/site-packages; do [ -d "$d" ] && export PYTHONPATH="$PYTHONPATH:$d"; done
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
note() { echo "$* (t=$(( $(date +%s) - t0 ))s)" | tee -a "$OUT/summary.txt"; }
case $stage in
  first)
    timeout 170 python -m pytest -q -x -p no:cacheprovider tests/test_captured_loop.py tests/test_stance_qp_kernel.py \
      tests/test_stance_qp_warm_start.py -k cuda > "$OUT/cuda_tests.log" 2>&1
    note "cuda_tests rc=$?"
    timeout 130 python benchmarks/env_throughput.py --no-cpu --sizes 4096 --ppo 4096 --steps 20 --repeats 10 \
      --ppo-iterations 2 > "$OUT/env_throughput.json" 2> "$OUT/env_throughput.log"
    note "env_throughput rc=$?"
    CHUNK_SECONDS=$(( $(left) - 50 )) OUT="$OUT" bash scripts/train_chunk.sh --num_envs 4096 > "$OUT/train.log" 2>&1
    note "train rc=$?"
    ;;
  bench)
    timeout 170 python -m pytest -q -x -p no:cacheprovider tests/test_captured_loop.py tests/test_stance_qp_kernel.py \
      tests/test_stance_qp_warm_start.py -k cuda > "$OUT/cuda_tests.log" 2>&1
    note "cuda_tests rc=$?"
    timeout $(( $(left) - 110 )) python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 1024 32768 \
      --ppo 4096 16384 --steps 20 --repeats 20 --ppo-iterations 2 > "$OUT/env_throughput.json" 2> "$OUT/env_throughput.log"
    note "env_throughput rc=$?"
    timeout 45 python benchmarks/stance_qp.py --no-warm > "$OUT/stance_qp.json" 2> "$OUT/stance_qp.log"
    note "stance_qp rc=$?"
    timeout $(( $(left) - 5 )) python benchmarks/stance_qp.py --warm-only > "$OUT/stance_qp_warm.json" \
      2> "$OUT/stance_qp_warm.log"
    note "stance_qp_warm rc=$?"
    ;;
  quick)
    timeout 150 python -m pytest -q -x -p no:cacheprovider tests/test_captured_loop.py tests/test_stance_qp_kernel.py \
      -k cuda > "$OUT/cuda_tests.log" 2>&1
    note "cuda_tests rc=$?"
    timeout $(( $(left) - 50 )) python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 --ppo 4096 --steps 10 \
      --repeats 10 --ppo-iterations 2 > "$OUT/env_throughput.json" 2> "$OUT/env_throughput.log"
    note "env_throughput rc=$?"
    timeout $(( $(left) - 5 )) python benchmarks/stance_qp.py --no-warm > "$OUT/stance_qp.json" 2> "$OUT/stance_qp.log"
    note "stance_qp rc=$?"
    ;;
  train)
    CHUNK_SECONDS=$(( $(left) - 50 )) OUT="$OUT" bash scripts/train_chunk.sh --num_envs 4096 > "$OUT/train.log" 2>&1
    note "train rc=$?"
    ;;
  eval)
    run=$(ls -d logs/go2_locojump/*/ | tail -1)
    timeout $(( $(left) / 2 )) python -m locojump.evaluate --sampled 100 --paired --load_run "$(basename "$run")" \
      --json "$OUT/eval_sampled100.json" > "$OUT/eval_sampled100.log" 2>&1
    note "eval sampled rc=$?"
    for f in examples/sequences/*.yaml; do
      n=$(basename "$f" .yaml)
      timeout 60 python -m locojump.evaluate --sequence "$f" --num_envs 16 --paired --load_run "$(basename "$run")" \
        --json "$OUT/eval_$n.json" > "$OUT/eval_$n.log" 2>&1
      note "eval $n rc=$?"
      [ "$(left)" -gt 70 ] || break
    done
    ;;
esac
