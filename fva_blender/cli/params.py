"""Click parameter types with the project's number rules (see ``fva_blender.io.checks``).

Click's own ``float`` accepts ``nan``, ``inf`` and ``1_000``; these types take plain finite
decimals in a range, so ``--fps 0``, ``--fps -1``, ``--fps inf`` and ``--fps nan`` are one clear
usage error (exit 2) before any work starts.
"""
from __future__ import annotations

import math
from pathlib import Path

import click

from fva_blender.errors import FVAError
from fva_blender.io.checks import INT64_MAX, parse_count, parse_float, quote


class FiniteFloat(click.ParamType):
    """A finite decimal number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""

    name = "number"

    def __init__(self, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False, unit: str = ""):
        self.lo, self.hi, self.lo_open, self.unit = lo, hi, lo_open, unit

    def convert(self, value, param, ctx):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            x, text = float(value), repr(value)
        else:
            text = str(value).strip()
            try:
                x = parse_float(text, "the value", error=FVAError)
            except FVAError:
                self.fail(f"{quote(text)} is not {self.describe()}", param, ctx)
        if not math.isfinite(x) or x < self.lo or x > self.hi or (self.lo_open and x == self.lo):
            self.fail(f"{text} is not {self.describe()}", param, ctx)
        return x

    def describe(self) -> str:
        if self.lo_open and self.lo == 0 and math.isinf(self.hi):
            span = "a finite number > 0"
        elif self.lo_open and self.lo == 0:
            span = f"a number > 0 and <= {self.hi:g}"
        elif math.isinf(self.lo) and math.isinf(self.hi):
            span = "a finite number"
        else:
            span = f"a number in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"
        return span + (f" ({self.unit})" if self.unit else "")

    def __repr__(self) -> str:
        return f"FiniteFloat({self.lo}, {self.hi})"


class WholeNumber(click.ParamType):
    """A whole number ``lo..hi`` written with ASCII digits (click's ``int`` also takes ``1_0``,
    ``١٠`` and ``+5``, and has no upper bound, so ``--spare 2147483648`` would run for minutes)."""

    name = "integer"

    def __init__(self, lo: int = 0, hi: int | None = None, *, unit: str = ""):
        """``hi`` None: no limit of its own (the caller checks one and names it), 64-bit at most."""
        self.lo, self.hi, self.unit = lo, INT64_MAX if hi is None else hi, unit
        self.open_ended = hi is None

    def convert(self, value, param, ctx):
        if isinstance(value, int) and not isinstance(value, bool):
            x = value
        else:
            try:
                x = parse_count(str(value).strip(), "the value", hi=self.hi, lo=self.lo, error=FVAError)
            except FVAError:
                self.fail(f"{quote(str(value))} is not {self.describe()}", param, ctx)
        if not self.lo <= x <= self.hi:
            self.fail(f"{x} is not {self.describe()}", param, ctx)
        return x

    def describe(self) -> str:
        span = f">= {self.lo}" if self.open_ended else f"in {self.lo}..{self.hi}"
        return f"a whole number {span}" + (f" ({self.unit})" if self.unit else "")

    def __repr__(self) -> str:
        return f"WholeNumber({self.lo}, {self.hi})"


FPS = FiniteFloat(0.0, 1000.0, lo_open=True, unit="frames per second")
SECONDS = FiniteFloat(0.0, 24 * 3600.0, lo_open=True, unit="seconds")
METRES = FiniteFloat(-1e4, 1e4, unit="metres")
DEGREES = FiniteFloat(-3600.0, 3600.0, unit="degrees")


def rig_file(rig: str | Path) -> Path:
    """The file a ``--rig`` value reads: the path itself, or for a name (``mixamo``, ``default``)
    its definition under rigs/ (an input too, which no output may replace)."""
    p = Path(str(rig)).expanduser()
    if p.suffix:
        return p
    from fva_blender.retarget.maps import BUILTIN, RIGS_DIR

    return RIGS_DIR / f"{BUILTIN.get(str(rig), str(rig))}.toml"


# The point-light controls (fva_blender.synth.pointlight), kept here so --help stays fast.
CONTROLS = ("none", "inverted", "scrambled", "limited-lifetime")


def pointlight_options(f):
    """``--control``, ``--dots`` and ``--lifetime`` for point-light displays (``--style points``)."""
    for deco in reversed([
        click.option("--control", type=click.Choice(CONTROLS), default="none", show_default=True,
                     help="Point-light control (--style points, fast engine): inverted = upside down about the "
                          "figure's centre; scrambled = each dot keeps its motion but starts at a random place in "
                          "the figure's box; limited-lifetime = each dot shows for --lifetime frames at a random "
                          "point of the limbs, then moves. Seeded by --seed."),
        click.option("--dots", type=click.Choice(("15", "13")), default="15", show_default=True,
                     help="15 dots (head, neck, shoulders, elbows, wrists, pelvis, hips, knees, ankles) or Cutting's 13 "
                          "(no neck, no pelvis); 13 needs the fast engine."),
        click.option("--lifetime", "lifetime_frames", type=WholeNumber(1, 1000), default=6, show_default=True,
                     metavar="N", help="Frames a limited-lifetime dot stays at one place of the limbs."),
    ]):
        f = deco(f)
    return f
