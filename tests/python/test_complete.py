"""Shape completion: `Completer` with the bundled default model, `Completion`, `evaluate`."""

from __future__ import annotations

import inspect
import threading
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

import gascn
from clouds import assert_same_cloud


@pytest.fixture(scope="module")
def completer() -> gascn.Completer:
    return gascn.Completer(device="cpu")


@pytest.fixture(scope="module")
def mug() -> gascn.Mesh:
    return gascn.procedural_shape("mug", seed=3)


@pytest.fixture(scope="module")
def partial(mug: gascn.Mesh) -> NDArray[np.float32]:
    """One exact view of a procedural mug: a real partial scan, in metres, z up."""
    (view,) = gascn.scan(mug, views=1, noise="off", seed=1)
    assert len(view) > 500
    return view.points


def extent(points: NDArray[np.float32]) -> float:
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))


def test_default_model_properties(completer: gascn.Completer) -> None:
    assert completer.name == "gascn-cpu-default"
    assert completer.device == "cpu"
    cfg = completer.config
    assert isinstance(cfg, dict) and cfg is not completer.config  # a fresh dict each time
    assert completer.coarse_points == cfg["coarse"]
    assert completer.fine_points == cfg["coarse"] * cfg["grid_size"] ** 2
    assert completer.min_points == (cfg["k"] + 1 if cfg["encoder"] == "gat" else 1)
    assert completer.input_points == 2048 and completer.up is None
    assert completer.precision == "fp32" and completer.batch_size == 8 and completer.seed == 0
    assert repr(completer) == (
        "Completer(model='gascn-cpu-default', device='cpu', input_points=2048, up=None, "
        "precision='fp32', batch_size=8, seed=0)"
    )


def test_signature_and_auto_device() -> None:
    assert str(inspect.signature(gascn.Completer)) == (
        "(model=None, device='auto', input_points=2048, up=None, precision='fp32', "
        "batch_size=8, seed=0, keep_input=True)"
    )
    c = gascn.Completer(input_points=None, up=[0, 0, 2], batch_size=3, seed=7)
    assert c.device == "cpu" or c.device.startswith("cuda:")
    assert c.input_points is None and c.up == (0.0, 0.0, 2.0)
    assert (c.batch_size, c.seed) == (3, 7)


def test_the_scan_is_kept_by_default_at_the_same_size(partial: NDArray[np.float32]) -> None:
    raw = gascn.Completer(device="cpu", keep_input=False).complete(partial)
    kept = gascn.Completer(device="cpu").complete(partial)
    assert kept.fine.shape == raw.fine.shape and kept.normals is not None
    assert kept.normals.shape == kept.fine.shape
    scan = {tuple(p) for p in partial.tolist()}
    from_scan = sum(tuple(p) in scan for p in kept.fine.tolist())
    assert sum(tuple(p) in scan for p in raw.fine.tolist()) == 0
    assert from_scan > len(kept.fine) // 10


def test_shapes_dtypes_and_normals(completer: gascn.Completer, partial: NDArray[np.float32]) -> None:
    out = completer.complete(partial)
    m, f = completer.coarse_points, completer.fine_points
    assert out.input_points == len(partial)
    assert out.coarse.shape == (m, 3) and out.coarse.dtype == np.float32
    assert out.fine.shape == (f, 3) and out.fine.dtype == np.float32
    assert out.normals is not None and out.coarse_normals is not None and out.sigma is not None
    assert out.normals.shape == (f, 3) and out.normals.dtype == np.float32
    assert out.coarse_normals.shape == (m, 3) and out.coarse_normals.dtype == np.float32
    assert out.sigma.shape == (m,) and out.sigma.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(out.normals, axis=1), 1.0, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(out.coarse_normals, axis=1), 1.0, atol=1e-4)
    assert (out.sigma > 0).all()
    assert not out.fine.flags.writeable
    assert repr(out) == f"Completion(input_points={len(partial)}, coarse={m}, fine={f}, normals=True)"
    # Deterministic, and float64 input is the same cloud (completed at float64 precision:
    # the float32 answer is its rounding).
    again = completer.complete(partial.astype(np.float64))
    assert again.fine.dtype == np.float64 and not again.fine.flags.writeable
    np.testing.assert_array_equal(again.fine.astype(np.float32), out.fine)


def test_output_is_in_the_input_units_and_frame(
    completer: gascn.Completer, partial: NDArray[np.float32]
) -> None:
    s, t = 3.7, np.array([10.0, -5.0, 2.0])
    moved = (partial.astype(np.float64) * s + t).astype(np.float32)
    a, b = completer.complete(partial), completer.complete(moved)
    tol = 1e-4 * extent(moved)
    assert a.normals is not None and b.normals is not None
    assert_same_cloud(b.fine, a.fine * s + t, tol, b.normals, a.normals)
    assert np.abs(b.coarse - (a.coarse * s + t)).max() < tol
    assert a.sigma is not None and b.sigma is not None
    np.testing.assert_allclose(b.sigma, a.sigma * s, rtol=1e-3)
    # The completion is where the scan is, not at the origin in normalised units.
    assert np.linalg.norm(b.fine.mean(axis=0) - moved.mean(axis=0)) < 0.5 * extent(moved)


def test_up_rotates_in_and_out(partial: NDArray[np.float32]) -> None:
    # R: a quarter turn about x, (x, y, z) → (x, −z, y); a scan with R applied has up = R·z.
    r = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    turned = (partial.astype(np.float64) @ r.T).astype(np.float32)
    a = gascn.Completer(device="cpu").complete(partial)
    b = gascn.Completer(device="cpu", up=(0.0, -1.0, 0.0)).complete(turned)
    assert np.abs(b.fine - a.fine @ r.T).max() < 1e-4 * extent(partial)
    assert a.normals is not None and b.normals is not None
    assert np.abs(b.normals - a.normals @ r.T).max() < 1e-3


@pytest.mark.parametrize("input_points", [2048, None])
def test_batch_equals_single(partial: NDArray[np.float32], input_points: int | None) -> None:
    c = gascn.Completer(device="cpu", input_points=input_points, batch_size=2)
    rng = np.random.default_rng(5)
    clouds = [partial[rng.permutation(len(partial))[:n]] for n in (300, len(partial), 900)]
    clouds.append(clouds[0] * 2.0 + 1.0)
    batch = c.complete_batch(clouds)
    assert len(batch) == len(clouds)
    for cloud, got in zip(clouds, batch):
        want = c.complete(cloud)
        assert got.input_points == len(cloud)
        assert_same_cloud(got.fine, want.fine, 1e-4 * extent(cloud))
    assert c.complete_batch([]) == []


def test_bad_input(completer: gascn.Completer, partial: NDArray[np.float32]) -> None:
    k = completer.min_points
    with pytest.raises(gascn.InvalidArgumentError, match=f"{k - 1} points; this model needs at least {k}"):
        completer.complete(partial[: k - 1])
    nan = partial.copy()
    nan[7, 1] = np.nan
    with pytest.raises(gascn.NonFiniteError, match="point 7"):
        completer.complete(nan)
    with pytest.raises(gascn.ShapeError, match=r"`points`.*\(100, 2\)"):
        completer.complete(partial[:100, :2])
    with pytest.raises(gascn.EmptyCloudError):
        completer.complete(np.zeros((0, 3)))
    with pytest.raises(gascn.InvalidArgumentError, match="coincide|zero|degenerate"):
        completer.complete(np.ones((100, 3)))
    for cls in (gascn.InvalidArgumentError, gascn.NonFiniteError, gascn.ShapeError):
        assert issubclass(cls, ValueError)


def test_missing_or_corrupt_checkpoint(tmp_path: Path) -> None:
    missing = tmp_path / "nope.safetensors"
    with pytest.raises(FileNotFoundError) as info:
        gascn.Completer(missing, device="cpu")
    assert info.value.filename == str(missing) and str(missing) in str(info.value)
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(gascn.FormatError, match="junk.safetensors"):
        gascn.Completer(str(junk), device="cpu")


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"device": "tpu"}, "device"),
        ({"precision": "fp8"}, "precision"),
        ({"batch_size": 0}, "batch_size"),
        ({"batch_size": -1}, "batch_size"),
        ({"input_points": 0}, "input_points"),
        ({"up": (0.0, 0.0, 0.0)}, "up"),
        ({"up": (0.0, 1.0)}, "up"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_options(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(gascn.InvalidArgumentError, match=f"`{name}`"):
        gascn.Completer(**kwargs)  # type: ignore[arg-type]


def test_batch_errors(completer: gascn.Completer, partial: NDArray[np.float32]) -> None:
    nan = partial.copy()
    nan[0, 0] = np.inf
    flat = np.zeros((4, 2), dtype=np.float32)
    clouds = [partial, nan, partial[:5], flat, partial[::2]]
    with pytest.raises(gascn.NonFiniteError, match=r"^clouds\[1\]: "):
        completer.complete_batch(clouds)
    # The first failure in order wins, whichever kind it is.
    with pytest.raises(gascn.ShapeError, match=r"clouds\[1\]"):
        completer.complete_batch([partial, flat, nan])
    with pytest.raises(gascn.InvalidArgumentError, match=r"^clouds\[0\]: "):
        completer.complete_batch([partial[:5], flat])
    out = completer.complete_batch(clouds, errors="return")
    assert len(out) == len(clouds)
    assert isinstance(out[0], gascn.Completion) and isinstance(out[4], gascn.Completion)
    assert isinstance(out[1], gascn.NonFiniteError) and str(out[1]).startswith("clouds[1]: ")
    assert isinstance(out[2], gascn.InvalidArgumentError) and "clouds[2]" in str(out[2])
    assert isinstance(out[3], gascn.ShapeError) and "clouds[3]" in str(out[3])
    # Batched matrix products may round differently from single ones.
    assert np.abs(out[4].fine - completer.complete(partial[::2]).fine).max() < 1e-4 * extent(partial)
    with pytest.raises(gascn.InvalidArgumentError, match="`errors`"):
        completer.complete_batch([partial], errors="ignore")


def test_shared_across_threads(completer: gascn.Completer, partial: NDArray[np.float32]) -> None:
    want = completer.complete(partial).fine
    got: list[NDArray[np.float32]] = []
    def work() -> None:
        got.append(completer.complete(partial).fine)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(got) == 4
    for g in got:
        np.testing.assert_array_equal(g, want)


def test_bf16_runs(partial: NDArray[np.float32]) -> None:
    c = gascn.Completer(device="cpu", precision="bf16")
    assert c.precision == "bf16"
    out = c.complete(partial)
    assert out.fine.shape == (c.fine_points, 3) and np.isfinite(out.fine).all()


def test_evaluate(partial: NDArray[np.float32], mug: gascn.Mesh, completer: gascn.Completer) -> None:
    same = gascn.evaluate(partial, partial)
    assert same["cd_l1"] == 0.0 and same["cd_l2"] == 0.0
    assert same["f_score"] == 1.0 and same["precision"] == 1.0 and same["recall"] == 1.0
    assert inspect.signature(gascn.evaluate).parameters["tau"].default == 0.01
    gt = gascn.sample_surface(mug, 16384).points
    out = completer.complete(partial)
    score = gascn.evaluate(out.fine, gt, tau=0.01)
    assert score == gascn.metrics(out.fine, gt, tau=0.01)
    assert set(score) >= {"cd_l1", "cd_l2", "f_score", "precision", "recall"}
    assert 0.0 <= score["f_score"] <= 1.0 and score["n_pred"] == completer.fine_points
    with pytest.raises(gascn.InvalidArgumentError, match="`tau`"):
        gascn.evaluate(partial, partial, tau=0.0)


def test_num_threads_round_trip() -> None:
    before = gascn.get_num_threads()
    try:
        gascn.set_num_threads(1)
        assert gascn.get_num_threads() == 1
    finally:
        gascn.set_num_threads(before)
    with pytest.raises(gascn.InvalidArgumentError, match="at least 1"):
        gascn.set_num_threads(0)


@pytest.mark.parametrize("offset", [1e6, 1e7])
def test_float64_far_from_the_origin_keeps_full_precision(
    completer: gascn.Completer, partial: NDArray[np.float32], offset: float
) -> None:
    # UTM-like coordinates: float32 would put the output on a 0.0625 (1e6) or 1.0 (1e7) grid.
    shift = np.array([offset, -offset, 0.5 * offset])
    here = completer.complete(partial)
    far = completer.complete(partial.astype(np.float64) + shift)
    assert here.fine.dtype == np.float32 and here.coarse.dtype == np.float32
    assert far.fine.dtype == np.float64 and far.coarse.dtype == np.float64
    assert far.normals is not None and far.normals.dtype == np.float32
    np.testing.assert_allclose(far.fine - shift, here.fine, rtol=0, atol=1e-5)
    np.testing.assert_allclose(far.coarse - shift, here.coarse, rtol=0, atol=1e-5)
    # Batches mix precisions, each cloud keeping its own.
    a, b = completer.complete_batch([partial, partial.astype(np.float64) + shift])
    assert a.fine.dtype == np.float32 and b.fine.dtype == np.float64
    np.testing.assert_allclose(b.fine - shift, here.fine, rtol=0, atol=1e-5)


def test_a_known_camera_carves_free_space(mug: gascn.Mesh) -> None:
    (view,) = gascn.scan(mug, views=1, noise="off", seed=1)
    eye = view.camera_to_object[:3, 3]
    c = gascn.Completer(device="cpu")
    plain, seen = c.complete(view.points), c.complete(view.points, camera=tuple(eye))
    assert seen.fine.shape == plain.fine.shape
    scan = {tuple(p) for p in view.points.tolist()}
    kept = [sum(tuple(p) in scan for p in out.fine.tolist()) for out in (plain, seen)]
    assert kept[1] >= kept[0], kept  # carved slots go to the scan
    # A camera that did not take this scan, or one with the raw output, is refused.
    with pytest.raises(gascn.InvalidArgumentError, match="camera"):
        c.complete(view.points, camera=tuple(view.points.mean(axis=0)))
    with pytest.raises(gascn.InvalidArgumentError, match="keep_input"):
        gascn.Completer(device="cpu", keep_input=False).complete(view.points, camera=tuple(eye))
    with pytest.raises((TypeError, ValueError)):
        c.complete(view.points, camera=(1.0, 2.0))
