#!/usr/bin/env bash
# One GPU session of this project, as a chain of device commands (each <= 10 minutes; the machine goes
# back after 30 s idle, so the calls run back to back). Results land in $OUT as they come: the JSON of
# each benchmark, summary.txt, logs.tar (every log, and the examples' evaluation JSON) and run.tar (the
# newest training run's configs, events and last checkpoint), since at most 8 files come back.
#   first:  the CUDA checks, the 4096-env throughput and profile, then training for the rest of the command
#   measure: the CUDA checks, the profile of one policy step at 4096 envs (one-pass and two-pass controller),
#           4096 and 16384 envs (policy steps/s, PPO at 4096), then 4096 envs with inductor (no training)
#   bench:  the CUDA checks, the profile of one policy step (4096, 16384 envs), then the fast-loop benchmarks
#           (every env count, the PPO iterations, the QP)
#   quick:  the CUDA checks, the profile at 4096 envs, then 4096 and 16384 envs only (policy steps/s, PPO
#           iterations at 4096), then the QP
#   train:  one more training chunk (resumes the newest run of $EXPERIMENT, default go2_locojump; TRAIN_ARGS:
#           more train.py flags, e.g. "--set rewards.tracking_sigma.pos=0.001", which a resume keeps anyway)
#   eval:   paired evaluation of the newest run of $EXPERIMENT on 100 held-out sequences, on the GPU
# LIMIT: seconds this command may take in all (default 580).
set -u
stage=${1:?stage: first | measure | bench | quick | train | eval}
case $stage in first|measure|bench|quick|train|eval) ;;
  *) echo "error: unknown stage '$stage'; allowed: first, measure, bench, quick, train, eval" >&2; exit 2 ;;
esac
limit=${LIMIT:-580}
. "$(dirname "${BASH_SOURCE[0]}")/../benchmarks/gpu_common.sh"   # $OUT, the environment, note, run
left() { echo $(( limit - ($(date +%s) - gpu_t0) )); }
cuda_tests() {  # timeout, test files...: the CUDA cases of the captured loop and the fused QP
  local seconds=$1; shift
  timeout "$seconds" python -m pytest -q -x -p no:cacheprovider "$@" -k cuda > "$LOGS/cuda_tests.log" 2>&1
  note "cuda_tests rc=$?"
}
train_rest() {  # one training chunk for what is left of this command, less 50 s to copy the run out
  CHUNK_SECONDS=$(( $(left) - 50 )) OUT="$OUT" bash scripts/train_chunk.sh --num_envs 4096 ${TRAIN_ARGS:-} \
    > "$LOGS/train.log" 2>&1
  note "train rc=$?"
}
loop_and_qp_tests=(tests/test_sim.py tests/test_captured_loop.py tests/test_stance_qp_kernel.py)
case $stage in
  first)
    cuda_tests 170 "${loop_and_qp_tests[@]}" tests/test_stance_qp_warm_start.py
    run env_throughput 130 python benchmarks/env_throughput.py --no-cpu --sizes 4096 --ppo 4096 --steps 20 --repeats 10 \
      --ppo-iterations 2
    run profile_env_step 60 python benchmarks/profile_env_step.py --device cuda --num_envs 4096
    train_rest
    ;;
  measure)
    # 150 s ran out while the kernels compiled on a fresh H200 (session 14): no verdict
    cuda_tests 210 "${loop_and_qp_tests[@]}"
    run profile_env_step 60 python benchmarks/profile_env_step.py --device cuda --num_envs 4096
    run profile_env_step_two_pass 45 python benchmarks/profile_env_step.py --device cuda --num_envs 4096 \
      --two-pass-qp
    run env_throughput 130 python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 --ppo 4096 \
      --steps 10 --repeats 10 --ppo-iterations 2
    run env_throughput_inductor $(( $(left) - 5 )) python benchmarks/env_throughput.py --no-cpu --sizes 4096 \
      --ppo 4096 --steps 10 --repeats 10 --ppo-iterations 2 --compile-backend inductor
    ;;
  bench)
    cuda_tests 170 "${loop_and_qp_tests[@]}" tests/test_stance_qp_warm_start.py
    run profile_env_step 90 python benchmarks/profile_env_step.py --device cuda --num_envs 4096 16384
    run env_throughput_inductor 200 python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 --ppo 4096 \
      --steps 20 --repeats 10 --ppo-iterations 2 --compile-backend inductor
    run env_throughput $(( $(left) - 110 )) python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 1024 32768 \
      --ppo 4096 16384 --steps 20 --repeats 20 --ppo-iterations 2
    run stance_qp 45 python benchmarks/stance_qp.py --no-warm
    run stance_qp_warm $(( $(left) - 5 )) python benchmarks/stance_qp.py --warm-only
    ;;
  quick)
    cuda_tests 150 "${loop_and_qp_tests[@]}"
    run profile_env_step 60 python benchmarks/profile_env_step.py --device cuda --num_envs 4096
    run profile_env_step_inductor 150 python benchmarks/profile_env_step.py --device cuda --num_envs 4096 \
      --compile-backend inductor
    run env_throughput $(( $(left) - 50 )) python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 --ppo 4096 \
      --steps 10 --repeats 10 --ppo-iterations 2
    run stance_qp $(( $(left) - 5 )) python benchmarks/stance_qp.py --no-warm
    ;;
  train)
    train_rest
    ;;
  eval)
    # the examples' references need CasADi (their transitions), which the device image lacks: evaluate
    # those on the CPU
    experiment=${EXPERIMENT:-go2_locojump}
    latest_run=$(basename "$(ls -d logs/"$experiment"/*/ | tail -1)")
    timeout $(( $(left) - 5 )) python -m locojump.evaluate --sampled 100 --paired --load_run "$latest_run" \
      --experiment_name "$experiment" --json "$OUT/eval_sampled100.json" > "$LOGS/eval_sampled100.log" 2>&1
    note "eval sampled rc=$?"
    ;;
esac
