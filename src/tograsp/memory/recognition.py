"""Recognising a named object among candidates by its taught exemplars (image-level retrieval).

A person who corrects a run can say which candidate *is* the named object ("this is the
hammer"); the object's image embedding, stored with its name, is an **exemplar**. Later, among
the object candidates of a cluttered scene, each candidate is labelled with the name of its
nearest exemplar (cosine of the image embeddings), and the target is the candidate labelled with
the target's name that is most similar to one of its exemplars, if that similarity reaches
``min_similarity``. A candidate nearer to another name's exemplar is never the target, however
large its own similarity: the exemplars of every taught name compete.

Pure functions over vectors: the embeddings come from an image embedder
(:mod:`tograsp.memory.embedders`; EfficientNet-Lite0 recognises a family's held-out view in
most cases, the silhouette-colour embedder in a third, see ``docs/benchmarks.md``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, InputError, describe

__all__ = ["RecognitionConfig", "Recognition", "recognise_target"]


@dataclass(frozen=True)
class RecognitionConfig:
    """Settings of :func:`recognise_target`.

    Attributes
    ----------
    min_similarity : float
        Least cosine similarity of the chosen candidate to one of the target's exemplars, in
        [-1, 1]; -1 accepts the best labelled candidate whatever its similarity.
    """

    min_similarity: float = -1.0

    def __post_init__(self) -> None:
        value = self.min_similarity
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not -1.0 <= value <= 1.0:
            raise ConfigError(describe("RecognitionConfig.min_similarity", "a cosine in [-1, 1]", repr(value)))


@dataclass(frozen=True, eq=False)
class Recognition:
    """Which candidate is the target, and why.

    Attributes
    ----------
    chosen : int or None
        Index of the chosen candidate (None: no candidate is labelled with the target's name, or
        none reaches ``min_similarity``).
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
    """

    chosen: int | None
    labels: tuple[str, ...]
    target_similarity: NDArray[np.float64]
    exemplar: int | None
    reason: str
    exemplar_id: str | None = None


def recognise_target(candidates: NDArray[np.floating], exemplars: NDArray[np.floating], names: Sequence[str],
                     target: str, config: RecognitionConfig | None = None,
                     ids: Sequence[str] | None = None) -> Recognition:
    """Choose the candidate that is ``target`` by its nearest exemplars; see the module docstring.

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
            or (ids is not None and len(ids) != len(e))):
        raise InputError(describe("candidates, exemplars, names, ids",
                                  "(N, D) and (M, D) embeddings with M names (and M ids)",
                                  f"{c.shape}, {e.shape}, {len(labels_all)} names"
                                  + ("" if ids is None else f", {len(ids)} ids")))
    is_target = np.array([n == target for n in labels_all])
    if not is_target.any():
        raise InputError(describe("target", f"one of the taught names {sorted(set(labels_all))}", repr(target),
                                  "Teach the object first (a correction naming it)."))
    if len(c) == 0:
        return Recognition(None, (), np.zeros(0), None, "no object candidate to recognise")
    similarity = c @ e.T  # (N, M)
    nearest = similarity.argmax(axis=1)
    labels = tuple(labels_all[j] for j in nearest)
    target_sim = np.where(is_target[None, :], similarity, -np.inf).max(axis=1)
    labelled = np.array([label == target for label in labels])
    if not labelled.any():
        return Recognition(None, labels, target_sim, None,
                           f"no candidate is nearer to a {target} exemplar than to another object's "
                           f"(nearest: {list(labels)})")
    best = int(np.argmax(np.where(labelled, target_sim, -np.inf)))
    if target_sim[best] < cfg.min_similarity:
        return Recognition(None, labels, target_sim, None,
                           f"candidate {best + 1} looks most like the {target} (similarity {target_sim[best]:.2f}), "
                           f"below the {cfg.min_similarity:.2f} required")
    exemplar = int(np.argmax(np.where(is_target, similarity[best], -np.inf)))
    exemplar_id = None if ids is None else str(ids[exemplar])
    named = f"exemplar {exemplar}" if exemplar_id is None else f"exemplar {exemplar_id}"
    return Recognition(best, labels, target_sim, exemplar,
                       f"candidate {best + 1} is nearest to the {target}'s {named} "
                       f"(similarity {target_sim[best]:.2f}); labels by nearest exemplar: {list(labels)}", exemplar_id)
