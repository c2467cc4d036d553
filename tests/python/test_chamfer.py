"""Chamfer distance, F-score and `chamfer` against distances from scipy's cKDTree."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial import cKDTree

import gascn
from conftest import KINDS, SIZES, cloud

REL = 1e-6


def reference(a: NDArray[np.float32], b: NDArray[np.float32], tau: float) -> dict[str, float]:
    """The metrics from cKDTree distances, in float64 on the same float32 coordinates."""
    a64, b64 = a.astype(np.float64), b.astype(np.float64)
    d_ab, _ = cKDTree(b64).query(a64)
    d_ba, _ = cKDTree(a64).query(b64)
    p, r = float(np.mean(d_ab < tau)), float(np.mean(d_ba < tau))
    return {
        "cd_l1": 0.5 * (d_ab.mean() + d_ba.mean()),
        "cd_l2": (d_ab**2).mean() + (d_ba**2).mean(),
        "precision": p,
        "recall": r,
        "f_score": 2 * p * r / (p + r) if p + r > 0 else 0.0,
    }


def pair(rng: np.random.Generator, n: int, kind: str) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    gt = cloud(rng, n, kind)
    scale = 100.0 if kind == "offset" else 1.0
    noise = rng.normal(scale=0.01 * scale, size=(max(n + n // 3, 1), 3))
    pred = (gt[rng.integers(0, n, len(noise))] + noise).astype(np.float32)
    return pred, gt


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", SIZES)
def test_metrics_match_ckdtree(rng: np.random.Generator, n: int, kind: str) -> None:
    pred, gt = pair(rng, n, kind)
    tau = 1.0 if kind == "offset" else 0.01
    want = reference(pred, gt, tau)
    m: dict[str, object] = dict(gascn.metrics(pred, gt, tau=tau))
    assert set(m) == {"cd_l1", "cd_l2", "f_score", "precision", "recall", "tau", "n_pred", "n_gt"}
    for key in ("cd_l1", "cd_l2"):
        assert m[key] == pytest.approx(want[key], rel=REL), key
    # Precision/recall are counts: exact unless a distance sits within rounding of tau.
    for key in ("precision", "recall", "f_score"):
        assert m[key] == pytest.approx(want[key], abs=1.5 / min(len(pred), len(gt))), key
    assert m["tau"] == tau
    assert (m["n_pred"], m["n_gt"]) == (len(pred), len(gt))
    assert isinstance(m["n_pred"], int) and isinstance(m["cd_l1"], float)

    assert gascn.chamfer_distance(pred, gt) == pytest.approx(want["cd_l1"], rel=REL)
    assert gascn.chamfer_distance(pred, gt, kind="l1") == m["cd_l1"]
    assert gascn.chamfer_distance(pred, gt, kind="l2") == m["cd_l2"]
    assert gascn.f_score(pred, gt, tau=tau) == m["f_score"]


def test_cd_is_symmetric_and_zero_on_itself(rng: np.random.Generator) -> None:
    a, b = cloud(rng, 500), cloud(rng, 300)
    assert gascn.chamfer_distance(a, b) == pytest.approx(gascn.chamfer_distance(b, a), rel=1e-12)
    assert gascn.chamfer_distance(a, a) == 0.0
    assert gascn.chamfer_distance(a, a, kind="l2") == 0.0
    assert gascn.f_score(a, a) == 1.0


def test_hand_computed_values() -> None:
    # Each direction: distances 0.003 and 0.02 (the core's doctest, through Python).
    gt = np.array([[0, 0, 0], [1, 0, 0]], dtype=np.float32)
    pred = np.array([[0, 0.003, 0], [1, 0, 0.02]], dtype=np.float32)
    d1, d2 = float(np.float32(0.003)), float(np.float32(0.02))
    assert gascn.chamfer_distance(pred, gt) == pytest.approx((d1 + d2) / 2, rel=1e-12)
    assert gascn.chamfer_distance(pred, gt, kind="l2") == pytest.approx(d1**2 + d2**2, rel=1e-12)
    assert gascn.f_score(pred, gt, tau=0.01) == pytest.approx(0.5)


def test_f_score_threshold_is_strict() -> None:
    a = np.zeros((1, 3), dtype=np.float32)
    b = np.array([[0.5, 0, 0]], dtype=np.float32)  # distance exactly 0.5
    assert gascn.f_score(a, b, tau=0.5) == 0.0
    assert gascn.f_score(a, b, tau=math.nextafter(0.5, 1.0)) == 1.0
    m = gascn.metrics(a, b, tau=0.5)
    assert (m["precision"], m["recall"], m["f_score"]) == (0.0, 0.0, 0.0)


def test_chamfer_result(rng: np.random.Generator) -> None:
    pred, gt = pair(rng, 700, "uniform")
    r = gascn.chamfer(pred, gt, tau=0.02)
    m = gascn.metrics(pred, gt, tau=0.02)
    for key in ("cd_l1", "cd_l2", "f_score", "precision", "recall", "tau", "n_pred", "n_gt"):
        assert getattr(r, key) == m[key], key

    a64, b64 = pred.astype(np.float64), gt.astype(np.float64)
    for d, i, q, t in ((r.dist_pred_to_gt, r.idx_pred_to_gt, a64, b64), (r.dist_gt_to_pred, r.idx_gt_to_pred, b64, a64)):
        assert d.dtype == np.float64 and i.dtype == np.int64 and d.shape == i.shape == (len(q),)
        ref_d, _ = cKDTree(t).query(q)
        np.testing.assert_allclose(d, ref_d, rtol=REL, atol=0)
        np.testing.assert_allclose(d, np.linalg.norm(q - t[i], axis=1), rtol=1e-12, atol=0)
        assert not d.flags.writeable  # frozen result
    assert r.cd_l1 == pytest.approx(0.5 * (r.dist_pred_to_gt.mean() + r.dist_gt_to_pred.mean()), rel=1e-12)

    with pytest.raises(AttributeError):
        r.cd_l1 = 0.0  # type: ignore[misc]
    assert repr(r).startswith("ChamferResult(cd_l1=")


def test_metrics_batch(rng: np.random.Generator) -> None:
    pairs = [pair(rng, n, "uniform") for n in (10, 333, 64)]
    out = gascn.metrics_batch([p for p, _ in pairs], [g for _, g in pairs], tau=0.02)
    assert len(out) == 3
    for (p, g), m in zip(pairs, out):
        assert m == gascn.metrics(p, g, tau=0.02)
    with pytest.raises(gascn.InvalidArgumentError, match="3 ground truths for 2 predictions"):
        gascn.metrics_batch([pairs[0][0], pairs[1][0]], [g for _, g in pairs])
    with pytest.raises(gascn.EmptyCloudError, match="ground truth 1"):
        gascn.metrics_batch([pairs[0][0]] * 2, [pairs[0][1], np.zeros((0, 3))])
    assert gascn.metrics_batch([], []) == []
    # A stacked [B, N, 3] array is a sequence of clouds too.
    preds = np.stack([cloud(rng, 50) for _ in range(3)])
    gts = np.stack([cloud(rng, 40) for _ in range(3)])
    assert gascn.metrics_batch(preds, gts) == [gascn.metrics(p, g) for p, g in zip(preds, gts)]
