#!/usr/bin/env bash
# One GPU session of this project, as a chain of device commands (each <= 10 minutes; the machine goes
# back after 30 s idle, so the calls run back to back). Results land in $OUT as they come: the JSON of
# each benchmark, summary.txt, logs.tar (every log, and the examples' evaluation JSON) and run.tar (the
# newest training run's configs, events and last checkpoint), since at most 8 files come back.
#   first:  the CUDA checks, the 4096-env throughput and profile, then training for the rest of the command
#   measure: the profile of one policy step at 4096 envs, 4096 and 16384 envs (policy steps/s, PPO at 4096),
#           the CUDA checks, the controller kernel against its stance QP, then 4096 envs with inductor (no training)
#   bench:  the CUDA checks, the profile of one policy step (4096, 16384 envs), then the fast-loop benchmarks
#           (every env count, the PPO iterations, the QP)
#   quick:  the CUDA checks, the profile at 4096 envs, then 4096 and 16384 envs only (policy steps/s, PPO
#           iterations at 4096), then the QP
#   verify: for a session left with ~10 device minutes on a fresh machine (LIMIT >= 590 for every step): 4096 and 16384 envs (policy steps/s, PPO
#           at 4096), the CUDA checks on the kernels that compiled, the controller kernel against its stance QP at
#           4096 envs, one GPU thread's QP latency per instance, then 4096 envs with inductor (no training)
#   profile: the profile of one policy step at 4096 and 16384 envs with random actions, as is and with the controller's
#           options that cut a warp's cold QP solves (cfg.controller.qp_deferred_cold_solves,
#           qp_warm_across_leg_switches, both): the controller kernel's time per launch in the loop is the stance
#           QP's as training runs it (PROFILE_ENVS: the env counts, default "4096 16384")
#   tiled:  the tiled stance QP (TiledStanceQP, one block of threads per env) beside the fused one: the QP alone (4096
#           and 16384 random cold instances, TILED_BLOCK_DIMS threads per env, default 32,64, and the first of them
#           with each register cap per lane of TILED_MAX_REGISTERS, default 128), the profile of one
#           policy step with random actions with it (PROFILE_ENVS, default "16384"), the same profile with the
#           fused QP, then the CUDA checks of the QP kernels
#   tiled_loop: 4096 and 16384 envs with the tiled QP (policy steps/s, PPO at 4096), as the verify stage's rows
#   lanes:  the lanes stance QP (LanesStanceQP, four lanes of a warp per env) beside the fused one: the QP alone
#           (4096 and 16384 random cold instances, at LANES_BLOCK_DIMS threads per block, default 128,32, and
#           the first of them under each register cap of LANES_MAX_REGISTERS, with shared-memory spills for each
#           block count of LANES_SMEM_SPILL_BLOCKS, each lanes-per-env count of LANES_PER_ENV, each polish_tol of
#           LANES_POLISH_TOL, default none), 4096 and 16384 envs with it (policy steps/s, PPO at 4096; eager,
#           then inductor), the profile of one policy step with random actions with it (PROFILE_ENVS, default
#           "16384"), then the CUDA checks of the QP kernels and the captured loop
#   lanes_ncu: the lanes stance QP alone at 4096 and 16384 random cold instances (LANES_BLOCK_DIMS, default 32,64,128;
#           LANES_MAX_REGISTERS, default 224,200; LANES_CARVEOUT, default 0,100: shared-memory carveouts), then Nsight
#           Compute's full report of one launch at 16384 and 4096 envs (and at 16384 with the most L1, carveout 0):
#           ncu_*.txt, and the per-instruction source page at 16384 envs as ncu_source_16384.csv.gz
#   train:  one more training chunk (resumes the newest run of $EXPERIMENT, default go2_locojump; TRAIN_ARGS:
#           more train.py flags, e.g. "--set rewards.tracking_sigma.pos=0.001", which a resume keeps anyway)
#   sweep:  one training chunk of each variant in $SWEEP (a file: lines "EXPERIMENT train.py flags...", # comments),
#           all at once on the one GPU, for comparisons: on an H100 three 4096-env runs did 1.2x the work of one
#           (2.9 s per iteration each against 1.1 s alone; one keeps it busy half the time). Each variant's run.tar and
#           checkpoints.tar come back as $OUT/<EXPERIMENT>/, its log in logs.tar: at most 8 files come back, so at most
#           3 variants (checked)
#   eval:   paired evaluation on the GPU of checkpoints $CHECKPOINTS (iterations; default -1, each experiment's newest)
#           of every experiment in $EXPERIMENTS (default $EXPERIMENT; the experiments side by side, the checkpoints of
#           each in turn), on $SAMPLED (default 100) sampled sequences from $SAMPLE_SEED (default 1000003, the
#           held-out set); one JSON line per checkpoint in $OUT/evals.jsonl. EVAL_ARGS: more evaluate flags, e.g.
#           "--sampler task" (the task's default sampler for every run, whatever sampler it was trained on).
#           To pick a checkpoint, use a validation seed (1000004) and keep the held-out set for the one picked:
#           on 50 sequences the validation ranking was off by 12 points of position MSE (session 16)
# A fresh machine compiles every CUDA module first (~150 s on an H100): build them here instead with
# scripts/prebuild_cuda_kernels.py and carry .cache/cuda-kernels/k<i> beside .devwheels/p<i> in the three install
# calls, each of which also sources scripts/park_kernels.sh (which unpacks them into $WARP_CACHE_PATH).
# NUM_ENVS: envs of a training chunk (default 4096).
# LIMIT: seconds this command may take in all (default 580).
set -u
stage=${1:?stage: first | measure | verify | profile | tiled | tiled_loop | lanes | lanes_ncu | bench | quick | train | sweep | eval}
case $stage in first|measure|verify|profile|tiled|tiled_loop|lanes|lanes_ncu|bench|quick|train|sweep|eval) ;;
  *) echo "error: unknown stage '$stage'; allowed: first, measure, verify, profile, tiled, tiled_loop, lanes, lanes_ncu, bench, quick, train, sweep, eval" >&2; exit 2 ;;
esac
if [ "$stage" = sweep ] && [ ! -f "${SWEEP:-}" ]; then
  echo "error: the sweep stage needs SWEEP=<file of 'EXPERIMENT train.py flags...' lines>; got '${SWEEP:-}'" >&2; exit 2
fi
if [ "$stage" = sweep ] && [ "$(grep -cvE '^[[:space:]]*(#|$)' "$SWEEP")" -gt 3 ]; then
  echo "error: $SWEEP has $(grep -cvE '^[[:space:]]*(#|$)' "$SWEEP") variants; allowed: at most 3 (two files each of the 8 that come back)" >&2
  exit 2
fi
limit=${LIMIT:-580}
. "$(dirname "${BASH_SOURCE[0]}")/../benchmarks/gpu_common.sh"   # $OUT, the environment, note, run
left() { echo $(( limit - ($(date +%s) - gpu_t0) )); }
capped() {  # seconds: at most that, and never past LIMIT (less 5 s to pack the logs), so a short LIMIT holds
  local most=$(( $(left) - 5 )); [ "$most" -lt 1 ] && most=1
  echo $(( $1 < most ? $1 : most ))
}
cuda_tests() {  # timeout, test files...: the CUDA cases of the captured loop and the fused QP (all of them: session 19's -x
  # stopped at the first failure, so the fused QP's case never ran)
  local seconds=$1; shift
  timeout "$seconds" python -m pytest -q -p no:cacheprovider "$@" -k cuda > "$LOGS/cuda_tests.log" 2>&1
  note "cuda_tests rc=$?"
}
train_rest() {  # one training chunk for what is left of this command, less 50 s to copy the run out
  CHUNK_SECONDS=$(( $(left) - 50 )) OUT="$OUT" bash scripts/train_chunk.sh --num_envs "${NUM_ENVS:-4096}" \
    ${TRAIN_ARGS:-} > "$LOGS/train.log" 2>&1
  note "train rc=$?"
}
sweep() {  # one chunk of every variant of $SWEEP side by side, each with its own experiment folder and $OUT/<name>
  local names=() pids=() name flags i
  while read -r name flags; do
    case $name in ''|'#'*) continue ;; esac
    mkdir -p "$OUT/$name"
    # a few CPU threads each: the runs share the host, whose single Python thread per run is the bottleneck
    OMP_NUM_THREADS=4 EXPERIMENT=$name CHUNK_SECONDS=$(( $(left) - 50 )) OUT="$OUT/$name" \
      bash scripts/train_chunk.sh --num_envs "${NUM_ENVS:-4096}" $flags > "$LOGS/train_$name.log" 2>&1 &
    names+=("$name"); pids+=($!)
  done < "$SWEEP"
  note "sweep: ${names[*]}"
  for i in "${!pids[@]}"; do
    wait "${pids[$i]}"; note "sweep ${names[$i]} rc=$? $(grep -c 'Learning iteration' "$LOGS/train_${names[$i]}.log") iterations"
  done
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
    # The timings first, then the CUDA checks on the kernels they compiled (150 s ran out while a fresh H200
    # compiled them for the tests, session 14: no verdict), then inductor with what is left. The profile
    # compiles every kernel on a fresh machine: 90 s ran out doing so on an H100 (session 15); warm, it
    # takes 41 s.
    run profile_env_step 200 python benchmarks/profile_env_step.py --device cuda --num_envs 4096
    run env_throughput 130 python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 --ppo 4096 \
      --steps 10 --repeats 10 --ppo-iterations 2
    cuda_tests 120 "${loop_and_qp_tests[@]}"
    # the controller kernel against the stance QP inside it, on one example's closed-loop states (4096 envs; two
    # examples ran out of 80 s on the H100, session 21, while their rollouts were recorded)
    run controller_kernel_parts 100 python benchmarks/controller_kernel_parts.py --examples trot_jump_transitions
    run env_throughput_inductor $(( $(left) - 5 )) python benchmarks/env_throughput.py --no-cpu --sizes 4096 \
      --ppo 4096 --steps 10 --repeats 10 --ppo-iterations 2 --compile-backend inductor
    ;;
  verify)
    # the throughput first: it compiles every kernel of the loop, which the CUDA checks and the kernel split
    # then load from the cache: ~150 s on a fresh H100, more than 230 s on a fresh H200 (session 23, no number).
    # Each step is capped by LIMIT: session 23's LIMIT=330 ran into the device call's own limit instead
    run env_throughput "$(capped 320)" python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 --ppo 4096 --steps 10 \
      --repeats 10 --ppo-iterations 2
    cuda_tests "$(capped 110)" "${loop_and_qp_tests[@]}"
    # the controller kernel against its QP on one example's whole rollout (recording it, one env stepping at a
    # time, takes most of a minute; two examples ran out of 80 s on the H100, session 21), then at 16 384 envs,
    # the QP target's size
    run controller_kernel_parts "$(capped 100)" python benchmarks/controller_kernel_parts.py --examples trot_jump_transitions
    # one GPU thread's latency per instance (a launch of one warp solving one problem): the tail sets a batch's time
    run stance_qp_per_instance "$(capped 60)" python benchmarks/stance_qp.py --per-instance 500
    # the same random batch as drawn and with alike problems side by side: how much of a launch is divergence
    # (4d48894, H100: 6.3 ms at 16 384 envs against 1.2 ms for the slowest instance alone)
    run stance_qp_grouped "$(capped 45)" python benchmarks/stance_qp.py --grouped 4096,16384
    # the loop with alike envs side by side in the controller kernel's warps (cfg.controller.qp_group_threads)
    run env_throughput_grouped "$(capped 100)" python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 \
      --ppo 4096 --steps 10 --repeats 10 --ppo-iterations 2 --group-threads
    # 4 096 envs with the step math compiled by inductor (the H100 reached 308k policy steps/s with it, 4d48894)
    run env_throughput_inductor $(( $(left) - 5 )) python benchmarks/env_throughput.py --no-cpu --sizes 4096 \
      --ppo 4096 --steps 10 --repeats 10 --ppo-iterations 2 --compile-backend inductor
    ;;
  profile)
    # A training batch's QPs (random actions: the residuals move every env's reference and feet) are what the
    # <= 1 ms target is about. At f34d92b (H100) the controller kernel took 4.4 ms per launch at 16384 envs
    # there, and alike envs side by side (qp_group_threads) did not change it; these variants cut the cold
    # solves a warp waits for: the deferred cold pass, the warm start across leg switches, and both
    for variant in plain two_pass across two_pass_across; do
      case $variant in
        plain) flags=--fused-qp ;; two_pass) flags="--fused-qp --two-pass-qp" ;;
        across) flags="--fused-qp --warm-across-switches" ;;
        two_pass_across) flags="--fused-qp --two-pass-qp --warm-across-switches" ;;
      esac
      run "profile_random_$variant" "$(capped 300)" python benchmarks/profile_env_step.py --device cuda \
        --num_envs ${PROFILE_ENVS:-4096 16384} --random-actions $flags
    done
    ;;
  tiled)
    # the QP alone first (the numbers the <= 1 ms target is about), then the loop with it and without, then
    # the CUDA checks
    run stance_qp_tiled "$(capped 200)" python benchmarks/stance_qp.py --tiled 4096,16384 \
      --tiled-block-dims ${TILED_BLOCK_DIMS:-32,64} --tiled-max-registers "${TILED_MAX_REGISTERS-128}"
    run profile_random_tiled "$(capped 200)" python benchmarks/profile_env_step.py --device cuda \
      --num_envs ${PROFILE_ENVS:-16384} --random-actions --tiled-qp
    run profile_random_plain "$(capped 200)" python benchmarks/profile_env_step.py --device cuda \
      --num_envs ${PROFILE_ENVS:-16384} --random-actions --fused-qp
    # last: they compile the CPU kernels they compare with (the timings above check the GPU kernels' answers
    # too: quality, and the tiled forces against the fused ones)
    cuda_tests "$(capped 150)" tests/test_stance_qp_kernel.py
    ;;
  tiled_loop)
    run env_throughput_tiled "$(capped 400)" python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 \
      --ppo 4096 --steps 20 --repeats 10 --ppo-iterations 2 --tiled-qp
    ;;
  lanes)
    # the QP alone first (the numbers the <= 1 ms target is about), then the loop with it, the profiles, and
    # last the CUDA checks (they compile the CPU kernels they compare with)
    run stance_qp_lanes "$(capped 180)" python benchmarks/stance_qp.py --lanes 4096,16384 \
      --lanes-block-dims ${LANES_BLOCK_DIMS:-128,32} --lanes-max-registers "${LANES_MAX_REGISTERS-}" \
      --lanes-smem-spill-blocks "${LANES_SMEM_SPILL_BLOCKS-}" --lanes-per-env "${LANES_PER_ENV-}" \
      --lanes-polish-tol "${LANES_POLISH_TOL-}"
    run env_throughput_lanes "$(capped 200)" python benchmarks/env_throughput.py --no-cpu --sizes 4096 16384 \
      --ppo 4096 --steps 20 --repeats 10 --ppo-iterations 2 --lanes-qp
    run env_throughput_lanes_inductor "$(capped 200)" python benchmarks/env_throughput.py --no-cpu \
      --sizes 16384 4096 --ppo 4096 --steps 20 --repeats 10 --ppo-iterations 2 --lanes-qp --compile-backend inductor
    run profile_random_lanes "$(capped 120)" python benchmarks/profile_env_step.py --device cuda \
      --num_envs ${PROFILE_ENVS:-16384} --random-actions --lanes-qp
    cuda_tests "$(capped 200)" "${loop_and_qp_tests[@]}"
    ;;
  lanes_ncu)
    run stance_qp_lanes "$(capped 240)" python benchmarks/stance_qp.py --lanes 4096,16384 \
      --lanes-block-dims ${LANES_BLOCK_DIMS:-32,64,128} --lanes-max-registers "${LANES_MAX_REGISTERS-224,200}" \
      --lanes-carveout "${LANES_CARVEOUT-0,100}"
    ncu_bin=$(command -v ncu || ls /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | tail -1)
    note "ncu: ${ncu_bin:-none}"
    ncu_launch() {  # name, seconds, stance_qp_launch.py flags: one launch's full report
      local name=$1 seconds=$2; shift 2
      timeout "$(capped "$seconds")" "$ncu_bin" --clock-control none --set full -k regex:lanes_stance --launch-skip 3 \
        --launch-count 1 python benchmarks/stance_qp_launch.py --solves 4 "$@" > "$OUT/ncu_$name.txt" 2> "$LOGS/ncu_$name.log"
      note "ncu $name rc=$?"
    }
    ncu_launch 16384 120 --num_envs 16384
    ncu_launch 4096 100 --num_envs 4096
    ncu_launch 16384_l1 100 --num_envs 16384 --shared-memory-carveout 0
    timeout "$(capped 120)" "$ncu_bin" --clock-control none --set full --import-source no -k regex:lanes_stance \
      --launch-skip 3 --launch-count 1 --page source --csv --print-source sass python benchmarks/stance_qp_launch.py \
      --solves 4 --num_envs 16384 2> "$LOGS/ncu_source.log" | gzip > "$OUT/ncu_source_16384.csv.gz"
    note "ncu source rc=${PIPESTATUS[0]}"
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
  sweep)
    sweep
    ;;
  eval)
    # the examples' references need CasADi (their transitions), which the device image lacks: evaluate
    # those on the CPU. One chain of checkpoints per experiment, the chains side by side (each process is
    # host-bound, the GPU has room); each chain keeps its own lines and $OUT/evals.jsonl is rebuilt from
    # all of them after every checkpoint (temporary name, then rename), so a cut-off command returns the
    # ones done
    root=${LOG_ROOT:-logs}
    gather_evals() { cat "$LOGS"/evals_*.jsonl > "$OUT/evals.jsonl.tmp" 2>/dev/null; mv "$OUT/evals.jsonl.tmp" "$OUT/evals.jsonl"; }
    eval_chain() {  # experiment: its checkpoints one after another
      local experiment=$1 it run_dir found name rc
      for it in ${CHECKPOINTS:--1}; do
        if [ "$it" = -1 ]; then
          run_dir=$(ls -d "$root/$experiment"/*/ | tail -1)
        else
          found=$(ls "$root/$experiment"/*/model_"$it".pt 2>/dev/null | tail -1)
          run_dir=${found:+$(dirname "$found")}
        fi
        [ -n "$run_dir" ] && [ -d "$run_dir" ] || { note "eval $experiment $it: no such checkpoint"; continue; }
        name=eval_${experiment}_${it}
        OMP_NUM_THREADS=4 timeout $(( $(left) - 5 )) python -m locojump.evaluate --sampled "${SAMPLED:-100}" \
          --sample_seed "${SAMPLE_SEED:-1000003}" --paired --load_run "$(basename "$run_dir")" --checkpoint "$it" \
          --experiment_name "$experiment" --log_root "$root" ${EVAL_ARGS:-} --json "$LOGS/$name.json" > "$LOGS/$name.log" 2>&1
        rc=$?
        [ "$rc" = 0 ] && python -c "import json, sys; print(json.dumps({'experiment': sys.argv[1], 'iteration': \
int(sys.argv[2]), **json.load(open(sys.argv[3]))}))" "$experiment" "$it" "$LOGS/$name.json" >> "$LOGS/evals_$experiment.jsonl"
        gather_evals
        note "eval $experiment $it rc=$rc"
      done
    }
    pids=()
    for experiment in ${EXPERIMENTS:-${EXPERIMENT:-go2_locojump}}; do
      eval_chain "$experiment" & pids+=($!)
    done
    wait "${pids[@]}"
    ;;
esac
