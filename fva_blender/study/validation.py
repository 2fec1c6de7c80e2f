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
from fva_blender.io.manifest import StimulusSet

DEFAULT_TOLERANCE = 0.1


@dataclass(frozen=True)
class AgentRow:
    """One row of the validation table; f values on [0, 1]."""

    rating_id: str
    stimuli: tuple[str, ...]
    description: str
    f_pred: tuple[float, float] | None      # None: nothing predicted (a skeleton study measures f)
    f_obtained: float | None
    ci95: tuple[float, float] | None
    n_raters: int
    unnatural_mean: float | None
    hit: bool | None
    ci_covers: bool | None

    def to_dict(self) -> dict:
        pred = None if self.f_pred is None else (self.f_pred[0] if self.f_pred[0] == self.f_pred[1]
                                                 else list(self.f_pred))
        return {"stimulus": self.rating_id, "videos": list(self.stimuli), "description": self.description,
                "f_pred": pred, "f_obtained": self.f_obtained,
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


def response_arrays(ratings: Ratings) -> dict[str, np.ndarray]:
    """Per response ``(N,)``: ``score`` (mean of the 7 items, 1..7), ``stimulus`` and ``participant``
    codes (first-appearance order), ``unnatural`` (NaN where not asked); ``items`` ``(N, 7)``."""
    n = len(ratings.responses)
    stim = {s: i for i, s in enumerate(ratings.stimuli)}
    people: dict[str, int] = {}
    items = ratings.item_matrix()
    return {"items": items, "score": items.mean(axis=1),
            "stimulus": np.fromiter((stim[r.stimulus] for r in ratings.responses), np.int64, n),
            "participant": np.fromiter((people.setdefault(r.participant, len(people)) for r in ratings.responses),
                                       np.int64, n),
            "unnatural": np.fromiter((np.nan if r.unnatural is None else r.unnatural for r in ratings.responses),
                                     float, n)}


def _ci(mean: float, sd: float, n: int) -> tuple[float, float] | None:
    """The 95 % t-interval of the mean score (1..7), cut to the scale: with few raters (two: t =
    12.7) the interval is wider than the scale, and f cannot leave [0, 1]."""
    if n < 2:
        return None
    half = float(sps.t.ppf(0.975, n - 1) * sd / np.sqrt(n))
    return max(1.0, mean - half), min(7.0, mean + half)


def _verdict(f_pred: tuple[float, float] | None, f: float | None, ci, tol: float) -> tuple[bool | None, bool | None]:
    if f is None or f_pred is None:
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


def _per_stimulus(x: dict[str, np.ndarray], k: int) -> dict[str, np.ndarray]:
    """Counts, mean and SD of the scores, raters and unnaturalness per stimulus code (bincount)."""
    codes, scores = x["stimulus"], x["score"]
    n = np.bincount(codes, minlength=k)
    mean = np.bincount(codes, weights=scores, minlength=k) / np.maximum(n, 1)
    sd = np.sqrt(np.bincount(codes, weights=(scores - mean[codes]) ** 2, minlength=k) / np.maximum(n - 1, 1))
    asked = ~np.isnan(x["unnatural"])
    un_n = np.bincount(codes[asked], minlength=k)
    un_s = np.bincount(codes[asked], weights=x["unnatural"][asked], minlength=k)
    pairs = np.unique(x["participant"] * k + codes)
    return {"n": n, "mean": mean, "sd": sd, "raters": np.bincount(pairs % k, minlength=k),
            "unnatural": np.divide(un_s, un_n, out=np.full(k, np.nan), where=un_n > 0)}


def _row(rid: str, agent, shown_in, st: dict, i: int | None, tolerance: float) -> AgentRow:
    f = ci = None
    if i is not None:
        f = float(normalise(st["mean"][i]))
        raw = _ci(st["mean"][i], st["sd"][i], int(st["n"][i]))
        ci = None if raw is None else (float(normalise(raw[0])), float(normalise(raw[1])))
    hit, covers = _verdict(agent.f_pred, f, ci, tolerance)
    unnat = None if i is None or np.isnan(st["unnatural"][i]) else float(st["unnatural"][i])
    return AgentRow(rating_id=rid, stimuli=tuple(s.id for s in shown_in), description=agent.description,
                    f_pred=agent.f_pred, f_obtained=f, ci95=ci, n_raters=0 if i is None else int(st["raters"][i]),
                    unnatural_mean=unnat, hit=hit, ci_covers=covers)


def validate(ratings: Ratings, stimuli: StimulusSet, tolerance: float = DEFAULT_TOLERANCE) -> Validation:
    """The validation table of ``ratings`` against the predictions in ``stimuli``."""
    _check_known(ratings, stimuli)
    x = response_arrays(ratings)
    names = ratings.stimuli
    st = _per_stimulus(x, len(names))
    index = {s: i for i, s in enumerate(names)}
    shown_in = stimuli.agent_stimuli()
    rows = tuple(_row(rid, agent, shown_in[rid], st, index.get(rid), tolerance)
                 for rid, agent in stimuli.agents().items())
    order = np.argsort(x["stimulus"], kind="stable")
    bounds = np.searchsorted(x["stimulus"][order], np.arange(len(names) + 1))
    scores = {s: normalise(x["score"][order[bounds[i]:bounds[i + 1]]]) for s, i in index.items()}
    asked = ~np.isnan(x["unnatural"])
    return Validation(path=ratings.path, rows=rows, n_participants=int(x["participant"].max()) + 1,
                      n_responses=len(ratings.responses), alpha=cronbach_alpha(x["items"]),
                      gender=gender_test(ratings), gender_participants=gender_test(ratings, per="participant"),
                      unnatural_mean=float(x["unnatural"][asked].mean()) if asked.any() else None,
                      tolerance=tolerance, scores=scores)
