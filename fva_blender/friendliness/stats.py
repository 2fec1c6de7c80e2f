"""The perception study's statistics (paper Section 4.1.4, Eq 1-2).

Per stimulus (gait) j: the item means r_{j,item} over its raters (Eq 1), their mean f_j over the
seven items (Eq 2, on the 1..7 scale), and f_j normalised to [0, 1] as (f_j - 1) / 6. Over the
whole study: Cronbach's alpha of the seven items, a male/female t-test, and the mean
unnaturalness rating.

Which t-test: Welch's two-sample t-test (``scipy.stats.ttest_ind(equal_var=False)``, two-sided)
on per-response friendliness scores (one score per participant x stimulus: the mean of its seven
items), female responses first, so t > 0 means female raters gave higher scores. The paper does not
say which test it ran; Welch's does not assume equal variances. Caveat: each participant contributes
several responses, so the responses are not independent and p is optimistic; the test is a check
for a gross gender effect, as in the paper, not a mixed model. As a robustness check the same test
is also run on per-participant means (one score per rater, independent samples, fewer of them).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats as sps

from fva_blender.friendliness.ratings import ITEMS, RATING_MAX, RATING_MIN, Ratings

LIKERT_SPAN = RATING_MAX - RATING_MIN  # 6: maps the 1..7 scale onto [0, 1]


@dataclass(frozen=True)
class StimulusResult:
    """Eq 1-2 for one stimulus.

    item_means : (7,) mean rating per item in ``ITEMS`` order, 1..7 (Eq 1).
    f_raw : mean of ``item_means``, 1..7 (Eq 2).
    f : ``f_raw`` normalised to [0, 1].
    n_raters : participants who rated the stimulus.
    unnatural_mean : mean unnaturalness rating 1..7 over those who answered, None if nobody did.
    """

    stimulus: str
    item_means: np.ndarray
    f_raw: float
    f: float
    n_raters: int
    unnatural_mean: float | None
    n_unnatural: int


@dataclass(frozen=True)
class GenderTest:
    """Welch's t-test of female vs male per-response scores; ``t``/``p`` are None if it cannot run."""

    t: float | None
    p: float | None
    dof: float | None
    n_female: int
    n_male: int
    mean_female: float | None
    mean_male: float | None
    note: str = ""


@dataclass(frozen=True)
class StudySummary:
    """The whole analysis of one ratings file."""

    path: str
    stimuli: tuple[StimulusResult, ...]
    n_participants: int
    n_responses: int
    alpha: float | None
    gender_test: GenderTest
    gender_test_participants: GenderTest
    unnatural_mean: float | None
    n_unnatural: int

    def by_stimulus(self) -> dict[str, StimulusResult]:
        return {s.stimulus: s for s in self.stimuli}


def normalise(f_raw: float | np.ndarray) -> float | np.ndarray:
    """Map a 1..7 Likert value onto [0, 1]: ``(f_raw - 1) / 6``."""
    return (f_raw - RATING_MIN) / LIKERT_SPAN


def cronbach_alpha(x: np.ndarray) -> float | None:
    """Cronbach's alpha of an ``(N, K)`` matrix: N complete responses (rows) of K items (columns).

    alpha = K / (K - 1) * (1 - sum_k var(x[:, k]) / var(sum_k x[:, k])), sample variances (ddof=1).
    None when it is undefined: fewer than 2 responses or items, or a total score with no variance.
    """
    x = np.asarray(x, float)
    if x.ndim != 2:
        raise ValueError(f"expected an (N, K) matrix, got shape {x.shape}")
    n, k = x.shape
    if n < 2 or k < 2:
        return None
    total_var = x.sum(axis=1).var(ddof=1)
    if total_var <= 0:
        return None
    return float(k / (k - 1) * (1.0 - x.var(axis=0, ddof=1).sum() / total_var))


def stimulus_result(ratings: Ratings, stimulus: str) -> StimulusResult:
    """Eq 1-2 for one stimulus of ``ratings``."""
    rows = [r for r in ratings.responses if r.stimulus == stimulus]
    if not rows:
        raise KeyError(stimulus)
    items = np.stack([r.items for r in rows]).astype(float)      # (n_k, 7)
    item_means = items.mean(axis=0)                              # Eq 1
    f_raw = float(item_means.sum() / len(ITEMS))                 # Eq 2
    unnatural = [r.unnatural for r in rows if r.unnatural is not None]
    return StimulusResult(stimulus=stimulus, item_means=item_means, f_raw=f_raw, f=float(normalise(f_raw)),
                          n_raters=len({r.participant for r in rows}),
                          unnatural_mean=float(np.mean(unnatural)) if unnatural else None,
                          n_unnatural=len(unnatural))


def _scores(ratings: Ratings, gender: str, per: str) -> np.ndarray:
    """Friendliness scores (1..7) of one gender: one per response, or one per participant (mean)."""
    rows = [r for r in ratings.responses if r.gender == gender]
    # Response.score for all rows at once (one numpy call instead of one per response)
    scores = np.stack([r.items for r in rows]).mean(axis=1) if rows else np.array([])
    if per == "response":
        return scores
    by_participant: dict[str, list[float]] = {}
    for r, score in zip(rows, scores.tolist()):
        by_participant.setdefault(r.participant, []).append(score)
    return np.array([np.mean(v) for v in by_participant.values()])


def gender_test(ratings: Ratings, per: str = "response") -> GenderTest:
    """Welch's t-test, female minus male, on friendliness scores (see the module docstring).

    per : "response" (one score per participant x stimulus, the paper-style test) or
        "participant" (each participant's mean score; independent samples).
    """
    if per not in ("response", "participant"):
        raise ValueError(f"per must be 'response' or 'participant', got {per!r}")
    female, male = _scores(ratings, "female", per), _scores(ratings, "male", per)
    means = (float(female.mean()) if female.size else None, float(male.mean()) if male.size else None)
    if female.size < 2 or male.size < 2:
        return GenderTest(None, None, None, female.size, male.size, *means,
                          note=f"needs at least 2 female and 2 male {per}s")
    if female.var(ddof=1) == 0 and male.var(ddof=1) == 0:
        return GenderTest(None, None, None, female.size, male.size, *means,
                          note="both groups have zero variance")
    res = sps.ttest_ind(female, male, equal_var=False)
    return GenderTest(float(res.statistic), float(res.pvalue), float(res.df), female.size, male.size, *means)


def analyse(ratings: Ratings) -> StudySummary:
    """Eq 1-2 per stimulus plus alpha, the gender t-test and mean unnaturalness for the study.

    Alpha pools every response of every stimulus (N x 7), as a scale's reliability is a property
    of the questionnaire, not of one gait. The study's mean unnaturalness is over all responses
    that answered it (1..7 scale, as the paper's 3.87).
    """
    unnatural = [r.unnatural for r in ratings.responses if r.unnatural is not None]
    return StudySummary(
        path=ratings.path,
        stimuli=tuple(stimulus_result(ratings, s) for s in ratings.stimuli),
        n_participants=len({r.participant for r in ratings.responses}),
        n_responses=len(ratings.responses),
        alpha=cronbach_alpha(ratings.item_matrix()),
        gender_test=gender_test(ratings),
        gender_test_participants=gender_test(ratings, per="participant"),
        unnatural_mean=float(np.mean(unnatural)) if unnatural else None,
        n_unnatural=len(unnatural))
