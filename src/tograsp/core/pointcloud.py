"""Point-cloud operations for grasp proposal: voxels, table plane, normals, clusters, sampling.

All points are (N, 3) float64 arrays in metres, in the camera optical frame unless
a function says otherwise. Every function is pure and deterministic given its
``rng`` or ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from tograsp.core.errors import InputError, describe
from tograsp.core.geometry import check_array

__all__ = [
    "Plane",
    "voxel_downsample",
    "fit_plane_ransac",
    "estimate_normals",
    "euclidean_clusters",
    "farthest_point_sampling",
]


@dataclass(frozen=True, eq=False)
class Plane:
    """A plane ``normal . p + offset = 0`` with a unit normal.

    Attributes
    ----------
    normal : numpy.ndarray, shape (3,)
        Unit normal; oriented towards the camera (the side the points are seen from).
    offset : float
        Plane offset in metres.
    inlier_count : int
        How many points the fit explained.
    """

    normal: NDArray[np.float64]
    offset: float
    inlier_count: int = 0

    def signed_distance(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N,) signed distance in metres; positive on the camera's side."""
        return np.asarray(points, dtype=np.float64) @ self.normal + self.offset


def voxel_downsample(
    points: NDArray[np.float64], voxel_size_m: float, *flags: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], tuple[NDArray[np.bool_], ...], NDArray[np.int64]]:
    """Average points per cubic voxel.

    Parameters
    ----------
    points : numpy.ndarray, shape (N, 3)
        Input points in metres.
    voxel_size_m : float
        Edge of a voxel in metres (> 0).
    *flags : numpy.ndarray of bool, shape (N,)
        Per-point flags; a voxel's flag is True if any of its points had it.

    Returns
    -------
    centers : numpy.ndarray, shape (M, 3)
        Mean of the points in each occupied voxel, ordered by voxel key.
    voxel_flags : tuple of numpy.ndarray of bool, shape (M,)
        The flags, per voxel.
    counts : numpy.ndarray of int64, shape (M,)
        Points per voxel.
    """
    pts = check_array(points, "points", (None, 3))
    if not voxel_size_m > 0:
        raise InputError(describe("voxel_size_m", "a voxel edge > 0 m", voxel_size_m))
    if len(pts) == 0:
        return pts, tuple(np.zeros(0, bool) for _ in flags), np.zeros(0, np.int64)
    cells = np.floor(pts / voxel_size_m).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]  # one int64 key per voxel
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    m = len(counts)
    # bincount with weights returns float64; numpy's stubs type every bincount result as intp.
    centers = cast("NDArray[np.float64]",
                   np.stack([np.bincount(inverse, weights=pts[:, i], minlength=m) for i in range(3)], axis=1))
    centers /= counts[:, None]
    voxel_flags = tuple(np.bincount(inverse, weights=np.asarray(f, dtype=float), minlength=m) > 0 for f in flags)
    return centers, voxel_flags, counts.astype(np.int64)


def fit_plane_ransac(
    points: NDArray[np.float64],
    distance_m: float,
    iterations: int,
    rng: np.random.Generator,
    min_inliers: int = 50,
) -> Plane | None:
    """Fit the dominant plane with RANSAC, then refine it by least squares on the inliers.

    The normal is oriented towards the origin (the camera), so points in front of
    the plane, as seen from the camera, have positive signed distance.

    Returns
    -------
    Plane or None
        None when fewer than ``min_inliers`` points support any plane.

    Raises
    ------
    InputError
        If ``iterations`` is not an integer >= 1 or ``distance_m`` not a finite distance > 0.
    """
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise InputError(describe("iterations", "an integer >= 1 (plane hypotheses)", repr(iterations),
                                  "Set the RANSAC iterations of the component's config to a positive count."))
    if isinstance(distance_m, bool) or not np.isfinite(distance_m) or distance_m <= 0:
        raise InputError(describe("distance_m", "a finite inlier distance > 0 in metres", repr(distance_m)))
    pts = check_array(points, "points", (None, 3))
    if len(pts) < max(3, min_inliers):
        return None
    picks = rng.integers(0, len(pts), size=(int(iterations), 3))
    a, b, c = pts[picks[:, 0]], pts[picks[:, 1]], pts[picks[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    good = norms > 1e-9
    if not good.any():
        return None
    normals = normals[good] / norms[good, None]
    offsets = -np.einsum("ij,ij->i", normals, a[good])
    # Score every hypothesis against a fixed subsample to keep this O(iterations * 2000).
    sample = pts if len(pts) <= 2000 else pts[rng.choice(len(pts), 2000, replace=False)]
    scores = (np.abs(sample @ normals.T + offsets) < distance_m).sum(axis=0)
    best = int(np.argmax(scores))
    inliers = np.abs(pts @ normals[best] + offsets[best]) < distance_m
    if inliers.sum() < min_inliers:
        return None
    inlier_pts = pts[inliers]
    centroid = inlier_pts.mean(axis=0)
    _, _, vt = np.linalg.svd(inlier_pts - centroid, full_matrices=False)
    normal = vt[2]
    offset = -float(normal @ centroid)
    if offset < 0:  # origin (camera) must be on the positive side
        normal, offset = -normal, -offset
    refined = np.abs(pts @ normal + offset) < distance_m
    return Plane(normal, offset, int(refined.sum()))


def estimate_normals(
    points: NDArray[np.float64], k: int, viewpoint: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """Unit normals by PCA of the ``k`` nearest neighbours, oriented towards ``viewpoint``.

    Parameters
    ----------
    points : numpy.ndarray, shape (N, 3)
    k : int
        Neighbours per point (including itself); clipped to N.
    viewpoint : numpy.ndarray, shape (3,), optional
        Normals are flipped to face it (default: the origin, i.e. the camera).

    Returns
    -------
    numpy.ndarray, shape (N, 3)
    """
    pts = check_array(points, "points", (None, 3))
    n = len(pts)
    if n < 3:
        return np.tile([0.0, 0.0, -1.0], (n, 1))
    k = int(min(max(k, 3), n))
    _, idx = cKDTree(pts).query(pts, k=k)
    neighbours = pts[idx]  # (N, k, 3)
    centred = neighbours - neighbours.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    view = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, dtype=np.float64)
    flip = np.einsum("ij,ij->i", normals, view - pts) < 0
    normals[flip] *= -1
    return normals


def euclidean_clusters(points: NDArray[np.float64], tolerance_m: float, min_size: int) -> NDArray[np.int64]:
    """Label connected components of points closer than ``tolerance_m``.

    Returns
    -------
    numpy.ndarray of int64, shape (N,)
        Cluster labels 0..C-1, ordered by decreasing cluster size; -1 for points
        in clusters smaller than ``min_size``.
    """
    pts = check_array(points, "points", (None, 3))
    if len(pts) == 0:
        return np.zeros(0, np.int64)
    pairs = cKDTree(pts).query_pairs(tolerance_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(pts), len(pts)))
    _, raw = connected_components(graph, directed=False)
    sizes = np.bincount(raw)
    order = np.argsort(-sizes, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    labels = rank[raw].astype(np.int64)
    labels[sizes[raw] < min_size] = -1
    return labels


def farthest_point_sampling(points: NDArray[np.float64], count: int, rng: np.random.Generator) -> NDArray[np.int64]:
    """Indices of ``count`` points spread by greedy farthest-point sampling (random start).

    Returns all indices (in sampling order) when ``count >= N``.
    """
    pts = check_array(points, "points", (None, 3))
    n = len(pts)
    if n == 0 or count <= 0:
        return np.zeros(0, np.int64)
    count = min(int(count), n)
    chosen = np.empty(count, np.int64)
    chosen[0] = int(rng.integers(n))
    distance = np.linalg.norm(pts - pts[chosen[0]], axis=1)
    for i in range(1, count):
        chosen[i] = int(np.argmax(distance))
        distance = np.minimum(distance, np.linalg.norm(pts - pts[chosen[i]], axis=1))
    return chosen
