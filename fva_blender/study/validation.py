"""The paper's validation table (Section 4.5, Table 2): f_obtained against f_pred per rated agent.

For each agent of the manifest (its ``rating_id`` is the ``stimulus`` column of the ratings CSV):
f_obtained by Eq 1-2 ((mean of the seven item means - 1) / 6), a 95 % t-interval over its
responses, and the verdict. Every response rates all seven items, so the mean of the item means
equals the mean of the per-response scores, and the interval is the t-interval of those scores
(normalised the same way). The verdict:

- a range prediction ``[lo, hi]`` (the paper's "f >= 0.5") holds when lo <= f_obtained <= hi;
- a single value (the paper's f_low = 0.20) holds when |f_obtained - f_pred| <= ``tolerance``;
  ``ci_covers`` says separately whether the 95 % interval contains it.

Also the study-wide figures of ``friendliness.stats``: Cronbach's alpha, the gender t-tests and the
mean unnaturalness. Per-agent statistics are vectorised (bincount over response codes).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats as sps

from fva_blender.errors import RatingsError
from fva_blender.friendliness.ratings import Ratings
from fva_blender.friendliness.stats import GenderTest, cronbach_alpha, gender_test, normalise
from fva_blender.study.manifest_in import StimulusSet

DEFAULT_TOLERANCE = 0.1


@dataclass(frozen=True)
class AgentRow:
    """One row of the validation table; f values on [0, 1]."""

    rating_id: str
    stimuli: tuple[str, ...]
    description: str
    f_pred: tuple[float, float]
    f_obtained: float | None
    ci95: tuple[float, float] | None
    n_raters: int
    unnatural_mean: float | None
    hit: bool | None
    ci_covers: bool | None

    def to_dict(self) -> dict:
        lo, hi = self.f_pred
        return {"stimulus": self.rating_id, "videos": list(self.stimuli), "description": self.description,
                "f_pred": lo if lo == hi else [lo, hi], "f_obtained": self.f_obtained,
                "ci95": None if self.ci95 is None else list(self.ci95), "n_raters": self.n_raters,
                "unnatural_mean": self.unnatural_mean, "as_predicted": self.hit, "ci_covers": self.ci_covers}


@dataclass(frozen=True)
class Validation:
    path: str
    rows: tuple[AgentRow, ...]
    n_participants: int
    n_responses: int
    alpha: float | None
    gender: GenderTest
    gender_participants: GenderTest
    unnatural_mean: float | None
    tolerance: float
    scores: dict[str, np.ndarray]        # rating_id -> normalised per-response scores (for plots)

    @property
    def n_hits(self) -> int:
        return sum(1 for r in self.rows if r.hit)

    @property
    def n_judged(self) -> int:
        return sum(1 for r in self.rows if r.hit is not None)


def response_arrays(ratings: Ratings) -> tuple[np.ndarray, np.ndarray, tuple[str, ...], np.ndarray]:
    """Per-response scores ``(N,)`` (1..7), stimulus codes ``(N,)``, the stimulus names, and the
    unnaturalness ratings ``(N,)`` (NaN where not asked)."""
    names = ratings.stimuli
    index = {s: i for i, s in enumerate(names)}
    codes = np.fromiter((index[r.stimulus] for r in ratings.responses), np.int64, len(ratings.responses))
    scores = ratings.item_matrix().mean(axis=1)
    unnatural = np.fromiter((np.nan if r.unnatural is None else r.unnatural for r in ratings.responses),
                            float, len(ratings.responses))
    return scores, codes, names, unnatural


def _ci(mean: float, sd: float, n: int) -> tuple[float, float] | None:
    if n < 2:
        return None
    half = float(sps.t.ppf(0.975, n - 1) * sd / np.sqrt(n))
    return mean - half, mean + half


def _verdict(f_pred: tuple[float, float], f: float | None, ci, tol: float) -> tuple[bool | None, bool | None]:
    if f is None:
        return None, None
    lo, hi = f_pred
    if lo != hi:                       # a range: ci_covers is only defined for a single value
        return bool(lo - 1e-12 <= f <= hi + 1e-12), None
    covers = None if ci is None else bool(ci[0] <= lo <= ci[1])
    return bool(abs(f - lo) <= tol + 1e-12), covers


def _check_known(ratings: Ratings, stimuli: StimulusSet) -> None:
    known = stimuli.agents()
    for name, line in ratings.stimulus_lines.items():
        if name not in known:
            raise RatingsError(f"column 'stimulus': {name!r} is not a rating_id of {stimuli.path} "
                               f"(rated agents: {', '.join(list(known)[:8])}{', ...' if len(known) > 8 else ''})",
                               path=ratings.path, line=line)


def validate(ratings: Ratings, stimuli: StimulusSet, tolerance: float = DEFAULT_TOLERANCE) -> Validation:
    """The validation table of ``ratings`` against the predictions in ``stimuli``."""
    _check_known(ratings, stimuli)
    scores, codes, names, unnatural = response_arrays(ratings)
    k = len(names)
    n = np.bincount(codes, minlength=k)
    mean = np.bincount(codes, weights=scores, minlength=k) / n
    sd = np.sqrt(np.bincount(codes, weights=(scores - mean[codes]) ** 2, minlength=k) / np.maximum(n - 1, 1))
    asked = ~np.isnan(unnatural)
    un_n = np.bincount(codes[asked], minlength=k)
    un_s = np.bincount(codes[asked], weights=unnatural[asked], minlength=k)
    pairs = np.unique(np.stack([codes, _participant_codes(ratings)]), axis=1)
    raters = np.bincount(pairs[0], minlength=k)
    index = {s: i for i, s in enumerate(names)}
    rows, per_agent = [], {}
    shown_in = stimuli.agent_stimuli()
    for rid, agent in stimuli.agents().items():
        i = index.get(rid)
        f = None if i is None else float(normalise(mean[i]))
        ci = None if i is None else _ci(mean[i], sd[i], int(n[i]))
        ci = None if ci is None else (float(normalise(ci[0])), float(normalise(ci[1])))
        hit, covers = _verdict(agent.f_pred, f, ci, tolerance)
        rows.append(AgentRow(rating_id=rid, stimuli=tuple(s.id for s in shown_in[rid]),
                             description=agent.description, f_pred=agent.f_pred, f_obtained=f, ci95=ci,
                             n_raters=0 if i is None else int(raters[i]),
                             unnatural_mean=None if i is None or un_n[i] == 0 else float(un_s[i] / un_n[i]),
                             hit=hit, ci_covers=covers))
        if i is not None:
            per_agent[rid] = normalise(scores[codes == i])
    return Validation(path=ratings.path, rows=tuple(rows), n_participants=len({r.participant for r in ratings.responses}),
                      n_responses=len(ratings.responses), alpha=cronbach_alpha(ratings.item_matrix()),
                      gender=gender_test(ratings), gender_participants=gender_test(ratings, per="participant"),
                      unnatural_mean=float(unnatural[asked].mean()) if asked.any() else None,
                      tolerance=tolerance, scores=per_agent)


def _participant_codes(ratings: Ratings) -> np.ndarray:
    index: dict[str, int] = {}
    return np.fromiter((index.setdefault(r.participant, len(index)) for r in ratings.responses), np.int64,
                       len(ratings.responses))
