"""Image-level retrieval precision of the object-image embedders on held-out views.

Hi-RAGrasp's image level asks "which stored object does this view show?". Here the store (the
gallery) holds one view per (family, tune seed) of the generator's tune split, rendered by the
simulator's angled camera, each object cut out by the simulator's own instance mask (so the
segmenter's errors do not enter); the queries are views of the test split (other seeds, so other
instances, sizes, colours and poses, held-out variants included). A query is answered by its
nearest gallery view (cosine of the embeddings); precision@1 is the share of queries whose answer
is of the query's family, precision@3 the share with the family among the three nearest.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tograsp.core.errors import InputError, describe
from tograsp.core.observation import Observation

__all__ = ["ImageRetrievalBenchConfig", "run_image_retrieval_benchmark", "single_object_views",
           "single_object_observations", "DEFAULT_FAMILIES"]

logger = logging.getLogger(__name__)

#: The families of the generator the benchmark draws (tools and containers).
DEFAULT_FAMILIES = ("travel_mug", "kettle", "hammer", "knife", "fork", "spoon", "comb", "brush", "cup", "mug", "box")


@dataclass(frozen=True)
class ImageRetrievalBenchConfig:
    """Settings of :func:`run_image_retrieval_benchmark`.

    Attributes
    ----------
    embedders : tuple of str
        Image-embedder backend names (``tograsp doctor`` lists them), compared on the same views; one
        with settings is written ``name[key=value;...]`` (:func:`tograsp.backends.parse_backend_spec`).
    families : tuple of str
        Generator families drawn.
    gallery_views : int
        Views per family in the gallery (tune seeds 0 ...).
    query_views : int
        Views per family queried (test seeds 1000 ...).
    camera : str
        Simulated camera.
    """

    embedders: tuple[str, ...] = ("colour-shape", "efficientnet-lite0", 'efficientnet-lite0[orientation="image"]')
    families: tuple[str, ...] = DEFAULT_FAMILIES
    gallery_views: int = 5
    query_views: int = 5
    camera: str = "angled"

    def __post_init__(self) -> None:
        for name in ("gallery_views", "query_views"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1000:
                raise InputError(describe(f"ImageRetrievalBenchConfig.{name}", "an integer in [1, 1000]", value))
        if not self.embedders or not self.families:
            raise InputError(describe("ImageRetrievalBenchConfig", "at least one embedder and one family",
                                      (self.embedders, self.families)))


def single_object_views(families: Sequence[str], split: str, first_seed: int, count: int, camera: str
                        ) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
    """(family, seed, rgb, object mask) of ``count`` seeded single-object scenes per family of ``split``.

    The mask is the simulator's instance mask (what a person's correction would mark); views whose
    object shows fewer than 3 pixels are left out.
    """
    return [(family, seed, observation.rgb, mask)
            for family, seed, observation, mask in single_object_observations(families, split, first_seed, count,
                                                                                camera)]


def single_object_observations(families: Sequence[str], split: str, first_seed: int, count: int, camera: str
                               ) -> list[tuple[str, int, Observation, np.ndarray]]:
    """As :func:`single_object_views`, with the whole observation (depth and camera pose) instead of the image."""
    from tograsp.sim.world import SceneConfig, SimWorld

    views = []
    for family in families:
        for seed in range(first_seed, first_seed + count):
            with SimWorld.from_seed(seed, family, scene=SceneConfig(family=family, split=split)) as world:
                rendered = world.render(camera)
            mask = rendered.ground_truth.instance_mask == 1
            if mask.sum() >= 3:
                views.append((family, seed, rendered.observation, mask))
    return views


def run_image_retrieval_benchmark(config: ImageRetrievalBenchConfig | None = None) -> dict[str, Any]:
    """Embed the gallery and the queries with each embedder and score the nearest views; see the module docstring.

    Raises
    ------
    BackendUnavailableError
        When an embedder's packages are not installed.
    """
    from tograsp.backends import backend_instance, parse_backend_spec

    cfg = config or ImageRetrievalBenchConfig()
    gallery = single_object_views(cfg.families, "tune", 0, cfg.gallery_views, cfg.camera)
    queries = single_object_views(cfg.families, "test", 1000, cfg.query_views, cfg.camera)
    labels = np.array([family for family, *_ in gallery])
    results: dict[str, Any] = {}
    for name in cfg.embedders:
        backend, settings = parse_backend_spec(name, "image embedder")
        embedder = backend_instance("image_embedder", backend, settings or None)
        stored = np.stack([embedder.embed(rgb, mask) for _, _, rgb, mask in gallery])
        top1 = top3 = 0
        by_family: dict[str, list[int]] = {}
        for family, _, rgb, mask in queries:
            similarity = stored @ embedder.embed(rgb, mask)
            order = np.argsort(-similarity, kind="stable")
            hit1, hit3 = labels[order[0]] == family, family in labels[order[:3]]
            top1 += int(hit1)
            top3 += int(hit3)
            by_family.setdefault(family, [0, 0])
            by_family[family][0] += int(hit1)
            by_family[family][1] += 1
        n = len(queries)
        results[name] = {"embedder": embedder.name, "precision_at_1": f"{top1}/{n}", "precision_at_3": f"{top3}/{n}",
                         "by_family_at_1": {f: f"{k}/{t}" for f, (k, t) in sorted(by_family.items())}}
        logger.info("image retrieval: %s precision@1 %d/%d", name, top1, n)
    return {"config": {"embedders": list(cfg.embedders), "families": list(cfg.families),
                       "gallery": f"tune seeds 0-{cfg.gallery_views - 1}",
                       "queries": f"test seeds 1000-{1000 + cfg.query_views - 1}", "camera": cfg.camera},
            "gallery_views": len(gallery), "query_views": len(queries), "embedders": results}
