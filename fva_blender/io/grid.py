"""A labelled grid of picture cells (rows x columns) as one BGR image: ``fva mocap check``'s sheet.

Each cell holds a few frames side by side and a status strip under them (green: passed; red:
failed, naming what); rows and columns carry their names. Pure numpy + OpenCV drawing, so it is
tested without Blender. Written with ``video.write_png`` (atomic).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FONT_SCALE = 0.45
HEADER_SCALE = 0.5
STRIP_PX = 20
HEADER_PX = 26
GAP_PX = 4
PAD_PX = 6
MAX_LABEL_PX = 260
BACKGROUND = (48, 48, 48)
TEXT = (235, 235, 235)
PASS = (60, 140, 40)
FAIL = (40, 40, 200)
EMPTY = (90, 90, 90)


@dataclass(frozen=True)
class Cell:
    """frames : BGR images of one size (none: the pair has no pictures). ok : passed. note : the
    strip's text ("OK", or what failed / why there is nothing)."""

    frames: tuple[np.ndarray, ...]
    ok: bool
    note: str


def _text_width(text: str, scale: float) -> int:
    import cv2

    return cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0]


def fit_text(text: str, width_px: int, scale: float = FONT_SCALE) -> str:
    """``text`` cut (with ``...``) to fit ``width_px`` pixels at ``scale``."""
    if _text_width(text, scale) <= width_px:
        return text
    while text and _text_width(text + "...", scale) > width_px:
        text = text[:-1]
    return text + "..."


def _put(img: np.ndarray, text: str, x: int, y: int, scale: float = FONT_SCALE, colour=TEXT) -> None:
    import cv2

    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def grid_image(cells: dict[tuple[int, int], Cell], rows: list[str], cols: list[str],
               tile: tuple[int, int], per_cell: int) -> np.ndarray:
    """The grid as an ``(H, W, 3)`` BGR image. ``tile`` : (width, height) of one frame;
    ``per_cell`` : frames a cell shows side by side (shorter or missing cells are padded grey)."""
    tw, th = tile
    cell_w, cell_h = tw * per_cell, th + STRIP_PX
    label_w = min(MAX_LABEL_PX, max([_text_width(r, FONT_SCALE) for r in rows] + [40]) + 2 * PAD_PX)
    width = label_w + len(cols) * (cell_w + GAP_PX) + GAP_PX
    height = HEADER_PX + len(rows) * (cell_h + GAP_PX) + GAP_PX
    img = np.full((height, width, 3), BACKGROUND, np.uint8)
    for c, name in enumerate(cols):
        x = label_w + GAP_PX + c * (cell_w + GAP_PX)
        _put(img, fit_text(name, cell_w - 2 * PAD_PX, HEADER_SCALE), x + PAD_PX, HEADER_PX - 8, HEADER_SCALE)
    for r, name in enumerate(rows):
        y = HEADER_PX + GAP_PX + r * (cell_h + GAP_PX)
        _put(img, fit_text(name, label_w - 2 * PAD_PX), PAD_PX, y + th // 2 + 5)
        for c in range(len(cols)):
            x = label_w + GAP_PX + c * (cell_w + GAP_PX)
            cell = cells.get((r, c))
            body = img[y:y + th, x:x + cell_w]
            body[:] = EMPTY
            frames = () if cell is None else cell.frames
            for k, frame in enumerate(frames[:per_cell]):
                body[:, k * tw:(k + 1) * tw] = frame[:th, :tw]
                if k:
                    body[:, k * tw] = BACKGROUND           # a hairline between a cell's frames
            if cell is None:
                continue
            strip = img[y + th:y + cell_h, x:x + cell_w]
            strip[:] = PASS if cell.ok else FAIL
            _put(img, fit_text(cell.note, cell_w - 2 * PAD_PX), x + PAD_PX, y + th + STRIP_PX - 6)
    return img
