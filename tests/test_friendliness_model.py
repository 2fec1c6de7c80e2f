"""Eq 3-5 and the gaze combination: every threshold at and around its boundary."""
from __future__ import annotations

import json
import time

import pytest

from fva_blender.errors import FVAError
from fva_blender.friendliness.library import GaitEntry, GaitLibrary, GaitLibraryError
from fva_blender.friendliness.model import (CueDecision, FriendlinessValueError, HandGesture, HeadGesture,
                                            check_f, combine_gaze, decide, gaze_flag, hand_gesture,
                                            head_gesture, pick_gait)


def _lib(**fs: float) -> GaitLibrary:
    return GaitLibrary(entries=tuple(GaitEntry(n, f"{n}.bvh", f, 0, "estimate") for n, f in fs.items()))


@pytest.mark.parametrize("f, expected", [
    (0.0, "absent"), (0.3299, "absent"), (0.33, "absent"), (0.3301, "closed"), (0.5, "closed"),
    (0.6699, "closed"), (0.67, "open"), (0.6701, "open"), (1.0, "open")])
def test_hand_gesture_eq3(f, expected):
    assert hand_gesture(f) == expected and isinstance(hand_gesture(f), HandGesture)


@pytest.mark.parametrize("f, present", [(0.0, False), (0.33, False), (0.4999, False), (0.5, True),
                                        (0.5001, True), (0.67, True), (1.0, True)])
def test_head_gesture_eq4_and_gaze_flag(f, present):
    assert head_gesture(f) == (HeadGesture.PRESENT if present else HeadGesture.ABSENT)
    assert gaze_flag(f) is present


@pytest.mark.parametrize("bad", [-0.0001, 1.0001, float("nan"), float("inf"), "high", None, True])
def test_f_outside_unit_interval_is_a_clear_error(bad):
    for fn in (hand_gesture, head_gesture, gaze_flag, check_f):
        with pytest.raises(FriendlinessValueError, match=r"\[0, 1\]"):
            fn(bad)
    assert issubclass(FriendlinessValueError, FVAError) and issubclass(FriendlinessValueError, ValueError)


def test_combine_gaze_is_and():
    assert [combine_gaze(a, b) for a, b in ((1, 1), (1, 0), (0, 1), (0, 0))] == [True, False, False, False]
    assert combine_gaze(True, True) is True
    with pytest.raises(TypeError):
        combine_gaze(2, 1)
    with pytest.raises(TypeError):
        combine_gaze(True, "yes")


def test_pick_gait_eq5_nearest_and_delta():
    lib = _lib(sad=0.2, neutral=0.52, happy=0.85)
    for f_des, name in ((0.0, "sad"), (0.35, "sad"), (0.37, "neutral"), (0.68, "neutral"), (0.69, "happy"),
                        (1.0, "happy")):
        gait, delta = pick_gait(lib, f_des)
        assert gait.name == name and delta == pytest.approx(abs(gait.f - f_des))


def test_pick_gait_ties_go_to_first_name_regardless_of_order():
    a = _lib(b_walk=0.4, a_walk=0.6)
    b = _lib(a_walk=0.6, b_walk=0.4)
    assert pick_gait(a, 0.5)[0].name == pick_gait(b, 0.5)[0].name == "a_walk"


def test_pick_gait_empty_library():
    with pytest.raises(GaitLibraryError, match="empty"):
        pick_gait(GaitLibrary(entries=()), 0.5)


@pytest.mark.parametrize("f, hand, head, xi", [(0.2, "absent", "absent", False), (0.5, "closed", "present", True),
                                               (0.9, "open", "present", True)])
def test_decide_paper_validation_levels(f, hand, head, xi):
    # the paper's web-study agents: f_low = 0.2, f_medium = 0.5, f_high = 0.9
    d = decide(f, _lib(sad=0.2, neutral=0.52, happy=0.85))
    assert (d.m_hand, d.m_head, d.xi_f) == (hand, head, xi)
    assert d.gait == {0.2: "sad", 0.5: "neutral", 0.9: "happy"}[f]
    assert d.gait_source == "estimate"


def test_decision_is_frozen_and_serialisable():
    d = decide(0.7, _lib(neutral=0.52, happy=0.85))
    with pytest.raises(AttributeError):
        d.gait = "x"
    data = json.loads(json.dumps(d.to_dict()))
    assert data["m_hand"] == "open" and data["m_head"] == "present" and data["xi_f"] is True
    assert data["gait"] == "happy" and data["delta_f"] == pytest.approx(0.15) and data["f_des"] == 0.7
    assert "Eq 3" in data["rules"]["m_hand"]
    assert isinstance(d, CueDecision)
    assert d.xi(True) is True and d.xi(False) is False
    assert decide(0.4, _lib(neutral=0.52)).xi(True) is False


def test_decide_is_fast():
    lib = _lib(**{f"g{i}": i / 49 for i in range(49)})       # the paper's 49 gaits
    n = 2000
    t0 = time.perf_counter()
    for i in range(n):
        decide(i / (n - 1), lib)
    per_call_s = (time.perf_counter() - t0) / n
    assert per_call_s < 1e-3    # far below a frame's render time; measured ~20 us
