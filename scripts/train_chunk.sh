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
# --finetune_from RUN_DIR (this script's flag, not train.py's): an experiment with no checkpoint yet starts as a
# resume of RUN_DIR's newest checkpoint, which must be a full one (optimiser included), copied in with RUN_DIR's
# configs as $LOG_ROOT/$EXPERIMENT/<RUN_DIR's name>/; later chunks resume the experiment's own newest run.
set -u
budget=${CHUNK_SECONDS:-480}
experiment=${EXPERIMENT:-go2_locojump}
root=${LOG_ROOT:-logs}
newest_iteration() {  # run folder: the highest N of its model_<N>.pt, -1 if none
  local f it best=-1
  for f in "$1"/model_*.pt; do
    [ -f "$f" ] || continue
    it=${f##*model_}; it=${it%.pt}
    [ "$it" -gt "$best" ] && best=$it
  done
  echo "$best"
}
has_checkpoint() { ls "$root/$experiment"/*/model_*.pt >/dev/null 2>&1; }
flags=(); finetune=""
while [ $# -gt 0 ]; do
  case $1 in
    --finetune_from) finetune=${2:-}; shift 2 || { echo "error: --finetune_from needs a run folder" >&2; exit 2; } ;;
    *) flags+=("$1"); shift ;;
  esac
done
if [ -n "$finetune" ] && ! has_checkpoint; then
  start=$(newest_iteration "$finetune")
  if [ "$start" -lt 0 ] || [ ! -f "$finetune/env_cfg.yaml" ]; then
    echo "error: --finetune_from $finetune: not a run folder with env_cfg.yaml and a model_<it>.pt" >&2; exit 2
  fi
  copy="$root/$experiment/$(basename "$finetune")"
  mkdir -p "$copy.tmp" && cp "$finetune"/*.yaml "$finetune"/*.json "$finetune/model_$start.pt" "$copy.tmp"/ \
    && mv "$copy.tmp" "$copy" || { rm -rf "$copy.tmp"; echo "error: could not copy $finetune into $copy" >&2; exit 2; }
  echo "fine-tuning $finetune/model_$start.pt as $experiment"
fi
resume=()
if has_checkpoint; then resume=(--resume --load_run -1); fi
timeout --preserve-status -s INT -k 60 "$budget" python train.py --task go2_locojump --experiment_name "$experiment" \
  --log_root "$root" --headless "${resume[@]}" "${flags[@]}"
rc=$?
newest=$(ls -d "$root/$experiment"/*/ 2>/dev/null | tail -1)
if [ -n "${OUT:-}" ] && [ -n "$newest" ]; then
  name=$(basename "$newest"); stage=$(mktemp -d); dest="$stage/runs/$name"; mkdir -p "$dest"
  cp "$newest"/*.yaml "$newest"/*.json "$newest"/events.* "$dest"/ 2>/dev/null
  best=$(newest_iteration "$newest")
  [ "$best" -ge 0 ] && cp "$newest/model_$best.pt" "$dest"/
  tar -cf "$OUT/run.tar.tmp" -C "$stage" runs && mv "$OUT/run.tar.tmp" "$OUT/run.tar"
  rm -rf "$stage"
  # the chunk's other checkpoints, actor only (~1.3 MB each), to pick the best iteration afterwards
  [ "$(ls "$newest"/model_*.pt 2>/dev/null | wc -l)" -gt 1 ] && python scripts/actor_checkpoints.py "$newest" "$OUT/checkpoints.tar"
fi
# 130: stopped at the time budget with a checkpoint saved, as planned
[ "$rc" = 130 ] && rc=0
exit "$rc"
