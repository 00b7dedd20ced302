"""Fixtures for grasping tests: ray-cast scenes from a fixed camera."""

from __future__ import annotations

import numpy as np
import pytest

from tests.grasping.scenes import look_at, render


@pytest.fixture
def camera_K() -> np.ndarray:
    return np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])


@pytest.fixture
def overhead(camera_K):
    """Render shapes from a camera 0.7 m above the table, tilted 20 degrees."""

    def make(shapes, table=True):
        return render(shapes, look_at([0.0, -0.25, 0.7], [0.0, 0.0, 0.0]), camera_K, table=table)

    return make
