"""Cue scheduling: per BFSM state, the friendliness model's decision combined with the state's permissions.

For a variant with friendliness f (a state may set its own ``gait_f``), ``friendliness.model.decide``
(the decision ``fva model pick`` prints) gives the gait (Eq 5), the hand and head gesture levels
(Eq 3-4) and xi_f. A state's gesture (the mapping GE) is performed only when the model allows it
(a nod or shake needs m_head = present; a wave needs m_hand != absent, its openness is m_hand) and
the variant uses gestures; its eye contact is ``xi = xi_f and xi_BFSM`` (GA), and off for a variant
without gaze. The paper's Default agent switches gestures and eye contact off explicitly (its
f = 0.52 would allow both under Eq 4-5); the decision is recorded either way.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fva_blender.friendliness.library import GaitLibrary
from fva_blender.friendliness.model import CueDecision, HandGesture, HeadGesture, decide
from fva_blender.sim.scenario import GESTURES, Scenario, Variant


@dataclass(frozen=True)
class StateCues:
    """Per state (all tuples indexed like ``Bfsm.states``).

    decisions : the model's CueDecision for the state's f (None without a gait library).
    gait : gait name; gait_file : absolute BVH path (None without a library); speed_m_s : the gait's
    own walking speed (navigation uses it as the preferred speed, so stride and speed agree).
    gesture : GESTURES index actually performed on entering the state (0 = none); wave_openness ;
    xi : eye contact permitted (xi_f and xi_BFSM and the variant's gaze).
    """

    decisions: tuple[CueDecision | None, ...]
    gait: tuple[str, ...]
    gait_file: tuple[str | None, ...]
    speed_m_s: np.ndarray
    gesture: np.ndarray
    wave_openness: tuple[str, ...]
    xi: np.ndarray


def _gesture_allowed(kind: str, d: CueDecision | None, variant: Variant) -> bool:
    if kind == "none" or not variant.gestures:
        return False
    if d is None:
        return True
    if kind in ("nod", "shake"):
        return d.m_head == HeadGesture.PRESENT
    return d.m_hand != HandGesture.ABSENT


def state_cues(scenario: Scenario, variant: Variant, library: GaitLibrary | None,
               speed_of=None) -> StateCues:
    """The cue table for ``variant``; ``speed_of(path) -> m/s`` measures a gait file's speed.

    Without a library every state walks at the scenario's ``default_speed_m_s`` with gait "default".
    """
    decisions, gaits, files, speeds, gestures, opens, xis = [], [], [], [], [], [], []
    cache: dict[str, float] = {}
    for s in scenario.bfsm.states:
        f = variant.f if s.gait_f is None else s.gait_f
        d = decide(f, library) if library is not None else None
        path = str(library.resolve(library.get(d.gait))) if d is not None else None
        if path is not None and path not in cache:
            cache[path] = float(speed_of(Path(path))) if speed_of else scenario.simulation.default_speed_m_s
        decisions.append(d)
        gaits.append(d.gait if d else "default")
        files.append(path)
        speeds.append(cache[path] if path else scenario.simulation.default_speed_m_s)
        gestures.append(GESTURES.index(s.gesture) if _gesture_allowed(s.gesture, d, variant) else 0)
        opens.append(str(d.m_hand) if d is not None and d.m_hand != HandGesture.ABSENT else "open")
        xi_f = d.xi_f if d is not None else True
        xis.append(bool(xi_f and s.gaze and variant.gaze))
    return StateCues(tuple(decisions), tuple(gaits), tuple(files), np.array(speeds), np.array(gestures, int),
                     tuple(opens), np.array(xis, bool))


def gesture_duration_s(kind: str, openness: str = "open", fps: float = 30.0) -> float:
    """How long the behaviour library's clip of ``kind`` lasts (0 for "none")."""
    from fva_blender.behavior import gestures

    if kind == "none":
        return 0.0
    return gestures.clip(kind, openness=openness, fps=fps).timing.duration_s
