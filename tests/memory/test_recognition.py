"""Recognising a named object among candidates by its look against the taught exemplars (and its sizes)."""

from __future__ import annotations

import numpy as np
import pytest

from tograsp.core.errors import ConfigError, InputError
from tograsp.memory.recognition import RecognitionConfig, recognise_target


def _unit(*rows):
    v = np.asarray(rows, float)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


EXEMPLARS = _unit([1, 0, 0], [0.9, 0.1, 0], [0, 1, 0], [0, 0, 1])
NAMES = ("hammer", "hammer", "knife", "spoon")


def test_the_target_is_the_candidate_most_like_its_exemplars_against_every_taught_name():
    candidates = _unit([0.1, 1, 0], [1, 0.2, 0], [0.6, 0.1, 0.8])
    found = recognise_target(candidates, EXEMPLARS, NAMES, "hammer")
    assert found.labels == ("knife", "hammer", "spoon")
    assert found.chosen == 1 and found.exemplar == 1  # the second hammer exemplar is the nearer one
    assert "candidate 2" in found.reason and "look" in found.reason
    assert found.probabilities.sum() == pytest.approx(1.0)
    # the third candidate is fairly hammer-like (0.6) but more spoon-like: it counts little as the hammer
    assert found.target_similarity[2] > 0.55 and found.probabilities[2] < 0.01


def test_looking_like_another_taught_name_counts_against_a_candidate():
    # the first candidate is nearer to a hammer exemplar than the second, but nearer still to the knife's
    candidates = _unit([0.6, 0.8, 0, 0], [0.55, 0.3, 0.3, 0.72])
    exemplars = _unit([1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0])
    sims = candidates @ exemplars.T
    assert sims[0, 0] > sims[1, 0] and sims[0, 1] > sims[0, 0]
    found = recognise_target(candidates, exemplars, ("hammer", "knife", "spoon"), "hammer")
    assert found.chosen == 1 and found.probabilities[1] > 0.9


def test_recognition_declines_when_no_candidate_is_clearly_the_target():
    twins = _unit([0.7, 0.7, 0], [0.7, 0.7, 0])
    found = recognise_target(twins, EXEMPLARS, NAMES, "hammer")
    assert found.chosen is None and "no candidate clearly is the hammer" in found.reason
    assert found.probabilities == pytest.approx([0.5, 0.5])
    # without a look (temperature 0) and without sizes nothing tells the candidates apart either
    blind = recognise_target(candidates := _unit([1, 0, 0], [0, 1, 0]), EXEMPLARS, NAMES, "hammer",
                             RecognitionConfig(temperature=0.0))
    assert blind.chosen is None and blind.probabilities == pytest.approx([0.5, 0.5])
    assert recognise_target(candidates, EXEMPLARS, NAMES, "hammer").chosen == 0


def test_sizes_decide_between_look_alikes_and_rule_out_what_cannot_be_the_target():
    twins = _unit([0.7, 0.7, 0], [0.7, 0.7, 0])
    fits = {"hammer": 2.0, "knife": 1.0, "spoon": 1.0, "box": 0.5}
    misfits = {"hammer": 0.1, "knife": 1.0, "spoon": 1.0, "box": 0.5}
    found = recognise_target(twins, EXEMPLARS, NAMES, "hammer", size_likelihoods=[misfits, fits])
    assert found.chosen == 1 and "look and size" in found.reason
    assert found.probabilities[1] == pytest.approx(20 / 21)
    ruled_out = {**fits, "hammer": 0.0}
    found = recognise_target(_unit([1, 0, 0], [0, 1, 0]), EXEMPLARS, NAMES, "hammer",
                             size_likelihoods=[ruled_out, fits])
    assert found.chosen == 1  # the hammer-looking candidate's size rules it out
    nothing = recognise_target(twins, EXEMPLARS, NAMES, "hammer", size_likelihoods=[ruled_out, ruled_out])
    assert nothing.chosen is None and "could be the hammer" in nothing.reason


def test_a_candidate_no_other_name_explains_does_not_overflow():
    twins = _unit([0.7, 0.7, 0], [0.7, 0.7, 0])
    only_hammer = {"hammer": 1e9, "knife": 0.0, "spoon": 0.0}  # every other density underflowed to 0
    found = recognise_target(twins, EXEMPLARS, NAMES, "hammer", size_likelihoods=[only_hammer, only_hammer])
    assert found.probabilities == pytest.approx([0.5, 0.5]) and found.chosen is None
    ordinary = {"hammer": 1.0, "knife": 1.0, "spoon": 1.0}
    found = recognise_target(twins, EXEMPLARS, NAMES, "hammer", size_likelihoods=[ordinary, only_hammer])
    assert found.chosen == 1 and found.probabilities[1] == pytest.approx(1.0)


def test_a_name_one_cue_lacks_takes_that_cues_mean():
    candidates = _unit([1, 0.3, 0], [0.3, 1, 0.2])
    sizes = [{"hammer": 1.0, "knife": 3.0}, {"hammer": 2.0, "knife": 1.0}]  # no word on the spoon
    explicit = [{**row, "spoon": float(np.mean(list(row.values())))} for row in sizes]
    implied = recognise_target(candidates, EXEMPLARS, NAMES, "hammer", size_likelihoods=sizes)
    stated = recognise_target(candidates, EXEMPLARS, NAMES, "hammer", size_likelihoods=explicit)
    assert implied.probabilities == pytest.approx(stated.probabilities)
    # a known object nobody taught (the box) looks like the taught ones on average: the choice stands
    with_box = [{**row, "box": 1.0} for row in explicit]
    assert recognise_target(candidates, EXEMPLARS, NAMES, "hammer", size_likelihoods=with_box).chosen == implied.chosen


def test_a_similarity_threshold_declines_a_weak_match():
    candidates = _unit([0.6, 0.5, 0.5])
    assert recognise_target(candidates, EXEMPLARS, NAMES, "hammer").chosen == 0  # the only candidate
    strict = recognise_target(candidates, EXEMPLARS, NAMES, "hammer", RecognitionConfig(min_similarity=0.9))
    assert strict.chosen is None and "below the 0.90 required" in strict.reason


def test_bad_input_is_refused():
    with pytest.raises(InputError, match="Teach the object first"):
        recognise_target(_unit([1, 0, 0]), EXEMPLARS, NAMES, "fork")
    with pytest.raises(InputError, match="embeddings with M names"):
        recognise_target(np.zeros((1, 2)), EXEMPLARS, NAMES, "hammer")
    with pytest.raises(ConfigError, match="min_similarity"):
        RecognitionConfig(min_similarity=2.0)
    with pytest.raises(ConfigError, match="temperature"):
        RecognitionConfig(temperature=-1.0)
    with pytest.raises(ConfigError, match="min_probability"):
        RecognitionConfig(min_probability=0.0)
    with pytest.raises(InputError, match="size likelihoods"):
        recognise_target(_unit([1, 0, 0]), EXEMPLARS, NAMES, "hammer", size_likelihoods=[{}, {}])
    empty = recognise_target(np.zeros((0, 3)), EXEMPLARS, NAMES, "hammer")
    assert empty.chosen is None and empty.labels == ()


def test_exemplar_ids_name_the_exemplar_that_recognised_the_target():
    candidates = _unit([1, 0.2, 0])
    found = recognise_target(candidates, EXEMPLARS, NAMES, "hammer", ids=("a", "b", "c", "d"))
    assert found.exemplar == 1 and found.exemplar_id == "b" and "exemplar b" in found.reason
    assert recognise_target(candidates, EXEMPLARS, NAMES, "hammer").exemplar_id is None
    with pytest.raises(InputError, match="M ids"):
        recognise_target(candidates, EXEMPLARS, NAMES, "hammer", ids=("a",))


def _profile(widths, length=0.18, height=0.01):
    from tograsp.core.shape_profile import ShapeProfile

    return ShapeProfile(length, np.asarray(widths, float), np.full(len(widths), height))


FORK = _profile([0.012, 0.012, 0.012, 0.025, 0.028])
COMB = _profile([0.028, 0.028, 0.028, 0.028, 0.028])


def test_the_shape_tells_look_alikes_of_one_size_apart():
    twins = _unit([0.7, 0.7, 0], [0.7, 0.7, 0])
    exemplars = _unit([1, 0, 0], [0, 1, 0])
    names = ("fork", "comb")
    # the two candidates look alike; the second's profile is a fork's seen from its other end
    found = recognise_target(twins, exemplars, names, "fork", candidate_profiles=[COMB, _profile(FORK.widths_m[::-1])],
                             exemplar_profiles=[FORK, COMB])
    assert found.chosen == 1 and "look and shape" in found.reason and "profile 0.0 mm" in found.reason
    assert found.profile_distance_m[1] == pytest.approx(0.0, abs=1e-9)
    assert found.profile_distance_m[0] > 0.005
    # the shape cue off, or no exemplar profile, and the twins are twins again
    off = recognise_target(twins, exemplars, names, "fork", RecognitionConfig(profile_scale_m=0.0),
                           candidate_profiles=[COMB, FORK], exemplar_profiles=[FORK, COMB])
    untaught = recognise_target(twins, exemplars, names, "fork", candidate_profiles=[COMB, FORK])
    for blind in (off, untaught):
        assert blind.chosen is None and blind.probabilities == pytest.approx([0.5, 0.5])
        assert np.isnan(blind.profile_distance_m).all() and "shape" not in blind.reason


def test_the_shape_cue_is_a_likelihood_at_the_configured_scale():
    twins = _unit([0.7, 0.7, 0], [0.7, 0.7, 0])
    exemplars = _unit([1, 0, 0], [0, 1, 0])
    off = _profile(FORK.widths_m + 0.005)  # 5 mm wider in every slice: one scale from the fork's exemplar
    comb_like = _profile(COMB.widths_m)
    found = recognise_target(twins, exemplars, ("fork", "comb"), "fork", RecognitionConfig(profile_scale_m=0.005),
                             candidate_profiles=[off, comb_like], exemplar_profiles=[FORK, COMB])
    from tograsp.core.shape_profile import profile_distance

    def evidence(p):  # fork's term over comb's, as the module docstring has it
        return np.exp(-0.5 * (profile_distance(p, FORK) / 0.005) ** 2) / np.exp(
            -0.5 * (profile_distance(p, COMB) / 0.005) ** 2)

    expected = evidence(off) / (evidence(off) + evidence(comb_like))
    assert found.probabilities[0] == pytest.approx(expected, rel=1e-6)


def test_candidates_or_exemplars_without_a_profile_are_not_judged_by_shape():
    twins = _unit([0.7, 0.7, 0], [0.7, 0.7, 0])
    exemplars = _unit([1, 0, 0], [0, 1, 0], [0, 0, 1])
    # the spoon taught without a profile takes the mean of the other names' shape terms
    found = recognise_target(twins, exemplars, ("fork", "comb", "spoon"), "fork",
                             candidate_profiles=[None, FORK], exemplar_profiles=[FORK, COMB, None])
    assert found.chosen == 1 and np.isnan(found.profile_distance_m[0])
    with pytest.raises(InputError, match="candidate profiles"):
        recognise_target(twins, exemplars, ("fork", "comb", "spoon"), "fork", candidate_profiles=[FORK])
    with pytest.raises(ConfigError, match="profile_scale_m"):
        RecognitionConfig(profile_scale_m=-0.001)


def test_profiles_far_from_every_exemplar_tell_nothing_beyond_the_outlier_distance():
    twins = _unit([0.7, 0.7, 0], [0.7, 0.7, 0])
    exemplars = _unit([1, 0, 0], [0, 1, 0])
    names = ("fork", "comb")
    # both candidates far from both exemplars; the second a little less unlike the fork
    far = _profile(FORK.widths_m + 0.1)
    nearer = _profile(FORK.widths_m + 0.08)
    bare = recognise_target(twins, exemplars, names, "fork", RecognitionConfig(profile_outlier_m=0.0),
                            candidate_profiles=[far, nearer], exemplar_profiles=[FORK, COMB])
    assert bare.chosen == 1 and bare.probabilities[1] > 0.99  # the Gaussian's tails decide by orders
    clipped = recognise_target(twins, exemplars, names, "fork", RecognitionConfig(profile_outlier_m=0.04),
                               candidate_profiles=[far, nearer], exemplar_profiles=[FORK, COMB])
    assert clipped.chosen is None and clipped.probabilities == pytest.approx([0.5, 0.5])
    # within the outlier distance the shape still tells (the default: no outlier distance)
    assert RecognitionConfig().profile_outlier_m == 0.0
    near = recognise_target(twins, exemplars, names, "fork", RecognitionConfig(profile_outlier_m=0.04),
                            candidate_profiles=[COMB, FORK], exemplar_profiles=[FORK, COMB])
    assert near.chosen == 1
    for bad in (-0.01, 2.0, True):
        with pytest.raises(ConfigError, match="profile_outlier_m"):
            RecognitionConfig(profile_outlier_m=bad)
