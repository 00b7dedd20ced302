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
