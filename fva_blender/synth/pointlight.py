"""Point-light displays and the standard controls of biological-motion research, on dot tracks.

A point-light walker (Johansson 1973) shows only dots at the joints. The controls test what the
display's perception rests on, and are computed here, in numpy, on the *image* tracks of the
joints (pixels, after the camera's projection), so what the tests check is what is drawn:

- ``none``: the dots at the joints (15: head, neck, shoulders, elbows, wrists, pelvis, hips,
  knees, ankles; or the 13 of Cutting's walker, without neck and pelvis).
- ``inverted``: the display upside down about the figure's centre: ``y' = 2 c - y``, with ``c``
  the middle of the figure's box over the clip, on a half-pixel so that the flip maps whole pixel
  rows onto whole rows (Pavlova & Sokolov 2000; Troje & Westhoff 2006).
- ``scrambled``: every dot keeps its own motion but starts at a random place within the figure's
  box: ``p'(t) = p(t) - p(0) + r``, ``r`` uniform in the box (Cutting et al. 1988; Troje &
  Westhoff 2006): the local motion without the body's form.
- ``limited-lifetime``: every dot shows for ``lifetime_frames`` frames at a random point of the
  limb segments (moving with that limb), then moves to a new random point; the dots' lives are
  staggered (Beintema & Lappe 2002): the form without the joints' local motion.

Randomness comes from one ``numpy.random.Generator`` seeded by the job's seed, so the same seed
gives the same display. Pure numpy, no Blender.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CONTROLS = ("none", "inverted", "scrambled", "limited-lifetime")
DOT_COUNTS = (13, 15)
DEFAULT_LIFETIME_FRAMES = 6
MAX_LIFETIME_FRAMES = 1000
# The 15 markers of a point-light walker, as canonical joints (head_centre: the middle of the head).
POINT_JOINTS = ("head_centre", "neck", "left_arm", "right_arm", "left_forearm", "right_forearm",
                "left_hand", "right_hand", "hips", "left_upleg", "right_upleg", "left_leg", "right_leg",
                "left_foot", "right_foot")
WITHOUT_IN_13 = ("neck", "hips")            # Cutting's 13-dot walker has no neck and no pelvis dot
# The limb segments a limited-lifetime dot lies on (stick figure between the 15 joints).
SEGMENTS = (("head_centre", "neck"), ("neck", "left_arm"), ("neck", "right_arm"), ("left_arm", "left_forearm"),
            ("left_forearm", "left_hand"), ("right_arm", "right_forearm"), ("right_forearm", "right_hand"),
            ("neck", "hips"), ("hips", "left_upleg"), ("hips", "right_upleg"), ("left_upleg", "left_leg"),
            ("left_leg", "left_foot"), ("right_upleg", "right_leg"), ("right_leg", "right_foot"))


@dataclass(frozen=True)
class PointLight:
    """How a point-light display is drawn: the control, the number of dots, a dot's lifetime."""

    control: str = "none"
    dots: int = 15
    lifetime_frames: int = DEFAULT_LIFETIME_FRAMES

    def check(self, error=ValueError) -> "PointLight":
        if self.control not in CONTROLS:
            raise error(f"unknown point-light control '{self.control}'; expected one of {', '.join(CONTROLS)}")
        if self.dots not in DOT_COUNTS:
            raise error(f"a point-light walker has 13 or 15 dots, not {self.dots}")
        if not 1 <= self.lifetime_frames <= MAX_LIFETIME_FRAMES:
            raise error(f"a dot's lifetime is 1..{MAX_LIFETIME_FRAMES} frames, not {self.lifetime_frames}")
        return self

    @property
    def plain(self) -> bool:
        return self.control == "none" and self.dots == 15

    def describe(self) -> str:
        """What makes this display more than the plain 15 dots, in option words (for errors)."""
        parts = ([f"--control {self.control}"] if self.control != "none" else []) + (
            [f"--dots {self.dots}"] if self.dots != 15 else [])
        return " and ".join(parts) or "the plain display"


@dataclass(frozen=True)
class Display:
    """The dots as drawn.

    px : ``(F, D, 2)`` pixel positions (x right, y down). depth : ``(F, D)`` camera distances
    (metres; a dot's drawn size follows it). life : ``(F, D)`` int, which life of its dot a frame
    shows (0, 1, ...; constant but for ``limited-lifetime``). centre_px : the figure's centre
    (the middle of its box over the clip). box_px : (x0, y0, x1, y1) of that box.
    """

    px: np.ndarray
    depth: np.ndarray
    life: np.ndarray
    centre_px: tuple[float, float]
    box_px: tuple[float, float, float, float]


def dot_joints(dots: int) -> tuple[str, ...]:
    return POINT_JOINTS if dots == 15 else tuple(j for j in POINT_JOINTS if j not in WITHOUT_IN_13)


def figure_box(px: np.ndarray) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1): the box of every joint over every frame (``px``: ``(F, J, 2)``)."""
    lo, hi = px.reshape(-1, 2).min(axis=0), px.reshape(-1, 2).max(axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def display(joints_px: np.ndarray, joints_depth: np.ndarray, spec: PointLight, seed: int) -> Display:
    """The dots of ``spec`` from the 15 joints' image tracks.

    joints_px : ``(F, 15, 2)`` pixels of ``POINT_JOINTS`` per frame. joints_depth : ``(F, 15)``.
    seed : the job's seed (the same seed gives the same display). Inputs are not changed.
    """
    spec.check()
    joints_px = np.asarray(joints_px, float)
    joints_depth = np.asarray(joints_depth, float)
    n_frames = joints_px.shape[0]
    box = figure_box(joints_px)
    centre = ((box[0] + box[2]) / 2, round(box[1] + box[3]) / 2)   # 2 c is whole: rows map onto rows
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, CONTROLS.index(spec.control), spec.dots])
    if spec.control == "limited-lifetime":
        return _limited_lifetime(joints_px, joints_depth, spec, rng, box, centre)
    keep = [POINT_JOINTS.index(j) for j in dot_joints(spec.dots)]
    px, depth = joints_px[:, keep].copy(), joints_depth[:, keep].copy()
    if spec.control == "inverted":
        px[..., 1] = 2.0 * centre[1] - px[..., 1]
    elif spec.control == "scrambled":
        start = np.stack([rng.uniform(box[0], box[2], len(keep)), rng.uniform(box[1], box[3], len(keep))], axis=-1)
        px = px + (start - px[0])[None]
    life = np.zeros((n_frames, len(keep)), np.int64)
    return Display(px=px, depth=depth, life=life, centre_px=centre, box_px=box)


def _limited_lifetime(joints_px, joints_depth, spec: PointLight, rng, box, centre) -> Display:
    """Each dot lives ``lifetime_frames`` frames at a random point of a random limb segment
    (segments weighted by their mean length on screen), lives staggered by a random phase."""
    n_frames, n = joints_px.shape[0], spec.dots
    life_n = spec.lifetime_frames
    a = np.array([POINT_JOINTS.index(s[0]) for s in SEGMENTS])
    b = np.array([POINT_JOINTS.index(s[1]) for s in SEGMENTS])
    lengths = np.linalg.norm(joints_px[:, b] - joints_px[:, a], axis=-1).mean(axis=0)
    weights = lengths / lengths.sum() if lengths.sum() > 0 else np.full(len(SEGMENTS), 1.0 / len(SEGMENTS))
    phase = rng.integers(0, life_n, n)                          # frames already lived before frame 0
    life = (np.arange(n_frames)[:, None] + phase[None]) // life_n          # (F, D): which life
    n_lives = int(life.max()) + 1
    seg = rng.choice(len(SEGMENTS), size=(n_lives, n), p=weights)          # per (life, dot)
    u = rng.uniform(0.0, 1.0, (n_lives, n))
    s, t = seg[life, np.arange(n)[None]], u[life, np.arange(n)[None]]     # (F, D)
    frames = np.arange(n_frames)[:, None]
    pa, pb = joints_px[frames, a[s]], joints_px[frames, b[s]]
    px = (1.0 - t)[..., None] * pa + t[..., None] * pb
    depth = (1.0 - t) * joints_depth[frames, a[s]] + t * joints_depth[frames, b[s]]
    return Display(px=px, depth=depth, life=life, centre_px=centre, box_px=box)
