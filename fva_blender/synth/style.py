"""Walking styles: the knobs of the procedural gait, and the named styles of the default library."""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from fva_blender.errors import FVAError
from fva_blender.synth.skeleton import SHIN_M, THIGH_M

LEG_LENGTH_M = THIGH_M + SHIN_M


@dataclass(frozen=True)
class GaitStyle:
    """How a synthetic walker walks. Every field carries its unit.

    speed_m_s : forward walking speed.
    stride_m : stride length (heel strike to the next heel strike of the same foot, = 2 steps);
        cadence follows as ``2 * speed_m_s / stride_m`` steps per second.
    arm_swing_deg : peak-to-peak forward/backward swing of each upper arm.
    head_pitch_deg : mean head pitch relative to level, + = looking up.
    torso_lean_deg : mean forward lean of the trunk (pelvis to neck), + = forward.
    bounce_m : peak-to-peak vertical travel of the pelvis over a step.
    elbow_flexion_deg : mean elbow bend (0 = straight arm).
    step_width_m : sideways distance between the left and right footprints' centres.
    pelvis_rotation_deg : peak-to-peak pelvis turn about the vertical axis over a stride.
    shoulder_slump_deg : shoulders rolled forward/down (a slumped posture), 0 = neutral.
    """

    speed_m_s: float = 1.3
    stride_m: float = 1.38
    arm_swing_deg: float = 30.0
    head_pitch_deg: float = 0.0
    torso_lean_deg: float = 3.0
    bounce_m: float = 0.045
    elbow_flexion_deg: float = 20.0
    step_width_m: float = 0.11
    pelvis_rotation_deg: float = 8.0
    shoulder_slump_deg: float = 0.0

    @property
    def cadence_steps_s(self) -> float:
        return 2.0 * self.speed_m_s / self.stride_m

    @property
    def stride_period_s(self) -> float:
        return self.stride_m / self.speed_m_s

    def validate(self) -> "GaitStyle":
        """``FVAError`` naming the field when a value is outside what a walk can be."""
        limits = {
            "speed_m_s": (0.2, 2.5), "stride_m": (0.3 * LEG_LENGTH_M, 2.2 * LEG_LENGTH_M),
            "arm_swing_deg": (0.0, 90.0), "head_pitch_deg": (-45.0, 30.0), "torso_lean_deg": (-15.0, 35.0),
            "bounce_m": (0.0, 0.10), "elbow_flexion_deg": (0.0, 120.0), "step_width_m": (0.0, 0.35),
            "pelvis_rotation_deg": (0.0, 30.0), "shoulder_slump_deg": (0.0, 30.0),
        }
        for name, (lo, hi) in limits.items():
            value = getattr(self, name)
            if not (np.isfinite(value) and lo <= value <= hi):
                raise FVAError(f"gait style field {name} = {value} is outside the walkable range [{lo:g}, {hi:g}]")
        cadence = self.cadence_steps_s
        if not 0.8 <= cadence <= 3.2:
            raise FVAError(f"gait style speed_m_s / stride_m gives {cadence:.2f} steps/s; a walk has "
                           f"0.8-3.2 (change speed_m_s or stride_m)")
        return self


# The default library spans the friendliness-relevant range: from a slow, slumped, head-down walk
# with little arm swing to a brisk, upright one with a big swing (relaxed, open gaits read as warm).
STYLES: dict[str, GaitStyle] = {
    "neutral": GaitStyle(),
    "slumped": GaitStyle(speed_m_s=0.75, stride_m=1.0, arm_swing_deg=10.0, head_pitch_deg=-22.0,
                         torso_lean_deg=14.0, bounce_m=0.025, elbow_flexion_deg=12.0,
                         pelvis_rotation_deg=5.0, shoulder_slump_deg=14.0),
    "tired": GaitStyle(speed_m_s=0.9, stride_m=1.12, arm_swing_deg=16.0, head_pitch_deg=-12.0,
                       torso_lean_deg=9.0, bounce_m=0.03, elbow_flexion_deg=15.0, shoulder_slump_deg=8.0),
    "relaxed": GaitStyle(speed_m_s=1.1, stride_m=1.28, arm_swing_deg=28.0, head_pitch_deg=-3.0,
                         torso_lean_deg=2.0, bounce_m=0.04, elbow_flexion_deg=18.0),
    "confident": GaitStyle(speed_m_s=1.45, stride_m=1.5, arm_swing_deg=40.0, head_pitch_deg=4.0,
                           torso_lean_deg=1.0, bounce_m=0.05, elbow_flexion_deg=22.0, pelvis_rotation_deg=10.0),
    "brisk": GaitStyle(speed_m_s=1.7, stride_m=1.62, arm_swing_deg=55.0, head_pitch_deg=3.0,
                       torso_lean_deg=4.0, bounce_m=0.055, elbow_flexion_deg=35.0, pelvis_rotation_deg=12.0),
    "bouncy": GaitStyle(speed_m_s=1.35, stride_m=1.36, arm_swing_deg=45.0, head_pitch_deg=6.0,
                        torso_lean_deg=0.0, bounce_m=0.075, elbow_flexion_deg=25.0, step_width_m=0.13),
    "stiff": GaitStyle(speed_m_s=1.2, stride_m=1.2, arm_swing_deg=6.0, head_pitch_deg=0.0,
                       torso_lean_deg=-2.0, bounce_m=0.03, elbow_flexion_deg=5.0, pelvis_rotation_deg=3.0),
}


def get_style(name: str) -> GaitStyle:
    """A named style; ``FVAError`` listing the known names otherwise."""
    try:
        return STYLES[name]
    except KeyError:
        raise FVAError(f"unknown gait style '{name}'; known: {', '.join(STYLES)}") from None


def random_style(rng: np.random.Generator) -> GaitStyle:
    """A style drawn between the named ones: a random convex mix of two styles plus small jitter.

    Mixing keeps the fields' correlations (slow walks are the slumped ones) instead of drawing each
    knob independently, which would give implausible combinations such as a brisk head-down stride.
    """
    names = list(STYLES)
    a, b = rng.choice(len(names), size=2, replace=False)
    w = float(rng.uniform(0.0, 1.0))
    sa, sb = STYLES[names[a]], STYLES[names[b]]
    values = {f.name: (1 - w) * getattr(sa, f.name) + w * getattr(sb, f.name) for f in fields(GaitStyle)}
    jitter = {"speed_m_s": 0.05, "stride_m": 0.04, "arm_swing_deg": 0.1, "bounce_m": 0.1, "elbow_flexion_deg": 0.1}
    for name, rel in jitter.items():
        values[name] *= float(np.exp(rng.normal(0.0, rel)))
    values["head_pitch_deg"] += float(rng.normal(0.0, 2.0))
    values["torso_lean_deg"] += float(rng.normal(0.0, 1.0))
    return replace(GaitStyle(), **values).validate()
