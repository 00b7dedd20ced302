"""How experience recall scales with the store: synthetic stores of 10^3 to 10^5 experiences.

For each size the benchmark writes a fresh SQLite store of synthetic experiences in bulk
(:meth:`~tograsp.memory.store.ExperienceStore.add_many`), opens it again and builds its
embedding indexes, and times :meth:`~tograsp.memory.retrieval.Recaller.recall` over
``queries`` queries; up to ``linear_max`` experiences it also times the linear scan
(``RetrievalConfig(search="scan")``) on the same queries and checks that both give the same
result (:func:`~tograsp.memory.retrieval.compare_recalls`).

The synthetic store
-------------------
* embeddings are random unit vectors of the real embedders' lengths and names: text
  ``minilm-l6-v2`` (384), image ``colour-shape-24x12-12x4-w0.5`` (336);
* ``experiences_per_task`` experiences share one instruction on average (and so one text
  embedding, as a real embedder gives one sentence one vector); each has its own image
  embedding, object name (one of 12), shape class and elongation;
* a query is, with probability ``hit_fraction``, a noisy copy of a stored experience (its
  task's text vector and its image vector, each with noise of norm 0.5: cosine about 0.89; its
  object name and shape; its elongation times exp(N(0, 0.1))), which passes every level of the
  cascade; otherwise a random text vector, which stops at the task level.

The embedders are replaced by stand-ins returning the query's vectors, so the times are those
of retrieval alone (embedding a sentence with MiniLM takes some 10 ms more on a CPU).
``build_s`` is the time to make the records and insert them (no crops); ``index_build_s`` the
time to read both indexes from the file just written (warm page cache).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import platform
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, describe
from tograsp.memory.embedders import ColourShapeImageEmbedder, MiniLMTextEmbedder
from tograsp.memory.experience import Experience
from tograsp.memory.retrieval import Recall, Recaller, RetrievalConfig, compare_recalls
from tograsp.memory.store import ExperienceStore

__all__ = ["MemoryScaleConfig", "run_memory_scale_benchmark", "parse_sizes"]

logger = logging.getLogger(__name__)

_OBJECTS = ("hammer", "mug", "cup", "travel mug", "kettle", "knife", "fork", "spoon", "comb", "brush", "pan", "box")


@dataclass(frozen=True)
class MemoryScaleConfig:
    """Settings of the memory-scale benchmark.

    Attributes
    ----------
    sizes : tuple of int
        Store sizes (experiences), each >= 1.
    queries : int
        Timed recalls per size (>= 1; report medians over >= 50).
    linear_max : int
        Largest size at which the linear scan is timed and compared too (0: never).
    experiences_per_task : int
        Mean number of experiences per instruction (>= 1).
    hit_fraction : float
        Share of queries made from a stored experience, in [0, 1].
    text_dim, image_dim : int
        Embedding lengths (default: those of MiniLM and the colour-shape embedder).
    seed : int
        Seed of the synthetic data (each size draws from ``(seed, size)``).
    folder : str or None
        Where the stores are written; None: a temporary folder, removed afterwards.
    """

    sizes: tuple[int, ...] = (1000, 10000, 100000)
    queries: int = 50
    linear_max: int = 10000
    experiences_per_task: int = 20
    hit_fraction: float = 0.8
    text_dim: int = MiniLMTextEmbedder.dim
    image_dim: int = ColourShapeImageEmbedder().dim
    seed: int = 0
    folder: str | None = None

    def __post_init__(self) -> None:
        counts = {"queries": self.queries, "experiences_per_task": self.experiences_per_task,
                  "text_dim": self.text_dim, "image_dim": self.image_dim}
        for name, value in counts.items():
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(describe(f"MemoryScaleConfig.{name}", "an integer >= 1", repr(value)))
        sizes = tuple(self.sizes)
        if not sizes or any(isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1 for n in sizes):
            raise ConfigError(describe("MemoryScaleConfig.sizes", "one or more store sizes >= 1", repr(self.sizes)))
        object.__setattr__(self, "sizes", tuple(int(n) for n in sizes))
        if isinstance(self.linear_max, bool) or not isinstance(self.linear_max, (int, np.integer)) \
                or self.linear_max < 0:
            raise ConfigError(describe("MemoryScaleConfig.linear_max", "an integer >= 0", repr(self.linear_max)))
        if not 0.0 <= self.hit_fraction <= 1.0:
            raise ConfigError(describe("MemoryScaleConfig.hit_fraction", "a share in [0, 1]", self.hit_fraction))


def parse_sizes(text: str) -> tuple[int, ...]:
    """``"1000,10000,100000"`` -> ``(1000, 10000, 100000)``.

    Raises
    ------
    ConfigError
        When an entry is not an integer >= 1.
    """
    try:
        sizes = tuple(int(part) for part in text.split(","))
    except ValueError:
        raise ConfigError(describe("--sizes", "comma-separated store sizes, e.g. 1000,10000,100000", repr(text))) \
            from None
    if not sizes or min(sizes) < 1:
        raise ConfigError(describe("--sizes", "store sizes >= 1", repr(text)))
    return sizes


class _QueryText:
    """A TextEmbedder stand-in: the query's prepared vector, under the real embedder's name."""

    def __init__(self, name: str, dim: int) -> None:
        self.name, self.vector = name, np.zeros(dim, np.float32)

    def embed(self, texts: list[str]) -> NDArray[np.float32]:
        return np.repeat(self.vector[None, :], len(texts), axis=0)


class _QueryImage:
    """An ImageEmbedder stand-in: the query's prepared vector, under the real embedder's name."""

    def __init__(self, name: str, dim: int) -> None:
        self.name, self.vector = name, np.zeros(dim, np.float32)

    def embed(self, rgb: NDArray[np.uint8], mask: NDArray[np.bool_]) -> NDArray[np.float32]:
        return self.vector.copy()


def _units(rng: np.random.Generator, n: int, dim: int) -> NDArray[np.float32]:
    vectors = rng.standard_normal((n, dim))
    return (vectors / np.linalg.norm(vectors, axis=1, keepdims=True)).astype(np.float32)


@dataclass(frozen=True)
class _Synthetic:
    tasks: NDArray[np.int64]
    task_vectors: NDArray[np.float32]
    images: NDArray[np.float32]
    objects: NDArray[np.int64]
    upright: NDArray[np.bool_]
    elongations: NDArray[np.float64]


def _synthetic(rng: np.random.Generator, n: int, cfg: MemoryScaleConfig) -> _Synthetic:
    tasks = max(1, math.ceil(n / cfg.experiences_per_task))
    return _Synthetic(tasks=rng.integers(0, tasks, n), task_vectors=_units(rng, tasks, cfg.text_dim),
                      images=_units(rng, n, cfg.image_dim), objects=rng.integers(0, len(_OBJECTS), n),
                      upright=rng.random(n) < 0.5, elongations=np.exp(rng.uniform(0.0, 1.6, n)))


def _records(data: _Synthetic, text_name: str, image_name: str):
    start = 1_700_000_000
    for i in range(len(data.tasks)):
        yield Experience(
            instruction=f"synthetic task {data.tasks[i]}", action="use", target_object=_OBJECTS[data.objects[i]],
            part_cue="synthetic part", part_role="grasp", object_shape="upright" if data.upright[i] else "elongated",
            elongation=float(data.elongations[i]), text_embedding=data.task_vectors[data.tasks[i]],
            text_embedder=text_name, image_embedding=data.images[i], image_embedder=image_name,
            reasoning="synthetic", experience_id=f"synthetic-{i:07d}",
            created_utc=time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime(start + i)), source="benchmark")


def _noisy(rng: np.random.Generator, vector: NDArray[np.float32], norm: float) -> NDArray[np.float32]:
    noise = rng.standard_normal(len(vector))
    out = vector + norm * noise / np.linalg.norm(noise)
    return (out / np.linalg.norm(out)).astype(np.float32)


def _queries(rng: np.random.Generator, data: _Synthetic, cfg: MemoryScaleConfig) -> list[dict[str, Any]]:
    out = []
    for _ in range(cfg.queries):
        if rng.random() < cfg.hit_fraction:
            j = int(rng.integers(len(data.tasks)))
            out.append({"text": _noisy(rng, data.task_vectors[data.tasks[j]], 0.5),
                        "image": _noisy(rng, data.images[j], 0.5), "target": _OBJECTS[data.objects[j]],
                        "shape": "upright" if data.upright[j] else "elongated",
                        "elongation": float(data.elongations[j] * math.exp(rng.normal(0.0, 0.1)))})
        else:
            out.append({"text": _units(rng, 1, cfg.text_dim)[0], "image": _units(rng, 1, cfg.image_dim)[0],
                        "target": _OBJECTS[0], "shape": "elongated", "elongation": 2.0})
    return out


_RGB = np.zeros((4, 4, 3), np.uint8)
_MASK = np.ones((4, 4), bool)


def _timed(recaller: Recaller, text: _QueryText, image: _QueryImage,
           queries: list[dict[str, Any]]) -> tuple[list[float], list[Recall]]:
    times, results = [], []
    for q in queries:
        text.vector, image.vector = q["text"], q["image"]
        start = time.perf_counter()
        result = recaller.recall("query", q["target"], _RGB, _MASK, q["shape"], q["elongation"])
        times.append((time.perf_counter() - start) * 1e3)
        results.append(result)
    return times, results


def _summary(times_ms: list[float]) -> dict[str, float]:
    return {"median": round(float(np.median(times_ms)), 3), "p95": round(float(np.percentile(times_ms, 95)), 3),
            "max": round(float(np.max(times_ms)), 3)}


def _one_size(n: int, cfg: MemoryScaleConfig, folder: Path, text_name: str, image_name: str) -> dict[str, Any]:
    rng = np.random.default_rng([cfg.seed, n])
    data = _synthetic(rng, n, cfg)
    path = folder / f"memory-{n}.sqlite"
    path.unlink(missing_ok=True)
    start = time.perf_counter()
    with ExperienceStore(path) as store:
        store.add_many(_records(data, text_name, image_name), batch_size=2000)
    build_s = time.perf_counter() - start
    text, image = _QueryText(text_name, cfg.text_dim), _QueryImage(image_name, cfg.image_dim)
    queries = _queries(rng, data, cfg)
    with ExperienceStore(path) as store:
        start = time.perf_counter()
        texts = store.embedding_index("text", text_name)
        images = store.embedding_index("image", image_name)
        index_build_s = time.perf_counter() - start
        indexed_ms, indexed = _timed(Recaller(store, text, image), text, image, queries)
        row: dict[str, Any] = {
            "experiences": n, "tasks": len(data.task_vectors), "db_mb": round(path.stat().st_size / 1e6, 1),
            "build_s": round(build_s, 3), "index_build_s": round(index_build_s, 3),
            "index_mb": round((texts.matrix.nbytes + images.matrix.nbytes) / 1e6, 1),
            "queries": len(queries), "recall_ms": _summary(indexed_ms),
            "levels": {level: sum(r.level == level for r in indexed) for level in ("none", "task", "object",
                                                                                     "instance")},
            "linear_scan_ms": None, "identical_to_linear_scan": None,
        }
        if n <= cfg.linear_max:
            scan = Recaller(store, text, image, RetrievalConfig(search="scan"))
            scanned_ms, scanned = _timed(scan, text, image, queries)
            differences = [d for a, b in zip(indexed, scanned, strict=True) for d in compare_recalls(a, b)]
            row["linear_scan_ms"] = _summary(scanned_ms)
            row["identical_to_linear_scan"] = not differences
            if differences:
                logger.warning("%d experiences: the index and the scan differ: %s", n, "; ".join(differences[:5]))
    path.unlink(missing_ok=True)
    logger.info("%d experiences: recall median %.2f ms", n, row["recall_ms"]["median"])
    return row


def run_memory_scale_benchmark(config: MemoryScaleConfig | None = None) -> dict[str, Any]:
    """Build each synthetic store, time recall through the index (and the linear scan up to ``linear_max``).

    Returns
    -------
    dict
        ``{"config", "machine", "sizes": [one row per size]}``; a row holds ``experiences``,
        ``tasks``, ``db_mb``, ``build_s``, ``index_build_s``, ``index_mb``, ``queries``,
        ``recall_ms`` (``median``, ``p95``, ``max``), ``levels`` (how many queries stopped at
        each level), ``linear_scan_ms`` and ``identical_to_linear_scan`` (None above ``linear_max``).
    """
    cfg = config or MemoryScaleConfig()
    text_name = MiniLMTextEmbedder.name if cfg.text_dim == MiniLMTextEmbedder.dim else f"synthetic-{cfg.text_dim}"
    colour_shape = ColourShapeImageEmbedder()
    image_name = colour_shape.name if cfg.image_dim == colour_shape.dim else f"synthetic-{cfg.image_dim}"
    with tempfile.TemporaryDirectory(prefix="tograsp-memory-scale-") as temporary:
        folder = Path(cfg.folder) if cfg.folder is not None else Path(temporary)
        folder.mkdir(parents=True, exist_ok=True)
        rows = [_one_size(n, cfg, folder, text_name, image_name) for n in cfg.sizes]
    return {
        "config": {**dataclasses.asdict(cfg), "sizes": list(cfg.sizes), "text_embedder": text_name,
                   "image_embedder": image_name},
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "numpy": np.__version__, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")},
        "sizes": rows,
    }
