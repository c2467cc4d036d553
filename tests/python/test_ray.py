"""`gascn.ray` on a local Ray cluster: reading, the actor-pool completion, atomic resumable
writes, a killed job resumed, the distributed evaluation, and parity with `gascn-cli`.

Needs the `ray` extra (`pip install 'gascn[ray]'`; the project venv has it). The whole module
shares one local cluster (`ray.init(num_cpus=2)`), started once.
"""

from __future__ import annotations

import glob
import json
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import gascn
from checkout import cli
from clouds import assert_same_cloud

ray = pytest.importorskip(
    "ray", reason="the gascn[ray] extra (ray[data]) is not installed: pip install 'gascn[ray]'"
)
pytest.importorskip("ray.data", reason="ray is installed without Ray Data: pip install 'ray[data]'")

import gascn.ray as gr  # noqa: E402 - only once Ray is known to be there
from gascn.ray.__main__ import main  # noqa: E402

# Ray's own modules warn about their deprecated settings when Ray Data starts; they are not
# ours to fix (pyproject's pytest settings turn warnings into errors).
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

VALID = 19  # scans in the test folder that complete; plus two that fail (below)


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """A local two-CPU Ray instance for the module; yields its address for subprocesses."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield str(ray.get_runtime_context().gcs_address)
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def scans(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """19 real partial scans (procedural objects through the virtual depth camera) in every
    format and nested folders, one corrupt PLY and one cloud too small for the model."""
    d = tmp_path_factory.mktemp("scans")
    formats = ["pcd", "ply", "npy", "xyz"]
    k = 0
    for i, cat in enumerate(gascn.shape_categories()):
        for j, view in enumerate(gascn.scan(gascn.procedural_shape(cat, seed=i), views=2, seed=i)):
            if k == VALID:
                break
            (d / cat).mkdir(exist_ok=True)
            gascn.write_point_cloud(d / cat / f"{j:02d}.{formats[k % 4]}", view.points)
            k += 1
    (d / "corrupt.ply").write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\n"
        b"end_header\n\x00\x01"
    )
    gascn.write_point_cloud(d / "tiny.xyz", np.random.default_rng(0).random((5, 3)))
    return d




@pytest.fixture(scope="module")
def reference(scans: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The single-machine answer: `gascn-cli complete DIR --out-dir OUT`."""
    out = tmp_path_factory.mktemp("cli")
    run = subprocess.run(
        [str(cli()), "complete", str(scans), "--out-dir", str(out), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 1, run.stderr  # the two bad inputs
    summary = json.loads(run.stdout)
    assert summary["completed"] == VALID and len(summary["failed"]) == 2
    return out


def outputs(d: Path) -> list[Path]:
    return sorted(p.relative_to(d) for p in d.rglob("*") if p.is_file())


def assert_same_clouds(a: Path, b: Path) -> None:
    assert outputs(a) == outputs(b)
    for rel in outputs(a):
        x, y = gascn.read_point_cloud(a / rel), gascn.read_point_cloud(b / rel)
        assert x.normals is not None and y.normals is not None
        assert_same_cloud(x.points, y.points, 1e-4, x.normals, y.normals)


# --- without a cluster ---------------------------------------------------------------------


def test_completer_class_is_the_gascn_completer(scans: Path) -> None:
    """The map_batches callable, called as Ray calls it: a batch dict in, a batch dict out."""
    paths = [scans / "bottle" / "00.pcd", scans / "bottle" / "01.ply", scans / "tiny.xyz"]
    clouds = [gascn.read_point_cloud(p).points for p in paths]
    batch = {
        "path": np.array([str(p) for p in paths], dtype=object),
        "points": clouds,
        "error": np.array(["", "", ""], dtype=object),
    }
    out = gr.Completer(device="cpu")(batch)
    assert list(out) == ["path", "fine", "normals", "coarse", "float64", "error"]
    assert list(out["float64"]) == [False, False, True]  # tiny.xyz holds float64 text
    # The same call as the actor's (one batch of the three): the merge's band is a threshold,
    # so a batch and single clouds, whose forward passes differ by rounding, may hand a point
    # or two at its edge to the scan differently.
    single = gascn.Completer(device="cpu")
    wants = single.complete_batch(clouds, errors="return")
    for i in range(2):
        want = wants[i]
        assert isinstance(want, gascn.Completion)
        assert out["error"][i] == "" and want.normals is not None
        np.testing.assert_allclose(out["fine"][i], want.fine, atol=1e-5)
        np.testing.assert_allclose(out["normals"][i], want.normals, atol=1e-5)
        np.testing.assert_allclose(out["coarse"][i], want.coarse, atol=1e-5)
    # A cloud the model cannot take is that row's error, never the batch's exception.
    assert "tiny.xyz" in out["error"][2] and "at least" in out["error"][2]
    assert out["fine"][2].shape == (0, 3)


def test_rows_with_an_error_pass_through_untouched() -> None:
    batch = {
        "path": np.array(["a.ply"], dtype=object),
        "points": [np.zeros((0, 3), np.float32)],
        "error": np.array(["a.ply: bad header"], dtype=object),
    }
    out = gr.Completer(device="cpu")(batch)
    assert out["error"][0] == "a.ply: bad header" and out["fine"][0].shape == (0, 3)


def test_actor_resources_leave_room_for_io() -> None:
    # A big node: each actor reserves its threads.
    assert gr.actor_resources(4, 2, resources={"CPU": 16.0}) == {"num_cpus": 2.0, "num_gpus": 0.0}
    # This machine: two actors on two CPUs would starve the reads; they share one CPU.
    assert gr.actor_resources(2, 1, resources={"CPU": 2.0}) == {"num_cpus": 0.5, "num_gpus": 0.0}
    assert gr.actor_resources(1, 1, resources={"CPU": 2.0}) == {"num_cpus": 1.0, "num_gpus": 0.0}
    # GPUs: one per actor by default, or what is asked.
    gpu = {"CPU": 32.0, "GPU": 4.0}
    assert gr.actor_resources(4, 4, resources=gpu) == {"num_cpus": 4.0, "num_gpus": 1.0}
    assert gr.actor_resources(8, 2, 0.5, resources=gpu)["num_gpus"] == 0.5
    with pytest.raises(ValueError, match="at least 1"):
        gr.actor_resources(0, 1, resources={"CPU": 2.0})


def test_output_layout_and_plan(scans: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert gr.output_path(scans / "cup" / "00.pcd", out, scans) == out / "cup" / "00.ply"
    assert gr.output_path(scans / "cup" / "00.pcd", out) == out / "00.ply"
    assert gr.output_path("x/a.ply", out, format="pcd-compressed") == out / "a.pcd"
    with pytest.raises(gascn.InvalidArgumentError, match="format"):
        gr.output_path("a.ply", out, format="obj")
    jobs, root = gr.plan(scans, out)
    assert root == str(scans.resolve()) and len(jobs) == VALID + 2
    assert [j[0] for j in jobs] == sorted(j[0] for j in jobs)
    # A glob keeps names only, so two matches with one name collide: an error, not a clobber.
    with pytest.raises(gascn.InvalidArgumentError, match="would both write"):
        gr.plan(str(scans / "*" / "00.*"), out)
    with pytest.raises(FileNotFoundError, match="matches no file"):
        gr.plan(str(scans / "*.nothing"), out)
    with pytest.raises(FileNotFoundError, match="no such file"):
        gr.plan(scans / "absent", out)


def test_plan_never_reads_back_its_own_outputs(tmp_path: Path) -> None:
    pts = np.random.default_rng(2).random((30, 3))
    gascn.write_point_cloud(tmp_path / "a.pcd", pts)
    gascn.write_point_cloud(tmp_path / "notes.txt.bak", pts, format="xyz")  # not a cloud name
    out = tmp_path / "out"
    (out / "deep").mkdir(parents=True)
    gascn.write_point_cloud(out / "a.ply", pts)
    gascn.write_point_cloud(out / "deep" / "b.ply", pts)
    jobs, _ = gr.plan(tmp_path, out)
    assert [(Path(i).name, o) for i, o in jobs] == [("a.pcd", out / "a.ply")]


# --- on the local cluster ------------------------------------------------------------------


def test_read_point_clouds(cluster: str, scans: Path) -> None:
    rows = {Path(r["path"]).relative_to(scans): r for r in gr.read_point_clouds(scans).iter_rows()}
    assert len(rows) == VALID + 2
    for rel, r in rows.items():
        if rel.name == "corrupt.ply":
            assert "corrupt.ply" in r["error"] and "invalid PLY" in r["error"]
            assert r["points"].shape == (0, 3)
        else:
            assert r["error"] == ""
            np.testing.assert_array_equal(r["points"], gascn.read_point_cloud(scans / rel).points)


def test_complete_command_matches_the_cli_and_resumes(
    cluster: str, scans: Path, reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = ["complete", str(scans), str(out), "--actors", "2", "--batch-size", "3", "--json"]
    assert main(args) == 1  # two inputs failed
    summary = json.loads(capsys.readouterr().out)
    assert summary["completed"] == VALID and summary["skipped"] == 0
    failed = {Path(f["input"]).name: f["reason"] for f in summary["failed"]}
    assert set(failed) == {"corrupt.ply", "tiny.xyz"}
    assert "corrupt.ply" in failed["corrupt.ply"] and "tiny.xyz" in failed["tiny.xyz"]
    assert_same_clouds(out, reference)
    # A rerun finds every good output done and only retries the failures.
    assert main(args) == 1
    again = json.loads(capsys.readouterr().out)
    assert again["completed"] == 0 and again["skipped"] == VALID and len(again["failed"]) == 2


def test_killed_job_resumes(
    cluster: str, scans: Path, reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Enough work (4 copies of the scans) that the job is still running when it is killed.
    big = tmp_path / "in"
    for n in range(4):
        shutil.copytree(scans, big / f"copy{n}")
    total = 4 * VALID
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "gascn.ray", "complete", str(big), str(out),
           "--address", cluster, "--actors", "1", "--batch-size", "1"]  # fmt: skip
    job = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while len(list(out.rglob("*.ply"))) < 3 and time.monotonic() < deadline:
            assert job.poll() is None, "the job ended before it could be killed"
            time.sleep(0.02)
        job.send_signal(signal.SIGKILL)
    finally:
        job.kill()
        job.wait()
    # Ray stops the dead driver's workers soon, not at once: a write in flight may still land
    # (whole, by its rename). Count once the folder has stopped changing.
    done = list(out.rglob("*.ply"))
    for _ in range(100):
        time.sleep(1.0)
        now = list(out.rglob("*.ply"))
        if len(now) == len(done):
            break
        done = now
    assert 3 <= len(done) < total
    # What the killed job left is whole: every output file parses with every point.
    for p in done:
        assert len(gascn.read_point_cloud(p)) == 16384
    assert main(["complete", str(big), str(out), "--json"]) == 1
    summary = json.loads(capsys.readouterr().out)
    assert summary["skipped"] == len(done) and summary["completed"] == total - len(done)
    assert len(summary["failed"]) == 8  # the corrupt and tiny file of each copy
    assert not [p for p in out.rglob(".*") if ".tmp-" in p.name]  # no temp file left behind
    for n in range(4):
        assert_same_clouds(out / f"copy{n}", reference)


def test_evaluate_matches_cli_eval(cluster: str, tmp_path: Path) -> None:
    data = tmp_path / "ds"
    subprocess.run(
        [str(cli()), "make-dataset", "--procedural", "--out", str(data), "--per-category", "3",
         "--categories", "cup,bowl,box,mug", "--views", "2", "--points", "4096"],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    want = json.loads(
        subprocess.run(
            [str(cli()), "eval", "--data", str(data), "--split", "test", "--json"],
            check=True, capture_output=True, text=True, timeout=300,
        ).stdout  # fmt: skip
    )["table"]
    views = sorted(glob.glob(str(data / "test" / "partial" / "*" / "*" / "00.pcd")))
    pred = gr.complete(gr.read_point_clouds(views), actors=1)
    table = gr.evaluate(pred, gr.read_point_clouds(data / "test" / "complete"))
    got = table.to_dict()
    assert got["failures"] == [] and set(got["categories"]) == set(want["categories"])
    for name in ["overall", "category_mean"]:
        for metric in ["cd_l1", "cd_l2", "f_score"]:
            assert got[name][metric] == pytest.approx(want[name][metric], rel=1e-4)
        assert got[name]["objects"] == want[name]["objects"]
    for cat, m in want["categories"].items():
        assert got["categories"][cat]["cd_l1"] == pytest.approx(m["cd_l1"], rel=1e-4)
    assert "| CD-L1 ×1e3 |" in table.to_markdown()


def test_evaluate_lists_what_cannot_be_scored(
    cluster: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rng = np.random.default_rng(1)
    gt = tmp_path / "complete" / "cat"
    gt.mkdir(parents=True)
    gascn.write_point_cloud(gt / "a.pcd", rng.random((500, 3)))
    (gt / "b.pcd").write_bytes(b"not a pcd")
    pred = tmp_path / "pred" / "cat"
    for model in ["a", "b", "c"]:
        (pred / model).mkdir(parents=True)
        gascn.write_point_cloud(pred / model / "00.ply", rng.random((400, 3)))
    table = gr.evaluate(
        gr.read_point_clouds(tmp_path / "pred"), gr.read_point_clouds(tmp_path / "complete")
    )
    assert table.overall.objects == 1 and list(table.categories) == ["cat"]
    reasons = dict(table.failures)
    assert set(reasons) == {"cat/b", "cat/c"}
    assert "ground truth" in reasons["cat/b"] and "b.pcd" in reasons["cat/b"]
    assert "no ground truth" in reasons["cat/c"]
    # The same through the command.
    code = main(["eval", str(tmp_path / "pred"), str(tmp_path / "complete"), "--json"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["overall"]["objects"] == 1 and len(printed["failures"]) == 2
    assert printed["overall"]["cd_l1"] == pytest.approx(table.overall.cd_l1)
    with pytest.raises(gascn.InvalidArgumentError, match="tau"):
        gr.evaluate(gr.read_point_clouds(tmp_path / "pred"),
                    gr.read_point_clouds(tmp_path / "complete"), tau=0.0)  # fmt: skip


def test_float64_scans_keep_full_precision(
    cluster: str, scans: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """float64 files far from the origin (UTM-like) come out float64, at full precision, in a
    job that mixes them with float32 files (one batch)."""
    base = gascn.read_point_cloud(scans / "bottle" / "00.pcd").points
    assert base.dtype == np.float32
    inp = tmp_path / "in"
    inp.mkdir()
    shifts = {"far6": np.array([1e6, -1e6, 5e5]), "far7": np.array([1e7, 1e7, -1e7])}
    gascn.write_point_cloud(inp / "here.pcd", base)
    gascn.write_point_cloud(inp / "far6.npy", base.astype(np.float64) + shifts["far6"])
    gascn.write_point_cloud(inp / "far7.ply", base.astype(np.float64) + shifts["far7"])
    out = tmp_path / "out"
    assert main(["complete", str(inp), str(out), "--batch-size", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["completed"] == 3
    here = gascn.read_point_cloud(out / "here.ply").points
    assert here.dtype == np.float32
    for name, shift in shifts.items():
        far = gascn.read_point_cloud(out / f"{name}.ply").points
        assert far.dtype == np.float64, name
        # float32 would be off by up to 0.03 (1e6) or 0.5 (1e7). Compared as clouds, not row by
        # row: the shifted input reaches the network different in the last bit (it is centred
        # in float64 before the cast), and a predicted point on the edge of the merge radius can
        # then flip between kept and replaced, which moves every later row by one.
        assert len(far) == len(here), name
        for a, b in [(far - shift, here), (here, far - shift)]:
            d, _ = gascn.nearest(a, b)
            # The network's float32 arithmetic moves the points by ~1e-6 (metres); a flipped
            # point's counterpart is a neighbour (the output's spacing, a few mm).
            spread = (name, np.quantile(d, [0.5, 0.99, 1.0]))
            assert np.mean(d <= 1e-5) > 0.99 and d.max() < 5e-3, spread
    # Scoring float64 predictions against float32 ground truth (one group-by) works too.
    gt = tmp_path / "gt" / "cat"
    gt.mkdir(parents=True)
    for model, src in [("a", "here"), ("b", "far6")]:
        (tmp_path / "pred" / "cat" / model).mkdir(parents=True)
        shutil.copy(out / f"{src}.ply", tmp_path / "pred" / "cat" / model / "00.ply")
        gascn.write_point_cloud(gt / f"{model}.pcd", base if model == "a" else base + shifts["far6"])
    table = gr.evaluate(gr.read_point_clouds(tmp_path / "pred"), gr.read_point_clouds(tmp_path / "gt"))
    assert table.failures == [] and table.overall.objects == 2
