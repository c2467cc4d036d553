#!/usr/bin/env python3
"""The cross-protocol test set of issue 13 and its one evaluation command.

Builds a deterministic test set of objects the bundled model is never trained on, scanned by
camera protocols that differ from training (and by a second scanner written here in numpy that
shares no code with gascn), completes every view with one or more models through
``gascn-cli complete``, scores partial, raw and delivered outputs against area-uniform surface
samples with scipy's cKDTree (independent of gascn's metrics) and prints a Markdown table per
group. Run it through ``scripts/cross-protocol`` (which builds what it needs); this file is the
implementation and is importable (the tests use its scanner and metrics).

    scripts/cross-protocol [--model PATH|bundled ...] [--delivered-args "ARGS"] [--out DIR]
                           [--cache DIR] [--quick] [--ycb DIR] [--no-ycb]

The set (``--cache``, default ``.cache/cross-protocol/full`` or ``…/quick``) is built once and
reused while its key (set version, mode, the YCB files' hashes) matches; completions and scores
are redone every run into ``--out`` (default ``out/cross-protocol``): ``report.md``,
``results.json`` and ``completions/<model>/{raw,delivered}/``.

Everything random is seeded from ``SET_SEED``: the same checkout gives the same files (the
report prints a fingerprint of the set; compare numbers only between equal fingerprints).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parent.parent

#: Bump when the code that makes the set changes (scanner, sampling, post-processing); the
#: tables and constants above and below are in the cache key by value (`recipe`).
SET_VERSION = 1
#: The one seed everything random in the set derives from.
SET_SEED = 13_013
#: Procedural test objects use seeds PROCEDURAL_SEED_BASE + i (i = 0, 1, …, under 20 per
#: family). Training data (`make-dataset --procedural`) draws each shape's seed as a 64-bit
#: mixed (hashed) seed, which hits one of these with probability ~1e-18 per object; a training
#: recipe must not pass seeds in [PROCEDURAL_SEED_BASE, PROCEDURAL_SEED_BASE + 1000) itself.
PROCEDURAL_SEED_BASE = 7_000_000
#: Ground-truth surface samples per object.
GT_POINTS = 16_384
#: A view with fewer points than this is redrawn (next attempt's seed), up to MAX_ATTEMPTS.
MIN_VIEW_POINTS = 200
MAX_ATTEMPTS = 12
#: Outlier threshold: an output point farther than this fraction of the diagonal from the
#: ground-truth samples.
OUTLIER_FRACTION_OF_DIAG = 0.15
#: A box whose thinnest extent is at most this fraction of its longest is a flat object (the
#: YCB flat objects: nine-hole peg test 0.21, gelatin box 0.30, cracker box 0.34).
FLAT_RATIO = 0.35
#: Groups, in report order, with their titles.
GROUPS: dict[str, str] = {
    "compact": "compact household objects",
    "thin": "thin tools",
    "flat": "flat objects",
    "furniture": "furniture-sized objects",
}

# ---------------------------------------------------------------------------------------------
# The objects: one table for both sources (README "Cross-protocol test set" repeats it).
# ---------------------------------------------------------------------------------------------

#: Held-out YCB development meshes (never trained on) and their groups.
YCB_HELD_OUT: dict[str, str] = {
    "005_tomato_soup_can": "compact",
    "006_mustard_bottle": "compact",
    "016_pear": "compact",
    "056_tennis_ball": "compact",
    "065-c_cups": "compact",
    "072-c_toy_airplane": "compact",
    "073-b_lego_duplo": "compact",
    "037_scissors": "thin",
    "048_hammer": "thin",
    "051_large_clamp": "thin",
    "003_cracker_box": "flat",
    "009_gelatin_box": "flat",
    "071_nine_hole_peg_test": "flat",
}

#: Procedural families: (family, group, objects). "box" appears twice: boxes whose thinnest
#: extent is > FLAT_RATIO × the longest are compact, the others (cereal-box style) flat; both
#: take the first seeds of the family's sequence that fit.
PROCEDURAL: list[tuple[str, str, int]] = [
    ("ball", "compact", 3),
    ("bottle", "compact", 3),
    ("bowl", "compact", 3),
    ("box", "compact", 3),
    ("can", "compact", 3),
    ("cup", "compact", 3),
    ("fruit", "compact", 3),
    ("jar", "compact", 3),
    ("mug", "compact", 3),
    ("tool", "thin", 5),
    ("box", "flat", 4),
    ("chair", "furniture", 3),
    ("table", "furniture", 3),
    ("sofa", "furniture", 3),
    ("cabinet", "furniture", 3),
    ("lamp", "furniture", 3),
]

#: Procedural families that are deliberately not in the set: added to the generator after the
#: set was fixed (session 10: utensils and plates, for the thin and flat objects completions
#: failed on). Keeping them out keeps every number measured on this set comparable; and their
#: test objects would come from the very generator the model then trains on, where the held-out
#: real scissors, clamp and boxes of YCB_HELD_OUT already test those shapes. Adding them is a
#: new set (a new hash) with the shipped model rerun beside the candidate.
NOT_IN_SET: frozenset[str] = frozenset({"utensil", "plate"})

#: --quick: one or two objects per group.
QUICK_YCB = ["056_tennis_ball", "048_hammer", "009_gelatin_box"]
QUICK_PROCEDURAL: list[tuple[str, str, int]] = [
    ("mug", "compact", 1),
    ("tool", "thin", 1),
    ("box", "flat", 1),
    ("chair", "furniture", 1),
]


# ---------------------------------------------------------------------------------------------
# The protocols: one per view of every object.
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Protocol:
    """How one view of each object is taken.

    scanner: "gascn" (`gascn-cli scan`) or "numpy" (this file's rasterizer).
    distance: camera distance from the bounding-box centre as a range of multiples of the
    mesh's bounding-box diagonal, drawn uniformly (the numpy scanner's convention is 2×).
    The focal length is fitted so the object stays in frame (see `fitted_focal`).
    resolution: (width, height). elevation: None = anywhere on the sphere with a random roll;
    (min, max) = upright cameras in that band of degrees above the horizon (z up).
    noise: "off" or "realistic" (gascn's sensor preset; the numpy scanner has its own model).
    table_cut: drop points within `table_margin` of the mesh's lowest z (the table plane).
    sparse: keep a uniform random subset of this many points (a range), else all.
    """

    name: str
    scanner: str
    distance: tuple[float, float]
    resolution: tuple[int, int]
    elevation: tuple[float, float] | None
    noise: str
    table_cut: bool = False
    sparse: tuple[int, int] | None = None


PROTOCOLS: list[Protocol] = [
    Protocol("near-640", "gascn", (0.6, 1.0), (640, 480), None, "off"),
    Protocol("table-320", "gascn", (1.0, 2.0), (320, 240), (15.0, 60.0), "realistic", table_cut=True),
    Protocol("far-160", "gascn", (2.5, 4.0), (160, 120), (0.0, 80.0), "off"),
    Protocol("sparse-320", "gascn", (1.0, 2.5), (320, 240), None, "off", sparse=(200, 600)),
    Protocol("indep-160", "numpy", (2.0, 2.0), (160, 120), None, "off"),
    Protocol("indep-320-noisy", "numpy", (2.0, 2.0), (320, 240), (10.0, 50.0), "realistic", table_cut=True),
]
QUICK_PROTOCOLS: list[Protocol] = [
    Protocol("table-160", "gascn", (1.0, 2.0), (160, 120), (15.0, 60.0), "realistic", table_cut=True),
    Protocol("indep-160", "numpy", (2.0, 2.0), (160, 120), None, "off"),
]

#: Fraction of the image's half-size the bounding sphere (gascn) or the projected vertices
#: (numpy) may fill.
FILL = 0.9


def table_margin(height: float) -> float:
    """How far above the table plane points are cut: 1 cm, at most 10 % of the object's height."""
    return min(0.01, 0.1 * height)


# ---------------------------------------------------------------------------------------------
# Meshes: a small PLY reader (binary little-endian or ASCII, triangles or polygons).
# ---------------------------------------------------------------------------------------------

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def read_ply_mesh(path: Path) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Vertices (V, 3) and triangles (T, 3) of a PLY mesh; polygons are fanned into triangles.

    Reads the vertex element's x, y, z and the face element's one list property; other
    elements (before or after) must have fixed-size properties.
    """
    data = path.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise ValueError(f"{path}: not a PLY file")
    body = data.index(b"\n", end) + 1
    header = data[:body].decode("ascii").splitlines()
    fmt = ""
    elements: list[dict[str, Any]] = []
    for line in header:
        w = line.split()
        if not w:
            continue
        if w[0] == "format":
            fmt = w[1]
        elif w[0] == "element":
            elements.append({"name": w[1], "count": int(w[2]), "props": []})
        elif w[0] == "property":
            if w[1] == "list":
                elements[-1]["props"].append((w[4], "list", _PLY_TYPES[w[2]], _PLY_TYPES[w[3]]))
            else:
                elements[-1]["props"].append((w[2], _PLY_TYPES[w[1]]))
    if fmt not in ("binary_little_endian", "ascii"):
        raise ValueError(f"{path}: PLY format {fmt!r} is not supported here")
    verts: NDArray[np.float64] | None = None
    tris: NDArray[np.int64] | None = None
    if fmt == "ascii":
        tokens = data[body:].split()
        pos = 0
        for el in elements:
            if el["name"] == "vertex":
                k = len(el["props"])
                arr = np.array(tokens[pos : pos + k * el["count"]], dtype=np.float64).reshape(-1, k)
                pos += k * el["count"]
                names = [p[0] for p in el["props"]]
                verts = arr[:, [names.index("x"), names.index("y"), names.index("z")]]
            elif el["name"] == "face":
                polys = []
                for _ in range(el["count"]):
                    n = int(tokens[pos])
                    polys.append([int(t) for t in tokens[pos + 1 : pos + 1 + n]])
                    pos += 1 + n
                tris = _fan(polys)
            else:
                pos += len(el["props"]) * el["count"]
    else:
        pos = body
        for el in elements:
            if any(p[1] == "list" for p in el["props"]):
                if el["name"] != "face" or len(el["props"]) != 1:
                    raise ValueError(f"{path}: unsupported list layout in element {el['name']}")
                _, _, ctype, itype = el["props"][0]
                cdt, idt = np.dtype("<" + ctype), np.dtype("<" + itype)
                n = el["count"]
                # Fast path: every face a triangle.
                rec = np.dtype([("n", cdt), ("i", idt, (3,))])
                if n == 0:
                    tris = np.zeros((0, 3), np.int64)
                    continue
                first = int(np.frombuffer(data, cdt, 1, pos)[0])
                size = n * rec.itemsize
                if first == 3 and pos + size <= len(data):
                    faces = np.frombuffer(data, rec, n, pos)
                    if np.all(faces["n"] == 3):
                        tris = faces["i"].astype(np.int64)
                        pos += size
                        continue
                polys = []
                for _ in range(n):
                    k = int(np.frombuffer(data, cdt, 1, pos)[0])
                    pos += cdt.itemsize
                    polys.append(np.frombuffer(data, idt, k, pos).tolist())
                    pos += k * idt.itemsize
                tris = _fan(polys)
            else:
                dt = np.dtype([(p[0], "<" + p[1]) for p in el["props"]])
                table: Any = np.frombuffer(data, dt, el["count"], pos)
                pos += dt.itemsize * el["count"]
                if el["name"] == "vertex":
                    verts = np.stack([table["x"], table["y"], table["z"]], axis=1).astype(np.float64)
    if verts is None or tris is None:
        raise ValueError(f"{path}: no vertex or face element")
    if len(tris) and (tris.min() < 0 or tris.max() >= len(verts)):
        raise ValueError(f"{path}: a face index is out of range")
    return verts, tris


def _fan(polys: Sequence[Sequence[int]]) -> NDArray[np.int64]:
    out = [(p[0], p[i], p[i + 1]) for p in polys for i in range(1, len(p) - 1)]
    return np.array(out, dtype=np.int64).reshape(-1, 3)


def read_mesh(path: Path) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """A mesh as numpy arrays: PLY with the reader above, other formats through gascn."""
    if path.suffix.lower() == ".ply":
        return read_ply_mesh(path)
    import gascn

    m = gascn.load_mesh(path)
    return m.vertices.astype(np.float64), m.triangles.astype(np.int64)


# ---------------------------------------------------------------------------------------------
# Ground truth: area-uniform surface samples.
# ---------------------------------------------------------------------------------------------


def sample_surface(
    verts: NDArray[np.float64], tris: NDArray[np.int64], n: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    """`n` points uniform by area on the triangles (area-weighted triangle, then the
    square-root barycentric map)."""
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    total = area.sum()
    if not total > 0:
        raise ValueError("the mesh has no area")
    t = rng.choice(len(tris), size=n, p=area / total)
    r1 = np.sqrt(rng.random(n))[:, None]
    r2 = rng.random(n)[:, None]
    return (1 - r1) * a[t] + r1 * (1 - r2) * b[t] + r1 * r2 * c[t]


# ---------------------------------------------------------------------------------------------
# The independent scanner: a perspective z-buffer rasterizer in numpy.
# ---------------------------------------------------------------------------------------------


@dataclass
class NumpyView:
    points: NDArray[np.float64]
    eye: NDArray[np.float64]
    focal: float
    distance: float


def look_at(direction: NDArray[np.float64], roll: float) -> NDArray[np.float64]:
    """World-to-camera rotation (rows: right, down, forward; OpenCV's axes) of a camera at
    `direction` (unit, from the target) looking back at the target, z up, rolled by `roll`."""
    forward = -direction / np.linalg.norm(direction)
    ref = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    right = np.cross(forward, ref)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    c, s = math.cos(roll), math.sin(roll)
    right, down = c * right + s * down, -s * right + c * down
    return np.stack([right, down, forward])


def rasterize(
    cam: NDArray[np.float64],
    tris: NDArray[np.int64],
    focal: float,
    width: int,
    height: int,
    chunk: int = 2_000_000,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Z-buffer of a mesh in camera coordinates (all vertices in front of the camera):
    depth per pixel (0 = no surface) and the triangle seen there (-1 = none).

    Pixel (i, j) covers [i, i+1) × [j, j+1) and is sampled at its centre; a pixel is covered
    when its centre is inside the projected triangle (edges inclusive); depth is interpolated
    perspective-correctly (1/z is affine in the image)."""
    z = cam[:, 2]
    if np.any(z <= 1e-9):
        raise ValueError("rasterize: a vertex is behind the camera")
    u = focal * cam[:, 0] / z + 0.5 * width
    v = focal * cam[:, 1] / z + 0.5 * height
    i0, i1, i2 = tris[:, 0], tris[:, 1], tris[:, 2]
    u0, u1, u2, v0, v1, v2 = u[i0], u[i1], u[i2], v[i0], v[i1], v[i2]
    area = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)
    imin = np.maximum(np.ceil(np.minimum(np.minimum(u0, u1), u2) - 0.5), 0).astype(np.int64)
    imax = np.minimum(np.floor(np.maximum(np.maximum(u0, u1), u2) - 0.5), width - 1).astype(np.int64)
    jmin = np.maximum(np.ceil(np.minimum(np.minimum(v0, v1), v2) - 0.5), 0).astype(np.int64)
    jmax = np.minimum(np.floor(np.maximum(np.maximum(v0, v1), v2) - 0.5), height - 1).astype(np.int64)
    nx = np.maximum(imax - imin + 1, 0)
    ny = np.maximum(jmax - jmin + 1, 0)
    count = np.where(np.abs(area) > 1e-12, nx * ny, 0)
    depth = np.full(width * height, np.inf)
    owner = np.full(width * height, -1, dtype=np.int64)
    live = np.flatnonzero(count)
    ends = np.cumsum(count[live])
    start = 0
    while start < len(live):
        # Triangles live[start:stop] expand to at most `chunk` candidate pixels (or one triangle).
        base = ends[start - 1] if start else 0
        stop = max(start + 1, int(np.searchsorted(ends, base + chunk, side="right")))
        t = live[start:stop]
        cnt = count[t]
        tt = np.repeat(t, cnt)
        off = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        px = imin[tt] + off % nx[tt]
        py = jmin[tt] + off // nx[tt]
        pu, pv = px + 0.5, py + 0.5
        a = area[tt]
        w0 = ((u1[tt] - pu) * (v2[tt] - pv) - (u2[tt] - pu) * (v1[tt] - pv)) / a
        w1 = ((u2[tt] - pu) * (v0[tt] - pv) - (u0[tt] - pu) * (v2[tt] - pv)) / a
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        tt, px, py = tt[inside], px[inside], py[inside]
        inv = w0[inside] / z[i0[tt]] + w1[inside] / z[i1[tt]] + w2[inside] / z[i2[tt]]
        d = 1.0 / inv
        pid = py * width + px
        order = np.lexsort((d, pid))
        pid, d, tt = pid[order], d[order], tt[order]
        first = np.ones(len(pid), dtype=bool)
        first[1:] = pid[1:] != pid[:-1]
        pid, d, tt = pid[first], d[first], tt[first]
        nearer = d < depth[pid]
        depth[pid[nearer]] = d[nearer]
        owner[pid[nearer]] = tt[nearer]
        start = stop
    depth[~np.isfinite(depth)] = 0.0
    return depth.reshape(height, width), owner.reshape(height, width)


def numpy_scan(
    verts: NDArray[np.float64],
    tris: NDArray[np.int64],
    rng: np.random.Generator,
    width: int,
    height: int,
    distance_factor: float = 2.0,
    elevation: tuple[float, float] | None = None,
    noise: str = "off",
) -> NumpyView:
    """One view by this file's own camera: at `distance_factor` × the bounding-box diagonal
    from its centre (uniform on the sphere with a random roll, or upright in an elevation band),
    focal length fitted so the projected vertices fill FILL of the frame, exact z-buffer, then
    (noise="realistic") this scanner's own sensor model: a lost return with probability rising
    from 0 at 70° to 1 at 85° between the surface normal and the ray, 1 % random dropout,
    axial Gaussian noise σ = 1.2 mm + 1.9 mm·(z − 0.4 m)² (Nguyen, Izadi & Lovell 2012) and
    1 mm depth steps. Points in the mesh's frame."""
    lo, hi = verts.min(0), verts.max(0)
    centre = 0.5 * (lo + hi)
    diag = float(np.linalg.norm(hi - lo))
    if elevation is None:
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        roll = rng.uniform(0.0, 2 * math.pi)
    else:
        e = math.radians(rng.uniform(*elevation))
        a = rng.uniform(0.0, 2 * math.pi)
        direction = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        roll = 0.0
    distance = distance_factor * diag
    eye = centre + distance * direction
    rot = look_at(direction, roll)
    cam = (verts - eye) @ rot.T
    x, y = cam[:, 0] / cam[:, 2], cam[:, 1] / cam[:, 2]
    focal = FILL * min(0.5 * width / np.abs(x).max(), 0.5 * height / np.abs(y).max())
    depth, owner = rasterize(cam, tris, focal, width, height)
    jj, ii = np.nonzero(owner >= 0)
    z = depth[jj, ii]
    rays = np.stack([(ii + 0.5 - 0.5 * width) / focal, (jj + 0.5 - 0.5 * height) / focal, np.ones_like(z)], 1)
    if noise == "realistic":
        t = tris[owner[jj, ii]]
        n = np.cross(cam[t[:, 1]] - cam[t[:, 0]], cam[t[:, 2]] - cam[t[:, 0]])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        cos = np.abs(np.sum(n * rays, 1)) / np.linalg.norm(rays, axis=1)
        angle = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
        keep = rng.random(len(z)) >= np.clip((angle - 70.0) / 15.0, 0.0, 1.0)
        keep &= rng.random(len(z)) >= 0.01
        sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2
        z = z + rng.normal(size=len(z)) * sigma
        z = np.round(z / 0.001) * 0.001
        keep &= z > 0
        z, rays = z[keep], rays[keep]
    elif noise != "off":
        raise ValueError(f"numpy scanner: unknown noise {noise!r}")
    pts_cam = rays * z[:, None]
    return NumpyView(points=pts_cam @ rot + eye, eye=eye, focal=float(focal), distance=distance)


# ---------------------------------------------------------------------------------------------
# Metrics: cKDTree, unsquared distances.
# ---------------------------------------------------------------------------------------------


def kdtree(points: NDArray[np.floating]) -> cKDTree:
    """scipy's kd-tree, built the way that answers far queries fast (the ground truth's unseen
    side against a partial: 15× faster than the default compact, balanced tree here)."""
    return cKDTree(np.asarray(points, dtype=np.float64), balanced_tree=False, compact_nodes=False)


def score(pred: NDArray[np.floating], gt: NDArray[np.floating], gt_tree: cKDTree | None = None) -> dict[str, float]:
    """CD-L1 = ½(mean‖p→G‖ + mean‖g→P‖), in the clouds' units and ÷ the ground truth's
    bounding-box diagonal; F-score (2PR/(P+R), P and R the fractions closer than τ) at τ = 1 %
    of the diagonal and at τ = 1 cm; the fraction of predicted points farther than
    OUTLIER_FRACTION_OF_DIAG × the diagonal from the ground truth."""
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    diag = float(np.linalg.norm(gt.max(0) - gt.min(0)))
    tree = gt_tree if gt_tree is not None else kdtree(gt)
    d_p, _ = tree.query(pred)
    d_g, _ = kdtree(pred).query(gt)
    out: dict[str, float] = {"points": float(len(pred)), "diag": diag}
    cd = 0.5 * (float(d_p.mean()) + float(d_g.mean()))
    out["cd_l1"] = cd
    out["cd_l1_diag"] = cd / diag
    for key, tau in (("diag", 0.01 * diag), ("1cm", 0.01)):
        p = float(np.mean(d_p < tau))
        r = float(np.mean(d_g < tau))
        out[f"precision_{key}"] = p
        out[f"recall_{key}"] = r
        out[f"f_{key}"] = 2 * p * r / (p + r) if p + r > 0 else 0.0
    out["outliers"] = float(np.mean(d_p > OUTLIER_FRACTION_OF_DIAG * diag))
    return out


# ---------------------------------------------------------------------------------------------
# Building the set.
# ---------------------------------------------------------------------------------------------


@dataclass
class Obj:
    name: str
    source: str  # "ycb" or "procedural"
    group: str
    family: str
    seed: int | None
    mesh: str  # path of the mesh file


def seed_of(*parts: object) -> int:
    """A 63-bit seed from SET_SEED and names/numbers (stable across runs and machines)."""
    words = [SET_SEED] + [zlib.crc32(str(p).encode()) for p in parts]
    return int(np.random.SeedSequence(words).generate_state(2, np.uint64)[0] >> np.uint64(1))


def rng_of(*parts: object) -> np.random.Generator:
    return np.random.default_rng(seed_of(*parts))


def default_ycb_dir() -> Path:
    env = os.environ.get("GASCN_YCB_DEV")
    return Path(env) if env else ROOT.parent / "shared" / "data" / "ycb-dev"


def plan_objects(quick: bool, ycb_dir: Path | None, mesh_dir: Path) -> list[Obj]:
    """The set's objects; writes the procedural meshes into `mesh_dir` (gascn.save_mesh)."""
    import gascn

    objs: list[Obj] = []
    if ycb_dir is not None:
        names = QUICK_YCB if quick else list(YCB_HELD_OUT)
        for name in names:
            path = ycb_dir / f"{name}.ply"
            if not path.is_file():
                raise SystemExit(f"cross-protocol: {path} is missing (held-out YCB mesh; --ycb DIR or --no-ycb)")
            objs.append(Obj(name, "ycb", YCB_HELD_OUT[name], "ycb", None, str(path)))
    mesh_dir.mkdir(parents=True, exist_ok=True)
    families = QUICK_PROCEDURAL if quick else PROCEDURAL
    known = set(gascn.shape_categories())
    next_seed: dict[tuple[str, str], int] = {}
    for family, group, count in families:
        if family not in known:
            raise SystemExit(f"cross-protocol: gascn has no shape family {family!r}")
        taken = 0
        i = next_seed.get((family, group), 0)
        while taken < count:
            if i >= 1000:
                raise SystemExit(f"cross-protocol: no {group} {family} in 1000 seeds")
            seed = PROCEDURAL_SEED_BASE + i
            i += 1
            mesh = gascn.procedural_shape(family, seed)
            if family == "box":
                ext = np.sort(np.ptp(mesh.vertices.astype(np.float64), axis=0))
                is_flat = ext[0] <= FLAT_RATIO * ext[2]
                if is_flat != (group == "flat"):
                    continue
            name = f"{family}-{seed}"
            path = mesh_dir / f"{name}.ply"
            if not path.is_file():
                gascn.save_mesh(path, mesh)
            objs.append(Obj(name, "procedural", group, family, seed, str(path)))
            taken += 1
        next_seed[(family, group)] = i
    return objs


def fitted_focal(radius: float, distance: float, width: int, height: int) -> float:
    """Focal length (px) at which a sphere of `radius` at `distance` fills FILL of the image's
    shorter half-size: the gascn views' "keep the object in frame" rule."""
    half = math.asin(min(radius / distance, 0.999))
    return FILL * 0.5 * min(width, height) / math.tan(half)


def gascn_view(cli: Path, obj: Obj, verts: NDArray[np.float64], proto: Protocol, rng: np.random.Generator,
               seed: int, tmp: Path) -> tuple[NDArray[np.float64], dict[str, Any]]:
    """One view by `gascn-cli scan` (cameras orbit the bounding-box centre; clouds come back in
    the mesh's frame)."""
    lo, hi = verts.min(0), verts.max(0)
    centre = 0.5 * (lo + hi)
    diag = float(np.linalg.norm(hi - lo))
    radius = float(np.linalg.norm(verts - centre, axis=1).max())
    k = float(rng.uniform(*proto.distance))
    distance = k * diag
    w, h = proto.resolution
    focal = fitted_focal(radius, distance, w, h)
    out = tmp / "view.npy"
    cmd = [
        str(cli), "scan", obj.mesh, "-o", str(out), "--views", "1", "--noise", proto.noise,
        "--resolution", f"{w}x{h}", "--focal", f"{focal:.6f}", "--distance", f"{distance:.9g}",
        "--seed", str(seed),
    ]
    if proto.elevation is not None:
        cmd += ["--elevation", f"{proto.elevation[0]:g},{proto.elevation[1]:g}", "--up", "z"]
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    run = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if run.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{run.stderr}")
    pts = np.load(out).astype(np.float64) if out.is_file() else np.zeros((0, 3))
    if out.is_file():
        out.unlink()
    return pts, {"distance": distance, "distance_diag": k, "focal": focal, "cli_seed": seed}


def make_view(cli: Path, obj: Obj, verts: NDArray[np.float64], tris: NDArray[np.int64], proto: Protocol,
              index: int, tmp: Path) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """A view of `obj` by `proto`, post-processed (table cut, sparse subset), redrawn with the
    next attempt's seed while it has fewer than MIN_VIEW_POINTS points."""
    for attempt in range(MAX_ATTEMPTS):
        rng = rng_of(obj.name, proto.name, index, attempt)
        info: dict[str, Any] = {"attempt": attempt}
        if proto.scanner == "gascn":
            pts, extra = gascn_view(cli, obj, verts, proto, rng, seed_of(obj.name, proto.name, index, attempt, "cli"), tmp)
            info.update(extra)
        else:
            k = float(rng.uniform(*proto.distance))
            v = numpy_scan(verts, tris, rng, *proto.resolution, distance_factor=k,
                           elevation=proto.elevation, noise=proto.noise)
            pts = v.points
            info.update({"distance": v.distance, "distance_diag": k, "focal": v.focal})
        info["scanned_points"] = len(pts)
        if proto.table_cut and len(pts):
            zmin = float(verts[:, 2].min())
            margin = table_margin(float(np.ptp(verts[:, 2])))
            pts = pts[pts[:, 2] >= zmin + margin]
            info["table_margin"] = margin
        if proto.sparse is not None and len(pts) >= MIN_VIEW_POINTS:
            n = int(rng.integers(proto.sparse[0], proto.sparse[1] + 1))
            if len(pts) > n:
                pts = pts[np.sort(rng.choice(len(pts), n, replace=False))]
        if len(pts) >= MIN_VIEW_POINTS:
            info["points"] = len(pts)
            return pts.astype(np.float32), info
    raise RuntimeError(f"{obj.name} / {proto.name}: under {MIN_VIEW_POINTS} points in {MAX_ATTEMPTS} attempts")


def build_object(cli: Path, obj: Obj, protos: Sequence[Protocol], cache: Path) -> dict[str, Any]:
    verts, tris = read_mesh(Path(obj.mesh))
    gt = sample_surface(verts, tris, GT_POINTS, rng_of(obj.name, "ground-truth")).astype(np.float32)
    np.save(cache / "gt" / f"{obj.name}.npy", gt)
    # The "surface" row: another GT_POINTS samples of the surface, what a perfect 16,384-point
    # completion would score against this ground truth (its F@1 % diag is below 1 where the
    # samples are sparser than 1 % of the diagonal: large or many-walled objects).
    ref = sample_surface(verts, tris, GT_POINTS, rng_of(obj.name, "reference")).astype(np.float32)
    np.save(cache / "ref" / f"{obj.name}.npy", ref)
    lo, hi = gt.min(0), gt.max(0)
    record: dict[str, Any] = {**asdict(obj), "diag": float(np.linalg.norm(hi - lo)),
                              "extent": (hi - lo).tolist(), "views": []}
    record["mesh"] = os.path.relpath(obj.mesh, ROOT) if Path(obj.mesh).is_relative_to(ROOT) else obj.mesh
    (cache / "views" / obj.name).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="xproto-") as tmp:
        for j, proto in enumerate(protos):
            pts, info = make_view(cli, obj, verts, tris, proto, j, Path(tmp))
            rel = f"views/{obj.name}/{j:02d}-{proto.name}.npy"
            np.save(cache / rel, pts)
            record["views"].append({"file": rel, "protocol": proto.name, **info})
    return record


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def recipe(quick: bool) -> dict[str, Any]:
    """The tables and constants the set is made from (part of the cache key)."""
    return {
        "seed": SET_SEED, "procedural_seed_base": PROCEDURAL_SEED_BASE, "gt_points": GT_POINTS,
        "min_view_points": MIN_VIEW_POINTS, "max_attempts": MAX_ATTEMPTS, "flat_ratio": FLAT_RATIO,
        "fill": FILL, "table_margin": [table_margin(h) for h in (0.02, 0.1, 1.0)],
        "ycb": QUICK_YCB if quick else YCB_HELD_OUT,
        "procedural": QUICK_PROCEDURAL if quick else PROCEDURAL,
        "protocols": [asdict(p) for p in (QUICK_PROTOCOLS if quick else PROTOCOLS)],
    }


def set_key(quick: bool, ycb_dir: Path | None) -> dict[str, Any]:
    """What a cached set must match to be reused: SET_VERSION (the code), a digest of the
    recipe, the mode and the YCB files' hashes."""
    names = (QUICK_YCB if quick else list(YCB_HELD_OUT)) if ycb_dir is not None else []
    digest = hashlib.sha256(json.dumps(recipe(quick), sort_keys=True).encode()).hexdigest()[:16]
    return {
        "set_version": SET_VERSION,
        "recipe": digest,
        "quick": quick,
        "ycb": {n: sha256(ycb_dir / f"{n}.ply") for n in names if (ycb_dir / f"{n}.ply").is_file()}
        if ycb_dir is not None else {},
    }


def fingerprint(cache: Path, manifest: dict[str, Any]) -> str:
    """sha256 over the set's files (ground truth and views), first 16 hex digits."""
    h = hashlib.sha256()
    for o in manifest["objects"]:
        h.update((cache / "gt" / f"{o['name']}.npy").read_bytes())
        h.update((cache / "ref" / f"{o['name']}.npy").read_bytes())
        for v in o["views"]:
            h.update((cache / v["file"]).read_bytes())
    return h.hexdigest()[:16]


def build_set(cli: Path, cache: Path, quick: bool, ycb_dir: Path | None, jobs: int, log: Any) -> dict[str, Any]:
    """The test set in `cache` (manifest.json + gt/ + views/ + meshes/), built unless a
    manifest with the same key is there."""
    key = set_key(quick, ycb_dir)
    manifest_path = cache / "manifest.json"
    if manifest_path.is_file():
        manifest = json.loads(manifest_path.read_text())
        if manifest.get("key") == key:
            print(f"test set present: {cache} ({manifest['fingerprint']})", file=log)
            return manifest
        print(f"test set in {cache} has another key; rebuilding", file=log)
    for sub in ("gt", "ref", "views", "meshes"):
        shutil.rmtree(cache / sub, ignore_errors=True)
    if manifest_path.is_file():
        manifest_path.unlink()
    for sub in ("gt", "ref", "views"):
        (cache / sub).mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    import gascn

    objs = plan_objects(quick, ycb_dir, cache / "meshes")
    protos = QUICK_PROTOCOLS if quick else PROTOCOLS
    print(f"building the test set: {len(objs)} objects × {len(protos)} views -> {cache}", file=log)
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        records = list(pool.map(lambda o: build_object(cli, o, protos, cache), objs))
    manifest = {
        "key": key,
        "set_seed": SET_SEED,
        "procedural_seed_base": PROCEDURAL_SEED_BASE,
        "gascn_version": gascn.__version__,
        "gt_points": GT_POINTS,
        "protocols": [asdict(p) for p in protos],
        "objects": records,
    }
    manifest["fingerprint"] = fingerprint(cache, manifest)
    tmp = manifest_path.with_suffix(".tmp")
    tmp.write_text(json.dumps(manifest, indent=1))
    tmp.replace(manifest_path)
    print(f"built in {time.monotonic() - start:.0f} s ({manifest['fingerprint']})", file=log)
    return manifest


# ---------------------------------------------------------------------------------------------
# Completing and scoring.
# ---------------------------------------------------------------------------------------------


def model_tags(models: Sequence[str]) -> list[str]:
    tags: list[str] = []
    for m in models:
        base = "bundled" if m == "bundled" else Path(m).stem
        tag, k = base, 2
        while tag in tags:
            tag, k = f"{base}-{k}", k + 1
        tags.append(tag)
    return tags


def run_complete(cli: Path, views: Path, out: Path, model: str, extra: Sequence[str], threads: int, log: Any) -> None:
    if out.exists():
        shutil.rmtree(out)
    cmd = [str(cli), "complete", "--out-dir", str(out), str(views), "--format", "npy", "--threads", str(threads), "--json"]
    if model != "bundled":
        cmd += ["--model", model]
    cmd += list(extra)
    print("$ " + " ".join(shlex.quote(c) for c in cmd), file=log)
    start = time.monotonic()
    run = subprocess.run(cmd, capture_output=True, text=True)
    summary: dict[str, Any] = {}
    try:
        summary = json.loads(run.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        pass
    if run.returncode != 0:
        failed = summary.get("failed", [])
        raise SystemExit(f"cross-protocol: complete failed (exit {run.returncode}): {failed or run.stderr}")
    print(f"  completed {summary.get('completed')} views in {time.monotonic() - start:.0f} s", file=log)


def view_camera(cli: Path, obj: dict[str, Any], index: int, view: dict[str, Any]) -> list[float]:
    """The camera centre of one view of the set, in the mesh's frame: replayed from the view's
    seeds (the numpy scanner's draws; `gascn-cli scan` rerun with the view's arguments, which
    prints it), so the set itself needs no change."""
    proto = {p.name: p for p in PROTOCOLS + QUICK_PROTOCOLS}[view["protocol"]]
    mesh = Path(obj["mesh"]) if Path(obj["mesh"]).is_absolute() else ROOT / obj["mesh"]
    if proto.scanner == "numpy":
        verts, _ = read_mesh(mesh)
        rng = rng_of(obj["name"], proto.name, index, view["attempt"])
        k = float(rng.uniform(*proto.distance))
        lo, hi = verts.min(0), verts.max(0)
        diag = float(np.linalg.norm(hi - lo))
        if proto.elevation is None:
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
        else:
            e = math.radians(rng.uniform(*proto.elevation))
            az = rng.uniform(0.0, 2 * math.pi)
            direction = np.array([math.cos(e) * math.cos(az), math.cos(e) * math.sin(az), math.sin(e)])
        if abs(k * diag - view["distance"]) > 1e-9 * view["distance"]:
            raise RuntimeError(f"{obj['name']} view {index}: the replayed camera does not match the set")
        return (0.5 * (lo + hi) + k * diag * direction).tolist()
    w, h = proto.resolution
    with tempfile.TemporaryDirectory(prefix="xproto-cam-") as tmp:
        cmd = [str(cli), "scan", str(mesh), "-o", str(Path(tmp) / "view.npy"), "--views", "1",
               "--noise", proto.noise, "--resolution", f"{w}x{h}", "--focal", f"{view['focal']:.6f}",
               "--distance", f"{view['distance']:.9g}", "--seed", str(view["cli_seed"])]
        if proto.elevation is not None:
            cmd += ["--elevation", f"{proto.elevation[0]:g},{proto.elevation[1]:g}", "--up", "z"]
        run = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, RAYON_NUM_THREADS="1"))
    found = re.search(r"camera at (\S+) (\S+) (\S+)\)", run.stderr)
    if run.returncode != 0 or not found:
        raise RuntimeError(f"{' '.join(cmd)}: no camera in its output:\n{run.stderr}")
    return [float(x) for x in found.groups()]


def set_cameras(cli: Path, cache: Path, manifest: dict[str, Any], log: Any) -> dict[str, list[float]]:
    """Every view's camera centre ({view file: [x, y, z]}), computed once into cameras.json."""
    path = cache / "cameras.json"
    if path.is_file():
        known = json.loads(path.read_text())
        if known.get("fingerprint") == manifest["fingerprint"]:
            return known["cameras"]
    print("cross-protocol: replaying the cameras of the set's views", file=log)
    cams = {v["file"]: view_camera(cli, o, j, v) for o in manifest["objects"] for j, v in enumerate(o["views"])}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"fingerprint": manifest["fingerprint"], "cameras": cams}))
    tmp.replace(path)
    return cams


def run_complete_with_cameras(cli: Path, cache: Path, cams: dict[str, list[float]], out: Path, model: str,
                              extra: Sequence[str], jobs: int, log: Any) -> None:
    """`complete --camera` on every view, each with its own camera (one process per view,
    `jobs` at a time, one libtorch thread each)."""
    if out.exists():
        shutil.rmtree(out)
    start = time.monotonic()

    def one(rel: str) -> None:
        dst = out / Path(rel).relative_to("views")
        dst.parent.mkdir(parents=True, exist_ok=True)
        cmd = [str(cli), "complete", str(cache / rel), "-o", str(dst), "--threads", "1",
               "--camera", ",".join(f"{c:.9g}" for c in cams[rel])]
        if model != "bundled":
            cmd += ["--model", model]
        run = subprocess.run(cmd + list(extra), capture_output=True, text=True)
        if run.returncode != 0:
            raise SystemExit(f"cross-protocol: {' '.join(cmd)} failed:\n{run.stderr}")

    print(f"$ gascn-cli complete VIEW -o OUT --camera X,Y,Z --threads 1 ({len(cams)} views)", file=log)
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        list(pool.map(one, sorted(cams)))
    print(f"  completed {len(cams)} views in {time.monotonic() - start:.0f} s", file=log)


#: The reference row: another 16,384 surface samples (see build_object).
SURFACE_ROW = "surface (16,384 other samples)"
ROW_KEYS = ("cd_l1_diag", "f_diag", "cd_l1", "f_1cm", "outliers", "precision_diag", "recall_diag")


def mean_rows(views: Sequence[dict[str, Any]], rows: Sequence[str]) -> dict[str, dict[str, float]]:
    """Means over views of each row's scores, plus the spread of the outlier share over views
    (median, 90th percentile, largest)."""
    out: dict[str, dict[str, float]] = {}
    for r in rows:
        out[r] = {k: float(np.mean([v["scores"][r][k] for v in views])) for k in ROW_KEYS}
        o = np.array([v["scores"][r]["outliers"] for v in views])
        out[r].update(outliers_p50=float(np.median(o)), outliers_p90=float(np.quantile(o, 0.9)),
                      outliers_max=float(o.max()))
    return out


def evaluate(cache: Path, manifest: dict[str, Any], comp_dirs: dict[str, Path]) -> list[dict[str, Any]]:
    """Scores of every view: {"partial": …, "<row>": …} per view."""
    results = []
    for o in manifest["objects"]:
        gt = np.load(cache / "gt" / f"{o['name']}.npy")
        tree = kdtree(gt)
        surface = score(np.load(cache / "ref" / f"{o['name']}.npy"), gt, tree)
        for v in o["views"]:
            rel = Path(v["file"]).relative_to("views")
            scores = {"partial": score(np.load(cache / v["file"]), gt, tree)}
            done: dict[Path, dict[str, float]] = {}
            for row, d in comp_dirs.items():
                if d not in done:  # a delivered row that is the raw output is scored once
                    done[d] = score(np.load(d / rel), gt, tree)
                scores[row] = done[d]
            scores[SURFACE_ROW] = surface
            results.append({"object": o["name"], "group": o["group"], "family": o["family"], "source": o["source"],
                            "protocol": v["protocol"], "file": v["file"], "scores": scores})
    return results


def aggregate(results: Sequence[dict[str, Any]], rows: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for g in ["overall", *GROUPS]:
        sel = [r for r in results if g == "overall" or r["group"] == g]
        if sel:
            out[g] = {"views": len(sel), "objects": len({r["object"] for r in sel}), "rows": mean_rows(sel, rows)}
    for part, field in (("protocols", "protocol"), ("sources", "source")):
        out[part] = {}
        for p in dict.fromkeys(r[field] for r in results):
            sel = [r for r in results if r[field] == p]
            out[part][p] = {"views": len(sel), "objects": len({r["object"] for r in sel}), "rows": mean_rows(sel, rows)}
    return out


HEADER = ("| | CD-L1/diag ×1e3 | F@1 % diag | CD-L1 ×1e3 (mm) | F@1 cm | > 15 % diag | CD/diag ÷ partial "
          "| F − partial | views |")


def markdown(agg: dict[str, Any], rows: Sequence[str], title: str) -> str:
    lines = [f"## {title}", ""]
    for g in ["overall", *GROUPS]:
        if g not in agg:
            continue
        a = agg[g]
        name = "overall" if g == "overall" else GROUPS[g]
        lines += [f"### {name} ({a['objects']} objects, {a['views']} views)", "", HEADER,
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        base = a["rows"]["partial"]
        for r in rows:
            m = a["rows"][r]
            lines.append(
                f"| {r} | {1e3 * m['cd_l1_diag']:.2f} | {m['f_diag']:.3f} | {1e3 * m['cd_l1']:.2f} | "
                f"{m['f_1cm']:.3f} | {100 * m['outliers']:.2f} % | {m['cd_l1_diag'] / base['cd_l1_diag']:.2f} | "
                f"{m['f_diag'] - base['f_diag']:+.3f} | {a['views']} |"
            )
        lines.append("")
    cols = [r for r in rows if r != SURFACE_ROW]  # the same in every protocol
    for part, what in (("protocols", "protocol"), ("sources", "source")):
        lines += [f"### by {what} (all groups): CD-L1/diag ×1e3 / F@1 % diag", "",
                  f"| {what} | views | " + " | ".join(cols) + " |", "|---|---:|" + "---:|" * len(cols)]
        for p, a in agg[part].items():
            cells = [f"{1e3 * a['rows'][r]['cd_l1_diag']:.2f} / {a['rows'][r]['f_diag']:.3f}" for r in cols]
            lines.append(f"| {p} | {a['views']} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def protocol_table(protos: Iterable[dict[str, Any]]) -> str:
    lines = ["| protocol | scanner | distance ÷ diag | image | cameras | sensor | table cut | points |",
             "|---|---|---|---|---|---|---|---|"]
    for p in protos:
        cams = "sphere, random roll" if p["elevation"] is None else f"upright, elevation {p['elevation'][0]:g}–{p['elevation'][1]:g}°"
        d = p["distance"]
        dist = f"{d[0]:g}" if d[0] == d[1] else f"{d[0]:g}–{d[1]:g}"
        sparse = "all" if p["sparse"] is None else f"{p['sparse'][0]}–{p['sparse'][1]}"
        lines.append(f"| {p['name']} | {p['scanner']} | {dist} | {p['resolution'][0]}×{p['resolution'][1]} | {cams} "
                     f"| {p['noise']} | {'yes' if p['table_cut'] else 'no'} | {sparse} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/cross-protocol", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", default=None, metavar="PATH",
                    help="checkpoint to evaluate, or 'bundled' (repeatable; default: the bundled model)")
    ap.add_argument("--delivered-args", default="", metavar="ARGS",
                    help="extra `gascn-cli complete` arguments of the delivered row, one string (write "
                         "--delivered-args=--up=z when it is one option); default none: "
                         "`complete`'s defaults, i.e. the scan kept in the output (the raw row "
                         "is `complete --raw`)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "cross-protocol", help="report folder")
    ap.add_argument("--cache", type=Path, default=None, help="test-set folder (default .cache/cross-protocol/full|quick)")
    ap.add_argument("--quick", action="store_true", help="a small set (7 objects × 2 views) for smoke tests")
    ap.add_argument("--ycb", type=Path, default=None, help="folder of the YCB development meshes "
                    "(default $GASCN_YCB_DEV or ../shared/data/ycb-dev)")
    ap.add_argument("--no-ycb", action="store_true", help="procedural objects only")
    ap.add_argument("--cli", type=Path, default=ROOT / "target" / "release" / "gascn-cli", help="gascn-cli binary")
    ap.add_argument("--threads", type=int, default=2, help="libtorch threads of `complete`")
    ap.add_argument("--jobs", type=int, default=2, help="objects scanned in parallel")
    ap.add_argument("--build-only", action="store_true", help="build the test set and stop")
    ap.add_argument("--camera", action="store_true",
                    help="also a 'camera' row per model: the delivered output given each view's camera "
                         "centre (`complete --camera`), as a robot that knows its camera pose gets it")
    a = ap.parse_args(argv)
    log = sys.stderr
    if not a.cli.is_file():
        raise SystemExit(f"cross-protocol: no gascn-cli at {a.cli} (cargo build --release -p gascn-cli)")
    ycb_dir = None if a.no_ycb else (a.ycb or default_ycb_dir())
    if ycb_dir is not None and not ycb_dir.is_dir():
        raise SystemExit(f"cross-protocol: no YCB mesh folder at {ycb_dir} (--ycb DIR, or --no-ycb)")
    mode = "quick" if a.quick else "full"
    cache = (a.cache or ROOT / ".cache" / "cross-protocol" / mode).resolve()
    cache.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    manifest = build_set(a.cli, cache, a.quick, ycb_dir, a.jobs, log)
    if a.build_only:
        return 0
    models = a.model or ["bundled"]
    tags = model_tags(models)
    delivered = shlex.split(a.delivered_args)
    out = a.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    comp_dirs: dict[str, Path] = {}
    rows = ["partial"]
    for m, tag in zip(models, tags):
        raw = out / "completions" / tag / "raw"
        run_complete(a.cli, cache / "views", raw, m, ["--raw"], a.threads, log)
        comp_dirs[f"raw {tag}"] = raw
        # The delivered row is what a user gets: `complete` with its defaults (the scan kept
        # in the output), plus --delivered-args.
        dl = out / "completions" / tag / "delivered"
        run_complete(a.cli, cache / "views", dl, m, delivered, a.threads, log)
        comp_dirs[f"delivered {tag}"] = dl
        rows += [f"raw {tag}", f"delivered {tag}"]
        if a.camera:
            cams = set_cameras(a.cli, cache, manifest, log)
            cd = out / "completions" / tag / "camera"
            run_complete_with_cameras(a.cli, cache, cams, cd, m, delivered, a.jobs, log)
            comp_dirs[f"camera {tag}"] = cd
            rows.append(f"camera {tag}")
    rows.append(SURFACE_ROW)
    results = evaluate(cache, manifest, comp_dirs)
    agg = aggregate(results, rows)
    n_obj = len(manifest["objects"])
    title = (f"Cross-protocol test set ({mode}: {n_obj} objects, {len(results)} views, set {manifest['fingerprint']})")
    notes = [
        f"Models: " + ", ".join(f"`{t}` = {m}" for t, m in zip(tags, models)) + ". Delivered row: "
        + (f"`complete {a.delivered_args}`." if delivered else "`complete`'s defaults (scan kept)."),
        "Means over views. CD-L1 = ½(mean p→G + mean g→P), ÷ the ground truth's bounding-box diagonal (×1e3) "
        "and in metres (×1e3 = mm); F-score at 1 % of the diagonal and at 1 cm; '> 15 % diag': output points "
        "farther than 15 % of the diagonal from the ground truth; ÷/− partial: against the partial row "
        "(issue 13's bar: CD/diag ≤ 0.5× and F@1 % diag ≥ +0.10). The last row scores another 16,384 samples "
        "of the true surface: the best a 16,384-point output can do against this ground truth.",
    ]
    report = markdown(agg, rows, title) + "\n" + "\n".join(notes) + "\n\nProtocols:\n\n" + protocol_table(manifest["protocols"]) + "\n"
    (out / "report.md").write_text(report)
    blob = {
        "set": {"cache": str(cache), "fingerprint": manifest["fingerprint"], "mode": mode, "objects": n_obj,
                "views": len(results), "set_version": SET_VERSION, "set_seed": SET_SEED,
                "procedural_seed_base": PROCEDURAL_SEED_BASE, "protocols": manifest["protocols"]},
        "models": dict(zip(tags, models)),
        "delivered_args": a.delivered_args,
        "rows": rows,
        "aggregate": agg,
        "views": results,
        "seconds": time.monotonic() - start,
    }
    tmp = out / "results.json.tmp"
    tmp.write_text(json.dumps(blob, indent=1))
    tmp.replace(out / "results.json")
    print(report)
    print(f"wrote {out / 'report.md'} and {out / 'results.json'} in {time.monotonic() - start:.0f} s", file=log)
    return 0


if __name__ == "__main__":
    sys.exit(main())
