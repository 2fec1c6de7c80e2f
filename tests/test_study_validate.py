"""`fva study validate`: f_obtained vs f_pred per rated agent, study statistics, plots, bad input."""
from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from fva_blender.cli import main
from fva_blender.errors import RatingsError
from fva_blender.friendliness.ratings import parse_ratings
from fva_blender.friendliness.stats import analyse
from fva_blender.friendliness.synthetic import synthetic_ratings_csv
from fva_blender.io.manifest import read_stimulus_set
from fva_blender.study.validation import validate
from study_helpers import tiny_set

TRUE_F = {"g0": 0.1, "g1": 0.3, "g2": 0.5, "g3": 0.7, "g4": 0.9, "nodding.nod": 0.8, "nodding.none": 0.3}


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    return tiny_set(tmp_path_factory.mktemp("set"), n_single=5)


def test_f_matches_eq_1_2_and_verdicts(manifest):
    ratings = parse_ratings(synthetic_ratings_csv(TRUE_F, n_participants=40, per_participant=5, seed=4), "r.csv")
    v = validate(ratings, read_stimulus_set(manifest))
    ref = analyse(ratings).by_stimulus()
    rows = {r.rating_id: r for r in v.rows}
    assert list(rows) == ["g0", "g1", "g2", "g3", "g4", "nodding.nod", "nodding.none"]   # manifest order
    for rid, r in rows.items():
        assert r.f_obtained == pytest.approx(ref[rid].f, abs=1e-12) and r.n_raters == ref[rid].n_raters
        assert r.ci95[0] < r.f_obtained < r.ci95[1]
        scores = (np.array([x.score for x in ratings.responses if x.stimulus == rid]) - 1) / 6
        half = r.f_obtained - r.ci95[0]
        assert half == pytest.approx(2.0 * scores.std(ddof=1) / np.sqrt(scores.size), rel=0.05)   # t ~ 2
        assert r.unnatural_mean == pytest.approx(ref[rid].unnatural_mean)
    assert rows["nodding.nod"].hit and rows["nodding.none"].hit and rows["nodding.nod"].ci_covers is None
    assert rows["nodding.nod"].stimuli == ("nodding_lr", "nodding_rl")     # pooled over both L/R orders
    s = analyse(ratings)
    assert v.alpha == pytest.approx(s.alpha) and v.unnatural_mean == pytest.approx(s.unnatural_mean)
    assert v.gender.t == pytest.approx(s.gender_test.t)
    # a tighter tolerance turns near misses into misses; a range is judged by the range only
    strict = {r.rating_id: r for r in validate(ratings, read_stimulus_set(manifest), tolerance=0.0).rows}
    assert not any(strict[g].hit for g in ("g0", "g1", "g2", "g3", "g4")) and strict["nodding.nod"].hit


def test_unrated_agent_is_listed_not_judged(manifest):
    text = synthetic_ratings_csv({"g0": 0.2, "g1": 0.4}, n_participants=6, per_participant=2, seed=1)
    v = validate(parse_ratings(text), read_stimulus_set(manifest))
    rows = {r.rating_id: r for r in v.rows}
    assert rows["g4"].f_obtained is None and rows["g4"].hit is None and rows["g4"].n_raters == 0
    assert v.n_judged == 2


def test_unknown_stimulus_names_the_line(manifest):
    text = "participant,gender,stimulus,item,rating\n" + "".join(
        f"p1,female,walk_x,{it},4\n" for it in ("pleasant", "sensitive", "friendly", "helpful", "likable",
                                                "approachable", "sociable"))
    with pytest.raises(RatingsError, match=r"r.csv:2: column 'stimulus': 'walk_x' is not a rating_id"):
        validate(parse_ratings(text, "r.csv"), read_stimulus_set(manifest))


def test_cli_table_json_plots(manifest, tmp_path):
    csv = tmp_path / "ratings.csv"
    csv.write_text(synthetic_ratings_csv(TRUE_F, n_participants=30, per_participant=5, seed=2))
    runner = CliRunner()
    res = runner.invoke(main, ["study", "validate", str(csv), "--manifest", str(manifest),
                               "--plots", str(tmp_path / "plots")])
    assert res.exit_code == 0, res.output
    assert "Cronbach's alpha (7 items) = " in res.output and "as predicted" in res.output
    assert "nodding.none    f <= 0.50" in res.output
    for name in ("validation", "f_distribution"):
        for ext in ("png", "svg"):
            assert (tmp_path / "plots" / f"{name}.{ext}").stat().st_size > 1000
    doc = json.loads(runner.invoke(main, ["study", "validate", str(csv), "--manifest", str(manifest), "--json"]).output)
    assert doc["stimuli"][5]["f_pred"] == [0.5, 1.0] and doc["stimuli"][0]["f_pred"] == 0.1
    assert doc["judged"] == 7 and 0 <= doc["as_predicted"] <= 7
    csv.write_text(csv.read_text().replace(",friendly,", ",friendlyy,", 1))
    res = runner.invoke(main, ["study", "validate", str(csv), "--manifest", str(manifest)])
    assert res.exit_code == 2 and res.output.count("\n") == 1 and "column 'item': unknown item 'friendlyy'" in res.output


def _result_csv(pid: str, gender: str, stimulus: str, value: int, attention: str = "passed") -> str:
    items = ("pleasant", "sensitive", "friendly", "helpful", "likable", "approachable", "sociable", "unnatural")
    head = "participant,gender,stimulus,item,rating,age,video,side,rating_position,plays,attention,slot,rt_ms\n"
    return head + "".join(f"{pid},{gender},{stimulus},{it},{value},30,{stimulus},center,1,1,{attention},0,100\n"
                          for it in items)


def test_collect_merges_downloads_and_posts(tmp_path):
    d = tmp_path / "downloads"
    d.mkdir()
    (d / "fva-ratings-a-1.csv").write_text(_result_csv("a", "female", "g0", 5))
    (d / "fva-ratings-a-2.csv").write_text(_result_csv("a", "female", "g0", 5))         # "save again"
    (d / "fva-ratings-c-1.csv").write_text(_result_csv("c", "male", "g1", 2, attention="failed"))
    post = tmp_path / "b.json"
    post.write_text(json.dumps({"format": "fva-study-result/1", "participant": "b",
                                "ratings_csv": _result_csv("b", "male", "g0", 3), "jspsych_data": []}))
    out = tmp_path / "ratings.csv"
    runner = CliRunner()
    res = runner.invoke(main, ["study", "collect", str(d), str(post), "-o", str(out), "--exclude-failed-attention"])
    assert res.exit_code == 0, res.output
    assert "2 participants, 16 rows; skipped 1 identical copy; excluded (attention check failed): c" in res.output
    merged = parse_ratings(out.read_text())
    assert sorted({r.participant for r in merged.responses}) == ["a", "b"]
    assert out.read_text().splitlines()[0].startswith("participant,gender,stimulus,item,rating,age,video")
    (d / "fva-ratings-a-3.csv").write_text(_result_csv("a", "female", "g1", 4))         # a second, different run
    res = runner.invoke(main, ["study", "collect", str(d), "-o", str(out)])
    assert res.exit_code == 2 and "participant 'a' is also in" in res.output and res.output.count("\n") == 1
    (d / "fva-ratings-a-3.csv").write_text(_result_csv("a", "female", "g1", 9))
    res = runner.invoke(main, ["study", "collect", str(d / "fva-ratings-a-3.csv"), "-o", str(out)])
    assert res.exit_code == 2 and "fva-ratings-a-3.csv:2: column 'rating': 9 is outside" in res.output


def _pixels_near(png, hex_colour: str, tol: int = 30) -> int:
    import cv2

    img = cv2.imread(str(png))[:, :, ::-1].astype(int)
    rgb = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(img - rgb).max(axis=2) <= tol).sum())


def test_validation_plot_shows_hits_green_and_misses_red(manifest, tmp_path):
    """What the figure shows: green markers where the prediction holds, red where it does not."""
    from fva_blender.study.plots import HIT, MISS, plot_validation

    ratings = parse_ratings(synthetic_ratings_csv(TRUE_F, n_participants=30, per_participant=5, seed=2))
    lenient = validate(ratings, read_stimulus_set(manifest), tolerance=1.0)          # everything holds
    strict = validate(ratings, read_stimulus_set(manifest), tolerance=0.0)           # single values miss
    assert lenient.n_hits == 7 and strict.n_hits == 2
    png_ok = plot_validation(lenient, tmp_path / "ok")[0]
    png_bad = plot_validation(strict, tmp_path / "bad")[0]
    assert _pixels_near(png_ok, HIT) > 300 and _pixels_near(png_ok, MISS) == 0
    assert _pixels_near(png_bad, MISS) > _pixels_near(png_bad, HIT) > 0            # 5 misses, 2 hits


def test_plots_of_a_large_set_draw_the_first_agents_and_say_so(tmp_path):
    """A chart holds at most MAX_PLOTTED_AGENTS columns: a set of thousands of videos must not make a
    figure thousands of inches wide (matplotlib refuses past 2**16 px, with a traceback)."""
    from fva_blender.study.plots import MAX_PLOTTED_AGENTS

    n = MAX_PLOTTED_AGENTS + 5
    manifest = tiny_set(tmp_path / "set", n_single=n, pair=False)
    csv = tmp_path / "ratings.csv"
    csv.write_text(synthetic_ratings_csv({f"g{i}": 0.1 + 0.8 * i / (n - 1) for i in range(n)},
                                         n_participants=6, per_participant=n, seed=1))
    res = CliRunner().invoke(main, ["study", "validate", str(csv), "--manifest", str(manifest),
                                    "--plots", str(tmp_path / "plots")])
    assert res.exit_code == 0, res.output
    assert f"each chart shows the first {MAX_PLOTTED_AGENTS} of {n} agents" in res.output
    assert f"g{n - 1} " in res.output                       # the table keeps every agent
    svg = (tmp_path / "plots" / "validation.svg").read_text()
    assert f"first {MAX_PLOTTED_AGENTS} of {n} agents" in svg and f"(n=" in svg
    assert svg.count("(n=") == MAX_PLOTTED_AGENTS           # one tick label per drawn agent
    assert str(MAX_PLOTTED_AGENTS) in CliRunner().invoke(main, ["study", "validate", "--help"]).output
