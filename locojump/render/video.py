"""Video files from rendered frames: .mp4 through imageio + ffmpeg, .gif through Pillow.

`VideoWriter(path, fps)` checks that the format can be written when it is made, i.e. before a run
starts, so a missing encoder is a one-line error instead of a traceback after minutes of simulation.
Frames stream into a temporary file next to `path`, which replaces `path` only when the video is
complete (`close`); a run that fails leaves nothing behind.

GIF needs only Pillow (installed with matplotlib); MP4 needs `pip install -e ".[video]"`
(imageio and imageio-ffmpeg, which brings its own ffmpeg binary).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from locojump.atomic import atomic_path
from locojump.errors import LocoJumpError

FORMATS = (".mp4", ".gif")
MP4_HINT = "pip install imageio imageio-ffmpeg (or pip install -e \".[video]\"), or write a .gif instead"


def check_video_path(path: Path) -> Path:
    """`path` if its format can be written here, else a LocoJumpError that says what to install."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise LocoJumpError(f"videos are written as {' or '.join(FORMATS)}; got {path.name!r}")
    if suffix == ".mp4":
        try:
            import imageio.v2  # noqa: F401
            import imageio_ffmpeg
        except ImportError as e:
            raise LocoJumpError(f"writing .mp4 needs {e.name or 'imageio'}: {MP4_HINT}") from e
        try:
            imageio_ffmpeg.get_ffmpeg_exe()
        except Exception as e:  # imageio-ffmpeg without a usable binary for this platform
            raise LocoJumpError(f"no ffmpeg binary for .mp4 ({e}): {MP4_HINT}") from e
    else:
        try:
            import PIL.Image  # noqa: F401
        except ImportError as e:
            raise LocoJumpError("writing .gif needs Pillow: pip install pillow") from e
    return path


class VideoWriter:
    """Frames [H, W, 3] uint8 to `path` at `fps` (see the module docstring)."""

    def __init__(self, path: Path, fps: float):
        self.path = check_video_path(path)
        if not fps > 0:
            raise LocoJumpError(f"video frame rate must be positive, got {fps}")
        self.fps = float(fps)
        self.gif = self.path.suffix.lower() == ".gif"
        self._tmp: Path | None = None
        self._file: contextlib.ExitStack | None = None   # holds atomic_path's temporary file open
        self._writer = None
        self._gif_frames: list = []
        self.count = 0

    def _open(self) -> None:
        self._file = contextlib.ExitStack()
        self._tmp = self._file.enter_context(atomic_path(self.path))
        if not self.gif:
            import imageio.v2 as imageio

            # yuv420p plays everywhere; frames have even sizes (SceneRenderer), so no resizing
            self._writer = imageio.get_writer(self._tmp, format="FFMPEG", fps=self.fps, codec="libx264",
                                              pixelformat="yuv420p", macro_block_size=2, quality=7)

    def append(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise LocoJumpError(f"video frames must be [H, W, 3] uint8, got {frame.shape} {frame.dtype}")
        if self._tmp is None:
            self._open()
        if self.gif:
            from PIL import Image

            # palette images (1 byte a pixel) keep a long run's frames small in memory; the octree palette
            # without dithering gives flat areas that compress (half the size of median cut's, same look)
            self._gif_frames.append(Image.fromarray(frame).quantize(colors=255, method=Image.Quantize.FASTOCTREE,
                                                                    dither=Image.Dither.NONE))
        else:
            self._writer.append_data(frame)
        self.count += 1

    def close(self) -> Path:
        """Finish the file and put it in place; a LocoJumpError if no frame was given."""
        try:
            if self.count == 0:
                raise LocoJumpError(f"no frames to write to {self.path}")
            if self.gif:
                first, *rest = self._gif_frames
                first.save(self._tmp, format="GIF", save_all=True, append_images=rest, loop=0,
                           duration=int(round(1000.0 / self.fps)), optimize=False, disposal=1)
            else:
                self._writer.close()
                self._writer = None
            self._file.close()       # renames the temporary file over `path`
            self._file = self._tmp = None
            return self.path
        finally:
            self.abort()

    def abort(self) -> None:
        """Drop the partial file (nothing happens after a successful close)."""
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.close()
            self._writer = None
        if self._file is not None:   # leaving atomic_path with an error removes the temporary file
            self._file.__exit__(LocoJumpError, LocoJumpError("video aborted"), None)
            self._file = self._tmp = None
        self._gif_frames = []

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
