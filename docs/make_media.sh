#!/usr/bin/env bash
# Regenerate the README's GIF and tracking plot of the parkour example (one env, CPU, about a minute).
# Needs an offscreen OpenGL context: EGL by default (MUJOCO_GL=osmesa where only OSMesa is installed).
set -euo pipefail
cd "$(dirname "$0")/.."
export WARP_CACHE_PATH="${WARP_CACHE_PATH:-$PWD/.cache/warp}" MUJOCO_GL="${MUJOCO_GL:-egl}"
python -m locojump.render.media --sequence examples/sequences/parkour.yaml \
    --gif docs/media/parkour.gif --plot docs/media/parkour_tracking.png
ls -l docs/media/parkour.gif docs/media/parkour_tracking.png
