"""An in-memory index of a store's embeddings: one contiguous matrix per kind and embedder.

:meth:`tograsp.memory.store.ExperienceStore.embedding_index` builds an :class:`EmbeddingIndex`
lazily, the first time retrieval asks for one kind of embedding (``"text"`` or ``"image"``) of
one embedder, and keeps it in step with the store's own :meth:`~ExperienceStore.add`,
:meth:`~ExperienceStore.add_many` and :meth:`~ExperienceStore.delete`; a change committed by
another connection (another process, or another store object on the same file) is noticed
through SQLite's ``PRAGMA data_version`` and the index is built again.

The index holds, for the experiences whose ``<kind>_embedder`` is ``embedder``:

* ``rowids``: their SQLite row numbers, ascending, shape (N,);
* ``matrix``: their embeddings divided by their norms (computed in float64), as one C-contiguous
  float32 matrix of shape (N, D), D being the most common embedding length of the rows; a row of
  another length is kept aside (it scores 0 against a query of length D, as
  :func:`tograsp.memory.embedders.cosine` does for vectors of different sizes);
* for text embeddings, each row's task: the instruction stripped and lower-cased (the key by
  which retrieval groups the exemplars of one task), as an integer code.

Scores are cosine similarities with a known error bound (:attr:`EmbeddingIndex.score_error`
for :meth:`~EmbeddingIndex.scores`, the float32 product over every row;
:attr:`EmbeddingIndex.gathered_error` for :meth:`~EmbeddingIndex.scores_at`, float64 on a few
gathered rows), so that a caller can recompute exactly (with ``cosine``) the few rows whose
approximate score lies too close to a threshold or to the best score to decide.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tograsp.core.errors import InputError, describe

__all__ = ["KINDS", "EmbeddingIndex", "task_key"]

logger = logging.getLogger(__name__)

#: The kinds of embedding a store keeps (the columns ``<kind>_embedding`` and ``<kind>_embedder``).
KINDS = ("text", "image")

#: Unit roundoff of float32.
_U32 = 2.0**-24


def task_key(instruction: str) -> str:
    """The key by which retrieval groups the experiences of one task: the instruction stripped and lower-cased."""
    return instruction.strip().lower()


def check_kind(kind: object) -> Literal["text", "image"]:
    """``kind`` when it is ``"text"`` or ``"image"``; InputError otherwise."""
    if kind not in KINDS:
        raise InputError(describe("embedding kind", "'text' or 'image'", repr(kind)))
    return kind  # type: ignore[return-value]


def _normalised(vectors: NDArray[np.floating]) -> NDArray[np.float32]:
    """Rows divided by their norms (float64 arithmetic), as float32; zero rows stay zero."""
    rows = np.array(vectors, np.float64)
    norms = np.sqrt(np.einsum("ij,ij->i", rows, rows))
    inverse = np.divide(1.0, norms, out=np.zeros_like(norms), where=norms > 0)
    rows *= inverse[:, None]
    return rows.astype(np.float32)


def _unit_query(query: ArrayLike) -> NDArray[np.float64] | None:
    """The query as a float64 unit vector, or None for a zero (or empty) query, which scores 0 against anything."""
    q = np.asarray(query, np.float64).ravel()
    norm = float(np.linalg.norm(q)) if q.size else 0.0
    return q / norm if norm > 0 else None


class EmbeddingIndex:
    """Normalised embeddings of one kind by one embedder, as one contiguous matrix (see the module docstring).

    Built and updated by :class:`tograsp.memory.store.ExperienceStore`; read it, do not change it.

    Parameters
    ----------
    kind : {"text", "image"}
        Which embedding of the experiences.
    embedder : str
        The embedder's name (rows of other embedders are not in the index).
    dim : int
        Length D of the embeddings in the matrix (0 until the first row arrives).
    capacity : int
        Rows to allocate ahead (the matrix grows by doubling).
    """

    def __init__(self, kind: str, embedder: str, dim: int = 0, capacity: int = 0) -> None:
        self.kind = check_kind(kind)
        self.embedder = str(embedder)
        self._dim = int(dim)
        self._dim_chosen = self._dim > 0  # else the first row added chooses it (again once the index is empty)
        self._n = 0
        capacity = max(int(capacity), 0)
        self._rowids = np.empty(capacity, np.int64)
        self._matrix = np.zeros((capacity, self._dim), np.float32)
        self._codes = np.full(capacity, -1, np.int32)
        self._odd: dict[int, NDArray[np.float32]] = {}  # rowid -> normalised vector of a length other than D
        self._code_of: dict[str, int] = {}

    # -- reading
    def __len__(self) -> int:
        return self._n

    def __repr__(self) -> str:
        return f"EmbeddingIndex({self.kind!r}, {self.embedder!r}, rows={self._n}, dim={self._dim})"

    @property
    def dim(self) -> int:
        """Length D of the embeddings in :attr:`matrix`."""
        return self._dim

    @property
    def rowids(self) -> NDArray[np.int64]:
        """(N,) int64: the rows' SQLite row numbers, ascending (read-only view)."""
        view = self._rowids[: self._n]
        view.flags.writeable = False
        return view

    @property
    def matrix(self) -> NDArray[np.float32]:
        """(N, D) float32, C-contiguous: row i is the unit vector of row ``rowids[i]`` (zero: a zero or odd vector)."""
        view = self._matrix[: self._n]
        view.flags.writeable = False
        return view

    @property
    def task_codes(self) -> NDArray[np.int32]:
        """(N,) int32: each row's task (:func:`task_key` of its instruction) as a code; -1 in an image index."""
        view = self._codes[: self._n]
        view.flags.writeable = False
        return view

    def task_code(self, instruction: str) -> int:
        """The code of the task of ``instruction`` (-1 when no row has it)."""
        return self._code_of.get(task_key(instruction), -1)

    @property
    def odd_rows(self) -> int:
        """Rows whose embedding length is not :attr:`dim` (kept aside, scored one by one)."""
        return len(self._odd)

    @property
    def nbytes(self) -> int:
        """Bytes held by the index's arrays (allocated capacity included)."""
        return int(self._rowids.nbytes + self._matrix.nbytes + self._codes.nbytes
                   + sum(v.nbytes for v in self._odd.values()))

    @property
    def score_error(self) -> float:
        """Bound on |:meth:`scores` - exact cosine| (float32 sums of D products of unit vectors)."""
        longest = max([self._dim, *(len(v) for v in self._odd.values())])
        return (longest + 4) * _U32 * 1.01 + 1e-12

    @property
    def gathered_error(self) -> float:
        """Bound on |:meth:`scores_at` - exact cosine| (float64 products; only the float32 rounding of the rows)."""
        return 3 * _U32 + 1e-12

    def positions(self, rowids: ArrayLike) -> NDArray[np.intp]:
        """Positions of ``rowids`` in the index, -1 for those not in it."""
        wanted = np.asarray(rowids, np.int64).ravel()
        have = self._rowids[: self._n]
        if not self._n:
            return np.full(len(wanted), -1, np.intp)
        at = np.minimum(np.searchsorted(have, wanted), self._n - 1)
        return np.where(have[at] == wanted, at, -1).astype(np.intp)

    def scores(self, query: ArrayLike) -> NDArray[np.float32]:
        """(N,) float32 cosine similarities of ``query`` to every row: one matrix-vector product.

        Within :attr:`score_error` of :func:`tograsp.memory.embedders.cosine`; exactly 0 for a
        zero query and for rows of another length than the query.
        """
        out = np.zeros(self._n, np.float32)
        q = _unit_query(query)
        if q is None or not self._n:
            return out
        q32 = q.astype(np.float32)
        if len(q) == self._dim:
            np.matmul(self._matrix[: self._n], q32, out=out)
        self._score_odd(out, q32, None)
        return out

    def scores_at(self, positions: ArrayLike, query: ArrayLike) -> NDArray[np.float64]:
        """(K,) float64 cosine similarities of ``query`` to the rows at ``positions`` (see :attr:`gathered_error`)."""
        at = np.asarray(positions, np.intp).ravel()
        out = np.zeros(len(at), np.float64)
        q = _unit_query(query)
        if q is None or not len(at):
            return out
        if len(q) == self._dim:
            out[:] = self._matrix[at].astype(np.float64) @ q
        self._score_odd(out, q, at)
        return out

    def _score_odd(self, out: NDArray[np.floating], q: NDArray[np.floating],
                   at: NDArray[np.intp] | None) -> None:
        """Scores of the rows kept aside into ``out`` (``out[i]`` for position ``at[i]``, or for position i when
        ``at`` is None); 0 where the lengths differ."""
        if not self._odd:
            return
        if at is None:
            rowids = list(self._odd)
            slots = self.positions(rowids)
        else:
            rowids = [int(self._rowids[p]) for p in at]
            slots = np.arange(len(at))
        for rowid, slot in zip(rowids, slots, strict=True):
            vector = self._odd.get(rowid)
            if vector is not None and slot >= 0:
                out[slot] = float(vector.astype(q.dtype) @ q) if len(vector) == len(q) else 0.0

    # -- changing (by the store)
    def _reserve(self, rows: int) -> None:
        if rows <= len(self._rowids):
            return
        capacity = max(rows, 2 * len(self._rowids), 16)
        matrix = np.zeros((capacity, self._dim), np.float32)
        matrix[: self._n] = self._matrix[: self._n]
        rowids = np.empty(capacity, np.int64)
        rowids[: self._n] = self._rowids[: self._n]
        codes = np.full(capacity, -1, np.int32)
        codes[: self._n] = self._codes[: self._n]
        self._matrix, self._rowids, self._codes = matrix, rowids, codes

    def _append(self, rowids: Sequence[int], vectors: NDArray[np.float32] | Sequence[NDArray[np.float32]],
                instructions: Sequence[str] | None = None) -> bool:
        """Add rows after the last one; False (nothing added) when ``rowids`` do not follow the last row number.

        ``vectors`` is a (K, D) array or K vectors of any lengths; ``instructions`` gives the tasks (text index).
        """
        ids = np.asarray(rowids, np.int64).ravel()
        k = len(ids)
        if not k:
            return True
        if np.any(np.diff(ids) <= 0) or (self._n and ids[0] <= self._rowids[self._n - 1]):
            return False
        if self._n == 0 and not self._odd and not self._dim_chosen:
            first = vectors.shape[1] if isinstance(vectors, np.ndarray) and vectors.ndim == 2 else len(vectors[0])
            self._dim_chosen = True
            if first != self._dim:
                self._dim = int(first)
                self._matrix = np.zeros((len(self._rowids), self._dim), np.float32)
        self._reserve(self._n + k)
        start = self._n
        if isinstance(vectors, np.ndarray) and vectors.ndim == 2 and vectors.shape[1] == self._dim:
            self._matrix[start: start + k] = _normalised(vectors)
        else:
            same = [i for i, v in enumerate(vectors) if len(v) == self._dim]
            if same:
                self._matrix[start + np.asarray(same)] = _normalised(np.stack([vectors[i] for i in same]))
            for i, vector in enumerate(vectors):
                if len(vector) != self._dim:
                    self._matrix[start + i] = 0.0
                    self._odd[int(ids[i])] = _normalised(np.asarray(vector)[None, :])[0]
        self._rowids[start: start + k] = ids
        if instructions is not None:
            code_of = self._code_of
            self._codes[start: start + k] = [code_of.setdefault(task_key(x), len(code_of)) for x in instructions]
        self._n += k
        return True

    def _remove(self, rowids: Sequence[int]) -> int:
        """Drop the rows with these row numbers (those present); returns how many were dropped."""
        at = self.positions(rowids)
        at = at[at >= 0]
        if not len(at):
            return 0
        keep = np.ones(self._n, bool)
        keep[at] = False
        for p in at:
            self._odd.pop(int(self._rowids[p]), None)
        m = int(keep.sum())
        self._matrix[:m] = self._matrix[: self._n][keep]
        self._rowids[:m] = self._rowids[: self._n][keep]
        self._codes[:m] = self._codes[: self._n][keep]
        self._matrix[m: self._n] = 0.0
        self._n = m
        if not m and not self._odd:
            self._dim_chosen = False
        return len(at)
