"""Building stimulus sets for the study tests: small MP4s and a manifest per the shared contract.

The manifest is written by the contract's own module (``fva_blender.io.manifest``), as the batch
writes it; tests build their own videos so they don't depend on the batch engine.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

def write_mp4(path: Path, frames: np.ndarray, fps: int = 30) -> Path:
    """Encode ``frames`` ``(N, H, W, 3) uint8`` RGB as H.264 yuv420p with PyAV."""
    import av

    n, h, w, _ = frames.shape
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for f in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return path


def moving_square(n: int = 12, size: tuple[int, int] = (64, 48), seed: int = 0) -> np.ndarray:
    """A tiny synthetic clip: a bright square crossing a grey field (for tests that need any video)."""
    w, h = size
    frames = np.full((n, h, w, 3), 60, np.uint8)
    rng = np.random.default_rng(seed)
    colour = rng.integers(120, 255, 3)
    for i in range(n):
        x = int(i * (w - 12) / max(n - 1, 1))
        frames[i, h // 2 - 6:h // 2 + 6, x:x + 12] = colour
    return frames


def side_by_side(left: Path, right: Path, out: Path) -> Path:
    """A pair video: the frames of ``left`` and ``right`` next to each other (same length: the shorter)."""
    from fva_blender.io.video import read_frames

    a, b = read_frames(left), read_frames(right)
    n = min(len(a), len(b))
    return write_mp4(out, np.concatenate([a[:n], b[:n]], axis=2))


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def agent(rating_id: str, side: str, f_pred, description: str = "") -> dict:
    return {"rating_id": rating_id, "side": side, "f_pred": f_pred, "cues": {}, "rig": "default",
            "description": description or rating_id}


def stimulus(folder: Path, sid: str, group: str, file: str, agents: list[dict], description: str = "") -> dict:
    from fva_blender.io.video import probe

    info = probe(folder / file)
    return {"id": sid, "group": group, "file": file, "sha256": _sha(folder / file), "sidecar": f"{sid}.json",
            "contact_sheet": f"{sid}.sheet.png", "frames": info.n_frames, "fps": info.fps,
            "resolution": [info.width, info.height], "duration_s": info.n_frames / info.fps,
            "description": description or sid, "seed": 0, "agents": agents, "inputs": {}}


def write_manifest(folder: Path, stimuli: list[dict], name: str = "test-set") -> Path:
    """``manifest.json`` and ``manifest.csv`` in ``folder``, written by the contract's own writer
    (``fva_blender.io.manifest``, as the batch writes them); returns the JSON path."""
    from fva_blender.io.manifest import FORMAT, write_manifest as write

    doc = {"format": FORMAT, "set": {"name": name, "file": "", "sha256": ""},
           "versions": {"fva_blender": "0.1.0"}, "stimuli": stimuli}
    return write(folder, doc)[0]


def tiny_set(folder: Path, n_single: int = 5, pair: bool = True) -> Path:
    """A set of ``n_single`` single-agent videos ``g0..`` plus, optionally, one pair in both L/R orders."""
    folder.mkdir(parents=True, exist_ok=True)
    stims = []
    for i in range(n_single):
        write_mp4(folder / f"g{i}.mp4", moving_square(seed=i))
        stims.append(stimulus(folder, f"g{i}", f"g{i}", f"g{i}.mp4",
                              [agent(f"g{i}", "center", round(0.1 + 0.8 * i / max(n_single - 1, 1), 3))]))
    if pair:
        for order, (l, r) in (("lr", ("nod", "none")), ("rl", ("none", "nod"))):
            write_mp4(folder / f"nodding_{order}.mp4", moving_square(seed=10))
            stims.append(stimulus(folder, f"nodding_{order}", "nodding", f"nodding_{order}.mp4",
                                  [agent(f"nodding.{l}", "left", [0.5, 1.0] if l == "nod" else [0.0, 0.5]),
                                   agent(f"nodding.{r}", "right", [0.5, 1.0] if r == "nod" else [0.0, 0.5])]))
    return write_manifest(folder, stims)
