"""Frame masks and their runs: the primitive the foot-contact detectors share.

``contacts`` (foot slide measured on any motion) and ``footskate_contacts`` (the cleanup's stance
detection) both turn per-frame masks into frame ranges; this module sits below both.
"""
from __future__ import annotations

import numpy as np

SIDES = ("left", "right")


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[(start, stop)) index ranges where ``mask (F,)`` is True."""
    padded = np.zeros(len(mask) + 2, bool)
    padded[1:-1] = mask
    edges = (padded[1:] != padded[:-1]).nonzero()[0].tolist()
    return list(zip(edges[::2], edges[1::2]))
