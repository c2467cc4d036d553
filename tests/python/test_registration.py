"""gascn.icp: rigid registration on NumPy arrays."""

from __future__ import annotations

import numpy as np
import pytest

import gascn


def _rot_x(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _object() -> np.ndarray:
    mesh = gascn.procedural_shape("mug", seed=3)
    return np.asarray(gascn.sample_surface(mesh, 3000, seed=1).points, dtype=np.float64)


def test_recovers_a_known_motion_both_methods() -> None:
    dst = _object()
    r_true, t_true = _rot_x(12.0), np.array([0.01, -0.02, 0.005])
    src = (dst - t_true) @ r_true  # = R^T (dst - t): so R src + t = dst
    for method in ("point-to-point", "point-to-plane"):
        r = gascn.icp(src, dst, method=method, max_iterations=100)
        assert r.transform.shape == (4, 4) and r.transform.dtype == np.float64
        assert np.allclose(r.transform[:3, :3], r_true, atol=1e-4), method
        assert np.allclose(r.transform[:3, 3], t_true, atol=1e-4), method
        assert r.rmse < 1e-4 and r.inlier_fraction == 1.0
        assert not r.transform.flags.writeable
        assert "Registration(" in repr(r)


def test_completion_normals_and_options() -> None:
    dst = _object()
    normals = gascn.sample_surface(gascn.procedural_shape("mug", seed=3), 3000, seed=1).normals
    src = dst + [0.004, 0.0, 0.0]
    r = gascn.icp(src, dst, method="point-to-plane", dst_normals=normals, trim=0.8, init=np.eye(4))
    assert np.allclose(r.transform[:3, 3], [-0.004, 0, 0], atol=1e-4)
    assert abs(r.inlier_fraction - 0.8) < 0.01


def test_bad_input_raises() -> None:
    line = np.stack([np.linspace(0, 1, 30), np.zeros(30), np.zeros(30)], axis=1)
    with pytest.raises(gascn.InvalidArgumentError, match="collinear"):
        gascn.icp(line, line)
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.icp(_object(), _object(), method="magic")
    with pytest.raises(gascn.ShapeError):
        gascn.icp(np.zeros((10, 2)), _object())
    with pytest.raises(gascn.NonFiniteError):
        gascn.icp(np.full((10, 3), np.nan), _object())
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.icp(_object(), _object(), init=np.eye(4) * 2)
    with pytest.raises(gascn.ShapeError):
        gascn.icp(_object(), _object(), init=np.eye(3))
