"""Comparing two completions of the same scan as clouds.

With the scan kept (the default), a predicted point at the edge of the merge radius goes to the
prediction or to the scan depending on the last bit of the network's output — which a batch, a
translated frame or another worker may change — and the output's rows after it shift by one.
Compared row by row two such outputs differ everywhere; compared as clouds they are the same
up to the few points that flipped.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

import gascn


def assert_same_cloud(
    got: NDArray[np.floating],
    want: NDArray[np.floating],
    atol: float,
    got_normals: NDArray[np.floating] | None = None,
    want_normals: NDArray[np.floating] | None = None,
    share: float = 0.99,
) -> None:
    """Same size, and at least `share` of each cloud's points within `atol` of the other's
    (and of those, `share` with a normal within 1e-3 of the matched point's, when given)."""
    assert got.shape == want.shape, (got.shape, want.shape)
    for a, b, na, nb in [(got, want, got_normals, want_normals), (want, got, want_normals, got_normals)]:
        d, idx = gascn.nearest(a, b)
        close = d <= atol
        assert close.mean() >= share, (close.mean(), np.quantile(d, [0.5, 0.99, 1.0]))
        if na is not None and nb is not None:
            # A scan point's normal is its nearest predicted point's, which a flip can change.
            same = np.abs(na[close] - nb[idx[close]]).max(axis=1) < 1e-3
            assert same.mean() >= share, same.mean()
