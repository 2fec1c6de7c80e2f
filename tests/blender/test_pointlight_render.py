"""Point-light controls as rendered (real bpy evaluation, the fast path's drawing, H.264 decoded):
inverted frames are the plain frames flipped about the figure's centre; scrambled dots keep each
joint's frame-to-frame motion; limited-lifetime dots live exactly N frames; the same seed gives
the same bytes; motion energy as measured while drawing matches the decoded video."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytestmark = pytest.mark.blender

os.environ.setdefault("FVA_NO_PROGRESS", "1")

from conftest import CMU_DIR  # noqa: E402

from fva_blender.io import video  # noqa: E402

WALK = CMU_DIR / "02_01_mb.bvh"
SIZE = (320, 240)
FRAMES = 36


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    if not WALK.is_file():
        pytest.skip(f"{WALK} missing")
    from fva_blender.blender.jobs import render_gait

    out = tmp_path_factory.mktemp("pld")
    runs = {"plain": {}, "inverted": dict(control="inverted"), "scrambled": dict(control="scrambled", seed=3),
            "scrambled_again": dict(control="scrambled", seed=3), "scrambled_seed4": dict(control="scrambled", seed=4),
            "lifetime": dict(control="limited-lifetime", lifetime_frames=5, seed=3), "dots13": dict(dots=13)}
    got = {}
    for name, kw in runs.items():
        got[name] = render_gait(WALK, out_mp4=out / f"{name}.mp4", style="points", engine="fast", resolution=SIZE,
                                fps=30, max_frames=FRAMES, in_place=True, camera="side", **kw)
    return got


def _grey(path):
    return video.read_frames(path).astype(float).mean(axis=-1)


def test_inverted_frames_are_the_plain_frames_flipped_about_the_centre(renders):
    plain, inv = _grey(renders["plain"].mp4), _grey(renders["inverted"].mp4)
    facts = json.loads(renders["inverted"].sidecar.read_text())["pointlight"]
    cy2 = int(round(2 * facts["centre_px"][1]))              # rows r and 2c - 1 - r swap
    h = plain.shape[1]
    rows = np.arange(h)
    src = cy2 - 1 - rows
    ok = (src >= 0) & (src < h)
    flipped = np.zeros_like(plain)
    flipped[:, ok] = plain[:, src[ok]]
    lit = (plain > 60).sum(axis=(1, 2))
    assert (lit > 40).all()                                  # every frame shows its dots
    for k in range(FRAMES):
        diff = np.abs(flipped[k] - inv[k])
        assert diff.mean() < 1.0 and (diff > 60).sum() <= 0.02 * lit[k], (k, diff.mean(), (diff > 60).sum())
        # the light sits where the flip puts it (intensity-weighted centroid, to a few tenths of a pixel:
        # anti-aliased circles and H.264 are not exactly mirror-symmetric)
        for axis in (0, 1):
            w_inv, w_flip = inv[k].sum(axis=1 - axis), flipped[k].sum(axis=1 - axis)
            at = np.arange(len(w_inv))
            assert abs(at @ w_inv / w_inv.sum() - at @ w_flip / w_flip.sum()) < 0.3, (k, axis)
    assert np.abs(plain - inv).mean() > 1.0                  # ... and it is not the plain display


def _bright_at(frames, px) -> float:
    """Share of (frame, dot) positions whose decoded pixel is bright."""
    k, d = np.meshgrid(np.arange(px.shape[0]), np.arange(px.shape[1]), indexing="ij")
    x = np.clip(np.floor(px[..., 0]).astype(int), 0, frames.shape[2] - 1)
    y = np.clip(np.floor(px[..., 1]).astype(int), 0, frames.shape[1] - 1)
    return float((frames[k, y, x] > 100).mean())


def test_scrambled_dots_keep_each_joints_motion(renders):
    inv, scr = renders["inverted"].dots, renders["scrambled"].dots
    joints = inv.px.copy()
    joints[..., 1] = 2 * inv.centre_px[1] - joints[..., 1]  # the joints' own tracks, as the renderer saw them
    assert np.allclose(np.diff(scr.px, axis=0), np.diff(joints, axis=0), atol=1e-9)
    assert np.abs(scr.px[0] - joints[0]).max() > 10
    assert _bright_at(_grey(renders["scrambled"].mp4), scr.px) > 0.97          # drawn where the tracks say


def test_limited_lifetime_shows_every_dot_exactly_n_frames(renders):
    shown = renders["lifetime"].dots
    assert shown.px.shape == (FRAMES, 15, 2)
    for d in range(15):
        cuts = np.flatnonzero(np.diff(shown.life[:, d])) + 1
        lengths = np.diff(np.r_[0, cuts, FRAMES])
        assert (lengths[1:-1] == 5).all() and (lengths <= 5).all()
    assert _bright_at(_grey(renders["lifetime"].mp4), shown.px) > 0.97
    facts = json.loads(renders["lifetime"].sidecar.read_text())["pointlight"]
    assert facts["control"] == "limited-lifetime" and facts["lifetime_frames"] == 5 and facts["seed"] == 3


def test_same_seed_same_bytes(renders):
    assert renders["scrambled"].mp4.read_bytes() == renders["scrambled_again"].mp4.read_bytes()
    assert renders["scrambled"].mp4.read_bytes() != renders["scrambled_seed4"].mp4.read_bytes()


def test_13_dots(renders):
    assert renders["dots13"].dots.px.shape == (FRAMES, 13, 2)


def test_motion_energy_as_drawn_matches_the_decoded_video(renders):
    for name in ("plain", "scrambled", "lifetime"):
        r = renders[name]
        decoded = video.motion_energy(r.mp4)
        assert r.motion_energy > 0 and decoded == pytest.approx(r.motion_energy, rel=0.1), (name, decoded)
    # a limited-lifetime display flickers: more of the picture changes per frame than in the plain one
    assert renders["lifetime"].motion_energy > renders["plain"].motion_energy


def test_controls_need_points_on_the_fast_engine(tmp_path):
    from fva_blender.blender.jobs import render_gait
    from fva_blender.errors import RenderError

    for kw in (dict(style="skeleton", engine="fast", control="inverted"), dict(style="points", engine="workbench",
                                                                               dots=13)):
        with pytest.raises(RenderError, match="needs --style points and --engine fast"):
            render_gait(WALK, out_mp4=tmp_path / "x.mp4", **kw)
    assert list(tmp_path.iterdir()) == []
