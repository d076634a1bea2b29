#!/usr/bin/env bash
# Everything LocoJump measures on a GPU machine, in one go; results land in $OUT (default ./out).
#   WARP_CACHE_PATH=/tmp/wc bash benchmarks/gpu_suite.sh      (SKIP_TESTS=1: the benchmarks alone)
set -u
. "$(dirname "${BASH_SOURCE[0]}")/gpu_common.sh"
# The GPU image has no proxsuite; a cp312 wheel carried in .devwheels/px (pip download --no-deps
# --python-version 3.12 proxsuite==0.8.0 -d .devwheels/px) lets the controller benchmark time it there.
if ls .devwheels/px/*.whl >/dev/null 2>&1; then
  # a cmeel wheel puts the package under cmeel.prefix/lib/pythonX.Y/site-packages, not at the top
  pip install -q --no-deps --no-index --target /tmp/px .devwheels/px/*.whl &&
    export PYTHONPATH="$(echo /tmp/px/cmeel.prefix/lib/python3*/site-packages):$PYTHONPATH"
fi
# the captured loop and the fused QP on CUDA first (correctness; on a fresh machine its first ~2 minutes
# compile every kernel into WARP_CACHE_PATH), then the throughput of the whole loop (about 9 minutes in
# all, the most one GPU command may run; sim_throughput.py is measured alone)
[ -n "${SKIP_TESTS:-}" ] || run cuda_tests 240 python -m pytest -q -p no:cacheprovider tests/test_captured_loop.py tests/test_stance_qp_kernel.py -k cuda
run profile_env_step 90 python benchmarks/profile_env_step.py --device cuda --num_envs 4096 16384
run env_throughput 240 python benchmarks/env_throughput.py --no-cpu --steps 30 --repeats 30 --ppo-iterations 2
run warp_controller 50 python benchmarks/warp_controller.py --no-cpu
run stance_qp 40 python benchmarks/stance_qp.py --no-warm
# the stance QP's warm start: QPs of a closed-loop rollout recorded on the CPU, and perturbed random ones,
# timed warm and cold on CUDA (about 2 minutes); WARM=1 adds it (with the tests, past one 10-minute command)
[ -z "${WARM:-}" ] || run stance_qp_warm 180 python benchmarks/stance_qp.py --warm-only
