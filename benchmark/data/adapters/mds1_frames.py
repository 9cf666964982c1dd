"""MDS-1's scene-camera frames: random access to a subject's video or folder of extracted frames.

The converter, :mod:`spbench.data.adapters.mds1`, reads frames through :func:`open_frames`.
OpenCV or imageio read videos when one is installed; a folder of frames needs only Pillow.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from spbench.data.adapters.manifest import InvalidManifestError

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv")
FRAME_SUFFIXES = (".png", ".jpg", ".jpeg")


class InvalidMds1Error(InvalidManifestError):
    """An MDS-1 folder, MATLAB file or label file is not as expected."""


class FrameSource:
    """Random access to a subject's scene-camera frames (RGB uint8 arrays)."""

    fps: float | None
    n_frames: int
    size: tuple[int, int]  # (width, height)

    def read(self, indices: Iterable[int]) -> Iterator[tuple[int, np.ndarray]]:
        raise NotImplementedError


class FrameFolder(FrameSource):
    """Extracted frames ``{index:06d}.png|.jpg`` in one folder."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.files = {}
        for p in folder.iterdir():
            if p.suffix.lower() in FRAME_SUFFIXES and p.stem.isdigit():
                self.files[int(p.stem)] = p
        if not self.files:
            raise InvalidMds1Error(f"{folder}: no frames named like 000000.png")
        self.n_frames = max(self.files) + 1
        self.fps = None
        from PIL import Image  # lazy: Pillow comes with the data / models extras

        with Image.open(self.files[min(self.files)]) as im:
            self.size = im.size

    def read(self, indices: Iterable[int]) -> Iterator[tuple[int, np.ndarray]]:
        from PIL import Image  # lazy: Pillow comes with the data / models extras

        for i in indices:
            path = self.files.get(int(i))
            if path is None:
                raise InvalidMds1Error(f"{self.folder}: frame {int(i):06d} is missing")
            with Image.open(path) as im:
                yield int(i), np.asarray(im.convert("RGB"))


class VideoFile(FrameSource):
    """A video read with OpenCV (preferred) or imageio, whichever is installed."""

    def __init__(self, path: Path):
        self.path = path
        try:
            import cv2  # lazy: OpenCV is optional (installed with ultralytics); only video frames need it
        except ImportError:
            cv2 = None  # type: ignore[assignment]  # no OpenCV: the imageio reader below
        if cv2 is not None:
            cap = cv2.VideoCapture(str(path))
            if not cap.isOpened():
                raise InvalidMds1Error(f"{path}: OpenCV cannot open the video")
            self.fps = float(cap.get(cv2.CAP_PROP_FPS)) or None
            self.n_frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            self.size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
            cap.release()
            self._backend = "cv2"
            return
        try:
            import imageio.v3 as iio  # lazy: the video extra (spbench[video])
        except ImportError:
            raise InvalidMds1Error(
                f"{path}: reading videos needs OpenCV (pip install opencv-python-headless) or imageio "
                "(pip install imageio imageio-ffmpeg); or extract the frames to a folder "
                f"{path.with_suffix('')}/ named 000000.png …"
            ) from None
        meta = iio.immeta(path)
        self.fps = float(meta.get("fps") or 0) or None
        n = meta.get("nframes")
        if not isinstance(n, (int, float)) or not math.isfinite(n):
            n = round(float(meta.get("duration") or 0) * (self.fps or 0))
        self.n_frames = int(n)
        width, height = meta.get("size") or (0, 0)
        self.size = (int(width), int(height))
        self._backend = "imageio"

    def read(self, indices: Iterable[int]) -> Iterator[tuple[int, np.ndarray]]:
        if self._backend == "imageio":
            # stream once through the video: memory stays at one frame, whatever its length
            import imageio.v3 as iio  # lazy: the video extra (spbench[video])

            wanted = sorted({int(j) for j in indices})
            if not wanted:
                return
            pos = 0
            for i, frame in enumerate(iio.imiter(self.path)):
                if i == wanted[pos]:
                    yield i, np.asarray(frame)[..., :3]
                    pos += 1
                    if pos == len(wanted):
                        return
            raise InvalidMds1Error(f"{self.path}: video ended before frame {wanted[pos]}")
        import cv2  # lazy: OpenCV is optional (installed with ultralytics); only video frames need it

        cap = cv2.VideoCapture(str(self.path))
        try:
            current = -1
            for i in sorted(int(j) for j in indices):
                if i != current + 1:
                    cap.set(cv2.CAP_PROP_POS_FRAMES, i)
                ok, frame = cap.read()
                if not ok:
                    raise InvalidMds1Error(f"{self.path}: cannot read frame {i}")
                current = i
                yield i, frame[..., ::-1].copy()  # BGR → RGB
        finally:
            cap.release()


def open_frames(video_dir: Path, subject: str) -> FrameSource:
    """The subject's video file or extracted-frames folder."""
    folder = video_dir / subject
    if folder.is_dir():
        return FrameFolder(folder)
    for suffix in VIDEO_SUFFIXES:
        if (video_dir / f"{subject}{suffix}").is_file():
            return VideoFile(video_dir / f"{subject}{suffix}")
    raise InvalidMds1Error(
        f"{video_dir}: no scene video for subject {subject} (expected {subject}.mp4 or a folder "
        f"{subject}/ of frames 000000.png …)"
    )
