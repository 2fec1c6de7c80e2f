"""Readable tables (and JSON documents) of ``validate`` and ``analyze`` results."""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:                      # analyze's tables must not pull in scipy.stats (slow to import)
    from fva_blender.friendliness.stats import GenderTest


def _f(x: float | None, spec: str = ".3f") -> str:
    return "n/a" if x is None or x != x else format(x, spec)


def _pred(f_pred: tuple[float, float] | None) -> str:
    if f_pred is None:
        return "-"
    lo, hi = f_pred
    if lo == hi:
        return f"{lo:.2f}"
    if lo <= 0.0:
        return f"f <= {hi:.2f}"
    if hi >= 1.0:
        return f"f >= {lo:.2f}"
    return f"{lo:.2f}..{hi:.2f}"


def _gender_line(t: GenderTest, per: str) -> str:
    if t.t is None:
        return f"gender t-test per {per}: not run ({t.note}; {t.n_female} female, {t.n_male} male)"
    return (f"gender (Welch's t-test, female - male, per {per}): t = {t.t:.3f}, p = {t.p:.3f}, "
            f"df = {t.dof:.1f} ({t.n_female} female, {t.n_male} male)")


def validation_table(v) -> str:
    """The paper's Table 2 layout plus n, the 95 % interval and the verdict."""
    w = max([len("stimulus")] + [len(r.rating_id) for r in v.rows])
    lines = [f"{v.n_responses} responses from {v.n_participants} participants on {len(v.scores)} rated agents",
             f"Cronbach's alpha (7 items) = {_f(v.alpha)}",
             _gender_line(v.gender, "response"), _gender_line(v.gender_participants, "participant"),
             f"mean unnaturalness (1-7) = {_f(v.unnatural_mean, '.2f')}", "",
             f"{'stimulus':<{w}}  {'f_pred':>11}  {'f_obtained':>10}  {'95% CI':>13}  {'n':>4}  "
             f"{'unnat':>5}  as predicted"]
    for r in v.rows:
        ci = "n/a" if r.ci95 is None else f"{r.ci95[0]:.2f}..{r.ci95[1]:.2f}"
        verdict = _verdict(r, v.tolerance)
        lines.append(f"{r.rating_id:<{w}}  {_pred(r.f_pred):>11}  {_f(r.f_obtained):>10}  {ci:>13}  "
                     f"{r.n_raters:>4}  {_f(r.unnatural_mean, '.2f'):>5}  {verdict}")
    lines.append(f"{v.n_hits} of {v.n_judged} rated agents as predicted")
    return "\n".join(lines)


def _verdict(r, tolerance: float) -> str:
    if r.f_obtained is None:
        return "not rated"
    if r.f_pred is None:
        return "no prediction"
    verdict = "yes" if r.hit else "NO"
    if r.f_pred[0] == r.f_pred[1]:
        ci = "no CI (one response)" if r.ci_covers is None else f"CI {'covers' if r.ci_covers else 'misses'}"
        verdict += f" (|diff| {'<=' if r.hit else '>'} {tolerance:g}; {ci})"
    return verdict


def validation_json(v) -> dict:
    g = (lambda t: {"t": t.t, "p": t.p, "df": t.dof, "n_female": t.n_female, "n_male": t.n_male,
                    "note": t.note})
    return {"file": v.path, "n_participants": v.n_participants, "n_responses": v.n_responses,
            "cronbach_alpha": v.alpha, "gender_test": g(v.gender), "gender_test_participants": g(v.gender_participants),
            "unnatural_mean": v.unnatural_mean, "tolerance": v.tolerance, "as_predicted": v.n_hits,
            "judged": v.n_judged, "stimuli": [r.to_dict() for r in v.rows]}


MAX_TABLE_CONDITIONS = 8


def analysis_table(results, scale: tuple[float, float]) -> str:
    """Per measure: mean (SD) per condition, improvement, Friedman chi2 and p (Tables 3-4)."""
    conds = list(dict.fromkeys(c for m in results for c in m.mean))
    a, b = results[0].baseline, results[0].treatment
    lines = [f"improvement = (mean {b} - mean {a}) / {scale[1] - scale[0]:g} (scale {scale[0]:g}..{scale[1]:g})"]
    if len(conds) > MAX_TABLE_CONDITIONS:      # a table measures x conditions wide: the compared two only
        lines.append(f"({len(conds)} conditions: showing {a} and {b}; --json has every condition)")
        conds = [a, b]
    w = max([len("measure")] + [len(m.measure) for m in results])
    head = f"{'measure':<{w}}  " + "  ".join(f"{c + ' mean (SD)':>18}" for c in conds)
    lines.append(head + f"  {'improv.':>8}  {'chi2':>7}  {'p':>6}  blocks")
    for m in results:
        cells = "  ".join(f"{_f(m.mean.get(c)) + ' (' + _f(m.sd.get(c)) + ')':>18}" if c in m.mean else f"{'-':>18}"
                          for c in conds)
        drop = f" ({m.blocks_dropped} incomplete dropped)" if m.blocks_dropped else ""
        lines.append(f"{m.measure:<{w}}  {cells}  {_f(m.improvement_pct, '.2f') + '%':>8}  {_f(m.chi2):>7}  "
                     f"{_f(m.p_value):>6}  {m.n_blocks}{drop}")
    return "\n".join(lines)


def analysis_json(file: str, scale: tuple[float, float], block: str, results) -> str:
    """``fva study analyze --json``: the header fields, then one measure per line (compact lines
    keep 100,000 measures to a fraction of a second; an indented dump takes seconds)."""
    import json

    from fva_blender.study.columns import paused_gc

    head = json.dumps({"file": file, "scale": list(scale), "block": block}, allow_nan=False)[:-1]
    encode = json.JSONEncoder(allow_nan=False).encode
    with paused_gc():                  # 100,000 small dicts: no collections while they come and go
        rows = ",\n".join([encode(m.to_dict()) for m in results])
    return f'{head}, "measures": [\n{rows}\n]}}'
