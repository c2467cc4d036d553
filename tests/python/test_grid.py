"""`densify`: the adaptive grid of GASCN §3.2.2–3.2.3."""

from __future__ import annotations

import numpy as np
import pytest

import gascn


def unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v / np.linalg.norm(v, axis=-1, keepdims=True))


@pytest.mark.parametrize("g", [1, 2, 3, 4, 7])
def test_patches_lie_in_their_planes(rng: np.random.Generator, g: int) -> None:
    m, side = 50, 0.1
    centers = rng.normal(size=(m, 3)).astype(np.float32)
    normals = rng.normal(size=(m, 3)).astype(np.float32)
    normals[0] = [0, 0, 1]
    normals[1] = [0, 0, -1]  # the flipped branch
    normals[2] = [0, 0, -3]  # not unit length
    sigma = rng.uniform(0.5, 2.0, size=m).astype(np.float32)

    dense = gascn.densify(centers, normals, sigma, grid_size=g, side=side)
    assert dense.shape == (m * g * g, 3) and dense.dtype == np.float32
    patches = dense.reshape(m, g * g, 3).astype(np.float64)
    rel = patches - centers[:, None, :]
    n = unit(normals.astype(np.float64))
    # In the plane through the center, orthogonal to the normal.
    np.testing.assert_allclose(np.einsum("mgd,md->mg", rel, n), 0.0, atol=1e-6)
    # Centred on the center; within the σ·l square (half-diagonal σ·l/√2).
    np.testing.assert_allclose(rel.mean(axis=1), 0.0, atol=1e-6)
    reach = np.linalg.norm(rel, axis=-1).max(axis=1)
    np.testing.assert_allclose(reach, sigma * side / np.sqrt(2) * (g > 1), rtol=1e-5, atol=1e-6)
    if g > 1:
        # Neighbouring samples are σ·l/(g−1) apart (rotation preserves the grid).
        step = np.linalg.norm(patches[:, 1] - patches[:, 0], axis=-1)
        np.testing.assert_allclose(step, sigma * side / (g - 1), rtol=1e-5)


def test_identity_normal_layout() -> None:
    dense = gascn.densify(np.array([[1.0, 2.0, 3.0]]), np.array([[0.0, 0.0, 1.0]]), 1.0, grid_size=3, side=0.2)
    want = [[1 + x, 2 + y, 3] for x in (-0.1, 0.0, 0.1) for y in (-0.1, 0.0, 0.1)]
    np.testing.assert_allclose(dense, want, atol=1e-6)


def test_sigma_forms_agree(rng: np.random.Generator) -> None:
    c = rng.normal(size=(8, 3))
    n = rng.normal(size=(8, 3))
    a = gascn.densify(c, n, 0.7)
    np.testing.assert_array_equal(a, gascn.densify(c, n, np.full(8, 0.7)))
    np.testing.assert_array_equal(a, gascn.densify(c, n, np.full((8, 1), 0.7, dtype=np.float32)))
    np.testing.assert_array_equal(a, gascn.densify(c, n, np.float32(0.7)))
    assert a.shape == (8 * 16, 3)


def test_densify_errors(rng: np.random.Generator) -> None:
    c = rng.normal(size=(4, 3))
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.densify(c, c, 1.0, grid_size=0)
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.densify(c, c, 1.0, grid_size=-2)
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.densify(c, c, 1.0, side=0.0)
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.densify(c, c[:3], 1.0)
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.densify(c, c, np.ones(3))
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.densify(c, np.zeros((4, 3)), 1.0)
    with pytest.raises(gascn.ShapeError, match="argument `sigma`"):
        gascn.densify(c, c, np.ones((4, 2)))
    with pytest.raises(gascn.ShapeError, match="argument `normals`"):
        gascn.densify(c, c[:, :2], 1.0)
    bad = c.copy()
    bad[2, 0] = np.nan
    with pytest.raises(gascn.NonFiniteError):
        gascn.densify(bad, c, 1.0)
