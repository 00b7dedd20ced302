"""Properties of the depth-noise model."""

from __future__ import annotations

import numpy as np
import pytest

from tograsp.core.errors import InputError
from tograsp.sim.noise import DepthNoiseConfig, apply_depth_noise

QUIET = DepthNoiseConfig(edge_dropout=0.0, dark_dropout=0.0, shiny_dropout=0.0, holes_mean=0.0, quantization_m=0.0)


def test_same_seed_same_noise_and_different_seed_differs():
    depth = np.full((60, 80), 0.8, np.float32)
    a = apply_depth_noise(depth, None, np.random.default_rng(3))
    b = apply_depth_noise(depth, None, np.random.default_rng(3))
    c = apply_depth_noise(depth, None, np.random.default_rng(4))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_noise_grows_with_distance():
    rng = np.random.default_rng(0)
    near = apply_depth_noise(np.full((100, 100), 0.5), None, rng, QUIET)
    far = apply_depth_noise(np.full((100, 100), 2.0), None, rng, QUIET)
    assert far.std() > 3 * near.std()
    assert near.std() == pytest.approx(0.0012 + 0.0019 * 0.01, rel=0.1)
    assert abs(far.mean() - 2.0) < 1e-3


def test_edges_dark_shiny_and_range_are_invalid():
    depth = np.full((40, 40), 0.7)
    depth[:, 20:] = 0.9  # a step edge
    depth[0, 0] = 5.0  # out of range
    rgb = np.full((40, 40, 3), 200, np.uint8)
    rgb[30:, :10] = 0  # a dark patch
    shiny = np.zeros((40, 40), bool)
    shiny[:10, 30:] = True
    cfg = DepthNoiseConfig(edge_dropout=1.0, dark_dropout=1.0, shiny_dropout=1.0, holes_mean=0.0)
    out = apply_depth_noise(depth, rgb, np.random.default_rng(0), cfg, shiny)
    assert out[0, 0] == 0
    assert np.all(out[:, 19:21] == 0)
    assert np.all(out[30:, :10] == 0)
    assert np.all(out[:10, 30:] == 0)
    assert (out[12:28, 2:16] > 0).all()
    np.testing.assert_allclose(out[12:28, 2:16], 0.7, atol=0.01)


def test_holes_quantisation_and_disabled():
    depth = np.full((100, 100), 1.0)
    holes = apply_depth_noise(depth, None, np.random.default_rng(1), DepthNoiseConfig(holes_mean=20.0))
    assert 0 < (holes == 0).mean() < 0.5
    valid = holes[holes > 0]
    np.testing.assert_allclose(valid / 0.001, np.round(valid / 0.001), atol=1e-3)
    clean = apply_depth_noise(depth, None, np.random.default_rng(1), DepthNoiseConfig(enabled=False))
    assert np.array_equal(clean, depth.astype(np.float32))


def test_bad_config_and_input():
    with pytest.raises(InputError, match="probability"):
        DepthNoiseConfig(edge_dropout=1.5)
    with pytest.raises(InputError, match=r"\(H, W\)"):
        apply_depth_noise(np.zeros((2, 2, 2)), None, np.random.default_rng(0))
