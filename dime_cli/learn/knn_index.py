"""Exact nearest-neighbour search in numpy: brute force for small sets, a KD-tree of leaf boxes beyond a threshold.

Both indexes are **exact** (the same neighbours and distances as brute force). The tree partitions the points
by median splits on the widest coordinate into contiguous leaves of ~``leaf_size`` points and keeps each leaf's
bounding box. A query computes the lower bound on the distance to every leaf box in one vectorised step, then
scans leaves in order of that bound and stops when the next bound exceeds the current k-th distance, so no
per-node Python traversal is needed. Demonstration states lie on a few low-dimensional trajectories, which is
where such a tree prunes well; on i.i.d. noise in 15-d it degrades gracefully towards a scan.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

AUTO_THRESHOLD = 5_000
"""Above this many points ``build_index(kind='auto')`` builds the tree (measured by ``dime bench learn``)."""


class NeighbourIndex(ABC):
    """k nearest neighbours of one query among fixed points (Euclidean)."""

    points: np.ndarray

    @abstractmethod
    def query(self, q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Indices (k,) into ``points`` and their distances (k,), nearest first."""


def _exact_rerank(points: np.ndarray, idx: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Distances of the few selected points recomputed directly, so an exact match has distance exactly 0.
    d = np.sqrt(((points[idx] - q) ** 2).sum(axis=1))
    order = np.lexsort((idx, d))
    return idx[order], d[order]


class BruteForceIndex(NeighbourIndex):
    """Exact scan with precomputed squared norms (one matrix-vector product per query)."""

    def __init__(self, points: np.ndarray) -> None:
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        self._sq = (self.points**2).sum(axis=1)

    def query(self, q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.points)
        k = min(k, n)
        d2 = self._sq - 2.0 * (self.points @ q)
        # A few extra candidates absorb the rounding of the norm expansion before the exact re-rank.
        m = min(n, k + 4)
        idx = np.argpartition(d2, m - 1)[:m] if m < n else np.arange(n)
        idx, d = _exact_rerank(self.points, idx, q)
        return idx[:k], d[:k]


class KDTreeIndex(NeighbourIndex):
    """Exact search over a KD-tree's leaves, pruned by vectorised leaf-box lower bounds."""

    def __init__(self, points: np.ndarray, leaf_size: int | None = None) -> None:
        pts = np.ascontiguousarray(points, dtype=np.float64)
        n = len(pts)
        self.leaf_size = leaf_size or max(32, int(np.sqrt(n)))
        order = np.arange(n)
        spans = [(0, n)]
        # Breadth-first median splits; each level reorders `order` inside every span.
        while True:
            nxt: list[tuple[int, int]] = []
            split_any = False
            for s, e in spans:
                if e - s <= self.leaf_size:
                    nxt.append((s, e))
                    continue
                sub = order[s:e]
                block = pts[sub]
                dim = int(np.argmax(block.max(axis=0) - block.min(axis=0)))
                mid = (e - s) // 2
                part = np.argpartition(block[:, dim], mid)
                order[s:e] = sub[part]
                nxt += [(s, s + mid), (s + mid, e)]
                split_any = True
            spans = nxt
            if not split_any:
                break
        self._order = order
        self.points = pts
        self._sorted = pts[order]
        self._starts = np.array([s for s, _ in spans])
        self._ends = np.array([e for _, e in spans])
        self._lo = np.stack([self._sorted[s:e].min(axis=0) for s, e in spans])
        self._hi = np.stack([self._sorted[s:e].max(axis=0) for s, e in spans])
        self._sq = (self._sorted**2).sum(axis=1)
        self.leaves_visited = 0
        """Leaves scanned by the last query (for benchmarks)."""

    def query(self, q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        k = min(k, len(self.points))
        gap = np.maximum(self._lo - q, 0.0) + np.maximum(q - self._hi, 0.0)
        bound = (gap * gap).sum(axis=1)
        leaves = np.argsort(bound)
        best_i = np.empty(0, dtype=np.int64)
        best_d2 = np.empty(0)
        kth = np.inf
        visited = 0
        for leaf in leaves:
            # Bounds are exact squared distances; the 1e-9 slack covers the norm expansion's rounding.
            if bound[leaf] > kth + 1e-9:
                break
            s, e = self._starts[leaf], self._ends[leaf]
            d2 = self._sq[s:e] - 2.0 * (self._sorted[s:e] @ q)
            cand_i = np.concatenate([best_i, np.arange(s, e)])
            cand_d2 = np.concatenate([best_d2, d2 + q @ q])
            m = min(len(cand_i), k + 4)
            sel = np.argpartition(cand_d2, m - 1)[:m] if m < len(cand_i) else np.arange(len(cand_i))
            best_i, best_d2 = cand_i[sel], cand_d2[sel]
            if len(best_i) >= k:
                kth = float(np.partition(best_d2, k - 1)[k - 1])
            visited += 1
        self.leaves_visited = visited
        idx, d = _exact_rerank(self.points, self._order[best_i], q)
        return idx[:k], d[:k]


def build_index(points: np.ndarray, kind: str = "auto", threshold: int = AUTO_THRESHOLD) -> NeighbourIndex:
    """An exact index over ``points``: ``brute``, ``kdtree``, or ``auto`` (brute up to ``threshold`` points)."""
    if kind == "auto":
        kind = "brute" if len(points) <= threshold else "kdtree"
    if kind == "brute":
        return BruteForceIndex(points)
    if kind == "kdtree":
        return KDTreeIndex(points)
    raise ValueError(f"index kind: expected auto, brute or kdtree, got '{kind}'")
