"""scripts/validation-split: the groups it reports, its errors, and one run end to end on a
small split made here (two objects, two views each) with the `gascn-cli` of this checkout
(GASCN_CLI, else target/debug, built by `cargo test`; built here if absent)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import gascn
import numpy as np
import pytest
from checkout import cli

ROOT = Path(__file__).resolve().parents[2]


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("validation_split", ROOT / "scripts" / "validation_split.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


vs = _load()




def test_boxes_are_grouped_by_their_shape_as_in_the_cross_protocol_set() -> None:
    cereal = np.array([[0, 0, 0], [0.05, 0.2, 0.3]], dtype=np.float64)  # thinnest 1/6 of longest
    cube = np.array([[0, 0, 0], [0.2, 0.2, 0.3]], dtype=np.float64)
    assert vs.group_of("box", cereal) == "flat"
    assert vs.group_of("box", cube) == "compact"
    assert vs.group_of("utensil", cube) == "thin"
    assert vs.group_of("ycb-dev", cube) == "real"
    with pytest.raises(SystemExit, match="no group"):
        vs.group_of("spaceship", cube)


def test_a_missing_split_or_view_is_named(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="is not a folder"):
        vs.views_of(tmp_path, ["01"])
    obj = tmp_path / "val" / "partial" / "ball" / "ball-1"
    obj.mkdir(parents=True)
    with pytest.raises(SystemExit, match=r"01\.pcd is missing"):
        vs.views_of(tmp_path, ["01"])


def _split(root: Path) -> None:
    for fam, seed in (("ball", 3), ("tool", 4)):
        mesh = gascn.procedural_shape(fam, seed)
        name = f"{fam}-{seed}"
        views = gascn.scan(mesh, views=6, noise="off", seed=seed)
        part = root / "val" / "partial" / fam / name
        part.mkdir(parents=True)
        for i in (1, 5):
            gascn.write_point_cloud(part / f"{i:02}.pcd", np.asarray(views[i].points, dtype=np.float32))
        (root / "val" / "complete" / fam).mkdir(parents=True)
        gt = gascn.sample_surface(mesh, 4096, seed=1)
        gascn.write_point_cloud(root / "val" / "complete" / fam / f"{name}.pcd",
                                np.asarray(getattr(gt, "points", gt), dtype=np.float32))


def test_end_to_end_on_a_small_split(tmp_path: Path) -> None:
    data = tmp_path / "data"
    _split(data)
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, str(ROOT / "scripts" / "validation_split.py"), "--data", str(data),
                          "--out", str(out), "--cli", str(cli()), "--threads", "1"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "| thin tools | 2 |" in run.stdout
    summary = json.loads((out / "summary.json").read_text())["groups"]
    assert summary["overall"]["views"] == 4
    assert set(summary) == {"overall", "compact", "thin"}
    views = json.loads((out / "views.json").read_text())
    assert len(views) == 4
    for v in views:
        # A completion of a clean scan lies on the object: far below a cloud the size of it.
        assert 0 < v["cd_l1_diag"] < 0.1 and 0 < v["f_diag"] <= 1
    # The raw output through --args, scored the same way: a different cloud.
    raw = subprocess.run([sys.executable, str(ROOT / "scripts" / "validation_split.py"), "--data", str(data),
                          "--out", str(tmp_path / "raw"), "--cli", str(cli()), "--threads", "1", "--args=--raw"],
                         capture_output=True, text=True)
    assert raw.returncode == 0, raw.stderr
    raw_views = json.loads((tmp_path / "raw" / "views.json").read_text())
    assert [v["cd_l1_diag"] for v in raw_views] != [v["cd_l1_diag"] for v in views]
