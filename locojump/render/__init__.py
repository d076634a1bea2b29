"""Pictures of the simulated Go2: a render-only model with the visual meshes (scene_model, collada),
a chase camera, reference overlays, tiled frames of running worlds (frames, recorder) and video files
(video). The simulated model is never changed by any of it."""

from __future__ import annotations

from pathlib import Path

from locojump.errors import LocoJumpError

VIDEO_FPS = 25.0   # 20 physics steps of 2 ms a frame: real time, and a whole number of ms for GIF frames


def frame_every(fps: float = VIDEO_FPS, dt: float = 0.002) -> int:
    """Physics steps between two video frames for `fps` at step `dt` (at least one)."""
    return max(1, int(round(1.0 / (fps * dt))))


def open_video(path: Path, envs: int = 1, num_envs: int = 1, fps: float = VIDEO_FPS, dt: float = 0.002):
    """(steps between frames, VideoWriter) for a video of the first `envs` of `num_envs` envs, after checking
    everything that would otherwise fail only once the run is over: the arguments, the video writer and
    an OpenGL context."""
    from locojump.render.gl import check_gl
    from locojump.render.video import VideoWriter

    if not 1 <= envs <= num_envs:
        raise LocoJumpError(f"--video_envs must be between 1 and --num_envs ({num_envs}), got {envs}")
    every = frame_every(fps, dt)
    writer = VideoWriter(path, 1.0 / (every * dt))
    check_gl()
    return every, writer
