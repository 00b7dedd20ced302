"""A seeded depth-noise model of a consumer RGB-D camera.

Axial noise grows with the square of the distance (Nguyen et al. 2012, Kinect:
``sigma = a + b (z - z0)^2``); depth is dropped at depth discontinuities (edges),
on dark and on shiny surfaces, outside the sensor's range and in random holes;
the result is quantised (1 mm by default). Invalid pixels are 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from tograsp.core.errors import InputError, describe

__all__ = ["DepthNoiseConfig", "apply_depth_noise"]


@dataclass(frozen=True)
class DepthNoiseConfig:
    """Parameters of :func:`apply_depth_noise`.

    Attributes
    ----------
    enabled : bool
        False returns the clean depth (still range-clipped).
    sigma_base_m : float
        Axial noise standard deviation at ``sigma_ref_m``, metres.
    sigma_quadratic : float
        Growth of the standard deviation per squared metre away from ``sigma_ref_m`` (1/m).
    sigma_ref_m : float
        Distance of least noise, metres.
    min_range_m, max_range_m : float
        Valid depth range of the sensor, metres; outside it depth is 0.
    edge_jump_m : float
        A depth jump between neighbouring pixels larger than this marks an edge.
    edge_dropout : float
        Probability that an edge pixel (dilated by ``edge_width_px``) is invalid.
    edge_width_px : int
        Dilation of the edge band in pixels.
    dark_luminance : float
        Luminance in [0, 1] below which a surface counts as dark.
    dark_dropout : float
        Probability that a dark pixel is invalid.
    shiny_dropout : float
        Probability that a pixel of a shiny (specular) surface is invalid.
    holes_mean : float
        Mean number of random holes per image (Poisson).
    hole_radius_px : tuple of int
        Range of hole radii in pixels.
    quantization_m : float
        Depth resolution in metres (0 disables quantisation).
    """

    enabled: bool = True
    sigma_base_m: float = 0.0012
    sigma_quadratic: float = 0.0019
    sigma_ref_m: float = 0.4
    min_range_m: float = 0.15
    max_range_m: float = 3.0
    edge_jump_m: float = 0.015
    edge_dropout: float = 0.6
    edge_width_px: int = 1
    dark_luminance: float = 0.06
    dark_dropout: float = 0.5
    shiny_dropout: float = 0.35
    holes_mean: float = 2.0
    hole_radius_px: tuple[int, int] = (2, 7)
    quantization_m: float = 0.001

    def __post_init__(self) -> None:
        for name in ("edge_dropout", "dark_dropout", "shiny_dropout"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise InputError(describe(f"DepthNoiseConfig.{name}", "a probability in [0, 1]", value))
        for name in ("sigma_base_m", "sigma_quadratic", "holes_mean", "quantization_m", "edge_jump_m"):
            if getattr(self, name) < 0:
                raise InputError(describe(f"DepthNoiseConfig.{name}", "a value >= 0", getattr(self, name)))
        if not 0 <= self.min_range_m < self.max_range_m:
            raise InputError(describe("DepthNoiseConfig.min_range_m", "0 <= min_range_m < max_range_m",
                                      (self.min_range_m, self.max_range_m)))


def apply_depth_noise(depth_m: NDArray[np.floating], rgb: NDArray[np.uint8] | None, rng: np.random.Generator,
                      config: DepthNoiseConfig = DepthNoiseConfig(),
                      shiny_mask: NDArray[np.bool_] | None = None) -> NDArray[np.float32]:
    """Return a noisy copy of ``depth_m`` (H, W) in metres; invalid pixels are 0.

    Parameters
    ----------
    depth_m : numpy.ndarray, shape (H, W)
        Clean depth along the optical axis, metres; 0 or NaN is invalid.
    rgb : numpy.ndarray of uint8, shape (H, W, 3), optional
        Colour image, for the dark-surface dropout.
    rng : numpy.random.Generator
        Source of randomness (same state, same output).
    config : DepthNoiseConfig
        Model parameters.
    shiny_mask : numpy.ndarray of bool, shape (H, W), optional
        Pixels on specular surfaces.
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    if depth.ndim != 2:
        raise InputError(describe("depth_m", "an (H, W) array", f"shape {depth.shape}"))
    valid = np.isfinite(depth) & (depth >= config.min_range_m) & (depth <= config.max_range_m)
    out = np.where(valid, depth, 0.0)
    if not config.enabled:
        return out.astype(np.float32)
    h, w = depth.shape
    sigma = config.sigma_base_m + config.sigma_quadratic * (out - config.sigma_ref_m) ** 2
    out = out + rng.standard_normal((h, w)) * sigma
    drop = np.zeros((h, w), dtype=bool)
    # Edges: large jumps to a neighbour.
    filled = np.where(valid, depth, 0.0)
    jump = np.zeros((h, w), dtype=bool)
    dx = np.abs(np.diff(filled, axis=1)) > config.edge_jump_m
    dy = np.abs(np.diff(filled, axis=0)) > config.edge_jump_m
    jump[:, 1:] |= dx
    jump[:, :-1] |= dx
    jump[1:, :] |= dy
    jump[:-1, :] |= dy
    if config.edge_width_px > 0:
        jump = ndimage.binary_dilation(jump, iterations=config.edge_width_px)
    drop |= jump & (rng.random((h, w)) < config.edge_dropout)
    if rgb is not None:
        lum = (np.asarray(rgb, float) @ np.array([0.299, 0.587, 0.114])) / 255.0
        drop |= (lum < config.dark_luminance) & (rng.random((h, w)) < config.dark_dropout)
    if shiny_mask is not None:
        drop |= np.asarray(shiny_mask, bool) & (rng.random((h, w)) < config.shiny_dropout)
    n_holes = int(rng.poisson(config.holes_mean))
    if n_holes:
        vv, uu = np.mgrid[0:h, 0:w]
        for _ in range(n_holes):
            cv, cu = rng.integers(0, h), rng.integers(0, w)
            r = rng.integers(config.hole_radius_px[0], config.hole_radius_px[1] + 1)
            v0, v1, u0, u1 = max(cv - r, 0), min(cv + r + 1, h), max(cu - r, 0), min(cu + r + 1, w)
            drop[v0:v1, u0:u1] |= (vv[v0:v1, u0:u1] - cv) ** 2 + (uu[v0:v1, u0:u1] - cu) ** 2 <= r * r
    if config.quantization_m > 0:
        out = np.round(out / config.quantization_m) * config.quantization_m
    out[~valid | drop] = 0.0
    out[out < 0] = 0.0
    return out.astype(np.float32)
