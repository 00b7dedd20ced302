"""Recognising a named object among candidates by its taught exemplars (image-level retrieval).

A person who corrects a run can say which candidate *is* the named object ("this is the
hammer"); the object's image embedding, stored with its name, is an **exemplar**. Later, among
the object candidates of a cluttered scene, the target is found as a naive-Bayes choice over the
taught names (the same model as the size reasoner's, :mod:`tograsp.reasoning.objects`, with the
look as one more cue):

* the **look** of candidate *i* as name *k* is ``exp(temperature * s_ik)``, ``s_ik`` its largest
  cosine similarity to one of *k*'s exemplars (a softmax over the taught names: a difference of
  0.05 in cosine is a factor of e at the default temperature 20);
* an object the knowledge knows but nobody taught looks to the candidate like the taught ones on
  average: its look is ``exp(temperature * mean_k s_ik)`` (on the tune split with a tenth or a
  third of the other families taught, this found 24 and 30 of 45 targets, the mean of the
  taught names' looks 21 and 26);
* optionally its **size**: the density of its measured sizes under each object's knowledge
  (:func:`tograsp.reasoning.objects.size_likelihoods`), multiplied in; a taught name unknown to
  the knowledge takes the mean density over the names it has, so it neither helps nor hurts;
* optionally its **shape**: where the exemplars and the candidate carry footprint profiles
  (:mod:`tograsp.perception.profile`: width and height slice by slice along the length), candidate
  *i* as name *k* is ``exp(-d_ik^2 / (2 profile_scale_m^2))``, ``d_ik`` its profile's distance to the
  nearest of *k*'s exemplars' (:func:`~tograsp.perception.profile.profile_distance`); a name none of
  whose exemplars has a profile (or one nobody taught) takes the mean of the others', as for the look;
  a fork and a comb that look alike and have the same size differ in it (on the clutter benchmark's tune
  split after instance splitting it found 39 of 45 targets against 34 without, docs/benchmarks.md);
* a candidate's **evidence** for the target is its likelihood as the target over its mean
  likelihood as every other name, and with exactly one target among the candidates, candidate *i*
  is the target with probability ``E_i / sum_j E_j``; the most probable is chosen when that
  probability reaches ``min_probability`` (and its similarity to a target exemplar
  ``min_similarity``), else recognition declines.

Every taught name competes: a candidate that looks more like another name's exemplar counts
little as the target, but unlike a nearest-exemplar label it is not ruled out, so a tool whose
one taught view was seen from another side can still be found by its size and what is left.
On the clutter benchmark's tune split (one taught view a family) this found 31 of 45 targets
with the sizes and 26 by the look alone, against 18 for the nearest-exemplar rule it replaced
(``docs/benchmarks.md``, clutter section).

Pure functions over vectors: the embeddings come from an image embedder
(:mod:`tograsp.memory.embedders`; EfficientNet-Lite0 recognises a family's held-out view in
most cases, the silhouette-colour embedder in a third, see ``docs/benchmarks.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.shape_profile import ShapeProfile, profile_distance

__all__ = ["RecognitionConfig", "Recognition", "recognise_target"]


@dataclass(frozen=True)
class RecognitionConfig:
    """Settings of :func:`recognise_target`.

    Attributes
    ----------
    min_similarity : float
        Least cosine similarity of the chosen candidate to one of the target's exemplars, in
        [-1, 1]; -1 accepts the most probable candidate whatever its similarity.
    temperature : float
        The look's sharpness, per unit of cosine similarity (>= 0; 0: the look says nothing).
        Chosen on the clutter benchmark's tune split with sizes: 10, 15, 20, 30 and 40 found 28,
        31, 31, 30 and 31 of 45 targets at ``min_probability`` 0.6.
    min_probability : float
        Least probability of the chosen candidate that it is the target, in (0, 1] (0.6, the size
        reasoner's, :func:`tograsp.reasoning.objects.select_object`).
    profile_scale_m : float
        The shape cue's scale, metres (>= 0; 0: profiles are not compared): a profile this far from an
        exemplar's is e^-0.5 as likely as one equal to it. Chosen on the clutter benchmark's tune split
        after instance splitting (look, size and shape): 0.003, 0.005, 0.0075, 0.01 and 0.02 m found 39,
        39, 38, 39 and 35 of 45 targets (34 without; the middle of the tied ones taken).
    profile_outlier_m : float
        Profile distances beyond this count as this (metres, >= 0; 0: none): a candidate unlike every
        name's exemplars (another kettle than the taught one) is no more one name than another by its shape,
        where the bare Gaussian would let the least unlike of far-off names take it by orders of magnitude
        (a tune kettle 116 mm from the taught kettle's profile and nearer a thermos's loses to any candidate
        less unlike a kettle).
        Off by default: on 135 clutter scenes of the tune split (both readings, one taught view a family,
        either segmenter setting) none / 20 / 25 / 30 / 35 / 40 / 50 mm found 100 / 99 / 102 / 103 / 102 / 102 /
        101 targets (ceiling 116), on the benchmark's first 45 of them 40 / 39 / 39 / 39 / 40 / 40 / 40, a gain
        within the noise; 40 mm then lost 2 of the test split's 37 (a cup 52 mm from its exemplar's profile and
        nearer it than any other name's, and a knife whose rivals' far profiles were cut to 40 mm): far profiles
        still rank the names.
    """

    min_similarity: float = -1.0
    temperature: float = 20.0
    min_probability: float = 0.6
    profile_scale_m: float = 0.005
    profile_outlier_m: float = 0.0

    def __post_init__(self) -> None:
        value = self.min_similarity
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not -1.0 <= value <= 1.0:
            raise ConfigError(describe("RecognitionConfig.min_similarity", "a cosine in [-1, 1]", repr(value)))
        value = self.temperature
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1000.0:
            raise ConfigError(describe("RecognitionConfig.temperature", "a number in [0, 1000] per unit cosine",
                                       repr(value)))
        value = self.min_probability
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value <= 1.0:
            raise ConfigError(describe("RecognitionConfig.min_probability", "a probability in (0, 1]", repr(value)))
        for name, zero in (("profile_scale_m", "off"), ("profile_outlier_m", "none")):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
                raise ConfigError(describe(f"RecognitionConfig.{name}", f"a length in [0, 1] m (0: {zero})",
                                           repr(value)))


@dataclass(frozen=True, eq=False)
class Recognition:
    """Which candidate is the target, and why.

    Attributes
    ----------
    chosen : int or None
        Index of the chosen candidate (None: recognition declined, see ``reason``).
    labels : tuple of str
        Per candidate, the name of its nearest exemplar.
    target_similarity : numpy.ndarray of float, shape (N,)
        Per candidate, its largest similarity to one of the target's exemplars.
    exemplar : int or None
        Index of the target exemplar nearest to the chosen candidate (which taught view recognised it).
    reason : str
        One sentence for the record.
    exemplar_id : str or None
        That exemplar's ID when the exemplars have IDs (an experience's, :meth:`Recaller.recognise
        <tograsp.memory.retrieval.Recaller.recognise>`), else None.
    probabilities : numpy.ndarray of float, shape (N,)
        Per candidate, the probability that it is the target (module docstring; zeros when no
        candidate could be the target).
    profile_distance_m : numpy.ndarray of float, shape (N,)
        Per candidate, its profile's distance to the nearest of the target's exemplars' profiles, metres
        (NaN where either was not measured or the shape cue is off).
    """

    chosen: int | None
    labels: tuple[str, ...]
    target_similarity: NDArray[np.float64]
    exemplar: int | None
    reason: str
    exemplar_id: str | None = None
    probabilities: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    profile_distance_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))


def _filled(values: dict[str, float], names: Sequence[str]) -> NDArray[np.float64]:
    """``values`` over ``names``, a name it lacks taking the mean of those it has (an uninformative cue)."""
    mean = float(np.mean(list(values.values()))) if values else 1.0
    return np.array([values.get(name, mean) for name in names], np.float64)


def _profile_distances(candidate_profiles: Sequence[ShapeProfile | None] | None,
                       exemplar_profiles: Sequence[ShapeProfile | None] | None, names: Sequence[str],
                       taught: Sequence[str], n: int) -> NDArray[np.float64]:
    """(N, len(taught)) distance of each candidate's profile to the nearest profile of each name's exemplars
    (NaN where either side has none, or only profiles of another number of slices: those are not comparable,
    and the name then takes the mean shape term like an untaught one)."""
    out = np.full((n, len(taught)), np.nan)
    if candidate_profiles is None or exemplar_profiles is None:
        return out
    for i, candidate in enumerate(candidate_profiles):
        if candidate is None:
            continue
        for k, name in enumerate(taught):
            distances = [profile_distance(candidate, p) for p, e in zip(exemplar_profiles, names, strict=True)
                         if e == name and p is not None and p.bins == candidate.bins]
            if distances:
                out[i, k] = min(distances)
    return out


def _shape_terms(distances: NDArray[np.float64], taught: Sequence[str], known: Sequence[str], scale: float,
                 outlier: float = 0.0) -> NDArray[np.float64]:
    """Per known name, the shape cue of one candidate (module docstring), relative to its best name (so no
    name underflows); ones where nothing was compared; distances beyond ``outlier`` (> 0) count as ``outlier``."""
    have = np.isfinite(distances)
    if scale <= 0 or not have.any():
        return np.ones(len(known))
    seen = distances[have] if outlier <= 0 else np.minimum(distances[have], outlier)
    exponent = -0.5 * (seen / scale) ** 2
    terms = dict(zip([t for t, h in zip(taught, have, strict=True) if h], np.exp(exponent - exponent.max()),
                     strict=True))
    unseen = float(np.mean(list(terms.values())))
    return np.array([terms.get(name, unseen) for name in known])


def recognise_target(candidates: NDArray[np.floating], exemplars: NDArray[np.floating], names: Sequence[str],
                     target: str, config: RecognitionConfig | None = None,
                     ids: Sequence[str] | None = None,
                     size_likelihoods: Sequence[Mapping[str, float]] | None = None,
                     candidate_profiles: Sequence[ShapeProfile | None] | None = None,
                     exemplar_profiles: Sequence[ShapeProfile | None] | None = None) -> Recognition:
    """Choose the candidate that is ``target`` by its look (and sizes); see the module docstring.

    Parameters
    ----------
    candidates : numpy.ndarray, shape (N, D)
        Unit image embeddings of the object candidates.
    exemplars : numpy.ndarray, shape (M, D)
        Unit image embeddings of the taught exemplars (the same embedder).
    names : sequence of str, length M
        The object name of each exemplar.
    target : str
        The name to find.
    config : RecognitionConfig, optional
    ids : sequence of str, length M, optional
        An ID per exemplar (an experience ID), reported as ``exemplar_id`` and in the reason.
    size_likelihoods : sequence of mappings, length N, optional
        Per candidate, the density of its sizes under each known object, by name
        (:func:`tograsp.reasoning.objects.size_likelihoods`); None: the look alone.
    candidate_profiles : sequence of ShapeProfile or None, length N, optional
        Per candidate, its footprint profile (None where not measured).
    exemplar_profiles : sequence of ShapeProfile or None, length M, optional
        Per exemplar, the profile taught with it (None where not measured). With both, the shape cue is
        weighed (``config.profile_scale_m`` > 0).

    Raises
    ------
    InputError
        When the shapes disagree, or no exemplar carries the target's name.
    """
    cfg = config or RecognitionConfig()
    c = np.asarray(candidates, np.float64)
    e = np.asarray(exemplars, np.float64)
    labels_all = [str(n) for n in names]
    if (c.ndim != 2 or e.ndim != 2 or c.shape[1] != e.shape[1] or len(labels_all) != len(e)
            or (ids is not None and len(ids) != len(e))
            or (size_likelihoods is not None and len(size_likelihoods) != len(c))
            or (candidate_profiles is not None and len(candidate_profiles) != len(c))
            or (exemplar_profiles is not None and len(exemplar_profiles) != len(e))):
        raise InputError(describe("candidates, exemplars, names, ids, size_likelihoods",
                                  "(N, D) and (M, D) embeddings with M names (and M ids, N size likelihoods)",
                                  f"{c.shape}, {e.shape}, {len(labels_all)} names"
                                  + ("" if ids is None else f", {len(ids)} ids")
                                  + ("" if size_likelihoods is None else
                                     f", {len(size_likelihoods)} size likelihoods")
                                  + ("" if candidate_profiles is None else
                                     f", {len(candidate_profiles)} candidate profiles")
                                  + ("" if exemplar_profiles is None else
                                     f", {len(exemplar_profiles)} exemplar profiles")))
    is_target = np.array([n == target for n in labels_all])
    if not is_target.any():
        raise InputError(describe("target", f"one of the taught names {sorted(set(labels_all))}", repr(target),
                                  "Teach the object first (a correction naming it)."))
    if len(c) == 0:
        return Recognition(None, (), np.zeros(0), None, "no object candidate to recognise")
    similarity = c @ e.T  # (N, M)
    labels = tuple(labels_all[j] for j in similarity.argmax(axis=1))
    target_sim = np.where(is_target[None, :], similarity, -np.inf).max(axis=1)
    taught = sorted(set(labels_all))
    known = sorted(set(taught).union(*(size_likelihoods or ())))
    others = [k for k, name in enumerate(known) if name != target]
    at = known.index(target)
    distances = _profile_distances(candidate_profiles if cfg.profile_scale_m > 0 else None, exemplar_profiles,
                                   labels_all, taught, len(c))
    target_distance = distances[:, taught.index(target)]
    shaped = bool(np.isfinite(distances).any())
    log_evidence = np.full(len(c), -np.inf)  # in logs: a candidate no other name explains must not overflow
    for i in range(len(c)):
        best = {name: float(np.max(similarity[i][[n == name for n in labels_all]])) for name in taught}
        top = max(best.values())
        # an object nobody taught looks, to the candidate, like the taught ones on average (the mean similarity)
        unseen = float(np.mean(list(best.values())))
        joint = np.array([math.exp(cfg.temperature * (best.get(name, unseen) - top)) for name in known])
        if size_likelihoods is not None:
            joint = joint * _filled(dict(size_likelihoods[i]), known)
        joint = joint * _shape_terms(distances[i], taught, known, cfg.profile_scale_m, cfg.profile_outlier_m)
        rest = float(np.mean(joint[others])) if others else 1.0
        if joint[at] > 0:
            log_evidence[i] = math.log(joint[at]) - math.log(max(rest, 1e-300))
    cue = {(False, False): "look", (True, False): "look and size", (False, True): "look and shape",
           (True, True): "look, size and shape"}[(size_likelihoods is not None, shaped)]
    if not np.isfinite(log_evidence).any():
        return Recognition(None, labels, target_sim, None,
                           f"no candidate could be the {target} by its {cue} (labels by nearest exemplar: "
                           f"{list(labels)})", probabilities=np.zeros(len(c)),
                           profile_distance_m=target_distance)
    weights = np.exp(log_evidence - log_evidence.max())
    probabilities = weights / weights.sum()
    best_i = int(np.argmax(probabilities))
    described = ", ".join(f"{i + 1}: {p:.2f}" for i, p in enumerate(probabilities))
    if probabilities[best_i] < cfg.min_probability:
        return Recognition(None, labels, target_sim, None,
                           f"no candidate clearly is the {target} by its {cue} against the taught objects "
                           f"(probability {described}, {cfg.min_probability:.2f} required; labels by nearest "
                           f"exemplar: {list(labels)})", probabilities=probabilities,
                           profile_distance_m=target_distance)
    if target_sim[best_i] < cfg.min_similarity:
        return Recognition(None, labels, target_sim, None,
                           f"candidate {best_i + 1} is most probably the {target} (probability "
                           f"{probabilities[best_i]:.2f}) but its similarity {target_sim[best_i]:.2f} to the "
                           f"{target}'s exemplars is below the {cfg.min_similarity:.2f} required",
                           probabilities=probabilities, profile_distance_m=target_distance)
    exemplar = int(np.argmax(np.where(is_target, similarity[best_i], -np.inf)))
    exemplar_id = None if ids is None else str(ids[exemplar])
    named = f"exemplar {exemplar}" if exemplar_id is None else f"exemplar {exemplar_id}"
    shape = (f", its profile {target_distance[best_i] * 1000:.1f} mm from the nearest {target} exemplar's"
             if np.isfinite(target_distance[best_i]) else "")
    return Recognition(best_i, labels, target_sim, exemplar,
                       f"candidate {best_i + 1} is most probably the {target} by its {cue} against the taught "
                       f"objects (probability {described}); nearest {target} {named}, similarity "
                       f"{target_sim[best_i]:.2f}{shape}; labels by nearest exemplar: {list(labels)}",
                       exemplar_id, probabilities, target_distance)
