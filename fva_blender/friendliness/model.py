"""From a desired friendliness f to nonverbal cues: the paper's Eq 3-5 and the gaze combination.

One number ``f in [0, 1]`` decides the gait (Eq 5: the library gait whose f_j is nearest), the hand
gesture (Eq 3), the head gesture (Eq 4) and whether the agent seeks eye contact (Eq 5 of Section
4.3, xi_f), which a BFSM state may veto (Section 5.6: xi = xi_f and xi_BFSM). :func:`decide`
returns all of it as a :class:`CueDecision` that a stimulus records verbatim.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from enum import StrEnum

from fva_blender.errors import FVAError
from fva_blender.friendliness.library import GaitEntry, GaitLibrary, GaitLibraryError

HAND_CLOSED_ABOVE = 0.33   # Eq 3: f <= 0.33 -> no hand gesture
HAND_OPEN_FROM = 0.67      # Eq 3: f >= 0.67 -> open gestures
HEAD_FROM = 0.5            # Eq 4: f >= 0.5 -> head gestures (nod / shake)
GAZE_FROM = 0.5            # Section 4.3: f >= 0.5 -> eye contact


class FriendlinessValueError(FVAError, ValueError):
    """A friendliness value that is not a number in [0, 1]."""


class HandGesture(StrEnum):
    ABSENT = "absent"
    CLOSED = "closed"
    OPEN = "open"


class HeadGesture(StrEnum):
    ABSENT = "absent"
    PRESENT = "present"   # nod when agreeing, shake when disagreeing (the BFSM state says which)


def check_f(f: float, name: str = "f") -> float:
    """``f`` as a float if it is a real number in [0, 1], else ``FriendlinessValueError``."""
    if isinstance(f, bool):
        raise FriendlinessValueError(f"{name} must be a number in [0, 1], got {f!r}")
    try:
        value = float(f)
    except (TypeError, ValueError):
        raise FriendlinessValueError(f"{name} must be a number in [0, 1], got {f!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise FriendlinessValueError(f"{name} must be in [0, 1] (0 = not at all friendly, 1 = very friendly), "
                                     f"got {f!r}")
    return value


def hand_gesture(f: float) -> HandGesture:
    """Eq 3: absent if f <= 0.33, closed if 0.33 < f < 0.67, open if f >= 0.67.

    The paper prints the middle case as "0.33 >= f < 0.67", which contradicts the first case; we
    implement the evident intent, a partition of [0, 1] (the paper's own Table 1 writes the closed
    wave as "0.33 <= f < 0.67"; we keep f = 0.33 itself as absent, as the first case says).
    """
    f = check_f(f)
    if f <= HAND_CLOSED_ABOVE:
        return HandGesture.ABSENT
    if f < HAND_OPEN_FROM:
        return HandGesture.CLOSED
    return HandGesture.OPEN


def head_gesture(f: float) -> HeadGesture:
    """Eq 4: head gestures (nodding, shaking) present iff f >= 0.5."""
    return HeadGesture.PRESENT if check_f(f) >= HEAD_FROM else HeadGesture.ABSENT


def gaze_flag(f: float) -> bool:
    """xi_f (Section 4.3): maintain eye contact iff f >= 0.5."""
    return check_f(f) >= GAZE_FROM


def combine_gaze(xi_f: bool, xi_bfsm: bool) -> bool:
    """xi = xi_f AND xi_BFSM (Section 5.6): a BFSM state (e.g. walking away) can veto eye contact.

    Accepts bools or the integers 0/1 the paper writes; anything else is a ``TypeError``.
    """
    for name, v in (("xi_f", xi_f), ("xi_bfsm", xi_bfsm)):
        if not (isinstance(v, bool) or (isinstance(v, int) and v in (0, 1))):
            raise TypeError(f"{name} must be a bool or 0/1, got {v!r}")
    return bool(xi_f) and bool(xi_bfsm)


def pick_gait(library: GaitLibrary, f_des: float) -> tuple[GaitEntry, float]:
    """Eq 5: the gait whose f_j is nearest to ``f_des``, and |f_j - f_des|.

    Ties (equal distance to 1e-12) go to the gait whose name sorts first, so the choice does not
    depend on the library's order.
    """
    f_des = check_f(f_des, "f_des")
    if not library.entries:
        raise GaitLibraryError("the gait library is empty: nothing to pick from", path=library.path)
    best = min(library.entries, key=lambda e: (round(abs(e.f - f_des), 12), e.name))
    return best, abs(best.f - f_des)


@dataclass(frozen=True)
class CueDecision:
    """Everything the friendliness model decided for one desired friendliness.

    gait : chosen gait name; gait_f its f_j; delta_f = |gait_f - f_des|; gait_source says whether
    gait_f is from ratings or an estimate. m_hand / m_head per Eq 3-4; xi_f per Section 4.3
    (combine with the BFSM state's flag via :func:`combine_gaze`).
    """

    f_des: float
    gait: str
    gait_file: str
    gait_f: float
    gait_source: str
    delta_f: float
    m_hand: HandGesture
    m_head: HeadGesture
    xi_f: bool

    def xi(self, xi_bfsm: bool) -> bool:
        """Eye contact for a BFSM state whose own flag is ``xi_bfsm``: xi_f AND xi_BFSM."""
        return combine_gaze(self.xi_f, xi_bfsm)

    def to_dict(self) -> dict:
        """Plain JSON-able data (str enums become strings), for manifests and ``--json``."""
        d = asdict(self)
        d["m_hand"] = str(self.m_hand)
        d["m_head"] = str(self.m_head)
        d["rules"] = {"m_hand": f"absent if f <= {HAND_CLOSED_ABOVE}, closed if {HAND_CLOSED_ABOVE} < f < "
                                f"{HAND_OPEN_FROM}, open if f >= {HAND_OPEN_FROM} (Eq 3)",
                      "m_head": f"present if f >= {HEAD_FROM} (Eq 4)",
                      "xi_f": f"1 if f >= {GAZE_FROM} (Section 4.3)",
                      "gait": "nearest f_j in the gait library (Eq 5)"}
        return d


def decide(f_des: float, library: GaitLibrary) -> CueDecision:
    """Gait, hand gesture, head gesture and gaze flag for ``f_des in [0, 1]`` (Eq 3-5)."""
    f_des = check_f(f_des, "f_des")
    gait, delta = pick_gait(library, f_des)
    return CueDecision(f_des=f_des, gait=gait.name, gait_file=gait.file, gait_f=gait.f, gait_source=gait.source,
                       delta_f=delta, m_hand=hand_gesture(f_des), m_head=head_gesture(f_des),
                       xi_f=gaze_flag(f_des))
