"""Multi-level experience retrieval and the geometry activation gate (Hi-RAGrasp 2.6-2.7, Algorithm 1).

Given the instruction, the target object's image and mask and its geometry, the
:class:`Recaller` walks the levels of Hi-RAGrasp's cascade, conservatively: each level
must pass its threshold or retrieval stops and the pipeline falls back to its own
reasoning.

1. **Task** (``text_threshold``): cosine similarity of the instruction to every stored
   instruction (same text embedder); the best-matching task and its exemplars go on.
2. **Object** (``image_threshold``): cosine similarity of the object's image embedding
   to each exemplar's, times ``label_mismatch_weight`` when the object names differ
   (the paper multiplies by a CLIP text-image score of the label; there is no such
   model offline, so the names are compared).
3. **Instance** (``instance_threshold``): a geometric instance distance, the absolute log
   ratio of footprint elongations (infinite across shape classes), stands in for the
   paper's DINOv2 feature distance; the nearest exemplar within it is selected.

The **geometry activation gate** then decides whether the exemplar's geometric part
cue may be applied to this object: only when the instance distance is within
``gate_threshold`` (the paper's tau_PCA, separate from the retrieval threshold).
Otherwise the experience is recorded as retrieved but not activated.

How it is computed (``RetrievalConfig.search``)
-----------------------------------------------
``"index"`` (the default) scores the instruction against every stored instruction with one
matrix-vector product over the store's text :class:`~tograsp.memory.index.EmbeddingIndex`, takes
the best task's exemplars from the index's task codes, reads only their fields from SQLite,
scores their images with one product over the image index, and builds an
:class:`~tograsp.memory.experience.Experience` only for the exemplar selected. The products are
float32 (text, over every row) and float64 (images, on the exemplars' rows), with known error
bounds; every score that a decision or the reported result depends on (the best task, a value
near a threshold, the best image, the selected exemplar's scores) is recomputed exactly with
:func:`~tograsp.memory.embedders.cosine`, so the result is the linear scan's: the same
experience, level and reason, and the same candidates in the same order with scores within
1e-6. ``"scan"`` is that linear scan: it builds every stored experience on every query (the
reference the index is tested against; slow beyond a few thousand experiences).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, describe
from tograsp.core.shape_profile import ShapeProfile
from tograsp.memory.embedders import ImageEmbedder, TextEmbedder, cosine
from tograsp.memory.experience import Experience
from tograsp.memory.index import task_key
from tograsp.memory.recognition import Recognition, RecognitionConfig, recognise_target
from tograsp.memory.store import ExperienceStore

__all__ = ["RetrievalConfig", "Recall", "Recaller", "compare_recalls", "instance_distance", "resolve_image_threshold",
           "DEFAULT_IMAGE_THRESHOLD"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RetrievalConfig:
    """Thresholds of the cascade (see the module docstring).

    Attributes
    ----------
    text_threshold : float
        Least instruction similarity (the paper's tau_LAN = 0.7 with CLIP text).
    image_threshold : float or None
        Least object similarity (image embedding x label factor). None (the default): the image
        embedder's own ``retrieval_threshold`` (colour-shape 0.6, EfficientNet-Lite0 0.55; 0.6 for
        an embedder without one), since each embedder's cosines have their own scale; the
        :class:`Recaller` resolves it.
    label_mismatch_weight : float
        Factor on the object similarity when the object names differ, in [0, 1].
    instance_threshold : float
        Largest instance distance for retrieval (|log elongation ratio|; 0.5 is a factor 1.65).
    gate_threshold : float
        Largest instance distance for activating the exemplar's geometric cue.
    search : {"index", "scan"}
        How the scores are computed (see the module docstring): through the store's embedding
        indexes, or by the linear scan over every stored experience; both give the same result.
    """

    text_threshold: float = 0.7
    image_threshold: float | None = None
    label_mismatch_weight: float = 0.5
    instance_threshold: float = 0.5
    gate_threshold: float = 0.35
    search: Literal["index", "scan"] = "index"

    def __post_init__(self) -> None:
        if self.search not in ("index", "scan"):
            raise ConfigError(describe("RetrievalConfig.search", "'index' or 'scan'", repr(self.search)))
        for name in ("text_threshold", "image_threshold", "label_mismatch_weight"):
            if name == "image_threshold" and self.image_threshold is None:
                continue
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(describe(f"RetrievalConfig.{name}", "a number in [0, 1]", getattr(self, name)))
        for name in ("instance_threshold", "gate_threshold"):
            if not getattr(self, name) >= 0:
                raise ConfigError(describe(f"RetrievalConfig.{name}", "a distance >= 0", getattr(self, name)))


@dataclass(frozen=True)
class Recall:
    """The outcome of one retrieval.

    Attributes
    ----------
    experience : Experience or None
        The selected exemplar (None when a level failed).
    level : {"none", "task", "object", "instance"}
        The last level passed.
    activated : bool
        Whether the geometry activation gate let the exemplar's cue be applied.
    text_similarity, image_similarity, instance_distance : float or None
        The selected (or best) scores at each level reached.
    reason : str
        What happened, in words (for the record).
    candidates : tuple of dict
        Per-exemplar scores that were computed (id, text, image, instance), for the record.
    """

    experience: Experience | None
    level: Literal["none", "task", "object", "instance"]
    activated: bool
    text_similarity: float | None
    image_similarity: float | None
    instance_distance: float | None
    reason: str
    candidates: tuple[dict, ...] = field(default_factory=tuple)


def instance_distance(shape_a: str, elongation_a: float, shape_b: str, elongation_b: float) -> float:
    """|log(elongation_a / elongation_b)|, infinite when the shape classes differ."""
    if shape_a != shape_b or elongation_a <= 0 or elongation_b <= 0:
        return math.inf
    return abs(math.log(elongation_a / elongation_b))


#: The object threshold of an image embedder that names none (the silhouette-colour embedder's).
DEFAULT_IMAGE_THRESHOLD = 0.6


def resolve_image_threshold(config: RetrievalConfig, image_embedder: object) -> RetrievalConfig:
    """``config`` with its ``image_threshold`` set: as given, else the embedder's ``retrieval_threshold``.

    An embedder without one gets :data:`DEFAULT_IMAGE_THRESHOLD`.
    """
    if config.image_threshold is not None:
        return config
    own = getattr(image_embedder, "retrieval_threshold", DEFAULT_IMAGE_THRESHOLD)
    return dataclasses.replace(config, image_threshold=float(own))


def _image_threshold(cfg: RetrievalConfig) -> float:
    """The object threshold of a (resolved) config; an unresolved one takes :data:`DEFAULT_IMAGE_THRESHOLD`."""
    return DEFAULT_IMAGE_THRESHOLD if cfg.image_threshold is None else cfg.image_threshold


class Recaller:
    """Retrieval over a store with one text and one image embedder (a resource: it holds models).

    Parameters
    ----------
    store : ExperienceStore
    text_embedder : TextEmbedder
    image_embedder : ImageEmbedder
    config : RetrievalConfig, optional
        Its ``image_threshold`` of None becomes the image embedder's own (see :func:`resolve_image_threshold`).
    """

    def __init__(self, store: ExperienceStore, text_embedder: TextEmbedder, image_embedder: ImageEmbedder,
                 config: RetrievalConfig | None = None) -> None:
        self.store, self.text_embedder, self.image_embedder = store, text_embedder, image_embedder
        self.config = resolve_image_threshold(config or RetrievalConfig(), image_embedder)

    def embed_object(self, rgb: NDArray[np.uint8], mask: NDArray[np.bool_]) -> NDArray[np.float32]:
        """The image embedding of the object inside ``mask``."""
        return self.image_embedder.embed(rgb, mask)

    def recognise(self, target_object: str, rgb: NDArray[np.uint8], masks: NDArray[np.bool_],
                  config: RecognitionConfig | None = None,
                  size_likelihoods: Sequence[Mapping[str, float]] | None = None,
                  candidate_profiles: Sequence[ShapeProfile | None] | None = None) -> Recognition:
        """Which of the object candidates ``masks`` is ``target_object``, by the stored experiences' object images.

        Every stored experience whose image embedding was made by this recaller's image embedder is
        an exemplar of the object it names (``target_object``: the person corrected a part of that
        object, or said which candidate it was (an object-only experience), so its crop shows it);
        :func:`~tograsp.memory.recognition.recognise_target` weighs each candidate's look against
        every taught name's exemplars (and its sizes, when given). With no experience of the target, or only the
        target's (no other object taught to compete: every candidate would be labelled the target),
        nothing is chosen and the reason says so.

        Parameters
        ----------
        target_object : str
            The name to find.
        rgb : numpy.ndarray of uint8, shape (H, W, 3)
        masks : numpy.ndarray of bool, shape (N, H, W)
            The object candidates.
        config : RecognitionConfig, optional
        size_likelihoods : sequence of mappings, optional
            Per candidate, the density of its sizes under each known object
            (:func:`tograsp.reasoning.objects.size_likelihoods`).
        candidate_profiles : sequence of ShapeProfile or None, optional
            Per candidate, its footprint profile (:func:`tograsp.perception.profile.shape_profile`); compared
            with the profiles the experiences were taught with, where they have one.

        Returns
        -------
        Recognition
            With ``exemplar_id`` the experience that recognised the target.
        """
        store = self.store
        with store.reading():
            index = store.embedding_index("image", self.image_embedder.name)
            rowids = index.rowids.copy()
            matrix = np.array(index.matrix, np.float64)
            meta = store.fields(rowids, ("target_object", "experience_id", "shape_profile")) if len(rowids) else {}
        keep = [i for i, r in enumerate(rowids.tolist()) if r in meta]
        names = [str(meta[int(rowids[i])][0]) for i in keep]
        ids = [str(meta[int(rowids[i])][1]) for i in keep]
        profiles = [_stored_profile(meta[int(rowids[i])][2]) for i in keep]
        none = np.full(len(masks), -np.inf)
        if target_object not in names:
            return Recognition(None, (), none, None, f"no stored experience shows a {target_object} "
                               f"(image embedder {self.image_embedder.name})", probabilities=np.zeros(len(masks)))
        if len(set(names)) < 2:
            return Recognition(None, (), none, None, f"only the {target_object}'s exemplars are stored: with no "
                               "other object taught, every candidate would look like it",
                               probabilities=np.zeros(len(masks)))
        embedded = (np.stack([self.embed_object(rgb, m) for m in masks]).astype(np.float64) if len(masks)
                    else np.zeros((0, matrix.shape[1])))
        return recognise_target(embedded, matrix[keep], names, target_object, config, ids=ids,
                                size_likelihoods=size_likelihoods, candidate_profiles=candidate_profiles,
                                exemplar_profiles=profiles)

    def recall(self, instruction: str, target_object: str, rgb: NDArray[np.uint8], object_mask: NDArray[np.bool_],
               object_shape: str, elongation: float) -> Recall:
        """Run the cascade for one object (see the module docstring).

        Parameters
        ----------
        instruction : str
            The task sentence.
        target_object : str
            The object's name (compared with the exemplars' for the label factor).
        rgb : numpy.ndarray of uint8, shape (H, W, 3)
            The image.
        object_mask : numpy.ndarray of bool, shape (H, W)
            The object's pixels.
        object_shape : {"elongated", "upright"}
            The object's shape class.
        elongation : float
            Its footprint length / width.

        Returns
        -------
        Recall
        """
        if self.config.search == "scan":
            return self._recall_scan(instruction, target_object, rgb, object_mask, object_shape, elongation)
        with self.store.reading():  # the index and the rows read after it from one committed state
            return self._recall_indexed(instruction, target_object, rgb, object_mask, object_shape, elongation)

    def _recall_scan(self, instruction: str, target_object: str, rgb: NDArray[np.uint8],
                     object_mask: NDArray[np.bool_], object_shape: str, elongation: float) -> Recall:
        """The cascade by a linear scan over every stored experience (the reference of the indexed one)."""
        cfg = self.config
        embedded = [e for e in self.store.all() if e.text_embedder == self.text_embedder.name]
        stored = [e for e in embedded if e.part_role != "object"]  # object-only ones say nothing about parts
        if not stored:
            return _empty(self.text_embedder.name, objects_only=bool(embedded))
        query = self.text_embedder.embed([instruction])[0]
        texts = {e.experience_id: cosine(query, e.text_embedding) for e in stored}
        best = max(stored, key=lambda e: (texts[e.experience_id], e.created_utc))
        best_text = texts[best.experience_id]
        if best_text < cfg.text_threshold:
            return _no_task(best_text, best.instruction, cfg)
        task = task_key(best.instruction)
        exemplars = [e for e in stored if task_key(e.instruction) == task]
        image = self.image_embedder.embed(rgb, object_mask)
        rows: list[dict[str, Any]] = []  # experience_id: str; text, image, instance: float
        for e in exemplars:
            similarity = cosine(image, e.image_embedding) if e.image_embedder == self.image_embedder.name else 0.0
            if e.target_object != target_object:
                similarity *= cfg.label_mismatch_weight
            distance = instance_distance(object_shape, elongation, e.object_shape, e.elongation)
            rows.append({"experience_id": e.experience_id, "text": texts[e.experience_id], "image": similarity,
                         "instance": distance})
        by_id = {e.experience_id: e for e in exemplars}
        objects = [r for r in rows if r["image"] >= _image_threshold(cfg)]
        if not objects:
            return _no_object(best_text, max(r["image"] for r in rows), best.instruction, rows, cfg)
        instances = sorted((r for r in objects if r["instance"] <= cfg.instance_threshold),
                           key=lambda r: (r["instance"], -r["image"]))
        if not instances:
            return _no_instance(best_text, max(r["image"] for r in objects), min(r["instance"] for r in objects),
                                best.instruction, rows, cfg)
        chosen = instances[0]
        return _found(by_id[chosen["experience_id"]], chosen, rows, cfg)

    def _recall_indexed(self, instruction: str, target_object: str, rgb: NDArray[np.uint8],
                        object_mask: NDArray[np.bool_], object_shape: str, elongation: float) -> Recall:
        """The cascade through the store's embedding indexes (inside the caller's read transaction)."""
        cfg, store = self.config, self.store
        texts = store.embedding_index("text", self.text_embedder.name)
        object_rows = store.rowids_of_role("object")  # they say nothing about parts: never recalled
        part_rows = ~np.isin(texts.rowids, object_rows) if len(object_rows) else np.ones(len(texts), bool)
        if not part_rows.any():
            return _empty(self.text_embedder.name, objects_only=bool(len(texts)))
        query = self.text_embedder.embed([instruction])[0]

        # level 1: every stored instruction in one product; the best (ties: newest, then first stored) exactly
        def exact_text(rowids: NDArray[np.int64]) -> NDArray[np.float64]:
            return _exact_scores(store, rowids, "text_embedding", query)

        approx = np.where(part_rows, texts.scores(query).astype(np.float64), -np.inf)
        near = np.flatnonzero(approx >= approx.max() - 2 * texts.score_error)
        near_rowids = texts.rowids[near]
        exact_near = dict(zip(near_rowids.tolist(), exact_text(near_rowids).tolist(), strict=True))
        meta = store.fields(near_rowids, ("created_utc", "instruction"))
        ordered = sorted(exact_near, key=lambda r: (meta[r][0], r))  # the scan's order: oldest first
        best_rowid = max(ordered, key=lambda r: (exact_near[r], meta[r][0]))
        best_text, best_instruction = exact_near[best_rowid], meta[best_rowid][1]
        if best_text < cfg.text_threshold:
            return _no_task(best_text, best_instruction, cfg)

        # the best task's exemplars: the index's task codes, their fields from SQLite, oldest first
        code = texts.task_codes[int(texts.positions([best_rowid])[0])]
        members = texts.rowids[np.flatnonzero((texts.task_codes == code) & part_rows)]
        info = store.fields(members, ("created_utc", "experience_id", "target_object", "object_shape", "elongation"))
        exemplars = np.asarray(sorted(info, key=lambda r: (info[r][0], r)), np.int64)
        text_values = texts.scores_at(texts.positions(exemplars), query)
        for i, rowid in enumerate(exemplars.tolist()):
            if rowid in exact_near:
                text_values[i] = exact_near[rowid]

        # level 2: the exemplars' images in one product, made exact where a decision needs it
        image = self.image_embedder.embed(rgb, object_mask)
        images = store.embedding_index("image", self.image_embedder.name)
        at = images.positions(exemplars)
        indexed = at >= 0  # exemplars of another image embedder score 0 (exactly)
        base = np.zeros(len(exemplars), np.float64)
        base[indexed] = images.scores_at(at[indexed], image)
        weights = np.array([1.0 if info[r][2] == target_object else cfg.label_mismatch_weight
                            for r in exemplars.tolist()])

        def exact_image(which: NDArray[np.intp]) -> NDArray[np.float64]:
            return _exact_scores(store, exemplars[which], "image_embedding", image) * weights[which]

        similarity = _Refinable(base * weights, images.gathered_error, exact_image, known=~indexed)
        distances = np.array([instance_distance(object_shape, elongation, info[r][3], info[r][4])
                              for r in exemplars.tolist()])
        everyone = np.arange(len(exemplars))

        def rows() -> list[dict[str, Any]]:
            return [{"experience_id": info[r][1], "text": float(text_values[i]), "image": float(similarity.values[i]),
                     "instance": float(distances[i])} for i, r in enumerate(exemplars.tolist())]

        objects = everyone[similarity.at_least(everyone, _image_threshold(cfg))]
        if not len(objects):
            top = similarity.values[similarity.first_max(everyone)]
            return _no_object(best_text, float(top), best_instruction, rows(), cfg)
        instances = objects[distances[objects] <= cfg.instance_threshold]
        if not len(instances):
            top = similarity.values[similarity.first_max(objects)]
            return _no_instance(best_text, float(top), float(distances[objects].min()), best_instruction, rows(), cfg)
        nearest = instances[distances[instances] == distances[instances].min()]
        chosen = similarity.first_max(nearest)  # level 3: the nearest instance, then the most similar image
        rowid = int(exemplars[chosen])
        if rowid not in exact_near:
            text_values[chosen] = float(exact_text(exemplars[chosen: chosen + 1])[0])
        table = rows()
        return _found(store.experience_at(rowid), table[chosen], table, cfg)


# ------------------------------------------------------------------------------------------ the outcomes


def _stored_profile(vector: NDArray[np.floating]) -> ShapeProfile | None:
    """An experience's stored profile (None when it has none)."""
    return ShapeProfile.from_vector(vector) if len(vector) else None


def _empty(embedder: str, objects_only: bool = False) -> Recall:
    if objects_only:
        return Recall(None, "none", False, None, None, None,
                      f"no part experience embedded with {embedder} in the store (only object-only ones, which "
                      "teach recognition)")
    return Recall(None, "none", False, None, None, None, f"no experience embedded with {embedder} in the store")


def _no_task(best_text: float, instruction: str, cfg: RetrievalConfig) -> Recall:
    return Recall(None, "none", False, best_text, None, None,
                  f"no stored task is similar enough (best {best_text:.2f} for {instruction!r} < {cfg.text_threshold})")


def _no_object(best_text: float, top: float, instruction: str, rows: list[dict[str, Any]],
               cfg: RetrievalConfig) -> Recall:
    return Recall(None, "task", False, best_text, top, None,
                  f"task {instruction!r} matched ({best_text:.2f}) but no exemplar looks like this object (best "
                  f"{top:.2f} < {cfg.image_threshold})", tuple(rows))


def _no_instance(best_text: float, top_image: float, top_distance: float, instruction: str,
                 rows: list[dict[str, Any]], cfg: RetrievalConfig) -> Recall:
    return Recall(None, "object", False, best_text, top_image, top_distance,
                  f"exemplars of {instruction!r} look alike but differ in geometry (instance distance "
                  f"{top_distance:.2f} > {cfg.instance_threshold})", tuple(rows))


def _found(experience: Experience, chosen: dict[str, Any], rows: list[dict[str, Any]], cfg: RetrievalConfig) -> Recall:
    activated = chosen["instance"] <= cfg.gate_threshold
    reason = (f"experience {experience.experience_id[:8]} ({experience.instruction!r}: "
              f"{experience.part_role} the {experience.part_cue!r}) matched: task {chosen['text']:.2f}, "
              f"object {chosen['image']:.2f}, instance distance {chosen['instance']:.2f}; "
              + ("geometry gate passed" if activated else
                 f"geometry gate closed ({chosen['instance']:.2f} > {cfg.gate_threshold})"))
    logger.info("%s", reason)
    return Recall(experience, "instance", activated, chosen["text"], chosen["image"], chosen["instance"],
                  reason, tuple(rows))


# ------------------------------------------------------------------------------------------ exact rescoring


def _exact_scores(store: ExperienceStore, rowids: NDArray[np.int64], column: str,
                  query: NDArray[np.floating]) -> NDArray[np.float64]:
    """:func:`cosine` of ``query`` to the stored ``column`` of each row, as the linear scan computes it."""
    out = np.zeros(len(rowids), np.float64)
    q = np.asarray(query)
    if not len(rowids) or not np.any(q):  # a zero query scores 0 against anything
        return out
    vectors = store.fields(rowids, (column,))
    done: dict[bytes, float] = {}  # equal stored vectors (one task's exemplars) score alike
    for i, rowid in enumerate(rowids.tolist()):
        vector = vectors[rowid][0]
        key = vector.tobytes()
        if key not in done:
            done[key] = cosine(q, vector)
        out[i] = done[key]
    return out


class _Refinable:
    """Approximate scores within ``error`` of the exact ones, recomputed exactly where a decision needs it.

    Parameters
    ----------
    approx : numpy.ndarray of float64, shape (K,)
    error : float
        Bound on |approx - exact|.
    exact : callable
        Exact scores of the given positions.
    known : numpy.ndarray of bool, shape (K,), optional
        Positions whose approximate score is already exact.
    """

    def __init__(self, approx: NDArray[np.float64], error: float,
                 exact: Callable[[NDArray[np.intp]], NDArray[np.float64]], known: NDArray[np.bool_] | None = None):
        self.values = np.array(approx, np.float64)
        self.error = float(error)
        self._exact = exact
        self.known = np.zeros(len(self.values), bool) if known is None else np.array(known, bool)

    def refine(self, which: NDArray[np.intp]) -> None:
        """Make the scores at ``which`` exact."""
        todo = which[~self.known[which]]
        if len(todo):
            self.values[todo] = self._exact(todo)
            self.known[todo] = True

    def at_least(self, which: NDArray[np.intp], threshold: float) -> NDArray[np.bool_]:
        """Whether the exact score at each of ``which`` is >= ``threshold`` (those near it recomputed)."""
        close = which[(np.abs(self.values[which] - threshold) <= self.error) & ~self.known[which]]
        self.refine(close)
        return self.values[which] >= threshold

    def first_max(self, which: NDArray[np.intp]) -> int:
        """The first of ``which`` (in their order) whose exact score is the largest among them."""
        values = self.values[which]
        near = which[values >= values.max() - 2 * self.error]  # every position that can hold the maximum
        self.refine(near)
        values = self.values[near]
        return int(near[np.flatnonzero(values == values.max())[0]])


# ------------------------------------------------------------------------------------------ comparing


def compare_recalls(a: Recall, b: Recall, tolerance: float = 1e-6) -> tuple[str, ...]:
    """The differences between two recalls (empty when they agree), scores compared within ``tolerance``.

    The level, activation, reason, selected experience (every field, embeddings bit for bit) and
    the candidates' IDs and order must be equal; the scores (similarities and distances, at the
    top level and per candidate) may differ by ``tolerance``.
    """
    found: list[str] = []

    def close(x: float | None, y: float | None) -> bool:
        if x is None or y is None:
            return x is y
        if math.isinf(x) or math.isinf(y):
            return x == y
        return abs(x - y) <= tolerance

    for name in ("level", "activated", "reason"):
        if getattr(a, name) != getattr(b, name):
            found.append(f"{name}: {getattr(a, name)!r} != {getattr(b, name)!r}")
    for name in ("text_similarity", "image_similarity", "instance_distance"):
        if not close(getattr(a, name), getattr(b, name)):
            found.append(f"{name}: {getattr(a, name)!r} != {getattr(b, name)!r}")
    if (a.experience is None) != (b.experience is None):
        found.append(f"experience: {a.experience is not None} != {b.experience is not None}")
    elif a.experience is not None and b.experience is not None:
        for f in dataclasses.fields(Experience):
            x, y = getattr(a.experience, f.name), getattr(b.experience, f.name)
            same = np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y
            if not same:
                found.append(f"experience.{f.name} differs")
    if [r["experience_id"] for r in a.candidates] != [r["experience_id"] for r in b.candidates]:
        found.append("candidates: different experiences or order")
    else:
        for ra, rb in zip(a.candidates, b.candidates, strict=True):
            for key in ("text", "image", "instance"):
                if not close(ra[key], rb[key]):
                    found.append(f"candidate {ra['experience_id']} {key}: {ra[key]!r} != {rb[key]!r}")
    return tuple(found)
