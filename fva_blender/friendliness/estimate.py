"""An *estimate* of a gait's friendliness from its movement features, for gaits nobody has rated.

This is not a measurement of perceived friendliness. The paper obtains f_j from ratings (Eq 1-2);
the project's procedural gaits have no ratings, yet Eq 5 needs an f_j for every gait. We give them
a documented heuristic, mark the result ``source = "estimate"`` with the features it used, and let
fitted ratings replace it (``fva model fit``).

The heuristic follows the gait-perception findings the paper builds on:

- Montepare, Goldstein & Clausen (1987), "The identification of emotions from gait information",
  J. Nonverbal Behavior 11(1): happy gaits were faster paced; sad gaits had less arm swing; angry
  and proud gaits had longer strides.
- Montepare & Zebrowitz-McArthur (1988), "Impressions of people created by age-related qualities
  of their gaits", JPSP 55(4) (the paper's gait citation): a bouncier gait with more arm swing and
  a faster pace was judged happier and more powerful.
- Roether, Omlor, Christensen & Giese (2009), "Critical features for the perception of emotion
  from gait", J. Vision 9(6):15: sad walking is slow, with the head inclined downward, reduced arm
  swing and a flexed upper body; happy walking is fast with larger arm movement and an upright
  posture.

So each feature gets a score in [-1, 1] by a clipped linear ramp around a typical adult walk
(:data:`FEATURE_RAMPS`): faster, longer-striding, more arm swing and head up score higher; leaning
or slumping forward scores lower. f = 0.5 + 0.4 * (weighted mean of the scores), so an estimate
always lies in [0.1, 0.9]: it never claims the extremes a rating study could show. f is monotone
(non-decreasing in speed, stride, arm swing and head pitch; non-increasing in torso lean).
Cadence is recorded but not scored: speed = cadence x step length already carries it.

Known limitation: energy cues (speed, arm swing) are shared by happy and *angry* walks (Roether
et al. 2009), so a fast, stomping, arm-swinging gait is estimated friendly. Only ratings fix that.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

from fva_blender.errors import FVAError

ESTIMATOR = "fva_blender gait-feature heuristic v1"

# feature: (reference value of a typical adult walk, change that saturates the score, direction)
# speed: preferred adult walking speed ~1.3 m/s; 0.8 m/s reads as dejected, 1.8 m/s as brisk.
# stride_norm: a full stride (two steps) over hip-to-ankle leg length; ~1.45 m / 0.85 m at
#   preferred speed (the real CMU walks in ../shared/fixtures measure 1.37-2.25, median ~1.6).
# arm_swing_deg: peak-to-peak sagittal swing of the upper arm; ~30 deg typical, ~10 deg in sad walks.
# head_pitch_deg: 0 = level gaze, positive = looking up; sad walks hold the head ~15 deg down.
# torso_lean_deg: positive = leaning forward (hips -> neck); ~0-4 deg in the CMU walks, a slump ~15.
FEATURE_RAMPS: dict[str, tuple[float, float, float]] = {
    "speed_m_s": (1.3, 0.5, +1.0),
    "stride_norm": (1.65, 0.4, +1.0),
    "arm_swing_deg": (30.0, 20.0, +1.0),
    "head_pitch_deg": (0.0, 15.0, +1.0),
    "torso_lean_deg": (3.0, 10.0, -1.0),
}
# Pace and arm swing are the cues every study above reports; posture (head, torso) next; stride
# least, since longer strides also read as angry or proud (Montepare et al. 1987).
FEATURE_WEIGHTS: dict[str, float] = {
    "speed_m_s": 0.30,
    "arm_swing_deg": 0.25,
    "head_pitch_deg": 0.20,
    "torso_lean_deg": 0.15,
    "stride_norm": 0.10,
}
F_CENTRE, F_HALF_RANGE = 0.5, 0.4


def feature_score(name: str, value: float) -> float:
    """The feature's score in [-1, 1]: a clipped linear ramp, positive = reads friendlier."""
    ref, span, sign = FEATURE_RAMPS[name]
    return float(min(1.0, max(-1.0, sign * (value - ref) / span)))


def estimate_friendliness(features: Mapping[str, float]) -> tuple[float, dict]:
    """Estimated friendliness f in [0.1, 0.9] of a gait, and an explanation of how it was reached.

    features : the dict of ``fva_blender.retarget.features.gait_features`` (speed_m_s,
        stride_norm, arm_swing_deg, head_pitch_deg, torso_lean_deg; cadence_steps_s is recorded
        but not scored). Extra keys are recorded and ignored.
    Returns ``(f, explanation)``; ``explanation`` holds the method, the features used, each
    feature's score and weight, and a note that f is an estimate. ``FVAError`` if a scored feature
    is missing or not a finite number.
    """
    missing = [k for k in FEATURE_WEIGHTS if k not in features]
    if missing:
        raise FVAError(f"cannot estimate friendliness: gait features missing {', '.join(missing)}")
    values = {}
    for k in FEATURE_WEIGHTS:
        v = features[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise FVAError(f"cannot estimate friendliness: gait feature {k} = {v!r} is not a finite number")
        values[k] = float(v)
    scores = {k: feature_score(k, v) for k, v in values.items()}
    total = sum(FEATURE_WEIGHTS.values())
    combined = sum(FEATURE_WEIGHTS[k] * s for k, s in scores.items()) / total
    f = round(F_CENTRE + F_HALF_RANGE * combined, 3)   # a heuristic: more digits would be false precision
    recorded = {k: round(float(v), 4) for k, v in features.items()
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)}
    explanation = {
        "method": ESTIMATOR,
        "note": "estimated from gait features (Montepare et al. 1987; Roether et al. 2009), not measured",
        "features": recorded,
        "scores": {k: round(s, 4) for k, s in scores.items()},
        "weights": dict(FEATURE_WEIGHTS),
    }
    return float(f), explanation
