"""Image-level retrieval precision: gallery from the tune split, queries from the test split."""

from __future__ import annotations

import pytest

from tograsp.bench.image_retrieval import ImageRetrievalBenchConfig, run_image_retrieval_benchmark
from tograsp.core.errors import InputError


def test_each_query_is_answered_by_its_nearest_gallery_view():
    result = run_image_retrieval_benchmark(ImageRetrievalBenchConfig(
        embedders=("colour-shape",), families=("hammer", "travel_mug"), gallery_views=2, query_views=2))
    assert result["gallery_views"] == 4 and result["query_views"] == 4
    row = result["embedders"]["colour-shape"]
    hits, total = (int(v) for v in row["precision_at_1"].split("/"))
    hits3, _ = (int(v) for v in row["precision_at_3"].split("/"))
    assert total == 4 and 0 <= hits <= hits3 <= total
    assert set(row["by_family_at_1"]) == {"hammer", "travel_mug"}
    assert row["embedder"].startswith("colour-shape")


def test_the_settings_are_checked():
    with pytest.raises(InputError, match="gallery_views"):
        ImageRetrievalBenchConfig(gallery_views=0)
    with pytest.raises(InputError, match="at least one embedder"):
        ImageRetrievalBenchConfig(embedders=())


def test_an_embedder_with_settings_is_compared_beside_the_default():
    result = run_image_retrieval_benchmark(ImageRetrievalBenchConfig(
        embedders=("colour-shape", "colour-shape[colour_weight=0.0]"), families=("hammer",), gallery_views=1,
        query_views=1))
    names = {spec: row["embedder"] for spec, row in result["embedders"].items()}
    assert set(names) == {"colour-shape", "colour-shape[colour_weight=0.0]"}
    assert names["colour-shape"] != names["colour-shape[colour_weight=0.0]"]  # the settings reached the embedder
    with pytest.raises(InputError, match="image embedder"):
        run_image_retrieval_benchmark(ImageRetrievalBenchConfig(embedders=("colour-shape[colour_weight=]",),
                                                                families=("hammer",), gallery_views=1, query_views=1))
