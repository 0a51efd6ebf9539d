"""Write a film's frames to a video file: GIF with Pillow, MP4 with imageio's FFmpeg plugin (``imageio-ffmpeg``,
part of the ``train`` extra), and tell whether TensorBoard can show videos (its ``add_video`` needs moviepy 1.x).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

__all__ = ["VIDEO_SUFFIXES", "write_video", "check_video_path", "VideoError"]

#: the file types :func:`write_video` writes
VIDEO_SUFFIXES = (".gif", ".mp4")


class VideoError(RuntimeError):
    """A video could not be written: an unknown file type, an unwritable path or a missing encoder."""


def check_video_path(path: str | Path) -> Path:
    """``path`` as a :class:`~pathlib.Path` after checking, before anything is played, that a video can be written
    there: a known suffix, an existing writable folder, and not a folder itself."""
    p = Path(path)
    if p.is_dir():
        raise VideoError(f"{str(p)!r} is a folder, not a file name")
    if p.suffix.lower() not in VIDEO_SUFFIXES:
        raise VideoError(f"{str(p)!r}: the video must be a {' or '.join(VIDEO_SUFFIXES)} file")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise VideoError(f"cannot write {str(p)!r}: the folder {str(folder)!r} does not exist")
    try:
        if p.exists():
            with open(p, "ab"):  # opens for writing, changes nothing
                pass
        else:
            tempfile.TemporaryFile(dir=folder).close()  # the folder takes a new file; nothing is left behind
    except OSError as err:
        raise VideoError(f"cannot write {str(p)!r}: {err.strerror or err}") from err
    return p


def write_video(frames: np.ndarray, path: str | Path, *, fps: float = 5.0) -> Path:
    """Write ``(F, H, W, 3)`` uint8 ``frames`` to ``path`` (``.gif`` or ``.mp4``) at ``fps`` frames per second."""
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be an (F, H, W, 3) uint8 array, got {frames.dtype} {frames.shape}")
    if len(frames) == 0:
        raise ValueError("frames is empty")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    p = check_video_path(path)
    if p.suffix.lower() == ".gif":
        images = [Image.fromarray(f) for f in frames]
        duration = max(int(round(1000 / fps)), 20)  # GIF timing is in hundredths of a second, 20 ms at least
        images[0].save(p, save_all=True, append_images=images[1:], duration=duration, loop=0)
        return p
    try:
        import imageio.v3 as iio
    except ImportError as err:
        raise VideoError("writing MP4 needs imageio and imageio-ffmpeg (pip install imageio imageio-ffmpeg)") from err
    # H.264 in yuv420p needs even sides: pad with white
    h, w = frames.shape[1:3]
    frames = np.pad(frames, ((0, 0), (0, h % 2), (0, w % 2), (0, 0)), constant_values=255)
    try:
        iio.imwrite(p, frames, extension=".mp4", fps=fps, codec="libx264", macro_block_size=1)
    except (ImportError, RuntimeError, OSError) as err:
        raise VideoError(f"could not write {str(p)!r} (is imageio-ffmpeg installed?): {err}") from err
    return p
