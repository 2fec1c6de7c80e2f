"""`fva study analyze`: the Friedman test (vs scipy, vs the k = 2 closed form), means, improvement, errors."""
from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings, strategies as st
from scipy import stats

from fva_blender.cli import main
from fva_blender.errors import StudyError
from fva_blender.study.analysis import analyze, friedman
from fva_blender.study.responses import parse_responses

HEADER = "participant,model,condition,measure,value\n"


@settings(max_examples=60, derandomize=True, deadline=None)
@given(n=st.integers(2, 25), k=st.integers(3, 6), levels=st.integers(2, 7), seed=st.integers(0, 10 ** 6))
def test_friedman_matches_scipy_for_three_or_more(n, k, levels, seed):
    x = np.random.default_rng(seed).integers(1, levels + 1, size=(n, k)).astype(float)   # many ties
    if np.all(x == x[:, :1]):
        return                                                 # scipy divides by zero here
    ours, ref = friedman(x), stats.friedmanchisquare(*x.T)
    assert ours.chi2 == pytest.approx(ref.statistic, rel=1e-9, abs=1e-12)
    assert ours.p_value == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-12)


@settings(max_examples=60, derandomize=True, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 10 ** 6))
def test_friedman_two_conditions_is_wins_minus_losses(n, seed):
    x = np.random.default_rng(seed).integers(1, 5, size=(n, 2)).astype(float)
    wins, losses = int((x[:, 1] > x[:, 0]).sum()), int((x[:, 1] < x[:, 0]).sum())
    res = friedman(x)
    if wins + losses == 0:
        assert np.isnan(res.chi2)
        return
    assert res.chi2 == pytest.approx((wins - losses) ** 2 / (wins + losses), abs=1e-9)
    assert res.p_value == pytest.approx(stats.chi2.sf((wins - losses) ** 2 / (wins + losses), 1))


def test_paper_friendliness_row():
    """12 of 16 blocks prefer FVA, 4 the Default: chi2 = (12 - 4)^2 / 16 = 4.000, p = 0.046 (Table 4);
    means 4.707 and 5.050 on a 1..7 scale give the paper's 5.71 % improvement."""
    rows = []
    d = np.array([4.0, 4.5, 5.0, 4.0, 5.5, 4.5, 4.0, 5.0, 5.5, 4.5, 5.0, 4.0, 4.5, 5.0, 4.5, 4.3])
    f = d.copy()
    f[:12] += 1.0
    f[12:] -= 1.0
    f += (5.050 - f.mean())
    d += (4.707 - d.mean())
    for i in range(16):
        p, model = f"p{i // 2:02d}", ("John", "Ryan")[i % 2]
        rows += [f"{p},{model},Default,friendliness,{d[i]!r}", f"{p},{model},FVA,friendliness,{f[i]!r}"]
    (res,) = analyze(parse_responses(HEADER + "\n".join(rows)))
    assert res.mean == {"Default": pytest.approx(4.707), "FVA": pytest.approx(5.050)}
    assert res.improvement_pct == pytest.approx(5.7167, abs=1e-3)
    assert res.chi2 == pytest.approx(4.0) and round(res.p_value, 3) == 0.046 and res.n_blocks == 16
    assert res.sd["Default"] == pytest.approx(np.std(d, ddof=1))


def test_blocks_and_dropped_incomplete():
    text = HEADER + "\n".join([
        "a,M1,A,m,3", "a,M1,B,m,5", "a,M2,A,m,4", "a,M2,B,m,2",
        "b,M1,A,m,2", "b,M1,B,m,6",
        "c,M1,A,m,4",                                   # block without B: dropped
    ])
    r = parse_responses(text)
    (pm,) = analyze(r)
    assert (pm.n_blocks, pm.blocks_dropped) == (3, 1) and pm.chi2 == pytest.approx((2 - 1) ** 2 / 3)
    (p,) = analyze(r, block=("participant",))           # a: A 3.5 vs B 3.5 (tie), b: win
    assert (p.n_blocks, p.blocks_dropped) == (2, 1) and p.chi2 == pytest.approx(1.0)
    assert p.mean == {"A": pytest.approx(13 / 4), "B": pytest.approx(13 / 3)}
    (swap,) = analyze(r, baseline="B", treatment="A")
    assert swap.improvement_pct == pytest.approx(-pm.improvement_pct)


@pytest.mark.parametrize("body, line, message", [
    ("a,M,A,m,3\na,M,B,m,x\n", 3, "column 'value': 'x' is not a number"),
    ("a,M,A,m,3\n\na,M,B,m,9\n", 4, "column 'value': 9 is outside the scale 1..7"),
    ("a,M,A,m,3\na,,B,m,4\n", 3, "column 'model' is empty"),
    ("a,M,A,m,3\na,M,B,m,4\na,M,A,m,5\n", 4, "duplicate response: participant 'a', model 'M', condition 'A', "
                                             "measure 'm' already has a value on line 2"),
    ("a,M,A,m\n", 2, "row has 4 cells"),
])
def test_bad_rows_name_line_and_column(body, line, message):
    with pytest.raises(StudyError) as exc:
        parse_responses(HEADER + body, "r.csv")
    assert exc.value.line == line and message in str(exc.value) and str(exc.value).startswith(f"r.csv:{line}: ")


def test_bad_header():
    with pytest.raises(StudyError, match="r.csv:1: missing column.s. condition"):
        parse_responses("participant,model,measure,value\na,M,m,3\n", "r.csv")


def test_cli_json_table_plots_and_errors(tmp_path):
    rng = np.random.default_rng(0)
    rows = [HEADER.strip()]
    for p in range(12):
        for model in ("John", "Ryan"):
            for m in ("friendliness", "social_presence", "engagement"):
                base = rng.uniform(3, 5)
                rows += [f"p{p},{model},Default,{m},{base:.3f}", f"p{p},{model},FVA,{m},{min(7, base + 0.4):.3f}"]
    csv = tmp_path / "ar.csv"
    csv.write_text("\n".join(rows) + "\n")
    runner = CliRunner()
    res = runner.invoke(main, ["study", "analyze", str(csv), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    for m in doc["measures"]:
        assert {"measure", "mean", "sd", "improvement_pct", "chi2", "p_value"} <= set(m)
        assert m["chi2"] == pytest.approx(24.0) and m["n_blocks"] == 24          # FVA wins every block
    res = runner.invoke(main, ["study", "analyze", str(csv), "--plots", str(tmp_path / "plots")])
    assert res.exit_code == 0 and "social_presence" in res.output and "24.000" in res.output
    for ext in ("png", "svg"):
        assert (tmp_path / "plots" / f"measures.{ext}").stat().st_size > 1000
    csv.write_text(HEADER + "a,M,A,m,3\na,M,B,m,oops\n")
    res = runner.invoke(main, ["study", "analyze", str(csv)])
    assert res.exit_code == 2 and res.output.strip().count("\n") == 0
    assert f"{csv}:3: column 'value': 'oops' is not a number" in res.output
    res = runner.invoke(main, ["study", "analyze", str(tmp_path / "nope.csv")])
    assert res.exit_code == 2 and "responses file not found" in res.output


def test_blank_rows_spaces_and_quotes_are_read_like_the_ratings_reader():
    plain = parse_responses(HEADER + "a,M,A,m,3\na,M,B,m,4\n")
    messy = parse_responses(" Participant ,MODEL,condition,measure,value,note\n\n a ,M, A ,m, 3 ,x\n,,,,,\n"
                            '"a","M","B","m","4","y"\n')
    assert messy.names == plain.names and np.array_equal(messy.value, plain.value)
    with pytest.raises(StudyError, match=r"r.csv:5: column 'condition' is empty"):
        parse_responses(HEADER + 'a,M,A,m,3\n\n,,,,\n"a","M","","m","4"\n', "r.csv")


@settings(max_examples=60, derandomize=True, deadline=None)
@given(n=st.integers(1, 20), k=st.integers(1, 8), levels=st.integers(1, 6), seed=st.integers(0, 10 ** 6))
def test_rank_rows_matches_scipy(n, k, levels, seed):
    from fva_blender.study.analysis import rank_rows

    x = np.random.default_rng(seed).integers(0, levels, size=(n, k)).astype(float)
    assert np.array_equal(rank_rows(x), stats.rankdata(x, axis=1))


@pytest.mark.parametrize("dof", list(range(1, 13)) + [25, 48])
def test_chi2_sf_matches_scipy(dof):
    from fva_blender.study.analysis import chi2_sf

    for x in (0.0, 1e-6, 0.3, 1.0, 3.841, 4.0, 6.125, 10.0, 30.0, 80.0, 300.0):
        assert chi2_sf(x, dof) == pytest.approx(stats.chi2.sf(x, dof), rel=1e-9, abs=1e-300)


def test_plots_of_many_measures_and_conditions_draw_the_first_and_say_so(tmp_path):
    """The wide layout of ../shared/fuzz_repro/study/make_responses_wide.py (a measure per row, many
    conditions) with --plots: the chart keeps its first measures and conditions, the table all."""
    from fva_blender.study.plots import MAX_PLOTTED_CONDITIONS, MAX_PLOTTED_MEASURES

    rows, k = 3 * MAX_PLOTTED_MEASURES, 2 * MAX_PLOTTED_CONDITIONS
    csv = tmp_path / "wide.csv"
    csv.write_text(HEADER + "".join(f"p{i},M,C{i % k},m{i},{1 + i % 7}\n" for i in range(rows)))
    runner = CliRunner()
    res = runner.invoke(main, ["study", "analyze", str(csv), "--plots", str(tmp_path / "plots")])
    assert res.exit_code == 0, res.output
    assert (f"the chart shows the first {MAX_PLOTTED_MEASURES} of {rows} measures and the first "
            f"{MAX_PLOTTED_CONDITIONS} of {k} conditions") in res.output
    assert f"m{rows - 1} " in res.output                       # the table keeps every measure
    svg = (tmp_path / "plots" / "measures.svg").read_text()
    assert f"first {MAX_PLOTTED_MEASURES} of {rows} measures, first {MAX_PLOTTED_CONDITIONS} of {k} conditions" in svg
    helptext = " ".join(runner.invoke(main, ["study", "analyze", "--help"]).output.split())
    assert f"{MAX_PLOTTED_MEASURES} measures and {MAX_PLOTTED_CONDITIONS} conditions" in helptext
