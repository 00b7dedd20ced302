"""Corrections read the run folder: the target and part candidates the run made, never recomputed."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tograsp.core.errors import FileFormatError
from tograsp.memory.embedders import ColourShapeImageEmbedder, HashingTextEmbedder
from tograsp.memory.hitl import object_crop
from tograsp.pipeline import PipelineConfig, select_grasp
from tograsp.reasoning.objects import ObjectChoice

pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def clutter():
    from tograsp.perception.tabletop import segment_tabletop
    from tograsp.sim.world import SceneConfig, SimWorld

    with SimWorld.from_seed(1, "mug", scene=SceneConfig(family="mug", clutter=True)) as world:
        rendered = world.render("angled")
    objects = segment_tabletop(rendered.observation).objects
    assert len(objects) >= 3
    return rendered, objects


def _run(tmp_path, rendered, monkeypatch, target_id):
    from tograsp.io.scene import save_scene
    from tograsp.outputs import write_selection

    def choose(task, sizes):
        return ObjectChoice(target_id, {s.id: 0.0 for s in sizes}, f"candidate {target_id} (test)")

    monkeypatch.setattr("tograsp.reasoning.reasoners.select_object", choose)
    observation = rendered.observation
    config = PipelineConfig(semantic_isolation=True, critic=True, fragment_gap_m=0.0)
    config = replace(config, reachability=replace(config.reachability, base_frame=observation.base_frame))
    selection = select_grasp(observation, "Pour water from the mug.", config)
    run = tmp_path / "run"
    write_selection(run, selection)
    save_scene(run / "scene.npz", observation, rendered.ground_truth)
    return run, selection


def test_a_correction_in_clutter_lands_on_the_object_the_run_chose(clutter, tmp_path, monkeypatch):
    from tograsp.corrections import correction_from_run

    rendered, objects = clutter
    run, selection = _run(tmp_path, rendered, monkeypatch, target_id=2)
    chosen = objects.mask_of(2)
    np.testing.assert_array_equal(selection.target_mask, chosen)
    assert selection.parts is not None and len(selection.parts)
    experience, crop = correction_from_run(run, 1, "test", HashingTextEmbedder(), ColourShapeImageEmbedder())
    rgb = rendered.observation.rgb
    part = selection.parts.masks[selection.parts.index_of(1)]
    np.testing.assert_array_equal(crop, object_crop(rgb, chosen, marked=part))  # the chosen part tinted
    assert not np.array_equal(crop, object_crop(rgb, chosen))
    assert crop.shape != object_crop(rgb, objects.masks[0]).shape or not np.array_equal(
        crop, object_crop(rgb, objects.masks[0], marked=part))  # not the largest object
    assert experience.part_cue in selection.parts.labels[0]
    assert experience.image_embedding.tolist() == ColourShapeImageEmbedder().embed(rgb, chosen).tolist()
    # the object's footprint profile, measured above the run's table, is kept for recognition
    from tograsp.perception.profile import shape_profile

    expected = shape_profile(rendered.observation, chosen, selection.table_z_m)
    assert experience.profile is not None
    np.testing.assert_allclose(experience.shape_profile, expected.as_vector())


def test_a_correction_refuses_another_scene_and_a_folder_without_masks(clutter, tmp_path, monkeypatch):
    from tograsp.corrections import correction_from_run
    from tograsp.io.scene import save_scene

    rendered, _ = clutter
    run, _ = _run(tmp_path, rendered, monkeypatch, target_id=2)
    other = tmp_path / "other.npz"
    shifted = replace(rendered.observation, rgb=np.roll(rendered.observation.rgb, 3, axis=1))
    save_scene(other, shifted)
    with pytest.raises(FileFormatError, match="the image the run was made on"):
        correction_from_run(run, 1, "test", HashingTextEmbedder(), ColourShapeImageEmbedder(), scene_path=other)
    (run / "masks.npz").unlink()
    with pytest.raises(FileFormatError, match="masks.npz"):
        correction_from_run(run, 1, "test", HashingTextEmbedder(), ColourShapeImageEmbedder())


def test_an_object_correction_teaches_the_object_the_run_did_not_choose(clutter, tmp_path, monkeypatch):
    from PIL import Image

    from tograsp.core.errors import InputError
    from tograsp.corrections import object_correction_from_run
    from tograsp.memory.retrieval import Recaller
    from tograsp.memory.store import ExperienceStore
    from tograsp.outputs import read_run

    rendered, objects = clutter
    truth, rgb = rendered.ground_truth, rendered.observation.rgb
    overlap = [float((m & (truth.instance_mask == 1)).sum() / m.sum()) for m in objects.masks]
    mug, other = int(np.argmax(overlap)) + 1, int(np.argmin(overlap)) + 1
    run, selection = _run(tmp_path, rendered, monkeypatch, target_id=other)  # the run took the wrong object
    kept = read_run(run)
    assert kept.objects is not None and kept.table_z_m == pytest.approx(selection.table_z_m)
    np.testing.assert_array_equal(kept.objects.masks, objects.masks)
    assert Image.open(run / "objects.png").size == rgb.shape[1::-1]  # the numbered objects a person points at
    text, image = HashingTextEmbedder(), ColourShapeImageEmbedder()
    taught, crop = object_correction_from_run(run, mug, "this is the mug", text, image)
    assert (taught.part_role, taught.part_cue, taught.target_object) == ("object", "whole object", "mug")
    assert taught.reasoning == "this is the mug" and taught.instruction == "Pour water from the mug."
    assert taught.image_embedding.tolist() == image.embed(rgb, objects.mask_of(mug)).tolist()
    np.testing.assert_array_equal(crop, object_crop(rgb, objects.mask_of(mug)))  # no part tinted
    assert taught.profile is not None and taught.profile.length_m > 0.03  # the mug's footprint, for recognition
    box, _ = object_correction_from_run(run, other, "not the mug", text, image, name="box")
    assert box.target_object == "box"
    with pytest.raises(InputError, match=r"candidate_id: expected one of \[1, 2, .*\], got 99"):
        object_correction_from_run(run, 99, "x", text, image)
    # a later run whose reasoner declines recognises the mug by what the person said
    monkeypatch.setattr("tograsp.reasoning.reasoners.select_object",
                        lambda task, sizes: ObjectChoice(None, {s.id: 0.0 for s in sizes}, "cannot tell (test)"))
    store = ExperienceStore(":memory:")
    store.add(taught, crop)
    store.add(box)
    observation = rendered.observation
    config = PipelineConfig(semantic_isolation=True, critic=True, memory=True, fragment_gap_m=0.0)
    config = replace(config, reachability=replace(config.reachability, base_frame=observation.base_frame))
    later = select_grasp(observation, "Pour water from the mug.", config, recaller=Recaller(store, text, image))
    stage = later.record.stage("objects").output
    assert stage["target_id"] == mug and stage["recognised_by"] == taught.experience_id
    assert "its profile 0.0 mm from the nearest mug exemplar's" in stage["recognition"]  # the stored profile read
    assert "recall" in later.record.fallbacks  # the object-only rows say nothing about the mug's parts
    assert "no part experience" in later.record.fallbacks["recall"]


def test_an_object_correction_needs_a_run_that_kept_its_objects(clutter, tmp_path, monkeypatch):
    from tograsp.corrections import object_correction_from_run

    rendered, _ = clutter
    run, _ = _run(tmp_path, rendered, monkeypatch, target_id=1)
    with np.load(run / "masks.npz") as data:
        older = {k: data[k] for k in data.files if k not in ("object_candidate_masks", "object_candidate_ids")}
    np.savez_compressed(run / "masks.npz", **older)  # what a run of an older tograsp kept
    with pytest.raises(FileFormatError, match=r"expected a run that kept its object candidates and table height"):
        object_correction_from_run(run, 1, "x", HashingTextEmbedder(), ColourShapeImageEmbedder())
