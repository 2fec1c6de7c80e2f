"""Behaviour on the canonical humanoid: gesture timing and clips, idle, layering, gaze (pure numpy).

- ``timing``: BML-like synchronisation points (start / ready / stroke / relax / end) and envelopes.
- ``gestures``: waves (closed / slight / open), folded arms, head nod and shake as ``GestureClip``.
- ``idle``: a standing idle ``CanonicalMotion`` (breathing, weight shift) to show gestures without a gait.
- ``layering``: blend clips over a gait or idle (upper body / head only; legs untouched).
- ``gaze``: Eq 6-7 eye contact with neck limits, speed limit, smoothing and line of sight
  (``visibility``: static box / circle obstacles).
- ``stimulus``: standing gesture and gaze stimuli retargeted to a rig, for ``fva render gesture``.
"""
