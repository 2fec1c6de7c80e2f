"""Confounds: what differs between stimuli besides the intended cues.

Per stimulus: duration, mean walking speed (of the gait, from its BVH), on-screen figure height
(pixels, from the rendered frames), mean luminance (Rec. 709 luma of the rendered frames, 0-255)
and motion energy (the mean absolute difference of consecutive frames' luma, 0-255: how much of
the picture changes per frame; ``io.video.MotionEnergy``, measured by the fast path on every frame
it draws, else on the decoded video), so conditions can be matched on it.
A researcher checks in ``confounds.csv`` / ``confounds.png`` that, say, the three gait videos do not
also differ in how large or how bright the figure is. Pure Python (PyAV/OpenCV via ``io.video``).
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from fva_blender.io import video
from fva_blender.io.atomic import atomic_path, write_text_atomic

TILE_MAX_W = 480                   # io.video.contact_sheet's default largest tile width
LABEL_BOX = (52, 24)               # (w, h) px of a tile's frame-number label, top-left
SAMPLES = 12                       # frames examined per video (evenly spaced, like the contact sheet)
LUMA = np.array([0.2126, 0.7152, 0.0722])
COLUMNS = ("id", "group", "duration_s", "walking_speed_m_s", "figure_height_px", "figure_height_frac",
           "mean_luminance", "motion_energy")


def finite_or_null(values: dict) -> dict:
    """``values`` with every non-finite number (NaN, infinity) as None: what the manifest stores
    (JSON ``null``; JSON has no NaN) where a confound has no value, e.g. the walking speed of a
    one-frame BVH (no displacement to measure), and ``confounds.csv`` leaves empty."""
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in values.items()}


def walking_speed_m_s(bvh: str | Path | None) -> float:
    """The gait's mean walking speed (m/s, from its BVH's hips path); 0.0 for a standing agent."""
    if bvh is None:
        return 0.0
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.features import gait_features

    return round(float(gait_features(read_bvh(bvh))["speed_m_s"]), 4)


def frame_confounds(frames: np.ndarray, step: int = 2) -> dict:
    """Figure height (median over frames of the foreground's bounding-box height) and mean luma.

    frames : (N, H, W, 3) uint8 RGB. The foreground is whatever differs from the frame's top and
    bottom rows (the studio background and the floor in front of the figure). Every second row
    and column (``step``) is examined (heights are good to 2 px), which keeps this cheap.
    """
    import cv2

    h = int(frames.shape[1])
    frames = frames[:, ::step, ::step]
    heights = []
    for f in frames:
        rows = _foreground_rows(f)
        heights.append(0 if len(rows) == 0 else int(rows[-1] - rows[0] + 1) * step)
    height_px = float(np.median(heights))
    return {"figure_height_px": round(height_px, 1), "figure_height_frac": round(height_px / h, 4),
            "mean_luminance": round(float(np.mean([cv2.mean(np.ascontiguousarray(f))[:3] for f in frames], axis=0)
                                          @ LUMA), 3)}


def _foreground_rows(frame: np.ndarray, tol: int = 24) -> np.ndarray:
    """Row indices holding a pixel unlike both stage colours (``video.foreground_mask``'s rule,
    largest channel difference > ``tol``, computed per colour to stay cheap)."""
    import cv2

    frame = np.ascontiguousarray(frame)
    background = np.zeros(frame.shape[:2], np.uint8)
    for c in video.border_colours(frame):
        lo, hi = np.clip(c - tol, 0, 255), np.clip(c + tol, 0, 255)
        background |= cv2.inRange(frame, lo, hi)          # every channel within tol of the colour
    return np.flatnonzero((background == 0).any(axis=1))


def video_confounds(mp4: str | Path, n_frames: int) -> dict:
    """Confounds from ``SAMPLES`` decoded frames of ``mp4`` (see :func:`frame_confounds`)."""
    picks = video.sheet_picks(n_frames, SAMPLES, 1)
    return frame_confounds(video.read_frames(mp4, list(picks)))


def sheet_tiles(sheet_png: str | Path, size: tuple[int, int], n_frames: int, cols: int = 4, rows: int = 3,
                image: np.ndarray | None = None) -> np.ndarray:
    """The frames of a contact sheet (``io.video.contact_sheet``'s layout) as ``(N, h, w, 3)`` RGB.

    The sheet already holds ``cols x rows`` evenly spaced frames, so the confounds need no second
    decode of the video. Each tile's frame-number label (top-left corner) is painted over with
    the tile's background colour. size : the video's (width, height); tiles may be scaled down.
    image : the sheet as written (BGR), when the caller still holds it (saves reading the PNG).
    """
    import cv2

    img = cv2.cvtColor(cv2.imread(str(sheet_png), cv2.IMREAD_COLOR) if image is None else image, cv2.COLOR_BGR2RGB)
    w, h = size
    tile_w = min(w, TILE_MAX_W)
    tile_h = img.shape[0] // rows
    n = len(video.sheet_picks(n_frames, cols, rows))
    tiles = np.stack([img[r * tile_h:(r + 1) * tile_h, c * tile_w:(c + 1) * tile_w]
                      for r, c in (divmod(k, cols) for k in range(n))])
    for t in tiles:
        t[:LABEL_BOX[1], :LABEL_BOX[0]] = np.median(t[:2].reshape(-1, 3), axis=0).astype(np.uint8)
    return tiles


def sheet_confounds(sheet_png: str | Path, size: tuple[int, int], n_frames: int, image: np.ndarray | None = None) -> dict:
    """Figure height and luminance from the contact sheet, in the video's own pixels
    (``image``: the sheet in memory, see ``sheet_tiles``)."""
    tiles = sheet_tiles(sheet_png, size, n_frames, image=image)
    out = frame_confounds(tiles, step=1)
    scale = size[1] / tiles.shape[1]
    out["figure_height_px"] = round(out["figure_height_px"] * scale, 1)
    return out


def write_confounds(folder: str | Path, stimuli: list[dict], *, chart: bool = True) -> tuple[Path, Path | None]:
    """``confounds.csv`` (one row per stimulus) and the chart ``confounds.png`` beside it."""
    folder = Path(folder)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    rows = []
    for st in sorted(stimuli, key=lambda s: s["id"]):
        c = st.get("confounds", {})
        row = [st["id"], st["group"], st["duration_s"]] + [_cell(c.get(k)) for k in COLUMNS[3:]]
        rows.append(row)
        w.writerow(row)
    table = write_text_atomic(folder / "confounds.csv", buf.getvalue())
    png = plot_confounds(folder / "confounds.png", rows) if rows and chart else None
    return table, png


def _cell(value) -> object:
    """A confound as ``confounds.csv`` writes it: empty where absent or null."""
    return "" if value is None else value


def preload_chart() -> None:
    """Import matplotlib (Agg) in a background thread, while the workers render: the chart is
    drawn after the last job, when every worker waits for it; its ~1 s import need not be then."""
    import threading

    def _load() -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401

    threading.Thread(target=_load, name="fva-preload-matplotlib", daemon=True).start()


def plot_confounds(out_png: Path, rows: list[list]) -> Path:
    """Five bar panels (duration, speed, figure height, luminance, motion energy), by group colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = [r[0] for r in rows]
    groups = sorted({r[1] for r in rows})
    singles = len(groups) == len(rows)          # a gait study: every video is its own group, no legend
    colours = {g: plt.cm.tab10(0 if singles else i % 10) for i, g in enumerate(groups)}
    panels = (("duration (s)", 2), ("mean walking speed (m/s)", 3), ("figure height (px)", 4),
              ("mean luminance (0-255)", 6), ("motion energy (mean |frame diff|)", 7))
    fig, axes = plt.subplots(1, len(panels), figsize=(19, max(3.0, 0.28 * len(ids) + 1.2)), sharey=True)
    for ax, (title, col) in zip(axes, panels):
        vals = [float(r[col]) if r[col] != "" else 0.0 for r in rows]
        ax.barh(range(len(ids)), vals, color=[colours[r[1]] for r in rows])
        ax.set_title(title, fontsize=10)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(range(len(ids)), ids, fontsize=8)
    axes[0].invert_yaxis()
    if not singles:
        handles = [plt.Rectangle((0, 0), 1, 1, color=colours[g]) for g in groups]
        fig.legend(handles, groups, loc="lower center", ncol=min(len(groups), 8), fontsize=8, frameon=False)
    fig.suptitle("Confounds per stimulus: conditions should differ only in the intended cues", fontsize=11)
    height_in = fig.get_size_inches()[1]       # fixed margins: tight_layout would draw the figure twice
    fig.subplots_adjust(left=min(0.4, (0.25 + 0.07 * max(map(len, ids))) / 19), right=0.99, wspace=0.08,
                        top=1 - 0.75 / height_in, bottom=0.85 / height_in)
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, dpi=100, metadata={"Software": None})
    plt.close(fig)
    return out_png
