"""Shared fixtures: small synthetic observations with known geometry."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# The tests talk to their own servers on 127.0.0.1; a proxy configured on the machine must not intercept them.
for _proxy in ("http_proxy", "https_proxy", "all_proxy", "HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY"):
    os.environ.pop(_proxy, None)
os.environ["NO_PROXY"] = os.environ["no_proxy"] = "127.0.0.1,localhost"

from hypothesis import settings  # noqa: E402

from tograsp.core.observation import Observation  # noqa: E402

# Property tests must not fail on a slow or busy machine: no per-example deadline.
settings.register_profile("tograsp", deadline=None, print_blob=True)
settings.load_profile("tograsp")


@pytest.fixture
def K() -> np.ndarray:
    """Intrinsics of a 64x48 camera with asymmetric focal lengths."""
    return np.array([[60.0, 0.0, 31.5], [0.0, 58.0, 23.2], [0.0, 0.0, 1.0]])


@pytest.fixture
def observation(K: np.ndarray) -> Observation:
    """A 64x48 view of a tilted plane with a ring of invalid pixels."""
    h, w = 48, 64
    v, u = np.mgrid[0:h, 0:w]
    depth = (0.6 + 0.002 * u + 0.001 * v).astype(np.float32)
    depth[0, :] = 0.0
    depth[:, 0] = np.nan
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[..., 0] = (u * 4).astype(np.uint8)
    return Observation(rgb, depth, K)
