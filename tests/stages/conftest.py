"""Synthetic inputs for the stage tests: tiny videos, GIFs and images made in tmp_path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


class Synth:
    """Makes synthetic inputs whose content names their source index.

    Frame i is a uniform gray of level ``i * GRAY_STEP`` (uint8 RGB, VIDEO_HEIGHT x
    VIDEO_WIDTH unless told otherwise), so a decoded frame's mean tells which source
    frame it was, despite lossy codecs.
    """

    GRAY_STEP = 20
    VIDEO_WIDTH, VIDEO_HEIGHT = 64, 48
    VIDEO_FPS = 10.0
    #: Largest gray-level error a lossy codec may add to a uniform frame.
    CODEC_TOLERANCE = 6.0

    def __init__(self, root: Path) -> None:
        self.root = root

    def gray(self, index: int, width: int | None = None, height: int | None = None
             ) -> np.ndarray:
        """(H, W, 3) uint8 RGB frame of uniform gray ``index * GRAY_STEP``."""
        return np.full((height or self.VIDEO_HEIGHT, width or self.VIDEO_WIDTH, 3),
                       index * self.GRAY_STEP, dtype=np.uint8)

    def index_of(self, rgb: np.ndarray) -> int:
        """The source index a decoded gray frame was made from."""
        return round(float(rgb.mean()) / self.GRAY_STEP)

    def video(self, name: str = "clip.mp4", n_frames: int = 12, *, fps: float | None = None,
              width: int | None = None, height: int | None = None,
              fourcc: str = "mp4v") -> Path:
        """Write ``n_frames`` gray frames with OpenCV's VideoWriter."""
        import cv2

        path = self.root / name
        size = (width or self.VIDEO_WIDTH, height or self.VIDEO_HEIGHT)
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc),
                                 fps or self.VIDEO_FPS, size)
        assert writer.isOpened(), f"OpenCV cannot write {path}"
        for i in range(n_frames):
            writer.write(self.gray(i, *size))  # uniform gray: RGB order == BGR order
        writer.release()
        return path

    def gif(self, name: str = "clip.gif", n_frames: int = 5, duration_ms: int = 100) -> Path:
        """Write an animated GIF with Pillow."""
        from PIL import Image

        path = self.root / name
        images = [Image.fromarray(self.gray(i)) for i in range(n_frames)]
        images[0].save(path, save_all=True, append_images=images[1:], duration=duration_ms,
                       loop=0)
        return path

    def image(self, relpath: str, index: int = 0) -> Path:
        """Write one gray image (format from the extension)."""
        from icon.io import write_image

        path = self.root / relpath
        path.parent.mkdir(parents=True, exist_ok=True)
        write_image(path, self.gray(index))
        return path

    def corrupt(self, relpath: str) -> Path:
        """Write a file of garbage bytes."""
        path = self.root / relpath
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"this is not a video or an image\n" * 64)
        return path


@pytest.fixture
def synth(tmp_path: Path) -> Synth:
    """Synthetic inputs under ``tmp_path / "in"``."""
    root = tmp_path / "in"
    root.mkdir()
    return Synth(root)
