"""Neighbour-search operators for point networks, in pure torch (CPU or any device).

These are the project's own implementations of the operators that PointNet++-style
networks take from compiled packages (``pointnet2_ops`` CUDA kernels,
``torch_cluster`` / ``torch_geometric``): furthest point sampling, ball query
(radius search), grouping, k-nearest neighbours, inverse-distance interpolation,
scatter max and a PointNet set-abstraction convolution. They are written for
clarity and moderate sizes (tens of thousands of points): distance matrices are
computed in chunks of queries so memory stays bounded.

All points are ``(N, 3)`` float tensors in metres in one frame; indices are int64.
Nothing here imports a model or touches global state; :mod:`tograsp.grasping.contact_graspnet`
exposes the operators under ``torch_geometric``'s names only while it loads
Contact-GraspNet (see :func:`torch_geometric_shim_modules`).
"""

from __future__ import annotations

import math
import types
from collections.abc import Iterator

import torch
from torch import Tensor

__all__ = [
    "furthest_point_sample",
    "ball_query",
    "ball_query_padded",
    "group_points",
    "knn",
    "knn_interpolate",
    "scatter_max",
    "global_max_pool",
    "fps",
    "radius",
    "PointNetConv",
    "torch_geometric_shim_modules",
]

#: Number of query rows per distance-matrix chunk (rows x N floats at a time).
_CHUNK = 1024


def _chunks(n: int, size: int = _CHUNK) -> Iterator[slice]:
    for start in range(0, n, size):
        yield slice(start, min(start + size, n))


def _squared_distances(queries: Tensor, sources: Tensor) -> Tensor:
    """(M, N) squared Euclidean distances by ``|q|^2 + |s|^2 - 2 q.s`` (fast; float32 rounding ~1e-8 m^2)."""
    d2 = (queries * queries).sum(1)[:, None] + (sources * sources).sum(1)[None, :] - 2.0 * (queries @ sources.T)
    return d2.clamp_min_(0.0)


def _exact_near(d2: Tensor, queries: Tensor, sources: Tensor, threshold: float, slack: float = 1e-6) -> Tensor:
    """Recompute, in the exact difference form, the entries of ``d2`` within ``slack`` of ``threshold``."""
    qi, si = torch.nonzero((d2 - threshold).abs() <= slack, as_tuple=True)
    if len(qi):
        d2[qi, si] = ((queries[qi] - sources[si]) ** 2).sum(1)
    return d2


def furthest_point_sample(points: Tensor, n_samples: int, start_index: int = 0) -> Tensor:
    """Furthest point sampling: greedily pick the point furthest from those already picked.

    Parameters
    ----------
    points : torch.Tensor, shape (N, 3)
        Point positions.
    n_samples : int
        Number M of points to pick, ``1 <= M <= N``.
    start_index : int, optional
        Index of the first pick (deterministic; permute the points for a random start).

    Returns
    -------
    torch.Tensor of int64, shape (M,)
        Indices into ``points`` in picking order; ties go to the lowest index.
    """
    n = int(points.shape[0])
    if not 1 <= n_samples <= n:
        raise ValueError(f"n_samples must be in [1, {n}], got {n_samples}")
    if not 0 <= start_index < n:
        raise ValueError(f"start_index must be in [0, {n}), got {start_index}")
    pts = points.detach()
    picked = torch.empty(n_samples, dtype=torch.long, device=pts.device)
    picked[0] = start_index
    min_d2 = ((pts - pts[start_index]) ** 2).sum(-1)
    for i in range(1, n_samples):
        nxt = torch.argmax(min_d2)
        picked[i] = nxt
        min_d2 = torch.minimum(min_d2, ((pts - pts[nxt]) ** 2).sum(-1))
    return picked


def ball_query(sources: Tensor, queries: Tensor, radius_m: float, max_neighbors: int) -> tuple[Tensor, Tensor]:
    """Radius search: for each query, the first ``max_neighbors`` sources closer than ``radius_m``.

    "First" is in source-index order (as the CUDA kernels do), so on a randomly
    ordered cloud the kept neighbours are a random subset of the ball.

    Parameters
    ----------
    sources : torch.Tensor, shape (N, 3)
        Points searched.
    queries : torch.Tensor, shape (M, 3)
        Ball centres.
    radius_m : float
        Ball radius; a source counts when its squared distance is ``< radius_m**2``.
    max_neighbors : int
        Most neighbours kept per query.

    Returns
    -------
    query_index, source_index : torch.Tensor of int64, shape (E,)
        One entry per (query, neighbour) pair, sorted by query then source index.
    """
    r2 = float(radius_m) ** 2
    rows, cols = [], []
    src = sources.detach()
    for sl in _chunks(int(queries.shape[0])):
        chunk = queries.detach()[sl]
        inside = _exact_near(_squared_distances(chunk, src), chunk, src, r2) < r2
        keep = inside & (torch.cumsum(inside.to(torch.int32), dim=1) <= max_neighbors)
        q, s = torch.nonzero(keep, as_tuple=True)
        rows.append(q + sl.start)
        cols.append(s)
    if not rows:
        empty = torch.zeros(0, dtype=torch.long, device=sources.device)
        return empty, empty.clone()
    return torch.cat(rows), torch.cat(cols)


def ball_query_padded(sources: Tensor, queries: Tensor, radius_m: float, n_samples: int) -> tuple[Tensor, Tensor]:
    """Ball query with a fixed-size (M, K) index table, as ``pointnet2_ops.ball_query``.

    Rows with fewer than K neighbours repeat their first neighbour; a row with none is all 0
    (check ``counts``).

    Returns
    -------
    index : torch.Tensor of int64, shape (M, K)
        Source indices per query.
    counts : torch.Tensor of int64, shape (M,)
        Number of real neighbours per query (``<= K``).
    """
    m = int(queries.shape[0])
    q, s = ball_query(sources, queries, radius_m, n_samples)
    counts = torch.bincount(q, minlength=m)
    index = torch.zeros((m, n_samples), dtype=torch.long, device=sources.device)
    starts = torch.cumsum(counts, 0) - counts
    slot = torch.arange(len(q), device=sources.device) - starts[q]
    index[q, slot] = s
    first = index[:, :1].expand(m, n_samples)
    pad = torch.arange(n_samples, device=sources.device)[None, :] >= counts[:, None]
    return torch.where(pad, first, index), counts


def group_points(features: Tensor, index: Tensor) -> Tensor:
    """Gather features by a neighbour table: ``out[m, k] = features[index[m, k]]``.

    Parameters
    ----------
    features : torch.Tensor, shape (N, C)
    index : torch.Tensor of int64, shape (M, K)

    Returns
    -------
    torch.Tensor, shape (M, K, C)
    """
    return features[index]


def knn(sources: Tensor, queries: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """The ``k`` nearest sources of each query.

    Returns
    -------
    index : torch.Tensor of int64, shape (M, k)
        Source indices, nearest first.
    squared_distance : torch.Tensor, shape (M, k)
    """
    k = min(int(k), int(sources.shape[0]))
    idx, d2 = [], []
    for sl in _chunks(int(queries.shape[0])):
        chunk = queries.detach()[sl]
        _, indices = torch.topk(_squared_distances(chunk, sources.detach()), k, dim=1, largest=False, sorted=True)
        exact = ((sources.detach()[indices] - chunk[:, None, :]) ** 2).sum(-1)  # exact for the weights
        order = torch.argsort(exact, dim=1, stable=True)
        idx.append(torch.gather(indices, 1, order))
        d2.append(torch.gather(exact, 1, order))
    return torch.cat(idx), torch.cat(d2)


def _by_batch(batch_x: Tensor | None, batch_y: Tensor | None) -> list[tuple[Tensor, Tensor]]:
    if batch_x is None or batch_y is None:
        return [(None, None)]  # type: ignore[list-item]
    return [(torch.nonzero(batch_x == b, as_tuple=True)[0], torch.nonzero(batch_y == b, as_tuple=True)[0])
            for b in torch.unique(batch_y).tolist()]


def knn_interpolate(x: Tensor, pos_x: Tensor, pos_y: Tensor, batch_x: Tensor | None = None,
                    batch_y: Tensor | None = None, k: int = 3, num_workers: int = 1) -> Tensor:
    """Inverse-squared-distance interpolation of features from ``pos_x`` onto ``pos_y``.

    ``y_i = sum_j w_ij x_j / sum_j w_ij`` over the k nearest ``x`` points of the same
    batch, ``w_ij = 1 / max(|p_i - p_j|^2, 1e-16)`` (``torch_geometric``'s ``knn_interpolate``
    and, for k = 3, ``pointnet2_ops``' ``three_nn`` + ``three_interpolate``).

    Parameters
    ----------
    x : torch.Tensor, shape (Nx, C)
    pos_x : torch.Tensor, shape (Nx, 3)
    pos_y : torch.Tensor, shape (Ny, 3)
    batch_x, batch_y : torch.Tensor of int64, shape (Nx,) and (Ny,), optional
    k : int
    num_workers : int
        Ignored (signature compatibility).

    Returns
    -------
    torch.Tensor, shape (Ny, C)
    """
    out = x.new_zeros((pos_y.shape[0], x.shape[1]))
    for ix, iy in _by_batch(batch_x, batch_y):
        px = pos_x if ix is None else pos_x[ix]
        py = pos_y if iy is None else pos_y[iy]
        fx = x if ix is None else x[ix]
        index, d2 = knn(px, py, k)
        weights = 1.0 / torch.clamp(d2, min=1e-16)
        values = (fx[index] * weights[..., None]).sum(1) / weights.sum(1, keepdim=True)
        if iy is None:
            out = values
        else:
            out[iy] = values
    return out


def scatter_max(src: Tensor, index: Tensor, size: int) -> Tensor:
    """Row-wise max of ``src`` (E, C) into ``size`` rows by ``index`` (E,); empty rows are 0."""
    out = src.new_zeros((size, src.shape[1]))
    if src.shape[0] == 0:
        return out
    return out.scatter_reduce(0, index[:, None].expand_as(src), src, reduce="amax", include_self=False)


def global_max_pool(x: Tensor, batch: Tensor | None, size: int | None = None) -> Tensor:
    """Per-batch max over points: (N, C) -> (B, C)."""
    if batch is None:
        return x.max(0, keepdim=True).values
    n_batches = int(batch.max().item()) + 1 if size is None else int(size)
    return scatter_max(x, batch, n_batches)


# --- torch_geometric-compatible call signatures -------------------------------------------------


def fps(src: Tensor, batch: Tensor | None = None, ratio: float = 0.5, random_start: bool = True,
        batch_size: int | None = None) -> Tensor:
    """``torch_geometric.nn.fps`` signature over :func:`furthest_point_sample`.

    Takes ``ceil(ratio * n)`` points per batch. The start is always the first point of
    each batch (``random_start`` is ignored: the caller shuffles the cloud with its own
    seeded generator, so runs are reproducible).
    """
    if batch is None:
        batch = torch.zeros(src.shape[0], dtype=torch.long, device=src.device)
    picked = []
    for b in torch.unique(batch).tolist():
        members = torch.nonzero(batch == b, as_tuple=True)[0]
        n = int(members.numel())
        m = max(1, min(n, math.ceil(ratio * n - 1e-6)))
        picked.append(members[furthest_point_sample(src[members], m, 0)])
    return torch.cat(picked)


def radius(x: Tensor, y: Tensor, r: float, batch_x: Tensor | None = None, batch_y: Tensor | None = None,
           max_num_neighbors: int = 32, num_workers: int = 1, batch_size: int | None = None) -> Tensor:
    """``torch_geometric.nn.radius`` signature over :func:`ball_query`.

    Returns
    -------
    torch.Tensor of int64, shape (2, E)
        Row 0 indexes ``y`` (queries), row 1 indexes ``x`` (neighbours), sorted by query.
    """
    rows, cols = [], []
    for ix, iy in _by_batch(batch_x, batch_y):
        px = x if ix is None else x[ix]
        py = y if iy is None else y[iy]
        q, s = ball_query(px, py, r, max_num_neighbors)
        rows.append(q if iy is None else iy[q])
        cols.append(s if ix is None else ix[s])
    return torch.stack([torch.cat(rows), torch.cat(cols)])


class PointNetConv(torch.nn.Module):
    """PointNet set-abstraction layer with ``torch_geometric.nn.PointNetConv``'s behaviour.

    For each destination point i, ``out_i = max_j local_nn([x_j, pos_j - pos_i])`` over its
    edges j -> i, then ``global_nn`` if given. With ``add_self_loops`` (the default), edges
    whose source and destination *indices* coincide are dropped and one edge k -> k is
    added for every ``k < min(N_src, N_dst)``, exactly as ``torch_geometric`` does for a
    bipartite graph (trained weights depend on it).

    Parameters
    ----------
    local_nn, global_nn : torch.nn.Module, optional
        Per-edge and per-point networks; attribute names match ``torch_geometric``'s, so
        state dicts load unchanged.
    add_self_loops : bool
    """

    def __init__(self, local_nn: torch.nn.Module | None = None, global_nn: torch.nn.Module | None = None,
                 add_self_loops: bool = True, **kwargs: object) -> None:
        super().__init__()
        self.local_nn = local_nn
        self.global_nn = global_nn
        self.add_self_loops = add_self_loops

    def forward(self, x: Tensor | tuple[Tensor | None, Tensor | None] | None,
                pos: Tensor | tuple[Tensor, Tensor], edge_index: Tensor) -> Tensor:
        """Aggregate.

        Parameters
        ----------
        x : torch.Tensor (N_src, C) or tuple (x_src, x_dst) or None
            Source features (may have C = 0).
        pos : torch.Tensor (N, 3) or tuple (pos_src (N_src, 3), pos_dst (N_dst, 3))
        edge_index : torch.Tensor of int64, shape (2, E)
            Row 0 source index, row 1 destination index.

        Returns
        -------
        torch.Tensor, shape (N_dst, C_out)
        """
        x_src = x[0] if isinstance(x, tuple) else x
        pos_src, pos_dst = pos if isinstance(pos, tuple) else (pos, pos)
        src, dst = edge_index[0], edge_index[1]
        if self.add_self_loops:
            keep = src != dst
            loops = torch.arange(min(pos_src.shape[0], pos_dst.shape[0]), device=src.device)
            src = torch.cat([src[keep], loops])
            dst = torch.cat([dst[keep], loops])
        message = pos_src[src] - pos_dst[dst]
        if x_src is not None:
            message = torch.cat([x_src[src], message], dim=1)
        if self.local_nn is not None:
            message = self.local_nn(message)
        out = scatter_max(message, dst, int(pos_dst.shape[0]))
        if self.global_nn is not None:
            out = self.global_nn(out)
        return out


def torch_geometric_shim_modules() -> dict[str, types.ModuleType]:
    """Module objects standing in for ``torch_geometric``, ``.nn`` and ``.nn.conv``.

    They expose only :func:`fps`, :func:`radius`, :func:`knn_interpolate`,
    :func:`global_max_pool` and :class:`PointNetConv`. The caller decides where and for how
    long they are visible (see ``tograsp.grasping.contact_graspnet``); creating them has no
    side effect.
    """
    root = types.ModuleType("torch_geometric", "tograsp stand-in for torch_geometric (neighbour ops only)")
    nn = types.ModuleType("torch_geometric.nn", "tograsp stand-in for torch_geometric.nn")
    conv = types.ModuleType("torch_geometric.nn.conv", "tograsp stand-in for torch_geometric.nn.conv")
    for name, value in (("fps", fps), ("radius", radius), ("knn_interpolate", knn_interpolate),
                        ("global_max_pool", global_max_pool), ("PointNetConv", PointNetConv)):
        setattr(nn, name, value)
    conv.PointNetConv = PointNetConv  # type: ignore[attr-defined]
    nn.conv = conv  # type: ignore[attr-defined]
    root.nn = nn  # type: ignore[attr-defined]
    root.__path__ = []  # a package, so that submodule imports resolve through sys.modules
    nn.__path__ = []
    return {"torch_geometric": root, "torch_geometric.nn": nn, "torch_geometric.nn.conv": conv}
