"""Comparing agents as in the paper's AR study (Section 6, Tables 3-4): means, SDs, improvement, Friedman.

Per measure (friendliness, awareness, social_presence, ...):

- mean and SD (ddof = 1) of the values of each condition;
- improvement = (mean_B - mean_A) / (scale_max - scale_min) in percent, A the baseline condition
  and B the treatment: the paper's 5.71 % is (5.050 - 4.707) / 6;
- the Friedman test over blocks (default block: participant x model; each block's values of one
  condition are averaged if the block has several), with the tie correction, chi2 and p from the
  chi-squared distribution with k - 1 degrees of freedom. Blocks lacking a condition are dropped
  and counted.

``scipy.stats.friedmanchisquare`` refuses two conditions, which is exactly the paper's design, so
:func:`friedman` implements the standard formula. All of it is vectorised over rows (bincount,
ranking along an axis), so 100,000 rows take milliseconds. It needs only numpy and ``math``:
importing ``scipy.stats`` alone takes longer than the whole analysis (tests compare the ranks and
the chi-squared tail with scipy's).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fva_blender.errors import StudyError
from fva_blender.study.responses import Responses

BLOCK_COLUMNS = ("participant", "model")


@dataclass(frozen=True)
class Friedman:
    chi2: float
    p_value: float
    n_blocks: int
    k: int


def rank_rows(x: np.ndarray) -> np.ndarray:
    """Ranks 1..k within each row of ``x`` ``(n, k)``, ties given their average rank
    (``scipy.stats.rankdata(x, axis=1)``)."""
    n, k = x.shape
    order = np.argsort(x, axis=1, kind="stable")
    xs = np.take_along_axis(x, order, axis=1)
    pos = np.broadcast_to(np.arange(k), (n, k))
    starts = np.ones((n, k), bool)
    starts[:, 1:] = xs[:, 1:] != xs[:, :-1]
    ends = np.ones((n, k), bool)
    ends[:, :-1] = starts[:, 1:]
    first = np.maximum.accumulate(np.where(starts, pos, 0), axis=1)
    last = np.minimum.accumulate(np.where(ends, pos, k - 1)[:, ::-1], axis=1)[:, ::-1]
    ranks = np.empty((n, k))
    np.put_along_axis(ranks, order, (first + last) / 2.0 + 1.0, axis=1)
    return ranks


def chi2_sf(x: float, dof: int) -> float:
    """P(X >= x) for X chi-squared with integer ``dof`` >= 1: the regularised upper incomplete gamma
    Q(dof/2, x/2) by its finite series (``scipy.stats.chi2.sf``)."""
    if x <= 0:
        return 1.0
    h = x / 2.0
    if dof % 2 == 0:
        terms = [i * math.log(h) - math.lgamma(i + 1) for i in range(dof // 2)]
        p = 0.0
    else:
        terms = [(i - 0.5) * math.log(h) - math.lgamma(i + 0.5) for i in range(1, dof // 2 + 1)]
        p = math.erfc(math.sqrt(h))
    return min(1.0, p + sum(math.exp(t - h) for t in terms))


def friedman(x: np.ndarray) -> Friedman:
    """Friedman's test of ``x`` ``(n_blocks, k)``: rows are blocks, columns conditions.

    Ranks within each block (average ranks for ties), R_j the rank sum of condition j:
    chi2 = [12 / (n k (k + 1)) sum_j R_j^2 - 3 n (k + 1)] / C,
    C = 1 - sum_blocks sum_ties (t^3 - t) / (n (k^3 - k)).
    The tie term of a block comes from its average ranks: sum (t^3 - t) = k^3 - k - 12 sum_j
    (r_j - (k + 1) / 2)^2. For k = 2 this is (wins - losses)^2 / (wins + losses), ties dropped.
    chi2 and p are NaN when every block is all ties (C = 0).
    """
    x = np.asarray(x, float)
    if x.ndim != 2 or x.shape[1] < 2 or x.shape[0] < 1:
        raise ValueError(f"expected (n_blocks >= 1, k >= 2) values, got shape {x.shape}")
    n, k = x.shape
    ranks = rank_rows(x)
    rank_sums = ranks.sum(axis=0)
    ties = (k ** 3 - k) - 12.0 * ((ranks - (k + 1) / 2.0) ** 2).sum(axis=1)
    c = 1.0 - ties.sum() / (n * (k ** 3 - k))
    if c <= 1e-12:
        return Friedman(float("nan"), float("nan"), n, k)
    chi2 = (12.0 / (n * k * (k + 1)) * (rank_sums ** 2).sum() - 3.0 * n * (k + 1)) / c
    chi2 = max(float(chi2), 0.0)           # rounding can give -1e-15 for identical rank sums
    return Friedman(chi2, chi2_sf(chi2, k - 1), n, k)


@dataclass(frozen=True)
class MeasureResult:
    """One measure's comparison; dicts are keyed by condition, in file order."""

    measure: str
    mean: dict[str, float]
    sd: dict[str, float | None]
    n: dict[str, int]
    baseline: str
    treatment: str
    improvement_pct: float
    chi2: float | None
    p_value: float | None
    n_blocks: int
    blocks_dropped: int

    def to_dict(self) -> dict:
        nan = (lambda v: None if v is None or v != v else v)
        return {"measure": self.measure, "mean": self.mean, "sd": self.sd, "n": self.n,
                "baseline": self.baseline, "treatment": self.treatment,
                "improvement_pct": nan(self.improvement_pct), "chi2": nan(self.chi2), "p_value": nan(self.p_value),
                "n_blocks": self.n_blocks, "blocks_dropped": self.blocks_dropped}


def _block_codes(r: Responses, block: tuple[str, ...], rows: np.ndarray) -> np.ndarray:
    code = np.zeros(rows.size, dtype=np.int64)
    for c in block:
        code = code * len(r.names[c]) + getattr(r, c)[rows]
    return np.unique(code, return_inverse=True)[1]


def block_matrix(r: Responses, rows: np.ndarray, block: tuple[str, ...]) -> tuple[np.ndarray, int]:
    """``(complete blocks, k)`` mean value per block and condition for ``rows``, and blocks dropped."""
    k = len(r.names["condition"])
    b = _block_codes(r, block, rows)
    n_b = int(b.max()) + 1 if b.size else 0
    cell = b * k + r.condition[rows]
    total = np.bincount(cell, weights=r.value[rows], minlength=n_b * k).reshape(n_b, k)
    count = np.bincount(cell, minlength=n_b * k).reshape(n_b, k)
    present = count.sum(axis=0) > 0                      # conditions this measure has at all
    complete = (count[:, present] > 0).all(axis=1)
    return total[complete][:, present] / count[complete][:, present], int((~complete).sum())


def _condition_stats(r: Responses, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    k = len(r.names["condition"])
    c, v = r.condition[rows], r.value[rows]
    n = np.bincount(c, minlength=k)
    s1 = np.bincount(c, weights=v, minlength=k)
    mean = np.divide(s1, n, out=np.full(k, np.nan), where=n > 0)
    dev2 = np.bincount(c, weights=(v - mean[c]) ** 2, minlength=k)
    sd = np.sqrt(np.divide(dev2, n - 1, out=np.full(k, np.nan), where=n > 1))
    return mean, sd, n


def _pick(names: tuple[str, ...], baseline: str | None, treatment: str | None) -> tuple[str, str]:
    for opt, v in (("--baseline", baseline), ("--treatment", treatment)):
        if v is not None and v not in names:
            raise StudyError(f"{opt} {v!r}: not a condition of the file (conditions: {', '.join(names)})")
    a = baseline or names[0]
    b = treatment or next((n for n in names if n != a), None)
    if b is None or a == b:
        raise StudyError(f"need two different conditions to compare, the file has {', '.join(names)}")
    return a, b


def analyze(r: Responses, *, block: tuple[str, ...] = BLOCK_COLUMNS, baseline: str | None = None,
            treatment: str | None = None, scale: tuple[float, float] = (1.0, 7.0)) -> list[MeasureResult]:
    """One :class:`MeasureResult` per measure (file order); see the module docstring."""
    bad = [c for c in block if c not in BLOCK_COLUMNS]
    if bad or not block:
        raise StudyError(f"--block {','.join(block)}: a block is made of participant and/or model")
    conds = r.names["condition"]
    a, b = _pick(conds, baseline, treatment)
    ia, ib = conds.index(a), conds.index(b)
    order = np.argsort(r.measure, kind="stable")
    bounds = np.searchsorted(r.measure[order], np.arange(len(r.names["measure"]) + 1))
    out = []
    for m, name in enumerate(r.names["measure"]):
        rows = order[bounds[m]:bounds[m + 1]]
        mean, sd, n = _condition_stats(r, rows)
        has = n > 0
        x, dropped = block_matrix(r, rows, block)
        test = friedman(x) if x.shape[0] >= 1 and x.shape[1] >= 2 else None
        out.append(MeasureResult(
            measure=name, mean={conds[j]: float(mean[j]) for j in range(len(conds)) if has[j]},
            sd={conds[j]: (None if np.isnan(sd[j]) else float(sd[j])) for j in range(len(conds)) if has[j]},
            n={conds[j]: int(n[j]) for j in range(len(conds)) if has[j]}, baseline=a, treatment=b,
            improvement_pct=float((mean[ib] - mean[ia]) / (scale[1] - scale[0]) * 100.0),
            chi2=None if test is None else test.chi2, p_value=None if test is None else test.p_value,
            n_blocks=int(x.shape[0]), blocks_dropped=dropped))
    return out
