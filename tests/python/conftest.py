"""Shared fixtures of the gascn Python tests.

The tests run against the installed package (`pip install .`, see pyproject.toml), never
against `python/gascn/` directly: the extension module only exists once built.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240601)


def cloud(rng: np.random.Generator, n: int, kind: str = "uniform") -> NDArray[np.float32]:
    """A random (n, 3) float32 cloud of one of the degenerate kinds the kernels must handle."""
    if kind == "uniform":
        pts = rng.random((n, 3))
    elif kind == "duplicates":
        # Every point appears 2-4 times: ties at distance 0 everywhere.
        base = rng.random((max(n // 3, 1), 3))
        pts = base[rng.integers(0, len(base), n)]
    elif kind == "offset":
        # Coordinates around 1e6, where float32's spacing is 1/16: heavy quantisation.
        pts = 1e6 + rng.random((n, 3)) * 100.0
    else:
        raise ValueError(kind)
    # The bindings compute in float32; the references must see the same coordinates.
    return np.ascontiguousarray(pts, dtype=np.float32)


KINDS = ["uniform", "duplicates", "offset"]
SIZES = [1, 17, 2048]
