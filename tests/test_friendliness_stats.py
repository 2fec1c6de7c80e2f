"""Eq 1-2, normalisation, Cronbach's alpha and the gender t-test against hand-computed values."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import TEST_DATA
from fva_blender.friendliness.ratings import ITEMS, parse_ratings, read_ratings
from fva_blender.friendliness.stats import analyse, cronbach_alpha, gender_test, normalise
from fva_blender.friendliness.synthetic import synthetic_ratings_csv


def test_eq1_eq2_on_tiny_fixture():
    s = analyse(read_ratings(TEST_DATA / "ratings_tiny.csv")).by_stimulus()
    a, b = s["walk_a"], s["walk_b"]
    # walk_a: p1 rated 5 on six items and 7 on friendly, p2 rated 3 everywhere.
    assert a.item_means.tolist() == [4, 4, 5, 4, 4, 4, 4]
    assert a.f_raw == pytest.approx(29 / 7)
    assert a.f == pytest.approx(11 / 21)              # (29/7 - 1) / 6
    assert (a.n_raters, a.unnatural_mean, a.n_unnatural) == (2, 3.0, 2)
    # walk_b: 7s and 6s -> 6.5 -> 5.5 / 6
    assert b.f_raw == pytest.approx(6.5) and b.f == pytest.approx(11 / 12)
    assert (b.n_raters, b.unnatural_mean, b.n_unnatural) == (2, 5.0, 1)


def test_study_level_numbers_on_tiny_fixture():
    summary = analyse(read_ratings(TEST_DATA / "ratings_tiny.csv"))
    assert (summary.n_participants, summary.n_responses) == (3, 4)
    assert summary.unnatural_mean == pytest.approx(11 / 3)
    # alpha by hand: item variances sum to 63.25/3, total-score variance is 424.75/3
    assert summary.alpha == pytest.approx(7 / 6 * (1 - 63.25 / 424.75))
    g = summary.gender_test
    assert g.t is None and (g.n_female, g.n_male) == (3, 1) and "2 female and 2 male responses" in g.note


def test_normalise_maps_scale_ends():
    assert normalise(1.0) == 0.0 and normalise(7.0) == 1.0 and normalise(4.0) == 0.5


def test_cronbach_alpha_hand_computed():
    # columns var 1 and 7/3, total (3, 5, 8) var 19/3 -> 2 * (1 - (10/3) / (19/3)) = 18/19
    assert cronbach_alpha(np.array([[1, 2], [2, 3], [3, 5]])) == pytest.approx(18 / 19)


def test_cronbach_alpha_matches_textbook_formula_on_random_data():
    rng = np.random.default_rng(7)
    latent = rng.normal(size=(200, 1))
    x = latent + rng.normal(scale=0.8, size=(200, 7))
    k = x.shape[1]
    # the equivalent "average covariance" form: k * mean_cov / (mean_var + (k - 1) * mean_cov)
    c = np.cov(x, rowvar=False)
    mean_var = np.trace(c) / k
    mean_cov = (c.sum() - np.trace(c)) / (k * (k - 1))
    expected = k * mean_cov / (mean_var + (k - 1) * mean_cov)
    assert cronbach_alpha(x) == pytest.approx(expected, rel=1e-12)
    assert 0.85 < cronbach_alpha(x) < 0.95           # 7 items loading ~0.78 each
    assert cronbach_alpha(rng.normal(size=(500, 7))) == pytest.approx(0.0, abs=0.15)  # unrelated items


def test_cronbach_alpha_undefined_cases():
    assert cronbach_alpha(np.ones((5, 7))) is None      # no variance
    assert cronbach_alpha(np.ones((1, 7))) is None      # one response
    with pytest.raises(ValueError):
        cronbach_alpha(np.ones(7))


def test_welch_t_test_hand_computed_and_sign():
    g = gender_test(read_ratings(TEST_DATA / "ratings_gender.csv"))
    # female scores 1, 2, 3 (mean 2, var 1); male 4, 6 (mean 5, var 2); other/blank excluded
    assert (g.n_female, g.n_male, g.mean_female, g.mean_male) == (3, 2, 2.0, 5.0)
    assert g.t == pytest.approx(-3 / np.sqrt(1 / 3 + 2 / 2))
    assert g.dof == pytest.approx((4 / 3) ** 2 / ((1 / 3) ** 2 / 2 + 1 ** 2 / 1))   # Welch-Satterthwaite
    assert 0.05 < g.p < 0.5


def test_welch_t_test_per_participant_hand_computed():
    def response(p, g, s, v):
        return "".join(f"{p},{g},{s},{it},{v}\n" for it in ITEMS)

    text = "participant,gender,stimulus,item,rating\n" + response("f1", "female", "s1", 1) + \
        response("f1", "female", "s2", 2) + response("f2", "female", "s1", 3) + \
        response("m1", "male", "s1", 4) + response("m1", "male", "s2", 6) + response("m2", "male", "s1", 7)
    g = gender_test(parse_ratings(text), per="participant")
    # participant means: female 1.5 and 3 (var 1.125), male 5 and 7 (var 2) -> -3.75 / sqrt(1.5625)
    assert (g.n_female, g.n_male, g.mean_female, g.mean_male) == (2, 2, 2.25, 6.0)
    assert g.t == pytest.approx(-3.0)
    assert g.dof == pytest.approx(1.5625 ** 2 / (0.5625 ** 2 + 1.0 ** 2))
    r = gender_test(parse_ratings(text))                  # per response: 3 and 3 scores
    assert (r.n_female, r.n_male) == (3, 3) and r.t != pytest.approx(g.t)
    with pytest.raises(ValueError):
        gender_test(parse_ratings(text), per="gait")


def test_synthetic_study_recovers_true_f_and_is_reproducible():
    true_f = {f"gait_{i}": v for i, v in enumerate([0.1, 0.3, 0.5, 0.7, 0.9])}
    text = synthetic_ratings_csv(true_f, n_participants=80, per_participant=5, seed=3)
    assert text == synthetic_ratings_csv(true_f, n_participants=80, per_participant=5, seed=3)
    assert text != synthetic_ratings_csv(true_f, n_participants=80, per_participant=5, seed=4)
    summary = analyse(parse_ratings(text))
    got = {s.stimulus: s.f for s in summary.stimuli}
    for name, f in true_f.items():
        assert got[name] == pytest.approx(f, abs=0.06)
    assert summary.alpha > 0.9
    assert summary.gender_test.p > 0.01          # the generator has no gender effect
    assert all(s.n_raters == 80 for s in summary.stimuli)
