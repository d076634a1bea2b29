#!/usr/bin/env bash
# One chunk of a training run on a machine that may be taken back: train for at most CHUNK_SECONDS,
# then stop as Ctrl-C would (SIGINT: the last finished iteration is saved), resuming the experiment's
# newest run when there is one. A chain of these is one training run, each chunk a new run folder
# whose iterations continue the last (resume -> model_<N+1>...).
#   CHUNK_SECONDS=480 bash scripts/train_chunk.sh --num_envs 4096
# With OUT set, the newest run's configs, TensorBoard events and last checkpoint are packed as $OUT/run.tar
# (runs/<run>/...: one file, as the GPU machine returns at most 8); `tar -xf run.tar -C logs/<experiment>`
# --strip-components 1 puts the run folder back. The chunk's other checkpoints come as actor-only copies in
# $OUT/checkpoints.tar (scripts/actor_checkpoints.py; same layout), for evaluation only.
set -u
budget=${CHUNK_SECONDS:-480}
experiment=${EXPERIMENT:-go2_locojump}
root=${LOG_ROOT:-logs}
resume=()
if ls "$root/$experiment"/*/model_*.pt >/dev/null 2>&1; then resume=(--resume --load_run -1); fi
timeout --preserve-status -s INT -k 60 "$budget" python train.py --task go2_locojump --experiment_name "$experiment" \
  --log_root "$root" --headless "${resume[@]}" "$@"
rc=$?
newest=$(ls -d "$root/$experiment"/*/ 2>/dev/null | tail -1)
if [ -n "${OUT:-}" ] && [ -n "$newest" ]; then
  name=$(basename "$newest"); stage=$(mktemp -d); dest="$stage/runs/$name"; mkdir -p "$dest"
  cp "$newest"/*.yaml "$newest"/*.json "$newest"/events.* "$dest"/ 2>/dev/null
  best=-1
  for f in "$newest"/model_*.pt; do
    [ -f "$f" ] || continue
    it=${f##*model_}; it=${it%.pt}
    [ "$it" -gt "$best" ] && best=$it
  done
  [ "$best" -ge 0 ] && cp "$newest/model_$best.pt" "$dest"/
  tar -cf "$OUT/run.tar.tmp" -C "$stage" runs && mv "$OUT/run.tar.tmp" "$OUT/run.tar"
  rm -rf "$stage"
  # the chunk's other checkpoints, actor only (~1.3 MB each), to pick the best iteration afterwards
  [ "$(ls "$newest"/model_*.pt 2>/dev/null | wc -l)" -gt 1 ] && python scripts/actor_checkpoints.py "$newest" "$OUT/checkpoints.tar"
fi
# 130: stopped at the time budget with a checkpoint saved, as planned
[ "$rc" = 130 ] && rc=0
exit "$rc"
