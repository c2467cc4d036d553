"""scripts/cross-protocol (issue 13's cross-protocol test set): its independent scanner, its
metrics, and a --quick run end to end (table structure, sane partial rows, a deterministic set).

The end-to-end tests run `scripts/cross_protocol.py` with the `gascn-cli` of this checkout
(GASCN_CLI, else target/debug, built by `cargo test`; built here if absent).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import gascn
import numpy as np
import pytest
from checkout import cli

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "cross_protocol.py"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("cross_protocol", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["cross_protocol"] = mod
    spec.loader.exec_module(mod)
    return mod


cp = _load()




def uv_sphere(radius: float, n_lat: int = 48, n_lon: int = 96) -> tuple[np.ndarray, np.ndarray]:
    """A closed UV sphere centred on the origin (poles plus rings)."""
    verts = [[0.0, 0.0, radius]]
    for i in range(1, n_lat):
        th = math.pi * i / n_lat
        for j in range(n_lon):
            ph = 2 * math.pi * j / n_lon
            verts.append([radius * math.sin(th) * math.cos(ph), radius * math.sin(th) * math.sin(ph), radius * math.cos(th)])
    verts.append([0.0, 0.0, -radius])
    tris = []
    ring = lambda i, j: 1 + (i - 1) * n_lon + j % n_lon  # noqa: E731
    for j in range(n_lon):
        tris.append([0, ring(1, j), ring(1, j + 1)])
        tris.append([len(verts) - 1, ring(n_lat - 1, j + 1), ring(n_lat - 1, j)])
    for i in range(1, n_lat - 1):
        for j in range(n_lon):
            a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)
            tris += [[a, c, b], [b, c, d]]
    return np.array(verts), np.array(tris, dtype=np.int64)


# ---- the numpy side ---------------------------------------------------------------------------


def test_ply_reader_matches_gascn(tmp_path: Path) -> None:
    mug = gascn.procedural_shape("mug", 3)
    gascn.save_mesh(tmp_path / "mug.ply", mug)
    for path in (tmp_path / "mug.ply", ROOT / "tests" / "data" / "ycb_002_master_chef_can.ply"):
        v, t = cp.read_ply_mesh(path)
        ref = gascn.load_mesh(path)
        assert v.shape == ref.vertices.shape and t.shape == ref.triangles.shape
        np.testing.assert_array_equal(v.astype(np.float32), ref.vertices)
        np.testing.assert_array_equal(t, ref.triangles)
    # ASCII with a quad: fanned into two triangles.
    (tmp_path / "quad.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n"
    )
    v, t = cp.read_ply_mesh(tmp_path / "quad.ply")
    assert v.shape == (4, 3) and t.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_surface_samples_are_area_uniform() -> None:
    # Two unit squares, one 4× the area of the other: the samples split 1 : 4.
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [2, 0, 1], [2, 2, 1], [0, 2, 1]], float)
    t = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    s = cp.sample_surface(v, t, 20_000, np.random.default_rng(0))
    big = np.mean(s[:, 2] > 0.5)
    assert abs(big - 0.8) < 0.015
    assert s[s[:, 2] < 0.5][:, :2].max() <= 1.0 and s[:, :2].min() >= 0.0


def test_rasterizer_covers_exactly_the_pixel_centres_inside() -> None:
    # A square facing the camera at depth 2, spanning x, y in [-0.5, 0.5]: with f = 80 px on a
    # 64 × 48 image (u = 40·x + 32) it covers u in [12, 52), v in [4, 44) -> 40 × 40 pixel centres.
    cam = np.array([[-0.5, -0.5, 2.0], [0.5, -0.5, 2.0], [0.5, 0.5, 2.0], [-0.5, 0.5, 2.0]])
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    depth, owner = cp.rasterize(cam, tris, 80.0, 64, 48)
    assert (owner >= 0).sum() == 40 * 40
    assert np.all(depth[owner >= 0] == pytest.approx(2.0))
    assert (owner[4:44, 12:52] >= 0).all()
    # A tilted plane: the perspective-correct depth matches the ray-plane intersection.
    cam = np.array([[-1.0, -1.0, 2.0], [1.0, -1.0, 2.0], [1.0, 1.0, 4.0], [-1.0, 1.0, 4.0]])
    depth, owner = cp.rasterize(cam, tris, 30.0, 64, 48, chunk=50)  # tiny chunks: one triangle each
    jj, ii = np.nonzero(owner >= 0)
    y = (jj + 0.5 - 24) / 30.0  # plane z = 3 + y_cam, ray (x, y, 1)·z -> z = 3 / (1 - y)
    np.testing.assert_allclose(depth[jj, ii], 3.0 / (1.0 - y), rtol=1e-9)


@pytest.mark.parametrize("elevation", [None, (20.0, 40.0)])
def test_numpy_scanner_sees_the_near_cap_of_a_sphere(elevation: tuple[float, float] | None) -> None:
    r = 0.05
    v, t = uv_sphere(r)
    v = v + [0.3, -0.2, 0.1]  # anywhere in its frame
    view = cp.numpy_scan(v, t, np.random.default_rng(7), 320, 240, elevation=elevation)
    p = view.points - [0.3, -0.2, 0.1]
    rad = np.linalg.norm(p, axis=1)
    assert len(p) > 5000
    assert np.all(np.abs(rad - r) < 0.002 * r)  # on the (tessellated) surface
    eye = view.eye - [0.3, -0.2, 0.1]
    d = np.linalg.norm(eye)
    assert d == pytest.approx(2.0 * math.sqrt(3) * 2 * r)  # twice the bounding-box diagonal
    cos = p @ eye / (rad * d)
    # Only the cap visible from the eye (cos ≥ r/d), give or take one facet (3.75°) at the rim.
    assert cos.min() > r / d - 0.07 and np.quantile(cos, 0.01) > r / d
    if elevation is not None:
        e = math.degrees(math.asin(eye[2] / d))
        assert 20.0 <= e <= 40.0
    noisy = cp.numpy_scan(v, t, np.random.default_rng(7), 320, 240, elevation=elevation, noise="realistic")
    err = np.abs(np.linalg.norm(noisy.points - [0.3, -0.2, 0.1], axis=1) - r)
    assert 0.0003 < np.median(err) < 0.003 and len(noisy.points) < len(p)


def test_metrics_agree_with_gascn_and_count_outliers(rng: np.random.Generator) -> None:
    gt = rng.random((3000, 3))
    pred = gt[:2000] + rng.normal(scale=0.01, size=(2000, 3))
    s = cp.score(pred, gt)
    diag = float(np.linalg.norm(gt.max(0) - gt.min(0)))
    assert s["diag"] == pytest.approx(diag)
    assert s["cd_l1"] == pytest.approx(gascn.chamfer_distance(pred, gt, kind="l1"), rel=1e-5)
    assert s["cd_l1_diag"] == pytest.approx(s["cd_l1"] / diag)
    assert s["f_diag"] == pytest.approx(gascn.f_score(pred, gt, tau=0.01 * diag), abs=1e-3)
    assert s["f_1cm"] == pytest.approx(gascn.f_score(pred, gt, tau=0.01), abs=1e-3)
    assert s["outliers"] == 0.0
    far = np.concatenate([gt[:300], gt[:100] + [0.0, 0.0, 3.0 * diag]])  # 100 of 400 points far off
    assert cp.score(far, gt)["outliers"] == pytest.approx(0.25)
    same = cp.score(gt, gt)
    assert same["cd_l1"] == 0.0 and same["f_diag"] == 1.0 and same["f_1cm"] == 1.0


def test_groups_cover_every_family_and_the_held_out_objects() -> None:
    fams = {f for f, _, _ in cp.PROCEDURAL}
    # Every family is in the set or named as left out, so a new one cannot be missed silently.
    assert fams.isdisjoint(cp.NOT_IN_SET)
    assert fams | cp.NOT_IN_SET == set(gascn.shape_categories())
    assert {g for _, g, _ in cp.PROCEDURAL} == set(cp.GROUPS) == {*cp.YCB_HELD_OUT.values(), "furniture"}
    assert len(cp.YCB_HELD_OUT) == 13
    assert cp.model_tags(["bundled", "a/m.safetensors", "b/m.safetensors"]) == ["bundled", "m", "m-2"]


# ---- end to end: --quick ----------------------------------------------------------------------


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, str(SCRIPT), "--quick", "--cli", str(cli()), "--jobs", "2", "--threads", "2", *args]
    if not cp.default_ycb_dir().is_dir():
        cmd.append("--no-ycb")
    return subprocess.run(cmd, capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("xproto")
    run = _run("--out", str(out), "--cache", str(out / "set"), "--delivered-args", "--points 1024", "--camera")
    assert run.returncode == 0, run.stderr
    assert "building the test set" in run.stderr
    assert run.stdout.startswith("## Cross-protocol test set (quick:")
    return out


def test_quick_report_has_a_table_per_group(quick: Path) -> None:
    md = (quick / "report.md").read_text()
    sections = re.findall(r"^### (.+) \((\d+) objects?, (\d+) views\)$", md, flags=re.M)
    assert [s[0] for s in sections] == ["overall", *cp.GROUPS.values()]
    assert int(sections[0][2]) == sum(int(s[2]) for s in sections[1:])
    assert md.count(cp.HEADER) == 5
    for block in md.split("### ")[1:6]:
        rows = [line.split(" | ")[0].lstrip("| ") for line in block.splitlines() if line.startswith("| ") and "---" not in line]
        assert rows[1:] == ["partial", "raw bundled", "delivered bundled", "camera bundled", cp.SURFACE_ROW]
    assert "### by protocol" in md and "| table-160 | gascn |" in md and "| indep-160 | numpy |" in md


def test_quick_partial_rows_are_sane(quick: Path) -> None:
    res = json.loads((quick / "results.json").read_text())
    assert res["rows"] == ["partial", "raw bundled", "delivered bundled", "camera bundled", cp.SURFACE_ROW]
    assert res["set"]["views"] == len(res["views"]) == 2 * res["set"]["objects"]
    for g in ["overall", *cp.GROUPS]:
        a = res["aggregate"][g]["rows"]["partial"]
        assert 2e-3 < a["cd_l1_diag"] < 0.15, g  # a partial misses part of the object, never all
        assert 0.1 < a["f_diag"] < 0.9, g
        assert a["outliers"] == 0.0, g  # scans lie on the surface
        ideal = res["aggregate"][g]["rows"][cp.SURFACE_ROW]
        assert ideal["cd_l1_diag"] < 0.25 * a["cd_l1_diag"] and ideal["f_diag"] > a["f_diag"] + 0.2, g
    for v in res["views"]:
        p = v["scores"]["partial"]
        assert p["recall_diag"] < 0.9  # one view never sees the whole object
        if v["protocol"] == "indep-160":  # noiseless: every point on the surface, as close to
            # the ground-truth samples as other samples of the surface are
            ideal = v["scores"][cp.SURFACE_ROW]["precision_diag"]
            assert p["precision_diag"] > ideal - 0.03, v["object"]
        raw, dl = v["scores"]["raw bundled"], v["scores"]["delivered bundled"]
        assert dl["points"] == 1024 and raw["points"] > 1024  # --delivered-args reached `complete`
        assert v["scores"]["camera bundled"]["points"] == 1024  # and `complete --camera`
        assert 0.0 <= raw["outliers"] <= 1.0 and raw["cd_l1_diag"] > 0


def test_quick_cameras_are_the_views_own(quick: Path) -> None:
    """Both scanners orbit the mesh's bounding-box centre at the view's distance, and every
    point of a view lies in front of its camera, looking at that centre."""
    manifest = json.loads((quick / "set" / "manifest.json").read_text())
    cams = json.loads((quick / "set" / "cameras.json").read_text())
    assert cams["fingerprint"] == manifest["fingerprint"]
    for o in manifest["objects"]:
        mesh = Path(o["mesh"]) if Path(o["mesh"]).is_absolute() else cp.ROOT / o["mesh"]
        verts, _ = cp.read_mesh(mesh)
        centre = 0.5 * (verts.min(0) + verts.max(0))
        for v in o["views"]:
            eye = np.array(cams["cameras"][v["file"]])
            assert abs(np.linalg.norm(eye - centre) - v["distance"]) < 1e-5 * v["distance"] + 2e-6, v["file"]
            pts = np.load(quick / "set" / v["file"])
            assert np.all((pts - eye) @ (centre - eye) > 0), v["file"]


def test_quick_set_is_deterministic_and_cached(quick: Path, tmp_path: Path) -> None:
    again = _run("--out", str(quick), "--cache", str(quick / "set"), "--build-only")
    assert again.returncode == 0 and "test set present" in again.stderr
    other = _run("--cache", str(tmp_path / "set"), "--build-only")
    assert other.returncode == 0, other.stderr
    a = json.loads((quick / "set" / "manifest.json").read_text())
    b = json.loads((tmp_path / "set" / "manifest.json").read_text())
    assert a["fingerprint"] == b["fingerprint"]
    assert [[v["points"] for v in o["views"]] for o in a["objects"]] == [[v["points"] for v in o["views"]] for o in b["objects"]]
