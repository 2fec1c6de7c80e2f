"""Checking rendered videos without Blender: probe, decode, foreground masks, contact sheets.

Pure Python (PyAV for the container facts, OpenCV for pixels); nothing here imports bpy, so the
checks run on any machine that has the MP4. Frames are ``(H, W, 3) uint8`` arrays in **RGB** order
(OpenCV's BGR is converted at the edge), frame indices are 0-based.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from fva_blender.errors import RenderError
from fva_blender.io.atomic import atomic_path


@dataclass(frozen=True)
class VideoInfo:
    """What the container says about a video stream.

    n_frames : frames actually decoded by OpenCV (not the header's estimate).
    fps : average frame rate (float, frames per second).
    codec : codec name as FFmpeg reports it (``"h264"``).
    pix_fmt : pixel format (``"yuv420p"``).
    width, height : pixels.
    constant_rate : True when every frame lasts exactly ``1 / fps`` (no dropped/duplicated stamps).
    """

    n_frames: int
    fps: float
    codec: str
    pix_fmt: str
    width: int
    height: int
    constant_rate: bool


def _open(path: str | Path):
    import av

    path = Path(path)
    if not path.is_file():
        raise RenderError("no such video", path=path)
    try:
        return av.open(str(path))
    except av.FFmpegError as exc:
        raise RenderError(f"not a readable video: {exc}", path=path) from None


def probe(path: str | Path) -> VideoInfo:
    """Frame count, fps, codec, pixel format and size of the first video stream of ``path``."""
    with _open(path) as container:
        if not container.streams.video:
            raise RenderError("file has no video stream", path=path)
        stream = container.streams.video[0]
        codec = stream.codec_context.name
        pix_fmt = stream.codec_context.format.name if stream.codec_context.format else ""
        fps = float(stream.average_rate) if stream.average_rate else 0.0
        width, height = stream.codec_context.width, stream.codec_context.height
        times = [float(p.pts * p.time_base) for p in container.demux(stream) if p.pts is not None]
    times.sort()
    steps = np.diff(times)
    constant = bool(fps > 0 and (len(steps) == 0 or np.allclose(steps, 1.0 / fps, atol=1e-3)))
    return VideoInfo(n_frames=count_frames(path), fps=fps, codec=codec, pix_fmt=pix_fmt,
                     width=width, height=height, constant_rate=constant)


def count_frames(path: str | Path) -> int:
    """Frames OpenCV decodes from ``path`` (decodes them all; exact, unlike the header count)."""
    return sum(1 for _ in iter_frames(path))


def iter_frames(path: str | Path) -> Iterator[np.ndarray]:
    """Decoded frames of ``path`` in order, each ``(H, W, 3) uint8`` RGB."""
    import cv2

    if not Path(path).is_file():
        raise RenderError("no such video", path=path)
    cap = cv2.VideoCapture(str(path))
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            yield bgr[:, :, ::-1]
    finally:
        cap.release()


def read_frames(path: str | Path, indices: list[int] | None = None) -> np.ndarray:
    """Frames of ``path`` as ``(N, H, W, 3) uint8`` RGB; all of them, or the 0-based ``indices``."""
    if indices is None:
        frames = list(iter_frames(path))
    else:
        frames = [bgr[:, :, ::-1] for bgr in _decode_picks(path, sorted(set(int(i) for i in indices)))]
    if not frames:
        raise RenderError("video has no decodable frames", path=path)
    return np.stack(frames)


def _decode_picks(path: str | Path, picks: list[int]) -> list[np.ndarray]:
    """The frames ``picks`` (sorted, 0-based) in OpenCV's **BGR** order: every frame is decoded,
    only these are converted (``grab``/``retrieve``: the same pixels ``read`` gives, cheaper)."""
    import cv2

    if not Path(path).is_file():
        raise RenderError("no such video", path=path)
    cap = cv2.VideoCapture(str(path))
    frames, i, wanted = [], 0, set(picks)
    try:
        while picks and i <= picks[-1] and cap.grab():
            if i in wanted:
                ok, bgr = cap.retrieve()
                if ok:
                    frames.append(bgr)
            i += 1
    finally:
        cap.release()
    return frames


def border_colours(frame: np.ndarray, rows: int = 2) -> np.ndarray:
    """Median colours ``(2, 3)`` of the top and bottom ``rows`` of a frame.

    With the project's framing the top is the studio background and the bottom is the floor in
    front of the character, so these two colours are "the stage" of a clean render.
    """
    f = np.asarray(frame)
    top = np.median(f[:rows].reshape(-1, 3), axis=0)
    bottom = np.median(f[-rows:].reshape(-1, 3), axis=0)
    return np.stack([top, bottom])


def foreground_mask(frame: np.ndarray, background: np.ndarray, tol: float = 24.0) -> np.ndarray:
    """``(H, W) bool``: pixels that differ from the background by more than ``tol`` (0-255 units).

    background : a colour ``(3,)``, several colours ``(K, 3)`` (a pixel is background if it is
        near any of them), or a clean-plate image ``(H, W, 3)``.
    The distance is the largest per-channel difference, which H.264's chroma blur affects least.
    """
    f = np.asarray(frame, np.int16)
    bg = np.asarray(background, np.int16)
    if bg.shape == f.shape:
        return np.abs(f - bg).max(axis=-1) > tol
    bg = bg.reshape(-1, 3)
    dist = np.abs(f[:, :, None, :] - bg[None, None]).max(axis=-1)   # (H, W, K)
    return dist.min(axis=-1) > tol


def bounding_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """``(x0, y0, x1, y1)`` inclusive pixel bounds of the True pixels, or None if there are none."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    return int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())


def frame_differences(frames: np.ndarray) -> np.ndarray:
    """``(N-1,)`` mean absolute difference (0-255 units) between consecutive frames ``(N, H, W, 3)``."""
    f = np.asarray(frames, np.int16)
    if len(f) < 2:
        return np.zeros(0)
    return np.abs(np.diff(f, axis=0)).mean(axis=(1, 2, 3))


class MotionEnergy:
    """Motion energy of a clip: the mean absolute difference of consecutive frames' luma (0-255;
    Y' = 0.299 R + 0.587 G + 0.114 B, the weights of OpenCV's grey and of the video's own Y'
    plane), over every pixel and every pair of frames. Frames are fed one by one (``add``), so a
    renderer measures what it draws without keeping the clip (~0.3 ms a 640x480 frame)."""

    def __init__(self):
        self._prev = None
        self._total = 0.0
        self.pairs = 0

    def add(self, frame: np.ndarray, order: str = "rgb") -> None:
        """One ``(H, W, 3) uint8`` frame, RGB (or ``order="bgr"``)."""
        import cv2

        y = cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2GRAY if order == "rgb" else cv2.COLOR_BGR2GRAY)
        if self._prev is not None:
            self._total += cv2.norm(y, self._prev, cv2.NORM_L1) / y.size
            self.pairs += 1
        self._prev = y

    @property
    def value(self) -> float:
        return round(self._total / self.pairs, 4) if self.pairs else 0.0


def motion_energy(path: str | Path) -> float:
    """``MotionEnergy`` of every decoded frame of the video ``path``."""
    energy = MotionEnergy()
    for frame in iter_frames(path):
        energy.add(frame)
    return energy.value


def sheet_path(video: str | Path) -> Path:
    """Where the contact sheet of ``video`` goes: ``walk.mp4`` -> ``walk.sheet.png`` beside it."""
    video = Path(video)
    return video.with_name(video.stem + ".sheet.png")


def sheet_picks(n_frames: int, cols: int = 4, rows: int = 3) -> np.ndarray:
    """0-based indices of the frames a ``cols x rows`` contact sheet of ``n_frames`` shows."""
    return np.unique(np.linspace(0, n_frames - 1, cols * rows).round().astype(int))


def contact_sheet(video: str | Path, out_png: str | Path | None = None, cols: int = 4, rows: int = 3,
                  label: bool = True, n_frames: int | None = None, max_tile_width: int = 480,
                  frames: dict[int, np.ndarray] | None = None) -> Path:
    """A grid of ``cols x rows`` evenly spaced frames of ``video`` as one PNG (written atomically).

    Each tile is labelled with its 1-based frame number (Blender's numbering) so a reviewer can
    name the frame where something looks wrong. ``n_frames``, when the caller knows it, saves
    decoding the video twice. Tiles wider than ``max_tile_width`` are scaled down (area
    averaging) to keep the sheet small. ``frames``, when the caller drew them (the fast path:
    ``{0-based index: BGR frame}`` holding at least ``sheet_picks(n_frames)``), are used instead of
    decoding the video: the tiles are then the frames as encoded, before H.264. Returns the PNG's path.
    """
    out_png = Path(out_png) if out_png is not None else sheet_path(video)
    sheet = sheet_image(video, cols, rows, label, n_frames, max_tile_width, frames)
    return write_png(sheet, out_png)


def sheet_image(video: str | Path, cols: int = 4, rows: int = 3, label: bool = True, n_frames: int | None = None,
                max_tile_width: int = 480, frames: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """The contact sheet of ``video`` (see ``contact_sheet``) as an ``(H, W, 3)`` BGR image."""
    import cv2

    n = count_frames(video) if n_frames is None else int(n_frames)
    if n == 0:
        raise RenderError("video has no decodable frames", path=video)
    picks = sheet_picks(n, cols, rows)
    if frames is None:
        decoded = _decode_picks(video, list(picks))          # BGR, as OpenCV draws and writes
    else:
        decoded = [frames[int(i)] for i in picks]
    if not decoded:
        raise RenderError("video has no decodable frames", path=video)
    frames = np.stack(decoded)
    if frames.shape[2] > max_tile_width:
        f = max_tile_width / frames.shape[2]
        frames = np.stack([cv2.resize(x, None, fx=f, fy=f, interpolation=cv2.INTER_AREA) for x in frames])
    h, w = frames.shape[1:3]
    sheet = np.zeros((rows * h, cols * w, 3), np.uint8)
    for k, (idx, frame) in enumerate(zip(picks, frames)):
        r, c = divmod(k, cols)
        tile = np.ascontiguousarray(frame)
        if label:
            cv2.putText(tile, str(idx + 1), (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 255), 1, cv2.LINE_AA)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile
    return sheet


def write_png(image: np.ndarray, out_png: str | Path) -> Path:
    """``image`` (BGR) as a PNG at ``out_png``, written atomically."""
    import cv2

    out_png = Path(out_png)
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise RenderError("could not encode the PNG", path=out_png)
    with atomic_path(out_png) as tmp:
        tmp.write_bytes(data.tobytes())
    return out_png
