"""Point-light controls on dot tracks (``fva_blender.synth.pointlight``), without Blender: the exact
properties each control promises, on a walker whose joints swing like a gait's."""
from __future__ import annotations

import numpy as np
import pytest

from fva_blender.synth.pointlight import (POINT_JOINTS, SEGMENTS, PointLight, display, dot_joints)


def walker(n_frames: int = 90, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(F, 15, 2) pixel tracks and (F, 15) depths of a stick walker: joints at fixed offsets from
    a bobbing pelvis, limbs swinging at the stride frequency, in a 640x480 frame."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / 30.0
    rest = {"head_centre": (0, -170), "neck": (0, -140), "left_arm": (-25, -130), "right_arm": (25, -130),
            "left_forearm": (-30, -90), "right_forearm": (30, -90), "left_hand": (-32, -55), "right_hand": (32, -55),
            "hips": (0, -40), "left_upleg": (-15, -35), "right_upleg": (15, -35), "left_leg": (-17, 25),
            "right_leg": (17, 25), "left_foot": (-18, 85), "right_foot": (18, 85)}
    swing = {j: (rng.uniform(5, 25) if j.endswith(("forearm", "hand", "leg", "foot")) else 1.0) for j in POINT_JOINTS}
    px = np.zeros((n_frames, 15, 2))
    for k, j in enumerate(POINT_JOINTS):
        phase = 0.0 if j.startswith("left") else np.pi
        px[:, k, 0] = 320 + rest[j][0] + swing[j] * np.sin(2 * np.pi * 0.9 * t + phase)
        px[:, k, 1] = 250 + rest[j][1] + 3 * np.sin(4 * np.pi * 0.9 * t)
    depth = 6.0 + 0.1 * np.sin(2 * np.pi * 0.9 * t)[:, None] + np.linspace(-0.1, 0.1, 15)[None]
    return px, depth


def test_none_draws_the_joints_13_or_15():
    px, depth = walker()
    full = display(px, depth, PointLight(), seed=1)
    assert np.array_equal(full.px, px) and np.array_equal(full.depth, depth)
    thirteen = display(px, depth, PointLight(dots=13), seed=1)
    keep = [POINT_JOINTS.index(j) for j in dot_joints(13)]
    assert thirteen.px.shape == (90, 13, 2) and np.array_equal(thirteen.px, px[:, keep])
    assert "neck" not in dot_joints(13) and "hips" not in dot_joints(13)


def test_inverted_is_the_plain_display_upside_down_about_the_figures_centre():
    px, depth = walker()
    before = px.copy()
    inv = display(px, depth, PointLight("inverted"), seed=1)
    assert np.array_equal(px, before)                                     # input untouched
    cx, cy = inv.centre_px
    assert (2 * cy) == round(2 * cy) and abs(cy - (px[..., 1].min() + px[..., 1].max()) / 2) <= 0.5
    assert np.array_equal(inv.px[..., 0], px[..., 0]) and np.allclose(inv.px[..., 1], 2 * cy - px[..., 1], atol=1e-12)
    head, feet = POINT_JOINTS.index("head_centre"), POINT_JOINTS.index("left_foot")
    assert (inv.px[:, head, 1] > inv.px[:, feet, 1]).all()                # the head is now at the bottom


def test_scrambled_keeps_each_dots_motion_and_starts_in_the_box():
    px, depth = walker()
    a = display(px, depth, PointLight("scrambled"), seed=7)
    x0, y0, x1, y1 = a.box_px
    assert np.allclose(np.diff(a.px, axis=0), np.diff(px, axis=0), atol=1e-9)    # each dot's own motion
    assert ((a.px[0, :, 0] >= x0) & (a.px[0, :, 0] <= x1) & (a.px[0, :, 1] >= y0) & (a.px[0, :, 1] <= y1)).all()
    assert np.abs(a.px[0] - px[0]).max() > 20                                     # ... from somewhere else
    assert np.array_equal(a.depth, depth)                                         # same size as before
    assert np.array_equal(display(px, depth, PointLight("scrambled"), seed=7).px, a.px)
    assert not np.allclose(display(px, depth, PointLight("scrambled"), seed=8).px, a.px)


def _runs(life: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of the runs of equal values in one dot's life ids."""
    cuts = np.flatnonzero(np.diff(life)) + 1
    starts = np.r_[0, cuts]
    return list(zip(starts, np.diff(np.r_[starts, len(life)])))


@pytest.mark.parametrize("lifetime", [1, 4, 6, 13])
@pytest.mark.parametrize("dots", [13, 15])
def test_limited_lifetime_dots_live_exactly_n_frames_on_the_limbs(lifetime, dots):
    px, depth = walker()
    shown = display(px, depth, PointLight("limited-lifetime", dots, lifetime), seed=3)
    assert shown.px.shape == (90, dots, 2) and shown.life.shape == (90, dots)
    a = np.array([POINT_JOINTS.index(s[0]) for s in SEGMENTS])
    b = np.array([POINT_JOINTS.index(s[1]) for s in SEGMENTS])
    starts = set()
    for d in range(dots):
        runs = _runs(shown.life[:, d])
        assert all(n == lifetime for _, n in runs[1:-1]) and all(n <= lifetime for _, n in runs)
        assert len(runs) == 1 or runs[0][1] + runs[-1][1] <= 2 * lifetime
        starts.add(runs[0][1])
        for start, n in runs:                     # one place of one limb, moving with it, per life
            p = shown.px[start:start + n, d]
            pa, pb = px[start:start + n, a], px[start:start + n, b]                # (n, S, 2)
            ab = pb - pa
            u = ((p[:, None] - pa) * ab).sum(-1) / (ab * ab).sum(-1)
            off = np.linalg.norm(pa + u[..., None] * ab - p[:, None], axis=-1)
            fits = (off.max(axis=0) < 1e-9) & (np.ptp(u, axis=0) < 1e-9) & (u.min(axis=0) >= -1e-12) & \
                   (u.max(axis=0) <= 1 + 1e-12)
            assert fits.any(), (d, start)
    if lifetime > 1:
        assert len(starts) > 1                    # staggered: the dots do not all jump together
    again = display(px, depth, PointLight("limited-lifetime", dots, lifetime), seed=3)
    assert np.array_equal(again.px, shown.px) and np.array_equal(again.life, shown.life)


@pytest.mark.parametrize("spec, message", [
    (PointLight("rotated"), "unknown point-light control 'rotated'"),
    (PointLight(dots=12), "13 or 15 dots, not 12"),
    (PointLight("limited-lifetime", lifetime_frames=0), "lifetime is 1..1000 frames"),
])
def test_bad_specs(spec, message):
    with pytest.raises(ValueError, match=message):
        spec.check()
