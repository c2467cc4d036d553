#!/usr/bin/env python3
"""The delivered (or raw) output of ``gascn-cli complete`` on the training data's validation
split, scored as the cross-protocol set is scored (CD-L1/diag, F@1 % diag; scipy, independent of
gascn's metrics), per group.

The validation split is where the completion's own settings (the merge's band, the refill, the
carving) are chosen, so that the held-out cross-protocol set only confirms them. Its views are
gascn's own camera protocols (``make-dataset --protocol mixed``) of objects that the bundled
model's training run held out for validation; two views per object (``--views``, default 01 and
05) keep a run to about a minute.

    scripts/validation-split [--data DIR] [--model PATH] [--args "COMPLETE ARGS"] [--out DIR]

Writes ``summary.json`` (per group: CD-L1/diag ×1e3, F@1 % diag, views) and ``views.json`` (per
view) into ``--out`` with the completions; prints one Markdown table.
"""
from __future__ import annotations

import argparse
import json
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cross_protocol as xp  # noqa: E402  (the scorer and the groups)

import gascn  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

#: The generator's families and the cross-protocol groups they belong to: the set's own table
#: (boxes go by their shape there too: thinnest extent ≤ FLAT_RATIO × the longest is flat), plus
#: the two families the set leaves out (``NOT_IN_SET``).
FAMILY_GROUPS: dict[str, str] = {
    **{family: group for family, group, _ in xp.PROCEDURAL if family != "box"},
    "utensil": "thin",
    "plate": "flat",
}

#: The family folder of the real meshes (their own row: the split holds few of them).
REAL = "ycb-dev"


def group_of(family: str, gt: np.ndarray) -> str:
    if family == REAL:
        return "real"
    if family == "box":
        ext = np.sort(np.ptp(gt, axis=0))
        return "flat" if ext[0] <= xp.FLAT_RATIO * ext[2] else "compact"
    if family not in FAMILY_GROUPS:
        raise SystemExit(f"validation-split: family {family!r} has no group (FAMILY_GROUPS)")
    return FAMILY_GROUPS[family]


def views_of(data: Path, names: Sequence[str]) -> list[tuple[str, str, str, Path]]:
    """(family, object, view, path) of every validation object's chosen views."""
    val = data / "val" / "partial"
    if not val.is_dir():
        raise SystemExit(f"validation-split: {val} is not a folder (make a dataset first: scripts/train-default data)")
    found = []
    for fam in sorted(p for p in val.iterdir() if p.is_dir()):
        for obj in sorted(p for p in fam.iterdir() if p.is_dir()):
            for v in names:
                path = obj / f"{v}.pcd"
                if not path.is_file():
                    raise SystemExit(f"validation-split: {path} is missing (the dataset has fewer views?)")
                found.append((fam.name, obj.name, v, path))
    if not found:
        raise SystemExit(f"validation-split: {val} holds no objects")
    return found


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/validation-split", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "zoo" / "default" / "data", help="dataset folder")
    ap.add_argument("--model", default="bundled", help="checkpoint (default: the bundled model)")
    ap.add_argument("--args", default="", help="extra arguments for `complete`, after an = sign (--args=--raw)")
    ap.add_argument("--views", default="01,05", help="view names per object")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "validation-split", help="report folder")
    ap.add_argument("--cli", type=Path, default=ROOT / "target" / "release" / "gascn-cli")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    views = views_of(a.data, a.views.split(","))
    comp = a.out / "completions"
    if comp.exists():  # only what this script writes: --out may hold other things
        shutil.rmtree(comp)
    a.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        # One flat folder of links: one `complete` call (one model load) for every view.
        for fam, obj, v, path in views:
            (Path(tmp) / f"{fam}__{obj}__{v}.pcd").symlink_to(path.resolve())
        cmd = [str(a.cli), "complete", "--out-dir", str(comp), tmp, "--format", "npy", "--threads",
               str(a.threads), "--json", *([] if a.model == "bundled" else ["--model", a.model]),
               *shlex.split(a.args)]
        print("$ " + " ".join(shlex.quote(c) for c in cmd), file=sys.stderr)
        start = time.monotonic()
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            raise SystemExit(f"validation-split: complete failed (exit {run.returncode}): {run.stderr[-2000:]}")
        print(f"completed {len(views)} views in {time.monotonic() - start:.0f} s", file=sys.stderr)
    per_view: list[dict[str, Any]] = []
    truth: dict[tuple[str, str], tuple[np.ndarray, Any]] = {}
    for fam, obj, v, _ in views:
        if (fam, obj) not in truth:
            gt_path = a.data / "val" / "complete" / fam / f"{obj}.pcd"
            gt = np.asarray(gascn.read_point_cloud(str(gt_path)).points, dtype=np.float64)
            truth[(fam, obj)] = (gt, xp.kdtree(gt))
        gt, tree = truth[(fam, obj)]
        s = xp.score(np.load(comp / f"{fam}__{obj}__{v}.npy"), gt, tree)
        per_view.append({"family": fam, "object": obj, "view": v, "group": group_of(fam, gt),
                         "cd_l1_diag": s["cd_l1_diag"], "f_diag": s["f_diag"]})
    summary: dict[str, Any] = {}
    for g in ["overall", *xp.GROUPS, "real"]:
        sel = [r for r in per_view if g == "overall" or r["group"] == g]
        if sel:
            summary[g] = {"cd_l1_diag_1e3": 1e3 * float(np.mean([r["cd_l1_diag"] for r in sel])),
                          "f_diag": float(np.mean([r["f_diag"] for r in sel])), "views": len(sel)}
    (a.out / "summary.json").write_text(json.dumps({"command": [c if c != tmp else "VIEWS" for c in cmd], "data": str(a.data), "views": a.views, "groups": summary}, indent=1) + "\n")
    (a.out / "views.json").write_text(json.dumps(per_view, indent=1) + "\n")
    print("| group | views | CD-L1/diag ×1e3 | F@1 % diag |\n|---|---:|---:|---:|")
    for g, s in summary.items():
        name = {"real": "real YCB meshes"}.get(g, xp.GROUPS.get(g, g))
        print(f"| {name} | {s['views']} | {s['cd_l1_diag_1e3']:.2f} | {s['f_diag']:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
