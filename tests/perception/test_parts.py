"""Geometric part candidates (GHS ends, body bands, side protrusions) against known geometry.

Two layers: ray-cast scenes whose geometry is exact (no simulator), and MuJoCo scenes whose
ground-truth part mask (which only tests and the evaluation may read) says which pixels
belong to which named part.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.grasping.scenes import Box, Cylinder, look_at, render
from tograsp.core.errors import InputError
from tograsp.core.geometry import transform_points
from tograsp.core.observation import Observation
from tograsp.perception.parts import GeometricParts, PartsConfig, _split_index, clear_of, geometric_parts
from tograsp.perception.tabletop import segment_tabletop

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
T = look_at([0.0, -0.35, 0.5], [0.0, 0.0, 0.0])


def check_structure(found: GeometricParts, object_mask: np.ndarray, observation: Observation) -> None:
    """Invariants every result must satisfy."""
    cands = found.candidates
    assert cands.kind == "part"
    assert cands.ids.tolist() == list(range(1, len(cands) + 1))
    assert len(found.cues) == len(cands)
    assert [c.label for c in found.cues] == list(cands.labels)
    assert cands.masks.shape[1:] == object_mask.shape
    for mask, cue in zip(cands.masks, found.cues, strict=True):
        assert mask.any()
        assert not (mask & ~object_mask).any()  # inside the object
        assert not (mask & ~observation.valid_depth).any()  # valid depth only
        assert int(mask.sum()) == cue.points
        assert cue.points >= PartsConfig().min_part_points
        assert set(cue.label.split()) <= set(cue.tags)
    assert (cands.masks.sum(axis=0) <= 1).all()  # pairwise disjoint
    assert found.height_m > 0


def world_points(observation: Observation, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pixels, points_cam = observation.points_cam(mask)
    return pixels, transform_points(observation.T_base_from_cam, points_cam)


def inside(points: np.ndarray, box: Box, tol: float = 1e-3) -> np.ndarray:
    lo = np.asarray(box.center) - box.half - tol
    hi = np.asarray(box.center) + box.half + tol
    return np.all((points >= lo) & (points <= hi), axis=1)


# ---------------------------------------------------------------------------------------- ray-cast scenes


@pytest.fixture(scope="module")
def raycast_tool():
    """A tool lying flat: a narrow low handle along -x and a wide high head along +x."""
    handle = Box((-0.06, 0.0, 0.01), (0.06, 0.01, 0.01))
    head = Box((0.03, 0.0, 0.015), (0.03, 0.035, 0.015))
    obs = render([handle, head], T, K)
    mask = segment_tabletop(obs).objects.masks[0]
    return obs, mask, handle, head, geometric_parts(obs, mask, 0.0)


def test_flat_tool_is_elongated_with_two_ends(raycast_tool):
    obs, mask, _, _, found = raycast_tool
    check_structure(found, mask, obs)
    assert found.shape == "elongated"
    assert sorted(found.candidates.labels) == ["narrow thin end", "wide thick end"]
    assert found.height_m == pytest.approx(0.03, abs=2e-3)


def test_flat_tool_ends_match_the_geometry(raycast_tool):
    obs, mask, handle, head, found = raycast_tool
    by_label = dict(zip(found.candidates.labels, found.candidates.masks, strict=True))
    cues = {c.label: c for c in found.cues}
    _, narrow = world_points(obs, by_label["narrow thin end"])
    _, wide = world_points(obs, by_label["wide thick end"])
    assert inside(narrow, handle).mean() > 0.95
    assert inside(wide, head).mean() > 0.95  # the cut falls where the cross-section changes
    assert narrow[:, 0].mean() < wide[:, 0].mean()  # the narrow end is on the handle's side
    assert cues["wide thick end"].extent_across_m > cues["narrow thin end"].extent_across_m
    assert cues["wide thick end"].extent_across_m == pytest.approx(0.07, abs=0.01)
    assert cues["wide thick end"].height_m > cues["narrow thin end"].height_m
    # the two ends cover the object between them
    union = found.candidates.masks.any(axis=0)
    assert union.sum() >= 0.95 * (mask & obs.valid_depth).sum()


def test_table_height_shifts_the_heights(raycast_tool):
    obs, mask, _, _, found = raycast_tool
    lowered = geometric_parts(obs, mask, -0.01)
    assert lowered.height_m == pytest.approx(found.height_m + 0.01, abs=1e-6)
    assert lowered.candidates.labels == found.candidates.labels


def test_upright_cylinder_has_lower_body_upper_body_and_top():
    obs = render([Cylinder((0.0, 0.0), 0.04, 0.15)], T, K)
    mask = segment_tabletop(obs).objects.masks[0]
    found = geometric_parts(obs, mask, 0.0)
    check_structure(found, mask, obs)
    assert found.shape == "upright"
    assert found.candidates.labels == ("lower body", "upper body", "top")  # no protrusions on a plain cylinder
    assert found.height_m == pytest.approx(0.15, abs=3e-3)
    cfg = PartsConfig()
    band = max(cfg.top_band_m, cfg.top_band_fraction * found.height_m)
    z = {label: world_points(obs, m)[1][:, 2] for label, m in zip(found.candidates.labels, found.candidates.masks,
                                                                    strict=True)}
    split = cfg.body_split_fraction * found.height_m
    assert z["lower body"].max() < split + 1e-6
    assert z["upper body"].min() >= split - 1e-6 and z["upper body"].max() < found.height_m - band + 1e-6
    assert z["top"].min() >= found.height_m - band - 1e-6
    body = found.cues[0].extent_across_m
    assert body == pytest.approx(0.08, abs=0.01)  # 2 x the body radius from the circle fit


def test_first_id_is_configurable(raycast_tool):
    obs, mask, _, _, _ = raycast_tool
    found = geometric_parts(obs, mask, 0.0, PartsConfig(first_id=7))
    assert found.candidates.ids.tolist() == [7, 8]


# ---------------------------------------------------------------------------------------- bad input


def test_mask_with_too_few_valid_depth_pixels_is_rejected(raycast_tool):
    obs, mask, _, _, _ = raycast_tool
    tiny = np.zeros_like(mask)
    v, u = np.nonzero(mask)
    tiny[v[:10], u[:10]] = True
    with pytest.raises(InputError, match="valid depth"):
        geometric_parts(obs, tiny, 0.0)


def test_mask_over_invalid_depth_is_rejected(observation):
    mask = np.zeros(observation.depth_m.shape, bool)
    mask[0, :] = True  # the conftest observation's first row has depth 0
    mask[:, 0] = True  # and its first column NaN
    with pytest.raises(InputError, match="at least 45 pixels of valid depth, got 0"):
        geometric_parts(observation, mask, 0.0)


def test_mask_of_the_wrong_shape_is_rejected(observation):
    with pytest.raises(InputError, match="mask"):
        geometric_parts(observation, np.ones((4, 4), bool), 0.0)


# ---------------------------------------------------------------------------------------- simulated objects

@pytest.fixture(scope="module")
def sim_scene():
    """(family, seed) -> (observation, object mask, part-name image, parts); each scene rendered once."""
    pytest.importorskip("mujoco")
    from tograsp.sim.world import SceneConfig, SimWorld

    cache: dict[tuple[str, int], tuple] = {}

    def get(family: str, seed: int):
        key = (family, seed)
        if key not in cache:
            with SimWorld.from_seed(seed, family, scene=SceneConfig(family=family)) as world:
                r = world.render("angled")
            obs = r.observation
            seg = segment_tabletop(obs)
            mask = seg.objects.masks[0]
            on_plane = -seg.table.offset * seg.table.normal  # the table point nearest the camera origin
            table_z = float(transform_points(obs.T_base_from_cam, on_plane[None])[0, 2])
            names = np.full(obs.depth_m.shape, "", dtype=object)
            for pid, name in r.ground_truth.part_names.items():
                names[r.ground_truth.part_mask == pid] = name.split("/")[-1]
            cache[key] = (obs, mask, names, geometric_parts(obs, mask, table_z))
        return cache[key]

    return get


def share(names: np.ndarray, mask: np.ndarray, *parts: str) -> float:
    """Fraction of the mask's pixels on the named ground-truth parts."""
    return float(np.isin(names[mask], parts).mean())


def only(found: GeometricParts, word: str) -> np.ndarray:
    masks = [m for m, label in zip(found.candidates.masks, found.candidates.labels, strict=True)
             if word in label.split()]
    assert len(masks) == 1, (word, found.candidates.labels)
    return masks[0]


@pytest.mark.parametrize("seed", [0, 1])
def test_hammer_narrow_end_is_the_handle(sim_scene, seed):
    obs, mask, names, found = sim_scene("hammer", seed)
    check_structure(found, mask, obs)
    assert found.shape == "elongated"
    assert share(names, only(found, "narrow"), "handle") > 0.9


@pytest.mark.parametrize("seed", [0, 1])
def test_kettle_handle_and_spout_protrusions(sim_scene, seed):
    obs, mask, names, found = sim_scene("kettle", seed)
    check_structure(found, mask, obs)
    assert found.shape == "upright"
    labels = found.candidates.labels
    assert labels.count("handle-like protrusion") == 1 and labels.count("spout-like protrusion") == 1
    assert share(names, found.candidates.masks[labels.index("handle-like protrusion")], "handle") > 0.9
    assert share(names, found.candidates.masks[labels.index("spout-like protrusion")], "spout") > 0.9


@pytest.mark.parametrize("seed", [0, 1])
def test_travel_mug_lower_body_and_top(sim_scene, seed):
    obs, mask, names, found = sim_scene("travel_mug", seed)
    check_structure(found, mask, obs)
    assert found.shape == "upright"
    assert "lower body" in found.candidates.labels and "top" in found.candidates.labels
    lower = found.candidates.masks[found.candidates.labels.index("lower body")]
    top = found.candidates.masks[found.candidates.labels.index("top")]
    assert share(names, lower, "body") > 0.95
    assert share(names, top, "lid", "opening") > 0.8
    assert not any("protrusion" in label for label in found.candidates.labels)  # a plain cylinder


@pytest.mark.parametrize("seed", [0, 1])
def test_knife_thick_end_is_the_handle(sim_scene, seed):
    obs, mask, names, found = sim_scene("knife", seed)
    check_structure(found, mask, obs)
    assert found.shape == "elongated"
    assert share(names, only(found, "thick"), "handle") > 0.9
    assert share(names, only(found, "thin"), "blade") > 0.9


def test_sim_heights_are_plausible(sim_scene):
    # tools lie flat (a few cm), containers stand (over 10 cm); the reading uses the depth only
    assert sim_scene("hammer", 0)[3].height_m < PartsConfig().max_elongated_height_m
    assert sim_scene("knife", 0)[3].height_m < 0.04
    assert sim_scene("kettle", 0)[3].height_m > 0.1
    assert sim_scene("travel_mug", 0)[3].height_m > 0.1


# ---------------------------------------------------------------------------------------- change point, clearance


@pytest.mark.parametrize("change", [1, 3, 6, 9, 11])
def test_split_index_finds_a_step_in_the_profile(change):
    profile = np.zeros((12, 2))
    profile[change:] = [1.5, -0.7]
    profile += np.random.default_rng(change).normal(0, 0.02, profile.shape)
    assert _split_index(profile, np.ones(12, bool), 1) == change


def test_split_index_ignores_missing_slices_and_respects_the_minimum():
    profile = np.zeros((12, 2))
    profile[10:] = 2.0
    valid = np.ones(12, bool)
    valid[4:7] = False
    profile[4:7] = 50.0  # garbage in slices without points must not matter
    assert _split_index(profile, valid, 1) == 10
    assert _split_index(profile, valid, 3) == 9  # at least 3 slices per end


def test_clear_of_drops_region_points_near_the_avoided_part(raycast_tool):
    obs, mask, _, _, found = raycast_tool
    by_label = dict(zip(found.candidates.labels, found.candidates.masks, strict=True))
    handle, head = by_label["narrow thin end"], by_label["wide thick end"]
    cleared = clear_of(obs, handle, head, 0.03)
    assert cleared.any() and not (cleared & ~handle).any()
    _, kept = world_points(obs, cleared)
    _, head_points = world_points(obs, head)
    nearest = np.min(np.linalg.norm(kept[:, None, :] - head_points[None, ::3, :], axis=2), axis=1)
    assert nearest.min() > 0.03 - 2e-3
    _, dropped = world_points(obs, handle & ~cleared)
    assert dropped[:, 0].mean() > kept[:, 0].mean()  # what went is the end next to the head
    np.testing.assert_array_equal(clear_of(obs, handle, head, 0.0), handle & obs.valid_depth)
    with pytest.raises(InputError, match="distance >= 0"):
        clear_of(obs, handle, head, -0.01)
