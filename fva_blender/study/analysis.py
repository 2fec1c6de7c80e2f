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
from typing import NamedTuple

import numpy as np

from fva_blender.errors import StudyError
from fva_blender.study.columns import combine, paused_gc
from fva_blender.study.responses import Responses

BLOCK_COLUMNS = ("participant", "model")


@dataclass(frozen=True)
class Friedman:
    chi2: float
    p_value: float
    n_blocks: int
    k: int


def grouped_ranks(group: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Ranks 1..size of each value within its group (``group`` (N,) int, ``value`` (N,) float), ties
    given their average rank: ``scipy.stats.rankdata`` per group, for all groups in one sort."""
    n = group.size
    order = np.lexsort((value, group))
    g, v = group[order], value[order]
    idx = np.arange(n)
    new_group = np.ones(n, bool)
    new_group[1:] = g[1:] != g[:-1]
    pos = idx - np.maximum.accumulate(np.where(new_group, idx, 0))        # 0-based place in its group
    run_start = new_group.copy()
    run_start[1:] |= v[1:] != v[:-1]
    run_end = np.ones(n, bool)
    run_end[:-1] = run_start[1:]
    first = pos[np.maximum.accumulate(np.where(run_start, idx, 0))]
    last = pos[np.minimum.accumulate(np.where(run_end, idx, n - 1)[::-1])[::-1]] if n else pos
    ranks = np.empty(n)
    ranks[order] = (first + last) / 2.0 + 1.0
    return ranks


def rank_rows(x: np.ndarray) -> np.ndarray:
    """Ranks 1..k within each row of ``x`` ``(n, k)``, ties given their average rank
    (``scipy.stats.rankdata(x, axis=1)``)."""
    n, k = x.shape
    return grouped_ranks(np.repeat(np.arange(n), k), np.asarray(x, float).ravel()).reshape(n, k)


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
    chi2, p = friedman_grouped(rank_rows(x).ravel(), np.zeros(n * k, np.int64), np.tile(np.arange(k), n),
                               np.array([n]), np.array([k]))
    return Friedman(float(chi2[0]), float(p[0]), n, k)


def friedman_grouped(ranks: np.ndarray, test: np.ndarray, column: np.ndarray, n: np.ndarray,
                     k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``friedman`` for many tests at once, each an ``(n[t], k[t])`` table given as cells: the
    cells' within-block ``ranks`` (N,), their ``test`` (N,) and a ``column`` code (N,) that is
    distinct for distinct (test, condition). Returns chi2 and p, ``(T,)`` each (NaN: all ties)."""
    n_tests = n.size
    kc = k[test].astype(float)
    col, col_of = np.unique(column, return_inverse=True)
    rank_sum = np.bincount(col_of, weights=ranks, minlength=col.size)
    col_test = np.zeros(col.size, np.int64)
    col_test[col_of] = test
    sum_r2 = np.bincount(col_test, weights=rank_sum ** 2, minlength=n_tests)
    spread = np.bincount(test, weights=(ranks - (kc + 1.0) / 2.0) ** 2, minlength=n_tests)
    nf, kf = n.astype(float), k.astype(float)
    cube = nf * (kf ** 3 - kf)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = 1.0 - (cube - 12.0 * spread) / cube
        chi2 = (12.0 / (nf * kf * (kf + 1.0)) * sum_r2 - 3.0 * nf * (kf + 1.0)) / c
    chi2 = np.where(c <= 1e-12, np.nan, np.maximum(chi2, 0.0))    # rounding can give -1e-15
    p = np.array([math.nan if x != x else chi2_sf(x, int(d) - 1) for x, d in zip(chi2.tolist(), k.tolist())])
    return chi2, p


class MeasureResult(NamedTuple):
    """One measure's comparison; dicts are keyed by condition, in file order. (A NamedTuple: as
    immutable as a frozen dataclass, and built 3x faster, which matters at 100,000 measures.)"""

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
        """Plain JSON data; NaN (no test, all ties, a condition missing) becomes None."""
        d = self._asdict()
        for k in ("improvement_pct", "chi2", "p_value"):
            if d[k] != d[k]:
                d[k] = None
        return d


def _pick(names: tuple[str, ...], baseline: str | None, treatment: str | None, path: str) -> tuple[str, str]:
    for opt, v in (("--baseline", baseline), ("--treatment", treatment)):
        if v is not None and v not in names:
            raise StudyError(f"{opt} {v!r}: not a condition of the file (conditions: {', '.join(names)})", path=path)
    a = baseline or names[0]
    b = treatment or next((n for n in names if n != a), None)
    if b is None or a == b:
        raise StudyError(f"column 'condition': need two different conditions to compare, the file has "
                         f"{', '.join(names)}", path=path)
    return a, b


def analyze(r: Responses, *, block: tuple[str, ...] = BLOCK_COLUMNS, baseline: str | None = None,
            treatment: str | None = None, scale: tuple[float, float] = (1.0, 7.0)) -> list[MeasureResult]:
    """One :class:`MeasureResult` per measure (file order); see the module docstring.

    Every measure at once, in time linear in the rows: statistics per (measure, condition) pair
    that occurs, Friedman cells per (measure, block, condition), complete blocks found by counting
    cells, ranks within blocks in one sort. Nothing is sized measures x conditions.
    """
    bad = [c for c in block if c not in BLOCK_COLUMNS]
    if bad or not block:
        raise StudyError(f"--block {','.join(block)}: a block is made of participant and/or model")
    conds = r.names["condition"]
    a, b = _pick(conds, baseline, treatment, r.path)
    n_measures = len(r.names["measure"])
    stats = _pair_stats(r)
    k = np.bincount(stats["measure"], minlength=n_measures)          # conditions present per measure
    means = {c: np.full(n_measures, np.nan) for c in (a, b)}
    for c in (a, b):
        at = stats["condition"] == conds.index(c)
        means[c][stats["measure"][at]] = stats["mean"][at]
    improvement = (means[b] - means[a]) / (scale[1] - scale[0]) * 100.0
    tests = _friedman_per_measure(r, block, k)
    with paused_gc():                   # 100,000 small records: no collections while they are built
        return _results(r, stats, (a, b), improvement, tests)


def _pair_stats(r: Responses) -> dict[str, np.ndarray]:
    """n, mean, SD (ddof 1, NaN below 2) per (measure, condition) pair present, sorted by measure
    then condition code."""
    pair, of_row = np.unique(combine(r.measure, r.condition), return_index=True, return_inverse=True)[1:]
    n = np.bincount(of_row)
    mean = np.bincount(of_row, weights=r.value) / n
    dev2 = np.bincount(of_row, weights=(r.value - mean[of_row]) ** 2)
    sd = np.sqrt(np.divide(dev2, n - 1, out=np.full(n.size, np.nan), where=n > 1))
    order = np.lexsort((r.condition[pair], r.measure[pair]))
    return {"measure": r.measure[pair][order], "condition": r.condition[pair][order], "n": n[order],
            "mean": mean[order], "sd": sd[order]}


def _friedman_per_measure(r: Responses, block: tuple[str, ...], k: np.ndarray):
    """(complete blocks, dropped blocks, chi2, p) per measure; chi2/p NaN where no test runs."""
    n_measures = k.size
    blocks = combine(*(getattr(r, c) for c in block))
    cell, first, of_row = np.unique(combine(r.measure, blocks, r.condition), return_index=True,
                                    return_inverse=True)
    count = np.bincount(of_row)
    value = np.bincount(of_row, weights=r.value) / count                # each cell's mean
    measure, cond, blk = r.measure[first], r.condition[first], blocks[first]
    mb_first, mb = np.unique(combine(measure, blk), return_index=True, return_inverse=True)[1:]
    filled = np.bincount(mb)
    mb_measure = measure[mb_first]
    complete_mb = filled == k[mb_measure]
    n_blocks = np.bincount(mb_measure[complete_mb], minlength=n_measures)
    dropped = np.bincount(mb_measure[~complete_mb], minlength=n_measures)
    chi2, p = np.full(n_measures, np.nan), np.full(n_measures, np.nan)
    tested = (n_blocks >= 1) & (k >= 2)
    keep = complete_mb[mb] & tested[measure]
    if keep.any():
        t_of, t_measure = _dense(measure[keep])
        ranks = grouped_ranks(mb[keep], value[keep])
        column = combine(measure[keep], cond[keep])
        chi2[t_measure], p[t_measure] = friedman_grouped(ranks, t_of, column, n_blocks[t_measure], k[t_measure])
    return n_blocks, dropped, chi2, p, tested


def _results(r: Responses, stats: dict, pair: tuple[str, str], improvement: np.ndarray, tests) -> list[MeasureResult]:
    """The per-measure records; Python touches each (measure, condition) pair once."""
    n_blocks, dropped, chi2, p, tested = (x.tolist() for x in tests)
    conds, names = r.names["condition"], r.names["measure"]
    bounds = np.searchsorted(stats["measure"], np.arange(len(names) + 1)).tolist()
    cond = [conds[c] for c in stats["condition"].tolist()]
    mean, n = stats["mean"].tolist(), stats["n"].tolist()
    sd = [None if x != x else x for x in stats["sd"].tolist()]
    a, b = pair
    return [MeasureResult(measure=name, mean=dict(zip(cond[lo:hi], mean[lo:hi])), sd=dict(zip(cond[lo:hi], sd[lo:hi])),
                          n=dict(zip(cond[lo:hi], n[lo:hi])), baseline=a, treatment=b, improvement_pct=imp,
                          chi2=x if t else None, p_value=y if t else None, n_blocks=nb, blocks_dropped=nd)
            for name, lo, hi, imp, x, y, t, nb, nd in zip(names, bounds, bounds[1:], improvement.tolist(), chi2, p,
                                                          tested, n_blocks, dropped)]


def _dense(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(dense codes 0..T-1, the distinct values) of ``codes``."""
    values, of = np.unique(codes, return_inverse=True)
    return of, values
