"""Subject sampling: phenotypes, statures, skin tones, hair (icon.synth.subjects)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from icon.synth import subjects as S

N = 300


@pytest.fixture(scope="module")
def subjects() -> list[S.SubjectSample]:
    return [S.sample_split_subject("train", i) for i in range(N)]


def test_deterministic_and_distinct():
    a, b = S.sample_split_subject("val", 11, seed=2), S.sample_split_subject("val", 11, seed=2)
    np.testing.assert_array_equal(a.phenotype, b.phenotype)
    np.testing.assert_array_equal(a.skin_rgb, b.skin_rgb)
    assert a.hair == b.hair
    for other in (S.sample_split_subject("val", 12, seed=2),
                  S.sample_split_subject("val", 11, seed=3),
                  S.sample_split_subject("test-nfp", 11, seed=2)):
        assert not np.array_equal(a.phenotype, other.phenotype)
    with pytest.raises(ValueError, match="unknown split"):
        S.sample_split_subject("training", 0)


def test_phenotype_coverage(subjects):
    ph = np.stack([s.phenotype for s in subjects])
    assert ph.dtype == np.float32 and ph.shape == (N, 6)
    assert ph.min() >= 0.0 and ph.max() <= 1.0
    gender, age, muscle, weight = ph[:, 0], ph[:, 1], ph[:, 2], ph[:, 3]
    assert (gender < 0.25).mean() > 0.3 and (gender > 0.75).mean() > 0.3, "both genders"
    assert age.min() >= S.AGE_RANGE[0] and age.max() <= S.AGE_RANGE[1]
    assert (age < 0.6).sum() > 10, "teenagers"
    assert (age > 0.9).sum() > 10, "elderly"
    for values in (muscle, weight):
        assert values.min() < 0.1 and values.max() > 0.9, "thin to heavy, weak to strong"


def test_stature_table_matches_anny(body):
    points = [(0.0, 2 / 3, 0.5), (1.0, 2 / 3, 0.3), (0.5, 0.55, 0.7), (0.2, 0.95, 0.1)]
    ph = np.array([[g, a, 0.5, 0.5, h, 0.5] for g, a, h in points])
    measured = S.measure_stature(body, ph)
    table = [S.stature_m(g, a, h) for g, a, h in points]
    np.testing.assert_allclose(measured, table, atol=0.005)
    assert abs(S.stature_m(0.0, 2 / 3, 0.5) - 1.914) < 0.005


def test_adult_statures_span_the_range(body, subjects):
    ph = np.stack([s.phenotype for s in subjects])
    measured = S.measure_stature(body, ph)
    adult = ph[:, 1] >= 2 / 3
    lo, hi = S.ADULT_STATURE_RANGE_M
    # the table alone is off by up to ~10 cm for old, muscular, heavy bodies
    assert measured[adult].min() > lo - 0.02 and measured[adult].max() < hi + 0.12
    assert measured[adult].min() < lo + 0.05 and measured[adult].max() > hi - 0.06
    assert np.median(np.abs(measured - [s.stature_m for s in subjects])) < 0.005


def test_body_calibrated_statures(body):
    for i in range(4):
        s = S.sample_split_subject("test-fp", i, body=body)
        plain = S.sample_split_subject("test-fp", i)
        assert S.measure_stature(body, s.phenotype[None])[0] == pytest.approx(s.stature_m,
                                                                              abs=1e-4)
        # the same draws: only the height is corrected
        np.testing.assert_array_equal(np.delete(s.phenotype, 4), np.delete(plain.phenotype, 4))
        assert S.ADULT_STATURE_RANGE_M[0] * S._TEEN_STATURE_FACTOR - 0.01 < s.stature_m < \
            S.ADULT_STATURE_RANGE_M[1] + 0.01


def test_skin_tones_light_to_dark(subjects):
    luma = np.array([0.2126, 0.7152, 0.0722])
    palette = np.asarray(S.SKIN_PALETTE) @ luma
    assert np.all(np.diff(palette) < 0), "palette ordered light to dark"
    skin = np.stack([s.skin_rgb for s in subjects])
    assert skin.dtype == np.float32 and skin.min() >= 0 and skin.max() <= 1
    y = skin @ luma
    assert y.min() < 0.25 and y.max() > 0.8
    assert 0.2 < (y < np.median(palette)).mean() < 0.8, "tones evenly spread"
    assert np.all(skin[:, 0] >= skin[:, 2]), "skin is warmer than it is blue"


def test_hair(subjects):
    styles = {s.hair.style for s in subjects}
    assert styles <= set(S.HAIR_STYLES) and len(styles) >= 4
    for s in subjects:
        assert all(0 <= c <= 1 for c in s.hair.rgb)
        if s.hair.style == "bald":
            assert s.hair.length_m == 0
    mean_len = {st: np.mean([s.hair.length_m for s in subjects if s.hair.style == st])
                for st in ("short_cap", "medium", "long")}
    assert mean_len["short_cap"] < mean_len["medium"] < mean_len["long"]
    old = [np.mean(s.hair.rgb) for s in subjects if s.phenotype[1] > 0.95]
    young = [np.mean(s.hair.rgb) for s in subjects if s.phenotype[1] < 0.75]
    assert np.mean(old) > np.mean(young), "hair greys with age"


def test_manifest_round_trip(subjects):
    s = subjects[0]
    back = S.SubjectSample.from_dict(json.loads(json.dumps(s.as_dict())))
    np.testing.assert_array_equal(back.phenotype, s.phenotype)
    np.testing.assert_allclose(back.skin_rgb, s.skin_rgb)
    assert back.hair == s.hair and back.stature_m == s.stature_m
    assert set(s.as_dict()["phenotype"]) == set(S.PHENOTYPE_NAMES)
