"""The exact neighbour indexes agree with brute force, and 'auto' picks by size."""

from __future__ import annotations

import numpy as np
import pytest

from dime_cli.learn.knn_index import BruteForceIndex, KDTreeIndex, build_index


def _trajectories(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    starts = rng.normal(size=(n // 200 + 1, 15))
    walk = np.cumsum(rng.normal(scale=0.02, size=(n, 15)), axis=0)
    return walk + np.repeat(starts, 200, axis=0)[:n]


@pytest.mark.parametrize("leaf_size", [None, 7, 64])
def test_kdtree_matches_brute_force(leaf_size: int | None) -> None:
    pts = _trajectories(3000)
    brute, tree = BruteForceIndex(pts), KDTreeIndex(pts, leaf_size=leaf_size)
    rng = np.random.default_rng(1)
    for q in pts[rng.integers(0, len(pts), 40)] + rng.normal(scale=0.05, size=(40, 15)):
        ib, db = brute.query(q, 5)
        it, dt = tree.query(q, 5)
        np.testing.assert_array_equal(ib, it)
        np.testing.assert_allclose(db, dt, rtol=0, atol=1e-12)
        np.testing.assert_allclose(db, np.sort(np.linalg.norm(pts - q, axis=1))[:5], atol=1e-9)


def test_tree_prunes_on_trajectories() -> None:
    pts = _trajectories(20_000)
    tree = KDTreeIndex(pts)
    tree.query(pts[123] + 0.001, 3)
    assert tree.leaves_visited < len(tree._starts) // 4


def test_exact_match_has_zero_distance_and_k_clamped() -> None:
    pts = _trajectories(50)
    for index in (BruteForceIndex(pts), KDTreeIndex(pts, leaf_size=8)):
        idx, d = index.query(pts[17], 100)
        assert idx[0] == 17 and d[0] == 0.0 and len(idx) == 50


def test_auto_threshold() -> None:
    pts = _trajectories(500)
    assert isinstance(build_index(pts, "auto", threshold=1000), BruteForceIndex)
    assert isinstance(build_index(pts, "auto", threshold=100), KDTreeIndex)
    with pytest.raises(ValueError, match="index kind"):
        build_index(pts, "lsh")
