"""The learned perception backends (grounded-sam, sam-parts, OWLv2, Grounding DINO, SAM) on tiny models built here.

Tiny random-initialised models of each architecture (one or two layers, hidden sizes of 16-32,
64-pixel inputs) and tiny tokenizers are written with ``save_pretrained`` into a session
folder, then loaded by the backends exactly as real checkpoints are (``local_files_only``).
Some output layers are set to known values so that what the tests check does not depend on
the random weights: the detectors' boxes are centred on their anchors and span the whole
image (every box holds the image centre), OWLv2's scores are ``sigmoid(cosine)`` (in [0.27,
0.73]), and one SAM folder ("whole") predicts every pixel as foreground. The pre- and
post-processing tests need neither torch nor transformers; the rest skip without them.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.grasping.scenes import Cylinder, look_at, render
from tograsp.core.errors import BackendUnavailableError, ConfigError, InputError
from tograsp.core.registry import module_available
from tograsp.perception.learned.grounded_sam import GroundedSamConfig, GroundedSamSegmenter, box_mask
from tograsp.perception.learned.loading import (
    MODEL_SPECS,
    MODELS_ENV,
    check_model_folder,
    clear_model_cache,
    model_folder_status,
)
from tograsp.perception.learned.processing import (
    CLIP_MEAN,
    CLIP_STD,
    IMAGENET_MEAN,
    IMAGENET_STD,
    box_iou,
    box_nms,
    grounding_dino_caption,
    grounding_dino_pixels,
    grounding_dino_resized_shape,
    mask_iou,
    mask_nms,
    owlv2_boxes_to_pixels,
    owlv2_pixels,
    relative_boxes_to_pixels,
    sam_coordinates,
    sam_pixels,
    sam_resized_shape,
    stability_scores,
)
from tograsp.perception.learned.sam_parts import SamPartProposer, SamPartsConfig, grid_points
from tograsp.perception.parts import PartsConfig, geometric_parts
from tograsp.perception.tabletop import segment_tabletop

HAVE_MODELS = module_available("torch") and module_available("transformers")
needs_models = pytest.mark.skipif(not HAVE_MODELS, reason="torch/transformers not installed: pip install "
                                                          "'tograsp[models]'")

# ---------------------------------------------------------------------------------------- preprocessing (numpy)


def test_owlv2_pads_a_2x3_image_to_a_square_with_grey_and_clip_normalises():
    rgb = np.array([[[0, 0, 0], [255, 255, 255], [51, 102, 153]],
                    [[255, 0, 0], [0, 255, 0], [0, 0, 255]]], np.uint8)
    pixels = owlv2_pixels(rgb, image_size=3)  # already 3 x 3 once padded: no resize
    assert pixels.shape == (3, 3, 3) and pixels.dtype == np.float32
    mean, std = np.array(CLIP_MEAN), np.array(CLIP_STD)
    expected = np.full((3, 3, 3), 0.5)
    expected[:2] = rgb / 255.0
    np.testing.assert_allclose(pixels, ((expected - mean) / std).transpose(2, 0, 1), rtol=1e-6)
    np.testing.assert_allclose(pixels[:, 2, 1], (0.5 - mean) / std, rtol=1e-6)  # the grey padding row
    black = owlv2_pixels(rgb, image_size=3, pad_value=0.0)
    np.testing.assert_allclose(black[:, 2, 0], -mean / std, rtol=1e-6)


def test_owlv2_resize_keeps_a_constant_image_and_the_value_range():
    grey = np.full((30, 40, 3), 200, np.uint8)
    pixels = owlv2_pixels(grey, image_size=16, pad_value=200 / 255)
    assert pixels.shape == (3, 16, 16)
    value = (200 / 255 - np.array(CLIP_MEAN)) / np.array(CLIP_STD)
    np.testing.assert_allclose(pixels, np.broadcast_to(value[:, None, None], pixels.shape), rtol=1e-5)
    noise = np.random.default_rng(0).integers(0, 256, (30, 40, 3), dtype=np.uint8)
    out = owlv2_pixels(noise, image_size=16) * np.array(CLIP_STD)[:, None, None] + np.array(CLIP_MEAN)[:, None, None]
    assert out.min() >= noise.min() / 255 - 1e-6 and out.max() <= noise.max() / 255 + 1e-6  # clipped to the input


def test_sam_resizes_the_longest_side_pads_with_zeros_and_imagenet_normalises():
    rgb = np.full((2, 3, 3), 128, np.uint8)
    pixels, resized = sam_pixels(rgb, image_size=6)
    assert resized == (4, 6) == sam_resized_shape(2, 3, 6)
    assert pixels.shape == (3, 6, 6)
    value = (128 / 255 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD)
    np.testing.assert_allclose(pixels[:, :4, :], np.broadcast_to(value[:, None, None], (3, 4, 6)), rtol=1e-6)
    assert np.all(pixels[:, 4:, :] == 0.0)  # padding after normalisation: zeros
    assert sam_resized_shape(480, 640, 1024) == (768, 1024)
    assert sam_resized_shape(3, 1000, 1024) == (3, 1024)  # rounded to the nearest pixel: 3.072 -> 3


def test_sam_coordinates_scale_points_and_boxes_into_the_resized_frame():
    points = np.array([[0.0, 0.0], [640.0, 480.0], [320.0, 240.0]])
    scaled = sam_coordinates(points, (480, 640), (768, 1024))
    np.testing.assert_allclose(scaled, [[0, 0], [1024, 768], [512, 384]])
    box = np.array([[10.0, 20.0, 110.0, 220.0]])
    np.testing.assert_allclose(sam_coordinates(box.reshape(1, 2, 2), (480, 640), (768, 1024)).reshape(1, 4),
                               [[16.0, 32.0, 176.0, 352.0]])


def test_grounding_dino_resize_rule_and_caption():
    assert grounding_dino_resized_shape(480, 640) == (800, 1066)
    assert grounding_dino_resized_shape(640, 480) == (1066, 800)
    assert grounding_dino_resized_shape(100, 2000) == (67, 1333)  # the longer side caps the scale
    assert grounding_dino_resized_shape(800, 900) == (800, 900)
    pixels = grounding_dino_pixels(np.full((6, 8, 3), 255, np.uint8), shortest_edge=3, longest_edge=10)
    assert pixels.shape == (3, 3, 4)
    np.testing.assert_allclose(pixels[:, 0, 0], (1.0 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD), rtol=1e-6)
    assert grounding_dino_caption("  Travel  Mug. ") == "travel mug."
    with pytest.raises(InputError, match="query"):
        grounding_dino_caption(" . ")
    with pytest.raises(InputError, match="longest_edge"):
        grounding_dino_resized_shape(10, 10, 800, 10)


def test_boxes_are_rescaled_back_to_pixels():
    # OWLv2: relative to the padded square (side = max(H, W) = 200), then clipped to the 100 x 200 image
    boxes = owlv2_boxes_to_pixels(np.array([[0.5, 0.25, 0.5, 0.5], [0.25, 0.75, 0.2, 0.2]]), 100, 200)
    np.testing.assert_allclose(boxes, [[50, 0, 150, 100], [30, 100, 70, 100]])
    # Grounding DINO: relative to the image itself
    np.testing.assert_allclose(relative_boxes_to_pixels(np.array([[0.5, 0.5, 0.5, 0.5]]), 100, 200),
                               [[50, 25, 150, 75]])
    with pytest.raises(InputError, match="rgb"):
        owlv2_pixels(np.zeros((4, 4), np.uint8), 8)


def test_box_and_mask_suppression_keep_the_best_of_each_overlapping_group():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30], [0, 0, 0, 5]], float)
    assert box_iou(boxes[:1], boxes[1:2])[0, 0] == pytest.approx(81 / 119)
    assert box_iou(boxes[3:], boxes[3:])[0, 0] == 0.0  # an empty box overlaps nothing
    np.testing.assert_array_equal(box_nms(boxes[:3], np.array([0.5, 0.9, 0.7]), 0.5), [1, 2])
    masks = np.zeros((3, 8, 8), bool)
    masks[0, :4] = True
    masks[1, :5] = True
    masks[2, 6:] = True
    assert mask_iou(masks[:1], masks[1:2])[0, 0] == pytest.approx(0.8)
    np.testing.assert_array_equal(mask_nms(masks, np.array([0.9, 0.8, 0.1]), 0.7), [0, 2])
    logits = np.array([[[2.0, 0.5], [-0.5, -2.0]]])
    assert stability_scores(logits, 0.0, 1.0)[0] == pytest.approx(1 / 3)  # > 1: one pixel; > -1: three


@settings(max_examples=40)
@given(st.lists(st.tuples(st.floats(0, 90), st.floats(0, 90), st.floats(1, 30), st.floats(1, 30),
                          st.floats(0, 1)), min_size=1, max_size=12), st.floats(0.05, 1.0))
def test_box_suppression_keeps_the_best_and_no_overlapping_pair(rows, threshold):
    data = np.array(rows)
    boxes = np.concatenate([data[:, :2], data[:, :2] + data[:, 2:4]], axis=1)
    keep = box_nms(boxes, data[:, 4], threshold)
    assert data[keep[0], 4] == data[:, 4].max()
    assert len(set(keep.tolist())) == len(keep) and np.all(np.diff(data[keep, 4]) <= 0)
    iou = box_iou(boxes[keep], boxes[keep])
    assert np.all(iou[~np.eye(len(keep), dtype=bool)] <= threshold)
    dropped = np.setdiff1d(np.arange(len(boxes)), keep)
    if len(dropped):  # each dropped box overlaps a kept one too much
        assert np.all(box_iou(boxes[dropped], boxes[keep]).max(axis=1) > threshold)


def test_grid_points_fall_on_the_mask_and_thin_masks_are_sampled():
    mask = np.zeros((20, 30), bool)
    mask[5:15, 10:20] = True
    points = grid_points(mask, 4, 32)
    assert len(points) == 16 and mask[points[:, 1], points[:, 0]].all()
    assert len(grid_points(mask, 8, 10)) == 10
    thin = np.zeros((20, 30), bool)
    thin[10, 2:28] = True  # one row: the grid's rows miss it
    sampled = grid_points(thin, 4, 8)
    assert 1 <= len(sampled) <= 8 and thin[sampled[:, 1], sampled[:, 0]].all()
    assert grid_points(np.zeros((4, 4), bool), 4, 8).shape == (0, 2)
    inside = box_mask(np.array([2.0, 1.0, 5.0, 3.0]), (6, 8))
    assert inside.sum() == 3 * 2 and inside[1:3, 2:5].all()
    assert box_mask(np.array([2.0, 1.0, 5.0, 3.0]), (6, 8), 1).sum() == 5 * 4


def _hf_processor(model: str, pil_class: str, numpy_class: str):
    """transformers' own image processor (its PIL/numpy one: no torchvision), or a skip."""
    import importlib

    for module, name in ((f"transformers.models.{model}.image_processing_pil_{model}", pil_class),
                         (f"transformers.models.{model}.image_processing_{model}", numpy_class)):
        try:
            return getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            continue
    pytest.skip(f"no {pil_class} or {numpy_class} in this transformers")


@needs_models
def test_preprocessing_matches_the_transformers_image_processors():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    square = rng.integers(0, 256, (40, 40, 3), dtype=np.uint8)  # OWLv2's pad value differs between versions
    owl = _hf_processor("owlv2", "Owlv2ImageProcessorPil", "Owlv2ImageProcessor")(size={"height": 16, "width": 16})
    np.testing.assert_allclose(owlv2_pixels(square, 16), owl(images=square, return_tensors="np")["pixel_values"][0],
                               atol=1e-5)
    sam = _hf_processor("sam", "SamImageProcessorPil", "SamImageProcessor")(
        size={"longest_edge": 64}, pad_size={"height": 64, "width": 64})
    theirs = sam(images=image, return_tensors="np")
    mine, resized = sam_pixels(image, 64)
    np.testing.assert_allclose(mine, theirs["pixel_values"][0], atol=1e-5)
    assert list(resized) == [int(v) for v in theirs["reshaped_input_sizes"][0]]
    dino = _hf_processor("grounding_dino", "GroundingDinoImageProcessorPil", "GroundingDinoImageProcessor")(
        size={"shortest_edge": 50, "longest_edge": 80})
    np.testing.assert_allclose(grounding_dino_pixels(image, 50, 80), dino(images=image, return_tensors="np")
                               ["pixel_values"][0], atol=1e-5)
    assert "torchvision" not in sys.modules


def test_configs_check_their_settings():
    with pytest.raises(ConfigError, match="box_threshold"):
        GroundedSamConfig(box_threshold=1.5)
    with pytest.raises(ConfigError, match="detector"):
        GroundedSamConfig(detector="yolo")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="device"):
        GroundedSamConfig(device="")
    with pytest.raises(ConfigError, match="min_part_fraction"):
        SamPartsConfig(min_part_fraction=0.5, max_part_fraction=0.4)
    with pytest.raises(ConfigError, match="points_per_side"):
        SamPartsConfig(points_per_side=0)
    assert GroundedSamConfig(detector="grounding-dino").detector_config().box_threshold == 0.35
    assert GroundedSamConfig(box_threshold=0.2).detector_config().score_threshold == 0.2


# ---------------------------------------------------------------------------------------- missing pieces


def test_missing_transformers_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "transformers", None)  # import transformers now fails
    with pytest.raises(BackendUnavailableError, match=r"pip install 'tograsp\[models\]'"):
        GroundedSamSegmenter(GroundedSamConfig(sam_dir=str(tmp_path))).load()
    with pytest.raises(BackendUnavailableError, match=r"no module named '(torch|transformers)'.*tograsp\[models\]"):
        SamPartProposer().load()
    from tograsp.backends import build_registries

    entry = build_registries(load_entry_points=False)["object_segmenter"].entry("grounded-sam")
    assert not entry.availability().available and "tograsp[models]" in entry.install_hint()


@needs_models
def test_missing_folder_says_what_to_download_and_where(tmp_path, monkeypatch):
    missing = tmp_path / "nowhere"
    with pytest.raises(BackendUnavailableError, match=r"sam_dir=.*nowhere.*facebook/sam-vit-base.*save_pretrained"):
        SamPartProposer(SamPartsConfig(sam_dir=str(missing))).load()
    monkeypatch.setenv(MODELS_ENV, str(tmp_path / "root"))
    with pytest.raises(BackendUnavailableError, match=r"detector_dir=.*root/owlv2-base-patch16-ensemble.*"
                                                      r"TOGRASP_MODELS_DIR.*google/owlv2-base-patch16-ensemble"):
        GroundedSamSegmenter().load()
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(BackendUnavailableError, match="without config.json"):
        check_model_folder("sam", str(empty), "sam_dir")


# ---------------------------------------------------------------------------------------- tiny models


def _word_tokenizer(max_length: int):
    """A WordLevel tokenizer (CLIP-like: BOS first, EOS the highest id, pad 0)."""
    from tokenizers import Tokenizer, models, normalizers, pre_tokenizers, processors
    from transformers import PreTrainedTokenizerFast

    words = ["a", "photo", "of", "the", "mug", "travel", "hammer", "kettle", "pan", "box", "cup", "."]
    vocab = {"<pad>": 0, "<unk>": 1, **{w: i + 2 for i, w in enumerate(words)}}
    vocab["<bos>"], vocab["<eos>"] = len(vocab), len(vocab) + 1
    tokenizer = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
    tokenizer.normalizer = normalizers.Lowercase()
    tokenizer.pre_tokenizer = pre_tokenizers.Sequence([pre_tokenizers.WhitespaceSplit(), pre_tokenizers.Punctuation()])
    tokenizer.post_processor = processors.TemplateProcessing(
        single="<bos> $A <eos>", special_tokens=[("<bos>", vocab["<bos>"]), ("<eos>", vocab["<eos>"])])
    return PreTrainedTokenizerFast(tokenizer_object=tokenizer, pad_token="<pad>", unk_token="<unk>",
                                   bos_token="<bos>", eos_token="<eos>", model_max_length=max_length), len(vocab)


def _bert_tokenizer(folder: Path):
    """A BERT WordPiece tokenizer whose special ids are bert-base-uncased's (Grounding DINO relies on them)."""
    from transformers import BertTokenizer

    special = {0: "[PAD]", 100: "[UNK]", 101: "[CLS]", 102: "[SEP]", 103: "[MASK]", 1012: ".", 1029: "?"}
    tokens = [special.get(i, f"[unused{i}]") for i in range(1040)]
    for k, word in enumerate(["a", "mug", "travel", "hammer", "kettle", "pan", "box", "cup", "the"]):
        tokens[200 + k] = word
    folder.mkdir(parents=True)
    (folder / "vocab.txt").write_text("\n".join(tokens) + "\n")
    return BertTokenizer.from_pretrained(str(folder), local_files_only=True), len(tokens)


def _save_owlv2(folder: Path) -> None:
    import torch
    from transformers import Owlv2Config, Owlv2ForObjectDetection

    tokenizer, vocab = _word_tokenizer(16)
    torch.manual_seed(0)
    config = Owlv2Config(
        text_config={"vocab_size": vocab, "hidden_size": 16, "intermediate_size": 32, "num_hidden_layers": 1,
                     "num_attention_heads": 2, "max_position_embeddings": 16, "pad_token_id": 0,
                     "bos_token_id": vocab - 2, "eos_token_id": vocab - 1},
        vision_config={"hidden_size": 16, "intermediate_size": 32, "num_hidden_layers": 1, "num_attention_heads": 2,
                       "image_size": 64, "patch_size": 16},
        projection_dim=16)
    model = Owlv2ForObjectDetection(config).eval()
    with torch.no_grad():
        model.box_head.dense2.weight.zero_()  # boxes: anchored on their patch, as large as the image
        model.box_head.dense2.bias.copy_(torch.tensor([0.0, 0.0, 12.0, 12.0]))
        for head in (model.class_head.logit_shift, model.class_head.logit_scale):
            head.weight.zero_()  # logit = cosine(image, query) in [-1, 1]: scores in [0.27, 0.73]
            head.bias.zero_()
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)


def _save_grounding_dino(folder: Path) -> None:
    import torch
    from transformers import BertConfig, GroundingDinoConfig, GroundingDinoForObjectDetection, SwinConfig

    tokenizer, vocab = _bert_tokenizer(folder.parent / "bert-vocab")
    torch.manual_seed(0)
    config = GroundingDinoConfig(
        backbone_config=SwinConfig(image_size=64, patch_size=4, embed_dim=8, depths=[1, 1, 1, 1],
                                   num_heads=[1, 1, 1, 1], window_size=4, out_indices=[2, 3, 4],
                                   out_features=["stage2", "stage3", "stage4"]),
        text_config=BertConfig(vocab_size=vocab, hidden_size=16, num_hidden_layers=1, num_attention_heads=2,
                               intermediate_size=32, max_position_embeddings=64),
        d_model=32, encoder_layers=1, decoder_layers=2, encoder_attention_heads=2, decoder_attention_heads=2,
        encoder_ffn_dim=32, decoder_ffn_dim=32, num_queries=8, encoder_n_points=2, decoder_n_points=2,
        max_text_len=32, num_feature_levels=3)
    model = GroundingDinoForObjectDetection(config).eval()
    with torch.no_grad():
        last = model.bbox_embed[0].layers[-1]  # shared by the encoder's proposals and every decoder layer
        last.weight.zero_()
        last.bias.copy_(torch.tensor([0.0, 0.0, 12.0, 12.0]))
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)


def _save_sam(folder: Path, whole: bool) -> None:
    import torch
    from transformers import SamConfig, SamMaskDecoderConfig, SamModel, SamPromptEncoderConfig, SamVisionConfig

    torch.manual_seed(1)
    config = SamConfig(
        vision_config=SamVisionConfig(hidden_size=16, num_hidden_layers=2, num_attention_heads=2, mlp_dim=32,
                                      image_size=64, patch_size=8, output_channels=16, global_attn_indexes=[1],
                                      window_size=4, num_pos_feats=8),
        prompt_encoder_config=SamPromptEncoderConfig(hidden_size=16, image_size=64, patch_size=8,
                                                     mask_input_channels=4),
        mask_decoder_config=SamMaskDecoderConfig(hidden_size=16, num_hidden_layers=2, num_attention_heads=2,
                                                 mlp_dim=32, iou_head_hidden_dim=16))
    model = SamModel(config).eval()
    if whole:  # every mask logit the same positive constant: every prompt's mask is the whole image
        with torch.no_grad():
            decoder = model.mask_decoder
            decoder.upscale_conv2.weight.zero_()
            decoder.upscale_conv2.bias.fill_(1.0)
            for mlp in decoder.output_hypernetworks_mlps:
                mlp.proj_out.weight.zero_()
                mlp.proj_out.bias.fill_(2.0)
    model.save_pretrained(folder)


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory) -> dict[str, str]:
    """Folders of tiny models: owlv2, grounding-dino, sam (random masks), sam-whole (whole-image masks)."""
    if not HAVE_MODELS:
        pytest.skip("torch/transformers not installed: pip install 'tograsp[models]'")
    root = tmp_path_factory.mktemp("models")
    folders = {"owlv2": root / MODEL_SPECS["owlv2"].folder, "grounding-dino": root / MODEL_SPECS["grounding-dino"]
               .folder, "sam": root / MODEL_SPECS["sam"].folder, "sam-whole": root / "sam-whole"}
    _save_owlv2(folders["owlv2"])
    _save_grounding_dino(folders["grounding-dino"])
    _save_sam(folders["sam"], whole=False)
    _save_sam(folders["sam-whole"], whole=True)
    return {"root": str(root), **{k: str(v) for k, v in folders.items()}}


@pytest.fixture(scope="module")
def mug_scene():
    """A ray-cast upright cylinder (a mug's body) 0.45 m in front of the base, painted red, 120 x 160.

    The principal point puts the object at pixel (100, 98), inside every box of the tiny OWLv2.
    """
    K = np.array([[120.0, 0.0, 100.0], [0.0, 120.0, 98.0], [0.0, 0.0, 1.0]])
    T = look_at([0.45, -0.32, 0.42], [0.45, 0.0, 0.04])
    obs = render([Cylinder((0.45, 0.0), 0.04, 0.1)], T, K, size=(120, 160))
    base = segment_tabletop(obs)
    rgb = obs.rgb.copy()
    rgb[base.objects.masks[0]] = (200, 40, 30)
    return replace(obs, rgb=rgb), base.objects.masks[0]


# ---------------------------------------------------------------------------------------- detectors and SAM


@needs_models
@pytest.mark.parametrize("name", ["owlv2", "grounding-dino"])
def test_detectors_return_pixel_boxes_above_the_threshold_best_first(tiny_models, mug_scene, name):
    from tograsp.perception.learned.detection import (
        GroundingDinoDetector,
        GroundingDinoDetectorConfig,
        Owlv2Detector,
        Owlv2DetectorConfig,
    )

    obs, _ = mug_scene
    h, w = obs.height, obs.width

    def make(threshold: float, most: int = 10):
        if name == "owlv2":
            return Owlv2Detector(Owlv2DetectorConfig(model_dir=tiny_models[name], score_threshold=threshold,
                                                     max_detections=most, nms_iou=1.0, num_threads=1))
        return GroundingDinoDetector(GroundingDinoDetectorConfig(
            model_dir=tiny_models[name], box_threshold=threshold, text_threshold=0.0, max_detections=most,
            nms_iou=1.0, shortest_edge=64, longest_edge=100, num_threads=1))

    found = make(0.0).detect(obs.rgb, "mug")
    assert found.detector == name and found.query == "mug" and found.image_hw == (h, w) and len(found) > 0
    assert found.boxes_xyxy.shape == (len(found), 4) and found.scores.shape == (len(found),)
    assert np.all(np.diff(found.scores) <= 0) and np.all((found.scores >= 0) & (found.scores <= 1))
    boxes = found.boxes_xyxy
    assert np.all(boxes[:, [0, 2]] >= 0) and np.all(boxes[:, [0, 2]] <= w)
    assert np.all(boxes[:, [1, 3]] >= 0) and np.all(boxes[:, [1, 3]] <= h)
    # the boxes' centres are their anchors and their sizes the whole (padded) image: OWLv2's anchors are patch
    # corners (1/4 ... 1 of the 160-pixel padded square), so every box holds [80, 120] x [80, 120]; Grounding
    # DINO's anchors lie anywhere in the image, so every box holds its centre
    low, high = ((80.5, 119.5), (80.5, 119.5)) if name == "owlv2" else ((w / 2, w / 2), (h / 2, h / 2))
    assert np.all((boxes[:, 0] <= low[0]) & (boxes[:, 2] >= low[1]) & (boxes[:, 1] <= high[0])
                  & (boxes[:, 3] >= high[1]))
    assert len(make(0.0, most=2).detect(obs.rgb, "mug")) == 2
    middle = float(np.median(found.scores))
    above = make(middle).detect(obs.rgb, "mug")
    assert 0 < len(above) <= len(found) and np.all(above.scores >= middle)
    none = make(1.0).detect(obs.rgb, "mug")
    assert len(none) == 0 and 1.0 > none.best_score >= found.scores.max()  # the best miss, before the threshold
    assert len(make(0.0).detect(obs.rgb, "travel mug")) > 0
    assert json.loads(json.dumps(found.to_json()))["detector"] == name


@needs_models
def test_owlv2_scores_are_the_query_similarity_and_suppression_merges_the_large_boxes(tiny_models, mug_scene):
    from tograsp.perception.learned.detection import Owlv2Detector, Owlv2DetectorConfig

    obs, _ = mug_scene
    every = Owlv2Detector(Owlv2DetectorConfig(model_dir=tiny_models["owlv2"], score_threshold=0.0, nms_iou=1.0,
                                              max_detections=100, num_threads=1)).detect(obs.rgb, "mug")
    assert np.all((every.scores > 0.26) & (every.scores < 0.74))  # sigmoid of a cosine
    merged = Owlv2Detector(Owlv2DetectorConfig(model_dir=tiny_models["owlv2"], score_threshold=0.0, nms_iou=0.3,
                                               max_detections=100, num_threads=1)).detect(obs.rgb, "mug")
    assert len(merged) < len(every) and merged.scores[0] == every.scores[0]
    with pytest.raises(InputError, match="query"):
        Owlv2Detector(Owlv2DetectorConfig(model_dir=tiny_models["owlv2"])).detect(obs.rgb, "  ")


@needs_models
def test_sam_masks_come_back_at_the_image_size(tiny_models, mug_scene):
    from tograsp.perception.learned.sam import SamPredictor

    obs, _ = mug_scene
    sam = SamPredictor(tiny_models["sam"], num_threads=1)
    embedding = sam.embed(obs.rgb)
    assert embedding.original_hw == (120, 160) and embedding.resized_hw == (48, 64)
    by_points = sam.predict(embedding, points_xy=np.array([[80.0, 60.0], [10.0, 10.0]]))
    assert by_points.masks.shape == (2, 3, 120, 160) and by_points.masks.dtype == bool
    assert by_points.predicted_iou.shape == (2, 3) and np.all((by_points.stability >= 0) & (by_points.stability <= 1))
    by_box = sam.predict(embedding, boxes_xyxy=np.array([[40.0, 20.0, 120.0, 100.0]]), multimask=False)
    assert by_box.masks.shape == (1, 1, 120, 160)
    whole = SamPredictor(tiny_models["sam-whole"], num_threads=1)
    assert whole.predict(whole.embed(obs.rgb), points_xy=np.array([[5.0, 5.0]])).masks.all()
    with pytest.raises(InputError, match="points_xy or boxes_xyxy"):
        sam.predict(embedding)


# ---------------------------------------------------------------------------------------- grounded-sam


def _grounded(tiny_models, **settings) -> GroundedSamSegmenter:
    base = {"detector_dir": tiny_models["owlv2"], "sam_dir": tiny_models["sam-whole"], "box_threshold": 0.0,
            "min_object_pixels": 50, "num_threads": 1}
    return GroundedSamSegmenter(GroundedSamConfig(**{**base, **settings}))


@needs_models
@pytest.mark.parametrize("detector", ["owlv2", "grounding-dino"])
def test_grounded_sam_masks_the_detected_object_off_the_table(tiny_models, mug_scene, detector):
    obs, truth = mug_scene
    extra = {"text_threshold": 0.0, "shortest_edge": 64, "longest_edge": 100} if detector == "grounding-dino" else {}
    segmenter = _grounded(tiny_models, detector=detector, detector_dir=tiny_models[detector], **extra)
    found = segmenter.segment(obs, query="mug")
    assert found.fallback_reason is None and found.source == "grounded-sam" and found.table is not None
    objects = found.objects
    assert objects.kind == "object" and objects.masks.shape[1:] == (120, 160)
    assert set(objects.methods) == {f"grounded-sam:{detector}+sam"} and set(objects.labels) == {"mug"}
    # whole-image SAM masks, clipped to their boxes, minus the table
    on_table = obs.valid_depth & ~found.above_table
    boxes = [box_mask(box, (120, 160), segmenter.config.box_margin_px) for box in found.detections.boxes_xyxy]
    for mask in objects.masks:
        assert not (mask & on_table).any() and not (mask & ~truth).any()  # only the object stands on the table
        assert any(not (mask & ~box).any() for box in boxes)  # inside the (grown) box that prompted it
    assert np.all((objects.scores >= 0) & (objects.scores <= 1)) and np.all(np.diff(objects.scores) <= 0)
    if detector == "owlv2":  # every box holds the object: the identical masks of the boxes are one candidate
        assert len(objects) == 1 and (objects.masks[0] & truth).sum() >= 0.95 * truth.sum()


@needs_models
def test_grounded_sam_falls_back_to_the_tabletop_with_the_reason(tiny_models, mug_scene):
    obs, truth = mug_scene
    blind = _grounded(tiny_models, box_threshold=0.8)  # OWLv2's scores here stay under 0.73
    found = blind.segment(obs, query="mug")
    assert found.source == "tabletop" and len(found.detections) == 0
    assert "owlv2 found no 'mug' scoring >= 0.80" in found.fallback_reason
    assert "tabletop segmenter's 1 candidate(s)" in found.fallback_reason
    np.testing.assert_array_equal(found.objects.masks, segment_tabletop(obs).objects.masks)
    unparsed = blind.segment(obs, query=None)
    assert unparsed.detections is None and "no object name" in unparsed.fallback_reason
    strict = _grounded(tiny_models, box_threshold=0.8, fallback=False).segment(obs, query="mug")
    assert len(strict.objects) == 0 and strict.source == "none" and "fallback off" in strict.fallback_reason
    too_few = _grounded(tiny_models, min_object_pixels=10 * int(truth.sum())).segment(obs, query="mug")
    assert too_few.source == "tabletop" and "fewer than" in too_few.fallback_reason


# ---------------------------------------------------------------------------------------- sam-parts


@needs_models
def test_sam_parts_lie_in_the_object_and_carry_cue_labels(tiny_models, mug_scene):
    obs, mask = mug_scene
    config = SamPartsConfig(sam_dir=tiny_models["sam"], pred_iou_threshold=0.0, stability_threshold=0.0,
                            min_part_fraction=0.0, max_part_fraction=1.0, max_parts=4, points_per_side=4,
                            parts=PartsConfig(first_id=3), num_threads=1)
    found = SamPartProposer(config).propose_parts(obs, mask, 0.0)
    parts = found.candidates
    assert found.fallback_reason is None and 1 <= len(parts) <= 4 and found.prompts >= 1
    assert parts.kind == "part" and parts.ids[0] == 3 and set(parts.methods) == {"sam-parts"}
    assert parts.masks.shape[1:] == mask.shape and not (parts.masks & ~mask).any()
    assert np.all((parts.scores >= 0) & (parts.scores <= 1))
    cue_labels = set(geometric_parts(obs, mask, 0.0).candidates.labels)
    for label, cue in zip(parts.labels, found.cues, strict=True):
        assert label in cue_labels or label.startswith("segment "), label
        assert cue.label == label and cue.points >= PartsConfig().min_part_points and cue.height_m > 0
    assert mask_iou(parts.masks, parts.masks)[~np.eye(len(parts), dtype=bool)].max(initial=0) <= 0.7
    assert found.shape == "upright" and found.height_m == pytest.approx(0.1, abs=0.01)


@needs_models
def test_sam_parts_fall_back_to_the_geometric_cues_with_the_reason(tiny_models, mug_scene):
    obs, mask = mug_scene
    # every mask is the whole object: more than max_part_fraction of it
    whole = SamPartProposer(SamPartsConfig(sam_dir=tiny_models["sam-whole"], num_threads=1))
    found = whole.propose_parts(obs, mask, 0.0)
    geometric = geometric_parts(obs, mask, 0.0)
    assert found.candidates.labels == geometric.candidates.labels
    assert "SAM kept none of the" in found.fallback_reason and "geometric cues'" in found.fallback_reason
    off = SamPartProposer(SamPartsConfig(sam_dir=tiny_models["sam-whole"], geometric_fallback=False, num_threads=1))
    assert len(off.propose_parts(obs, mask, 0.0).candidates) == 0
    tiny = np.zeros_like(mask)
    tiny[60, 80] = True
    with pytest.raises(InputError, match="valid depth"):
        whole.propose_parts(obs, tiny, 0.0)


# ---------------------------------------------------------------------------------------- registry, pipeline, CLI


@pytest.fixture
def fresh_backends():
    from tograsp.backends import reset_registries

    reset_registries()
    clear_model_cache()
    yield
    reset_registries()
    clear_model_cache()


@needs_models
def test_backends_are_built_once_per_config_and_share_one_sam(tiny_models, fresh_backends):
    from tograsp.backends import backend_instance

    options = {"detector_dir": tiny_models["owlv2"], "sam_dir": tiny_models["sam"]}
    segmenter = backend_instance("object_segmenter", "grounded-sam", options)
    assert isinstance(segmenter, GroundedSamSegmenter)
    assert backend_instance("object_segmenter", "grounded-sam", dict(options)) is segmenter
    parts = backend_instance("part_proposer", "sam-parts", {"sam_dir": tiny_models["sam"]})
    assert isinstance(parts, SamPartProposer)
    segmenter.load()
    parts.load()
    assert segmenter.sam._model is parts.sam._model  # one SAM in memory for both
    with pytest.raises(ConfigError, match="unknown key"):
        backend_instance("part_proposer", "sam-parts", {"sam_folder": "x"})


def _pipeline_config(tiny_models, **backend_options):
    from tograsp.grasping.reachability import ReachabilityConfig
    from tograsp.pipeline import PipelineConfig

    options = {"grounded-sam": {"detector_dir": tiny_models["owlv2"], "sam_dir": tiny_models["sam-whole"],
                                "box_threshold": 0.0, "min_object_pixels": 50, "num_threads": 1},
               "sam-parts": {"sam_dir": tiny_models["sam"], "pred_iou_threshold": 0.0, "stability_threshold": 0.0,
                             "points_per_side": 4, "num_threads": 1}}
    for name, extra in backend_options.items():
        options[name.replace("_", "-")] = {**options[name.replace("_", "-")], **extra}
    return PipelineConfig(semantic_isolation=True, critic=True, object_segmenter="grounded-sam",
                          part_proposer="sam-parts", backend_options=options,
                          reachability=ReachabilityConfig(base_frame="world"))


@needs_models
def test_select_grasp_with_grounded_sam_and_sam_parts_is_recorded(tiny_models, mug_scene, fresh_backends):
    from tograsp.core.decision_record import DecisionRecord
    from tograsp.pipeline import select_grasp

    obs, truth = mug_scene
    selection = select_grasp(obs, "pour water from the mug", _pipeline_config(tiny_models))
    record = selection.record
    stages = {s.name: s for s in record.stages}
    assert stages["objects"].backend == "grounded-sam" and "objects" not in record.fallbacks
    assert stages["parts"].backend == "sam-parts+rule"
    assert (selection.target_mask & truth).sum() >= 0.95 * truth.sum()
    assert set(selection.parts.methods) == {"sam-parts"} and not (selection.parts.masks & ~selection.target_mask).any()
    assert record.stage("parse").output["task"]["target_object"] == "mug"
    assert len(record.stage("parts").output["candidates"]) == len(selection.parts)
    again = DecisionRecord.from_json(json.loads(json.dumps(record.to_json())))
    assert again.config["object_segmenter"] == "grounded-sam"
    assert again.config["backend_options"]["sam-parts"]["sam_dir"] == tiny_models["sam"]

    blind = select_grasp(obs, "pour water from the mug", _pipeline_config(
        tiny_models, grounded_sam={"box_threshold": 0.8}, sam_parts={"sam_dir": tiny_models["sam-whole"]}))
    assert "owlv2 found no 'mug'" in blind.record.fallbacks["objects"]
    assert "tabletop segmenter's" in blind.record.fallbacks["objects"]
    assert "sam-parts: SAM kept none" in blind.record.fallbacks["parts"]
    assert set(blind.parts.methods) == {"geometric-cues"}
    assert "torchvision" not in sys.modules  # preprocessing is tograsp's, the tokenizers need none


@needs_models
def test_toml_and_cli_flags_choose_the_learned_backends(tiny_models, mug_scene, tmp_path, fresh_backends, capsys):
    from tograsp.cli import main
    from tograsp.core.config import load_toml_config
    from tograsp.io.scene import save_scene
    from tograsp.pipeline import PipelineConfig

    obs, _ = mug_scene
    toml = tmp_path / "learned.toml"
    toml.write_text(f"""
object_segmenter = "tabletop"
semantic_isolation = true
critic = true

[reachability]
base_frame = "world"

[backend_options.grounded-sam]
detector_dir = "{tiny_models['owlv2']}"
sam_dir = "{tiny_models['sam-whole']}"
box_threshold = 0.0
min_object_pixels = 50
num_threads = 1

[backend_options.sam-parts]
sam_dir = "{tiny_models['sam']}"
pred_iou_threshold = 0.0
stability_threshold = 0.0
points_per_side = 4
num_threads = 1
""")
    config = load_toml_config(PipelineConfig, toml)
    assert config.backend_options["grounded-sam"]["sam_dir"] == tiny_models["sam-whole"]
    scene = save_scene(tmp_path / "scene.npz", obs)
    out = tmp_path / "run"
    code = main(["select", str(scene), "pour water from the mug", "--out", str(out), "--config", str(toml),
                 "--segmenter", "grounded-sam", "--part-proposer", "sam-parts", "--json"])
    reply = json.loads(capsys.readouterr().out)
    assert code in (0, 1)  # 1: no grasp reachable (the tiny models decide nothing about grasps)
    assert "objects" not in reply["fallbacks"]
    resolved = json.loads((out / "config.resolved.json").read_text())["config"]
    assert resolved["object_segmenter"] == "grounded-sam" and resolved["part_proposer"] == "sam-parts"
    assert main(["select", str(scene), "pour water from the mug", "--out", str(tmp_path / "bad"), "--segmenter",
                 "nonexistent"]) == 2
    assert "object_segmenter" in capsys.readouterr().err


@needs_models
def test_doctor_reports_the_model_folders(tiny_models, monkeypatch, tmp_path):
    from tograsp.diagnostics import collect_diagnostics

    monkeypatch.setenv(MODELS_ENV, tiny_models["root"])  # the session folder holds the default folder names
    report = collect_diagnostics(render_check=False)
    learned = report["learned_models"]
    assert learned["available"] and learned["versions"]["transformers"]
    assert learned["models_root"] == tiny_models["root"]
    assert all(learned["models"][key]["ready"] for key in ("owlv2", "grounding-dino", "sam"))
    rows = {row["name"]: row for row in report["backends"]["object_segmenter"]["backends"]}
    assert rows["grounded-sam"]["available"] and rows["grounded-sam"]["weights_ready"]
    assert set(rows["grounded-sam"]["weights"]) == {"owlv2", "grounding-dino", "sam"}
    assert report["extras"]["models"]["available"]
    monkeypatch.setenv(MODELS_ENV, str(tmp_path))
    empty = model_folder_status()
    assert not any(m["exists"] for m in empty["models"].values())
    rows = {row["name"]: row for row in collect_diagnostics(render_check=False)["backends"]["part_proposer"]
            ["backends"]}
    assert rows["sam-parts"]["weights_ready"] is False
    assert rows["sam-parts"]["weights"]["sam"]["hub_id"] == "facebook/sam-vit-base"


@needs_models
def test_the_clutter_benchmark_runs_with_the_tiny_grounded_sam(tiny_models, fresh_backends):
    pytest.importorskip("mujoco")
    from tograsp.bench.clutter import ClutterBenchConfig, run_clutter_benchmark

    result = run_clutter_benchmark(ClutterBenchConfig(split="test", scenes=1, tasks=("pour_kettle",),
                                                      pipeline=_pipeline_config(tiny_models)))
    entry = result["trials"][0]["grounded-sam"]  # meaningless masks: the code path, scored like any reading
    assert list(result["instances"]) == ["grounded-sam"] and len(entry["instance_ious"]) == entry["instances"] >= 1
    assert entry["error"] is None and isinstance(entry["chose"], bool)
    assert result["config"]["segmenter"]["grounded-sam"]["sam_dir"] == tiny_models["sam-whole"]
