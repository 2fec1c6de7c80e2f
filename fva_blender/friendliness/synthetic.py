"""A SYNTHETIC ratings study, for tests and demos only: random numbers, not anyone's perception.

The generative model is a simple latent-trait one, so that the analysis has something to recover:
response (participant k, stimulus j) has a latent level ``1 + 6 f_j + b_k + e_kj`` on the 1..7
scale (b_k a participant bias, e_kj response noise); each of the seven items is that level plus
item noise, rounded and clipped to 1..7. Participants see a random subset of stimuli, as in the
paper (10 of 49 gaits each). Every file written says SYNTHETIC in its participant ids.
"""
from __future__ import annotations

import csv
import io
from collections.abc import Mapping

import numpy as np

from fva_blender.friendliness.ratings import COLUMNS, ITEMS, UNNATURAL_ITEM


def synthetic_ratings_csv(true_f: Mapping[str, float], *, n_participants: int = 30, per_participant: int = 10,
                          seed: int = 0, bias_sd: float = 0.4, response_sd: float = 0.4, item_sd: float = 0.5,
                          unnatural: bool = True) -> str:
    """CSV text of a synthetic study over stimuli ``true_f`` ({stimulus: f in [0, 1]}).

    Uses its own ``numpy.random.default_rng(seed)``; the same arguments give the same text.
    Genders alternate female/male, with every fifth participant ``other``.
    """
    rng = np.random.default_rng(seed)
    stimuli = list(true_f)
    per = min(per_participant, len(stimuli))
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(COLUMNS)
    for k in range(n_participants):
        pid = f"synthetic-{k:03d}"
        gender = "other" if k % 5 == 4 else ("female" if k % 2 == 0 else "male")
        bias = rng.normal(0.0, bias_sd)
        for j in rng.permutation(len(stimuli))[:per]:
            level = 1.0 + 6.0 * float(true_f[stimuli[j]]) + bias + rng.normal(0.0, response_sd)
            ratings = np.clip(np.rint(level + rng.normal(0.0, item_sd, len(ITEMS))), 1, 7).astype(int)
            for item, r in zip(ITEMS, ratings):
                w.writerow((pid, gender, stimuli[j], item, int(r)))
            if unnatural:
                w.writerow((pid, gender, stimuli[j], UNNATURAL_ITEM, int(rng.integers(2, 6))))
    return out.getvalue()
