#!/usr/bin/env python3
"""A plain-PyTorch (eager) twin of gascn's network, as a benchmark peer (issue 14).

What it mirrors
---------------
The Rust model in ``crates/gascn-core/src/model`` (the specification), presets ``cpu``, ``paper``
and ``pcn`` of ``config.rs``: the same layers, widths, parameter counts and output shapes, and
the same parameter names (``encoder.gat.0.w``, ``decoder.coarse.2.weight``, ...), so the
breakdown by module prefix is the one ``gascn-cli model-info`` prints.

- ``Mlp`` (``mlp.rs``): Linear layers over the last dimension named ``0``, ``1``, ...; LeakyReLU
  (slope ``negative_slope`` = 0.2) between them and, when ``final_activation``, after the last.
  What leaves an MLP is fp32 (in bf16 the chain runs in bf16 and is cast back at the end,
  exactly where the Rust code casts).
- ``Gat`` (``gat.rs``): single head, ``w [in, out]`` without bias, ``a_src [out]``, ``a_dst [out]``;
  ``z = h·w``; ``e_ij = LeakyReLU(a_srcᵀz_i + a_dstᵀz_j)`` over the kNN neighbourhood (column 0 is
  the point itself), softmax over it, ``LeakyReLU(Σ_j α_ij z_j)``. Neighbour gathers are
  ``index_select`` on the flattened ``[B·N, D]`` tensor, as ``graph.rs`` does.
- ``GatEncoder`` (``encoder.rs``): kNN graph (k + self-loop), GAT stack, ``cart`` MLP (with final
  activation), ``[F_graph ‖ F_cart ‖ max F_graph ‖ max F_cart]``, ``fuse`` MLP (no final
  activation), max-pool → latent. ``PointNetEncoder`` (``pcn``): ``first``, max-pool, concat,
  ``second``, max-pool (no final activations).
- ``AdaptiveGridDecoder`` (``decoder.rs``): coarse FC → ``[B, M, 3]``; GCN (mean over the coarse
  kNN graph with ``coarse_k`` + self, Linear, LeakyReLU); ``c_map``, ``g_map``; ``phi1`` on
  ``[C_local ‖ C_map ‖ G_map]``; ``phi2`` → normals normalised (norm clamped at 1e-8);
  ``phi_sigma`` on ``[N_imd ‖ ctx]`` → log σ clamped to [-10, 10] → exp; the adaptive grid
  (``grid/tensor.rs`` ``densify``/``frame``, ``grid/mod.rs`` ``coord``/``offsets``: the closed-form
  Rodrigues rotation with the flipped branch below ``nz = -1 + 1e-4``, every branch evaluated and
  picked with ``where``); refinement MLP on ``[dense ‖ centre]`` as a residual on the dense cloud.
  ``FoldingDecoder`` (``folding.rs``, ``pcn``): the coarse FC, then ``[grid ‖ centre ‖ latent]`` →
  ``folding`` MLP → residual on the repeated coarse point.
- Two op sequences for the same arithmetic (``--mirror`` selects both Rust choices):
  ``--act leaky_relu`` (default, ``F.leaky_relu(x, 0.2)``: what ``mlp.rs`` calls since session 16,
  through its C++ shim) or ``prelu`` (what it called before: PReLU with a constant one-element
  weight); ``--globals concat`` (default: the global vectors
  expanded to every point and ``torch.cat``-ed, as the equations read) or ``split`` (what
  ``Mlp::forward_with_globals`` does: the first layer's weight split by columns,
  ``W_x·x + b`` per point plus ``W_g·g`` once per cloud, broadcast). The defaults are what a
  PyTorch user would write; ``--mirror`` gives outputs bit-identical to the Rust build's, in
  fp32 and bf16 (``--crosscheck``).
- Only unpadded batches (every cloud has the same number of points), so no masks.
- Weights: PyTorch's default ``nn.Linear`` init, Glorot-uniform for the GAT (as ``gat.rs``),
  fixed seed (``--seed``). Init does not matter for timing.

kNN graph and Chamfer loss
--------------------------
- kNN graph (encoder k, decoder coarse_k), no gradient: by default ``scipy.spatial.cKDTree`` per
  cloud on the detached points (``query`` of k + 2, the point itself removed and put in column
  0, so duplicate points from resampling cannot displace it), like the Rust CPU path, which
  also searches a tree per cloud. ``--knn cdist`` instead uses ``torch.cdist`` + ``topk`` on the
  whole batch (the usual pure-PyTorch way, diagonal excluded then prepended).
- Loss: ``CD(coarse, gt) + alpha·CD(fine, gt)``, alpha = 1, where ``CD(P, Q) = mean_p min_q |p-q|
  + mean_q min_p |p-q|`` (unsquared Euclidean, per cloud, then the batch mean). The nearest
  neighbour indices come from ``cKDTree`` (one tree on the ground truth, one on each prediction,
  ``query(k=1, workers=--kd-workers)``, default 2) on detached numpy arrays, without gradient;
  the distances are then recomputed with torch (``gather`` + ``linalg.vector_norm``) so that
  autograd flows into the predictions. The loss is always fp32, outside autocast.

Precision
---------
fp32, or bf16 via ``torch.autocast("cpu", dtype=torch.bfloat16)`` around the forward. To match
the Rust ``Precision::Bf16`` scope (Linear layers and the GAT's ``h·w`` in bf16, everything else
fp32) the twin casts each MLP output back to fp32 and turns autocast off for the GAT's attention
scores and aggregation; the grid, normalisation, σ and loss therefore run in fp32 as in Rust.
Weights and Adam state stay fp32.

Data
----
``--data DIR``: a PCN-layout dataset (``DIR/<split>/{partial,complete}/<category>/...`` or a split
directory itself): ``complete/<cat>/<model>.pcd`` and ``partial/<cat>/<model>/<view>.pcd``
(binary or ascii PCD with x y z float fields). Samples are chosen at random (``--seed``), one
random view each, normalised like the Rust loader's default frame (``FrameMode::Partial``: the
partial's bounding-box centre to the origin, half its diagonal to 1, the same map applied to
the complete cloud), and resampled like ``loader.rs`` ``resample`` (a uniform random subset
when there are enough points, otherwise every point plus random repeats, shuffled) to 2048
partial / 16384 complete points. Without ``--data``: ``--synthetic sphere`` (default) is
``examples/bench_model.rs``'s synthetic input (the unit sphere as ground truth, its upper half
with 1 % noise as the partial); ``--synthetic ellipsoid`` is random ellipsoid surfaces with
noise, the partial a cap of a second sampling of the same surface, normalised as above.

Heap: ``--malloc reuse`` raises glibc's mmap/trim thresholds as ``gascn_core::memory::
reuse_freed_memory`` does (bench_model.rs calls it); the default leaves glibc as it comes, as
for any PyTorch user. It matters: 10-40 MB temporaries are otherwise mmap'ed and page-faulted
on every step (paper batch-8 inference 755 → 492 ms on the project's 2-core box).

The Rust counterpart is ``crates/gascn-core/examples/bench_model.rs`` (same step, same inputs,
same statistics); the JSON's ``summary`` list repeats the results in the shape it prints.

How to run
----------
    .venv/bin/python benches/twin.py --check                 # param counts + shapes, all presets
    .venv/bin/python benches/twin.py --preset cpu --json out/twin-cpu.json
    .venv/bin/python benches/twin.py --preset paper --precision fp32 --bench train --reps 5
    .venv/bin/python benches/twin.py --preset cpu --profile --precision fp32,bf16 --top 15
    .venv/bin/python benches/twin.py --preset cpu --data zoo/default/data \
        --weights crates/gascn-core/models/gascn-cpu-default.safetensors   # real data, trained weights
    .venv/bin/python benches/twin.py --crosscheck crates/gascn-core/models/gascn-cpu-default.safetensors

Timing runs on the shared 2-core box: pause the training run and take the bench lock, e.g.
``flock /tmp/bench.lock -c 'kill -STOP $(cat /work/train.pid); trap "kill -CONT $(cat
/work/train.pid)" EXIT; .venv/bin/python benches/twin.py ...'``. Every run prints how much CPU
other processes used meanwhile (from /proc/stat) and flags it above 5 % of the machine.

Weights matter for the loss's cost: at PyTorch's init every prediction sits in a small blob
near the origin inside the ground-truth shell, where a kd-tree query degenerates towards brute
force (about 1.9 s of the ``cpu`` step instead of 0.4 s with trained weights). ``--weights``
loads a gascn ``.safetensors`` checkpoint (the parameter names are the same), which also makes
the twin comparable with ``profile_step --weights``.

``--crosscheck CKPT`` completes one cloud with ``gascn-cli complete`` and with the twin holding
the same weights: fp32 and bf16 outputs are bit-identical with ``--mirror`` (``F.leaky_relu``,
the Rust kernel, and the split first layer); ``--act prelu`` (the Rust kernel before session
16: PReLU with a bf16 weight, i.e. slope bf16(0.2) = 0.2002) differs by bf16 rounding.

Timed quantities (after ``--warmup`` untimed repetitions; median, p90, min over the repetitions):
``train`` = zero_grad + forward + loss (kd-trees included) + backward + ``torch.optim.Adam`` step
(lr 1e-4, PyTorch's default single-tensor implementation on CPU unless ``--adam``), batch
``--batch`` (8) of 2048-point partials against 16384-point ground truths, with
the phases timed separately too; ``infer1`` / ``infer8`` = one forward under
``torch.inference_mode`` for a batch of 1 / 8 clouds (kNN graphs included). Statistics as
bench_model.rs: the sorted sample at ``round((n - 1)·q)``. Threads:
``torch.set_num_threads(--threads)`` (default 2). ``--check`` compares the parameter counts with
the numbers of the Rust build (built in below, and also queried from
``target/release/gascn-cli model-info --json`` when that binary exists) and exits 1 on a
mismatch.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from scipy.spatial import cKDTree

REPO = Path(__file__).resolve().parent.parent

# --------------------------------------------------------------------------------------------
# Configuration (config.rs)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Config:
    encoder: str = "gat"  # "gat" | "pointnet"
    decoder: str = "adaptive-grid"  # "adaptive-grid" | "folding"
    k: int = 20
    gat_layers: int = 1
    gat_dim: int = 256
    cart_mlp: tuple = (128, 256)
    fuse_hidden: tuple = (512,)
    latent: int = 1024
    coarse: int = 1024
    coarse_fc: tuple = (1024, 1280)
    coarse_k: int = 5
    gcn_dim: int = 128
    c_map: tuple = (128, 256)
    g_map: tuple = (512, 256)
    phi1: tuple = (512, 512)
    phi2_hidden: tuple = (256,)
    phi_sigma_hidden: tuple = (512, 256)
    grid_size: int = 4
    grid_side: float = 0.1
    refine_hidden: tuple = (256, 256)
    folding_hidden: tuple = (512, 512)
    negative_slope: float = 0.2

    @property
    def fine_points(self) -> int:
        return self.coarse * self.grid_size * self.grid_size


PAPER = Config()
PRESETS = {
    "paper": PAPER,
    "pcn": replace(PAPER, encoder="pointnet", decoder="folding", coarse_fc=(1024, 1024)),
    "cpu": replace(
        PAPER,
        k=12,
        gat_dim=48,
        cart_mlp=(64, 128),
        fuse_hidden=(256,),
        latent=512,
        coarse=1024,
        coarse_fc=(512, 512),
        gcn_dim=32,
        c_map=(32, 64),
        g_map=(128, 64),
        phi1=(128, 128),
        phi2_hidden=(64,),
        phi_sigma_hidden=(64, 32),
        refine_hidden=(64, 64),
        folding_hidden=(64, 64),
    ),
}

# `gascn-cli model-info --preset P` of the Rust build (trainable parameters per module).
RUST_COUNTS = {
    "cpu": {
        "total": 2479287,
        "fine_points": 16384,
        "coarse_points": 1024,
        "parts": {
            "decoder.c_map": 2240,
            "decoder.coarse": 2101248,
            "decoder.g_map": 73920,
            "decoder.gcn": 128,
            "decoder.phi1": 37120,
            "decoder.phi2": 8451,
            "decoder.phi_sigma": 20609,
            "decoder.refine": 4803,
            "encoder.cart": 8576,
            "encoder.fuse": 221952,
            "encoder.gat": 240,
        },
    },
    "paper": {
        "total": 9585159,
        "fine_points": 16384,
        "coarse_points": 1024,
        "parts": {
            "decoder.c_map": 33536,
            "decoder.coarse": 6296832,
            "decoder.g_map": 656128,
            "decoder.gcn": 512,
            "decoder.phi1": 590848,
            "decoder.phi2": 132099,
            "decoder.phi_sigma": 721921,
            "decoder.refine": 68355,
            "encoder.cart": 33536,
            "encoder.fuse": 1050112,
            "encoder.gat": 1280,
        },
    },
    "pcn": {
        "total": 6861059,
        "fine_points": 16384,
        "coarse_points": 1024,
        "parts": {
            "decoder.coarse": 5248000,
            "decoder.folding": 791555,
            "encoder.first": 33536,
            "encoder.second": 787968,
        },
    },
}

FLIP_EPS = 1e-4  # grid/mod.rs
NORM_EPS = 1e-12  # grid/tensor.rs
NORMAL_EPS = 1e-8  # decoder.rs, before the grid
LOG_SIGMA_RANGE = (-10.0, 10.0)  # decoder.rs

# --------------------------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------------------------

ACTIVATION = "leaky_relu"  # or "prelu" (--act): the Rust code's kernel, and its old one
GLOBALS = "concat"  # or "split" (--globals): how [x ‖ g repeated] enters a first layer


def leaky(x: torch.Tensor, slope: float) -> torch.Tensor:
    if ACTIVATION == "prelu":
        # What mlp.rs did before session 16: PReLU with a constant one-element weight in x's
        # dtype (so the slope is bf16(0.2) = 0.2002 in bf16). Autocast lists prelu as a bf16
        # op; keep it out so it runs in x's dtype, as in Rust.
        with no_autocast():
            return torch.prelu(x, torch.full((1,), slope, dtype=x.dtype))
    return F.leaky_relu(x, slope)


def no_autocast():
    return torch.autocast("cpu", enabled=False)


class Graph:
    """kNN indices ``[B, N, K]`` (column 0 = the point itself) and their flat ``b·N`` offsets."""

    def __init__(self, indices: torch.Tensor):
        b, n, k = indices.shape
        self.indices = indices
        self.b, self.n, self.k = b, n, k
        offsets = (torch.arange(b, dtype=torch.int64) * n).view(b, 1, 1)
        self.flat = (indices + offsets).reshape(-1)

    def gather(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, N, ...]`` → ``[B, N, K, ...]``."""
        rest = x.shape[2:]
        g = x.reshape(self.b * self.n, *rest).index_select(0, self.flat)
        return g.reshape(self.b, self.n, self.k, *rest)


KNN_METHOD = "kdtree"  # or "cdist" (--knn)


def _self_first(idx: np.ndarray, k: int) -> np.ndarray:
    """From ``[N, k + 2]`` nearest indices, ``[N, k + 1]``: self, then the k nearest others."""
    n = idx.shape[0]
    own = np.arange(n)[:, None]
    keep = idx != own
    # Rows where the point itself was not returned (more than k + 1 duplicates): drop the last.
    missing = keep.all(axis=1)
    keep[missing, -1] = False
    others = idx[keep].reshape(n, idx.shape[1] - 1)[:, :k]
    return np.concatenate([own, others], axis=1)


@torch.no_grad()
def knn_graph(points: torch.Tensor, k: int, workers: int) -> Graph:
    """The kNN graph with self-loop of every cloud of ``points [B, N, 3]``, without gradient."""
    with torch.profiler.record_function("twin::knn_graph"):
        b, n, _ = points.shape
        if KNN_METHOD == "cdist":
            p = points.detach().float()
            d = torch.cdist(p, p)
            d.diagonal(dim1=1, dim2=2).fill_(float("inf"))
            nb = d.topk(k, dim=-1, largest=False).indices
            own = torch.arange(n, dtype=torch.int64).view(1, n, 1).expand(b, n, 1)
            return Graph(torch.cat([own, nb], dim=-1))
        pts = points.detach().float().numpy()
        out = np.empty((b, n, k + 1), dtype=np.int64)
        for i in range(b):
            _, idx = cKDTree(pts[i]).query(pts[i], k=k + 2, workers=workers)
            out[i] = _self_first(idx, k)
        return Graph(torch.from_numpy(out))


def masked_max(x: torch.Tensor) -> torch.Tensor:
    return x.amax(dim=1)


def concat_global(f: torch.Tensor, globals_: list[torch.Tensor]) -> torch.Tensor:
    n = f.shape[1]
    return torch.cat([f] + [g.unsqueeze(1).expand(-1, n, -1) for g in globals_], dim=-1)


class Mlp(nn.Module):
    """Shared MLP; layers registered as ``0``, ``1``, ... (the Rust variable names)."""

    def __init__(self, in_dim: int, widths, final_activation: bool, slope: float):
        super().__init__()
        d = in_dim
        self.n = len(widths)
        for i, w in enumerate(widths):
            self.add_module(str(i), nn.Linear(d, w))
            d = w
        self.out_dim = d
        self.final_activation = final_activation
        self.slope = slope

    def forward(self, x: torch.Tensor, globals_: tuple = ()) -> torch.Tensor:
        """``[..., in]`` → ``[..., out]``; with ``globals_`` (each ``[B, G]``) the input is
        ``[x ‖ g₁ ‖ g₂ …]`` with every global repeated on each of x's ``N`` points."""
        if globals_ and GLOBALS == "concat":
            x, globals_ = concat_global(x, list(globals_)), ()
        h = x
        for i in range(self.n):
            layer = getattr(self, str(i))
            if i == 0 and globals_:
                # Rust's Mlp::forward_with_globals: W = [W_x | W_g₁ | …], W_x·x + b computed
                # per point, each W_g·g once per cloud and broadcast over the points.
                fx = x.shape[-1]
                h = F.linear(x, layer.weight[:, :fx], layer.bias)
                off, per_cloud = fx, None
                for g in globals_:
                    part = F.linear(g, layer.weight[:, off : off + g.shape[-1]])
                    off += g.shape[-1]
                    per_cloud = part if per_cloud is None else per_cloud + part
                h = h + per_cloud.unsqueeze(1)
            else:
                h = layer(h)
            if i + 1 < self.n or self.final_activation:
                h = leaky(h, self.slope)
        return h.float()  # what leaves an MLP is fp32 (a no-op in fp32)


class Gat(nn.Module):
    def __init__(self, in_dim: int, out_dim: int, slope: float):
        super().__init__()

        def glorot(shape, fan_in, fan_out):
            b = math.sqrt(6.0 / (fan_in + fan_out))
            return nn.Parameter(torch.empty(shape).uniform_(-b, b))

        self.w = glorot((in_dim, out_dim), in_dim, out_dim)
        self.a_src = glorot((out_dim,), 2 * out_dim, 1)
        self.a_dst = glorot((out_dim,), 2 * out_dim, 1)
        self.slope = slope

    def forward(self, h: torch.Tensor, graph: Graph) -> torch.Tensor:
        z = torch.matmul(h, self.w).float()  # Eq. 1 (bf16 under autocast), [B, N, d]
        with no_autocast():
            s_dst = torch.matmul(z, self.a_src)  # [B, N]
            s_nb = graph.gather(torch.matmul(z, self.a_dst))  # [B, N, K]
            e = leaky(s_nb + s_dst.unsqueeze(-1), self.slope)
            alpha = torch.softmax(e, dim=-1)  # Eq. 3
            zj = graph.gather(z)  # [B, N, K, d]
            agg = torch.matmul(alpha.unsqueeze(2), zj).squeeze(2)
            return leaky(agg, self.slope)  # Eq. 4


class GatEncoder(nn.Module):
    def __init__(self, cfg: Config, workers: int):
        super().__init__()
        s = cfg.negative_slope
        self.gat = nn.ModuleList(
            Gat(3 if i == 0 else cfg.gat_dim, cfg.gat_dim, s) for i in range(cfg.gat_layers)
        )
        self.cart = Mlp(3, cfg.cart_mlp, True, s)
        fuse_in = 2 * (cfg.gat_dim + self.cart.out_dim)
        self.fuse = Mlp(fuse_in, list(cfg.fuse_hidden) + [cfg.latent], False, s)
        self.k = cfg.k
        self.workers = workers

    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        graph = knn_graph(xyz, self.k, self.workers)
        f_graph = xyz
        for layer in self.gat:
            f_graph = layer(f_graph, graph)
        g_graph = masked_max(f_graph)
        f_cart = self.cart(xyz)
        g_cart = masked_max(f_cart)
        f_bar = torch.cat([f_graph, f_cart], dim=-1)
        return masked_max(self.fuse(f_bar, (g_graph, g_cart)))  # on [F̄ ‖ ḡ]


class PointNetEncoder(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        s = cfg.negative_slope
        self.first = Mlp(3, cfg.cart_mlp, False, s)
        self.second = Mlp(
            2 * self.first.out_dim, list(cfg.fuse_hidden) + [cfg.latent], False, s
        )

    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        f = self.first(xyz)
        f2 = self.second(f, (masked_max(f),))
        return masked_max(f2)


class Gcn(nn.Linear):
    """``LeakyReLU(W · mean_{j ∈ N(i)} x_j + b)``; variables ``weight``, ``bias``."""

    def __init__(self, in_dim: int, out_dim: int, slope: float):
        super().__init__(in_dim, out_dim)
        self.slope = slope

    def forward(self, x: torch.Tensor, graph: Graph) -> torch.Tensor:
        mean = graph.gather(x).mean(dim=2)
        return leaky(F.linear(mean, self.weight, self.bias).float(), self.slope)


def grid_coord(cfg: Config, i: int) -> np.float32:
    """``grid/mod.rs`` ``coord``, in f32 arithmetic."""
    if cfg.grid_size <= 1:
        return np.float32(0.0)
    g1 = np.float32(cfg.grid_size - 1)
    side = np.float32(cfg.grid_side)
    return side * ((np.float32(2.0) * np.float32(i) - g1) / (np.float32(2.0) * g1))


def grid_offsets(cfg: Config) -> np.ndarray:
    """``[g², 2]``: entry ``i·g + j`` is ``(X_i, Y_j)``."""
    g = cfg.grid_size
    return np.array(
        [[grid_coord(cfg, s // g), grid_coord(cfg, s % g)] for s in range(g * g)],
        dtype=np.float32,
    )


def frame(normals: torch.Tensor):
    """Columns ``a``, ``b`` of the rotation ``R`` with ``R·ẑ = n̂``, and ``n̂`` (grid/tensor.rs)."""
    norm = torch.linalg.vector_norm(normals, ord=2, dim=-1, keepdim=True).clamp_min(NORM_EPS)
    n = normals / norm
    nx, ny, c = n[..., 0], n[..., 1], n[..., 2]
    s = nx * nx + ny * ny
    upper = c > (-1.0 + FLIP_EPS)
    pos = c >= 0.0
    mid = upper & ~pos
    flip = ~upper
    ones = torch.ones_like(c)
    k_pos = torch.where(pos, 1.0 + c, ones).reciprocal()
    k_mid = (1.0 - c) / torch.where(mid, s, ones)
    k_flip = torch.where(flip, 1.0 - c, ones).reciprocal()
    k = torch.where(pos, k_pos, torch.where(upper, k_mid, k_flip))
    t = torch.where(upper, 1.0, -1.0).to(c.dtype)
    kx = k * nx
    kxy = kx * ny
    a = torch.stack([1.0 - kx * nx, -kxy, -(t * nx)], dim=-1)
    b = torch.stack([-(t * kxy), t * (1.0 - k * ny * ny), -ny], dim=-1)
    return a, b, n


def densify(centers: torch.Tensor, normals: torch.Tensor, sigma: torch.Tensor, cfg: Config):
    """``[B, M, 3]`` ×2, ``[B, M]`` → ``[B, M·g², 3]`` (the g² samples of a point consecutive)."""
    b, m, _ = centers.shape
    gg = cfg.grid_size * cfg.grid_size
    off = torch.from_numpy(grid_offsets(cfg)).to(centers.dtype)
    x = off[:, 0].reshape(1, 1, gg, 1)
    y = off[:, 1].reshape(1, 1, gg, 1)
    a, bcol, _ = frame(normals)
    sig = sigma.unsqueeze(-1)
    sa = (a * sig).unsqueeze(2)
    sb = (bcol * sig).unsqueeze(2)
    q = centers.unsqueeze(2) + x * sa + y * sb
    return q.reshape(b, m * gg, 3)


class AdaptiveGridDecoder(nn.Module):
    def __init__(self, cfg: Config, workers: int):
        super().__init__()
        s = cfg.negative_slope
        self.cfg = cfg
        self.workers = workers
        self.coarse = Mlp(cfg.latent, list(cfg.coarse_fc) + [3 * cfg.coarse], False, s)
        self.gcn = Gcn(3, cfg.gcn_dim, s)
        self.c_map = Mlp(3, cfg.c_map, True, s)
        self.g_map = Mlp(cfg.latent, cfg.g_map, True, s)
        ctx = cfg.gcn_dim + self.c_map.out_dim + self.g_map.out_dim
        self.phi1 = Mlp(ctx, cfg.phi1, True, s)
        n_imd = self.phi1.out_dim
        self.phi2 = Mlp(n_imd, list(cfg.phi2_hidden) + [3], False, s)
        self.phi_sigma = Mlp(n_imd + ctx, list(cfg.phi_sigma_hidden) + [1], False, s)
        self.refine = Mlp(6, list(cfg.refine_hidden) + [3], False, s)

    def forward(self, latent: torch.Tensor) -> dict:
        cfg = self.cfg
        coarse = self.coarse(latent).view(-1, cfg.coarse, 3)
        m = coarse.shape[1]
        graph = knn_graph(coarse, cfg.coarse_k, self.workers)
        c_local = self.gcn(coarse, graph)
        c_map = self.c_map(coarse)
        g_map = self.g_map(latent)
        local = torch.cat([c_local, c_map], dim=-1)
        n_imd = self.phi1(local, (g_map,))  # on ctx = [C_local ‖ C_map ‖ G_map]
        raw = self.phi2(n_imd)
        norm = torch.linalg.vector_norm(raw, ord=2, dim=-1, keepdim=True).clamp_min(NORMAL_EPS)
        normals = raw / norm
        log_sigma = (
            self.phi_sigma(torch.cat([n_imd, local], dim=-1), (g_map,))  # [N_imd ‖ ctx]
            .squeeze(-1)
            .clamp(LOG_SIGMA_RANGE[0], LOG_SIGMA_RANGE[1])
        )
        sigma = log_sigma.exp()
        dense = densify(coarse, normals, sigma, cfg)
        gg = cfg.grid_size * cfg.grid_size
        centers = coarse.repeat_interleave(gg, dim=1, output_size=m * gg)
        fine = dense + self.refine(torch.cat([dense, centers], dim=-1))
        return {"coarse": coarse, "normals": normals, "sigma": sigma, "dense": dense, "fine": fine}


class FoldingDecoder(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        s = cfg.negative_slope
        self.cfg = cfg
        self.coarse = Mlp(cfg.latent, list(cfg.coarse_fc) + [3 * cfg.coarse], False, s)
        self.folding = Mlp(2 + 3 + cfg.latent, list(cfg.folding_hidden) + [3], False, s)

    def forward(self, latent: torch.Tensor) -> dict:
        cfg = self.cfg
        coarse = self.coarse(latent).view(-1, cfg.coarse, 3)
        b, m, _ = coarse.shape
        gg = cfg.grid_size * cfg.grid_size
        f = m * gg
        grid = (
            torch.from_numpy(grid_offsets(cfg))
            .to(latent.dtype)
            .view(1, 1, gg, 2)
            .expand(b, m, gg, 2)
            .reshape(b, f, 2)
        )
        centers = coarse.repeat_interleave(gg, dim=1, output_size=f)
        fine = centers + self.folding(torch.cat([grid, centers], dim=-1), (latent,))
        return {"coarse": coarse, "fine": fine}


class Twin(nn.Module):
    def __init__(self, cfg: Config, workers: int = 2):
        super().__init__()
        self.cfg = cfg
        self.encoder = GatEncoder(cfg, workers) if cfg.encoder == "gat" else PointNetEncoder(cfg)
        self.decoder = (
            AdaptiveGridDecoder(cfg, workers)
            if cfg.decoder == "adaptive-grid"
            else FoldingDecoder(cfg)
        )

    def forward(self, xyz: torch.Tensor) -> dict:
        return self.decoder(self.encoder(xyz))


def breakdown(model: nn.Module, depth: int = 2) -> dict:
    out: dict = {}
    for name, p in model.named_parameters():
        if p.requires_grad:
            key = ".".join(name.split(".")[:depth])
            out[key] = out.get(key, 0) + p.numel()
    return dict(sorted(out.items()))


# --------------------------------------------------------------------------------------------
# Loss
# --------------------------------------------------------------------------------------------


def _nearest(tree: cKDTree, query: np.ndarray, workers: int) -> np.ndarray:
    return tree.query(query, k=1, workers=workers)[1]


def chamfer_l1(pred: torch.Tensor, gt: torch.Tensor, workers: int, gt_trees=None) -> torch.Tensor:
    """Per-cloud ``mean_p min_q |p - q| + mean_q min_p |p - q|`` ``[B]``; indices from cKDTree."""
    b = pred.shape[0]
    with torch.profiler.record_function("twin::chamfer_kdtree"):
        p_np = pred.detach().float().numpy()
        g_np = gt.detach().float().numpy()
        i_pg = np.empty(pred.shape[:2], dtype=np.int64)
        i_gp = np.empty(gt.shape[:2], dtype=np.int64)
        for i in range(b):
            gtree = gt_trees[i] if gt_trees is not None else cKDTree(g_np[i])
            i_pg[i] = _nearest(gtree, p_np[i], workers)
            i_gp[i] = _nearest(cKDTree(p_np[i]), g_np[i], workers)
    i_pg = torch.from_numpy(i_pg).unsqueeze(-1).expand(-1, -1, 3)
    i_gp = torch.from_numpy(i_gp).unsqueeze(-1).expand(-1, -1, 3)
    d_pg = torch.linalg.vector_norm(pred - torch.gather(gt, 1, i_pg), dim=-1)
    d_gp = torch.linalg.vector_norm(gt - torch.gather(pred, 1, i_gp), dim=-1)
    return d_pg.mean(dim=1) + d_gp.mean(dim=1)


def loss_fn(out: dict, gt: torch.Tensor, alpha: float, workers: int) -> torch.Tensor:
    g_np = gt.detach().numpy()
    # One tree per ground truth, shared by the coarse and fine queries (built every step).
    with torch.profiler.record_function("twin::chamfer_kdtree"):
        trees = [cKDTree(g_np[i]) for i in range(gt.shape[0])]
    coarse = out["coarse"].float()
    fine = out["fine"].float()
    cd_c = chamfer_l1(coarse, gt, workers, trees)
    cd_f = chamfer_l1(fine, gt, workers, trees)
    return (cd_c + alpha * cd_f).mean()


# --------------------------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------------------------

_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "<i1", ("I", 2): "<i2",
              ("I", 4): "<i4", ("I", 8): "<i8", ("U", 1): "<u1", ("U", 2): "<u2",
              ("U", 4): "<u4", ("U", 8): "<u8"}


def read_pcd(path: Path) -> np.ndarray:
    """x, y, z of a binary or ascii PCD file as ``[N, 3]`` float32."""
    raw = path.read_bytes()
    header: dict = {}
    pos = 0
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    fields = header["FIELDS"]
    sizes = [int(s) for s in header.get("SIZE", ["4"] * len(fields))]
    types = header.get("TYPE", ["F"] * len(fields))
    counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
    n = int(header["POINTS"][0])
    kind = header["DATA"][0].lower()
    names = []
    for f, c in zip(fields, counts):
        names += [f] if c == 1 else [f"{f}_{j}" for j in range(c)]
    if kind == "ascii":
        table = np.loadtxt(raw[pos:].decode().splitlines(), dtype=np.float64, ndmin=2)[:n]
        cols = [names.index(a) for a in "xyz"]
        return table[:, cols].astype(np.float32)
    if kind != "binary":
        raise ValueError(f"{path}: PCD DATA {kind} is not supported (binary or ascii)")
    dt = []
    for f, s, t, c in zip(fields, sizes, types, counts):
        code = _PCD_TYPES[(t.upper(), s)]
        dt += [(f, code)] if c == 1 else [(f"{f}_{j}", code) for j in range(c)]
    rec = np.frombuffer(raw, dtype=np.dtype(dt), count=n, offset=pos)
    return np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float32)


def resample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """As loader.rs ``resample``: a uniform random subset, or all points + random repeats."""
    m = len(points)
    if m >= n:
        idx = rng.permutation(m)[:n]
    else:
        idx = np.concatenate([np.arange(m), rng.integers(0, m, n - m)])
        rng.shuffle(idx)
    return points[idx]


def normalize(partial: np.ndarray, complete: np.ndarray):
    """FrameMode::Partial: the partial's bbox centre → 0, half its bbox diagonal → 1."""
    p = partial.astype(np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    center = 0.5 * (lo + hi)
    scale = 0.5 * float(np.sqrt(((hi - lo) ** 2).sum()))
    f = lambda x: ((x.astype(np.float64) - center) / scale).astype(np.float32)  # noqa: E731
    return f(partial), f(complete)


def load_dataset(root: Path, split: str, count: int, n_partial: int, n_complete: int,
                 rng: np.random.Generator):
    d = root if (root / "partial").is_dir() else root / split
    if not (d / "partial").is_dir() or not (d / "complete").is_dir():
        raise SystemExit(f"--data {root}: no {{partial,complete}} under {d}")
    pairs = []
    for cfile in sorted((d / "complete").glob("*/*.pcd")):
        vdir = d / "partial" / cfile.parent.name / cfile.stem
        views = sorted(vdir.glob("*.pcd")) if vdir.is_dir() else []
        if views:
            pairs.append((cfile, views))
    if not pairs:
        raise SystemExit(f"--data {root}: no complete/<cat>/<model>.pcd with partial views")
    chosen = rng.choice(len(pairs), size=count, replace=len(pairs) < count)
    parts, comps, names = [], [], []
    for j in chosen:
        cfile, views = pairs[j]
        view = views[rng.integers(len(views))]
        p, c = normalize(read_pcd(view), read_pcd(cfile))
        parts.append(resample(p, n_partial, rng))
        comps.append(resample(c, n_complete, rng))
        names.append(f"{cfile.parent.name}/{cfile.stem}/{view.name}")
    return np.stack(parts), np.stack(comps), names


def sphere_dataset(count: int, n_partial: int, n_complete: int, rng: np.random.Generator):
    """bench_model.rs's synthetic clouds: the unit sphere as ground truth, its upper half
    (``z → |z|``) with 1 % Gaussian noise as the partial; not normalised."""

    def on_sphere(n):
        p = rng.standard_normal((count, n, 3)).astype(np.float32)
        return p / np.linalg.norm(p, axis=-1, keepdims=True)

    gt = on_sphere(n_complete)
    cap = on_sphere(2 * n_partial)
    cap[..., 2] = np.abs(cap[..., 2])
    part = cap[:, :n_partial] + 0.01 * rng.standard_normal((count, n_partial, 3)).astype(np.float32)
    return part.astype(np.float32), gt, [f"sphere-{i}" for i in range(count)]


def random_dataset(count: int, n_partial: int, n_complete: int, rng: np.random.Generator):
    """Ellipsoid surfaces with noise; the partial a cap (one side) of a second sampling."""
    parts, comps = [], []
    for _ in range(count):
        radii = rng.uniform(0.5, 1.0, 3)

        def surface(n):
            u = rng.normal(size=(n, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            return u, u * radii + rng.normal(scale=0.005, size=(n, 3))

        _, complete = surface(n_complete)
        view = rng.normal(size=3)
        view /= np.linalg.norm(view)
        dirs, pts = surface(4 * n_partial)
        cap = pts[dirs @ view > 0.2]
        p, c = normalize(cap.astype(np.float32), complete.astype(np.float32))
        parts.append(resample(p, n_partial, rng))
        comps.append(c)
    return np.stack(parts), np.stack(comps), [f"random-{i}" for i in range(count)]


# --------------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------------


def autocast_ctx(precision: str):
    if precision == "bf16":
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return torch.autocast("cpu", enabled=False)


@dataclass
class Trainer:
    model: Twin
    opt: torch.optim.Optimizer
    partial: torch.Tensor
    gt: torch.Tensor
    precision: str
    alpha: float
    workers: int
    phases: dict = field(default_factory=dict)

    def step(self) -> float:
        t0 = time.perf_counter()
        self.opt.zero_grad(set_to_none=True)
        with torch.profiler.record_function("twin::forward"):
            with autocast_ctx(self.precision):
                out = self.model(self.partial)
        t1 = time.perf_counter()
        with torch.profiler.record_function("twin::loss"):
            loss = loss_fn(out, self.gt, self.alpha, self.workers)
        t2 = time.perf_counter()
        with torch.profiler.record_function("twin::backward"):
            loss.backward()
        t3 = time.perf_counter()
        with torch.profiler.record_function("twin::adam_step"):
            self.opt.step()
        t4 = time.perf_counter()
        for k, v in (("forward", t1 - t0), ("loss", t2 - t1), ("backward", t3 - t2),
                     ("adam", t4 - t3)):
            self.phases.setdefault(k, []).append(v)
        if not math.isfinite(loss.item()):
            raise RuntimeError(f"non-finite loss {loss.item()}")
        return t4 - t0


def cpu_busy_s() -> float | None:
    """CPU seconds all processes have been busy since boot (Linux /proc/stat), else None."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
    except OSError:
        return None
    v = [int(x) for x in fields]
    idle = v[3] + (v[4] if len(v) > 4 else 0)  # idle + iowait
    return (sum(v[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def own_cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def stats(times: list, batch: int | None = None) -> dict:
    """Median, p90 and min as bench_model.rs takes them: the sorted sample at
    ``round((n - 1)·q)`` (nearest rank, halves rounded up)."""
    a = np.sort(np.asarray(times) * 1e3)
    at = lambda q: float(a[int(math.floor((len(a) - 1) * q + 0.5))])  # noqa: E731
    out = {
        "n": len(times),
        "median_ms": at(0.5),
        "p90_ms": at(0.9),
        "min_ms": float(a[0]),
        "mean_ms": float(a.mean()),
    }
    if batch is not None:
        out["samples_per_s"] = batch / (out["median_ms"] / 1e3)
    return out


def summaries(meta: dict, results: list, cfg: Config) -> list:
    """One object per precision in the shape bench_model.rs prints."""
    out = []
    for p in dict.fromkeys(r["precision"] for r in results):
        by = {r["bench"]: r for r in results if r["precision"] == p}
        ms = lambda r: {"median": r["median_ms"], "p90": r["p90_ms"], "min": r["min_ms"]}  # noqa
        s = {"impl": "pytorch-eager-twin", "preset": meta["preset"], "precision": p,
             "threads": meta["threads"], "batch": meta["batch"], "data": meta["data"],
             "fine_points": cfg.fine_points, "parameters": meta["parameters"]}
        if "train" in by:
            s["train_step_ms"] = ms(by["train"])
            s["train_samples_per_s"] = by["train"]["samples_per_s"]
        if "infer1" in by:
            s["infer_1_ms"] = ms(by["infer1"])
        if "infer8" in by:
            s["infer_8_ms"] = ms(by["infer8"])
            s["infer_8_clouds_per_s"] = by["infer8"]["samples_per_s"]
        out.append(s)
    return out


def reuse_freed_memory() -> bool:
    """What ``gascn_core::memory::reuse_freed_memory`` does (bench_model.rs and the trainer call
    it): glibc ``M_MMAP_THRESHOLD`` and ``M_TRIM_THRESHOLD`` to 1 GiB, so the step's 10–40 MB
    temporaries are reused from the heap instead of mmap'ed, page-faulted and unmapped again
    every step. Returns whether glibc accepted both."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3
        return bool(libc.mallopt(m_mmap_threshold, 1 << 30)) and bool(
            libc.mallopt(m_trim_threshold, 1 << 30))
    except (OSError, AttributeError):
        return False


def make_optimizer(model: nn.Module, lr: float, impl: str):
    kw = {}
    if impl == "foreach":
        kw["foreach"] = True
    elif impl == "fused":
        kw["fused"] = True
    return torch.optim.Adam(model.parameters(), lr=lr, **kw)


def build_model(cfg, args) -> Twin:
    """A fresh twin (seeded default init), with ``--weights`` loaded when given."""
    torch.manual_seed(args.seed)
    model = Twin(cfg, args.kd_workers)
    if args.weights_sd is not None:
        model.load_state_dict(args.weights_sd, strict=True)
    return model


def bench_train(cfg, args, partial, gt, precision):
    model = build_model(cfg, args).train()
    opt = make_optimizer(model, args.lr, args.adam)
    tr = Trainer(model, opt, partial, gt, precision, args.alpha, args.kd_workers)
    for _ in range(args.warmup):
        tr.step()
    tr.phases = {}
    times = [tr.step() for _ in range(args.reps)]
    r = stats(times, partial.shape[0])
    r["phases_median_ms"] = {k: float(np.median(v) * 1e3) for k, v in tr.phases.items()}
    return r


def bench_infer(cfg, args, partial, precision, batch):
    model = build_model(cfg, args).eval()
    x = partial[:batch].contiguous()
    times = []
    with torch.inference_mode():
        for i in range(args.warmup + args.infer_reps):
            t0 = time.perf_counter()
            with autocast_ctx(precision):
                out = model(x)
            dt = time.perf_counter() - t0
            if i >= args.warmup:
                times.append(dt)
    assert out["fine"].shape == (batch, cfg.fine_points, 3)
    return stats(times, batch)


def profile_train(cfg, args, partial, gt, precision) -> list:
    from torch.profiler import ProfilerActivity, profile

    model = build_model(cfg, args).train()
    opt = make_optimizer(model, args.lr, args.adam)
    tr = Trainer(model, opt, partial, gt, precision, args.alpha, args.kd_workers)
    for _ in range(max(1, args.warmup)):
        tr.step()
    steps = args.profile_steps
    tr.phases = {}
    with profile(activities=[ProfilerActivity.CPU], record_shapes=args.profile_shapes) as prof:
        for _ in range(steps):
            tr.step()
    ka = prof.key_averages(group_by_input_shape=args.profile_shapes)
    total_self = sum(e.self_cpu_time_total for e in ka)
    rows = sorted(ka, key=lambda e: e.self_cpu_time_total, reverse=True)
    step_ms = float(np.median([sum(v) for v in zip(*tr.phases.values())]) * 1e3)
    print(f"\n== profile: preset {args.preset}, {precision}, training step, batch "
          f"{partial.shape[0]}, {steps} steps, {torch.get_num_threads()} threads "
          f"(median step under the profiler {step_ms:.1f} ms) ==")
    hdr = f"{'op':<58} {'self ms/step':>12} {'self %':>7} {'calls/step':>10} {'total ms/step':>13}"
    if args.profile_shapes:
        hdr += "  input shapes"
    print(hdr)
    out = []
    for e in rows[: args.top]:
        row = {
            "op": e.key,
            "self_ms_per_step": e.self_cpu_time_total / 1e3 / steps,
            "self_pct": 100.0 * e.self_cpu_time_total / total_self if total_self else 0.0,
            "calls_per_step": e.count / steps,
            "total_ms_per_step": e.cpu_time_total / 1e3 / steps,
        }
        if args.profile_shapes:
            row["input_shapes"] = str(e.input_shapes)
        out.append(row)
        line = (f"{e.key[:58]:<58} {row['self_ms_per_step']:12.2f} {row['self_pct']:6.1f}% "
                f"{row['calls_per_step']:10.1f} {row['total_ms_per_step']:13.2f}")
        if args.profile_shapes:
            line += "  " + row["input_shapes"][:120]
        print(line)
    if args.trace:
        path = Path(args.trace.replace("{precision}", precision))
        prof.export_chrome_trace(str(path))
        print(f"chrome trace: {path}")
    return out


# --------------------------------------------------------------------------------------------
# --check
# --------------------------------------------------------------------------------------------


def rust_model_info(cli: Path, preset: str):
    try:
        res = subprocess.run([str(cli), "model-info", "--preset", preset, "--json"],
                             capture_output=True, text=True, timeout=60, check=True)
        info = json.loads(res.stdout)
    except (OSError, subprocess.SubprocessError, json.JSONDecodeError) as exc:
        print(f"  (could not query {cli}: {exc}; using the built-in numbers)")
        return None
    return {
        "total": info["parameters"]["total"],
        "parts": info["parameters"]["parts"],
        "fine_points": info["fine_points"],
        "coarse_points": info["coarse_points"],
    }


def check(presets: list, args) -> int:
    failures = 0
    cli = Path(args.rust_cli) if args.rust_cli else REPO / "target/release/gascn-cli"
    for name in presets:
        cfg = PRESETS[name]
        torch.manual_seed(args.seed)
        model = Twin(cfg, args.kd_workers).eval()
        parts = breakdown(model, 2)
        total = sum(p.numel() for p in model.parameters() if p.requires_grad)
        want = RUST_COUNTS[name]
        live = rust_model_info(cli, name) if cli.exists() else None
        if live is not None and live != want:
            print(f"  note: {cli} reports different numbers from the built-in table; "
                  "comparing with the binary")
            want = live
        origin = f"from {cli}" if live else "built-in table"
        print(f"preset {name}: {cfg.encoder} encoder, {cfg.decoder} decoder, "
              f"{total:,} parameters (Rust: {want['total']:,}, {origin})")
        keys = sorted(set(parts) | set(want["parts"]))
        for k in keys:
            got, exp = parts.get(k), want["parts"].get(k)
            mark = "ok" if got == exp else "MISMATCH"
            failures += got != exp
            print(f"  {k:<20} {got if got is not None else '-':>10} "
                  f"{exp if exp is not None else '-':>10}  {mark}")
        if total != want["total"]:
            failures += 1
            print(f"  total MISMATCH: {total} vs {want['total']}")
        for precision in ("fp32", "bf16"):
            x = torch.from_numpy(random_dataset(2, args.points, 16, np.random.default_rng(0))[0])
            with torch.inference_mode(), autocast_ctx(precision):
                out = model(x)
            shapes = {k: list(v.shape) for k, v in out.items()}
            dtypes = sorted({str(v.dtype).replace("torch.", "") for v in out.values()})
            ok = (
                shapes["coarse"] == [2, want["coarse_points"], 3]
                and shapes["fine"] == [2, want["fine_points"], 3]
                and all(torch.isfinite(v).all().item() for v in out.values())
            )
            failures += not ok
            print(f"  outputs {precision} (batch 2 × {args.points} points): "
                  + ", ".join(f"{k} {v}" for k, v in shapes.items())
                  + f"  dtype {'/'.join(dtypes)}  {'ok' if ok else 'MISMATCH'}")
    print("check: " + ("all ok" if failures == 0 else f"{failures} mismatches"))
    return 1 if failures else 0


# --------------------------------------------------------------------------------------------
# --crosscheck: the same weights through the Rust binary and the twin
# --------------------------------------------------------------------------------------------

_ST_DTYPES = {"F32": "<f4", "F64": "<f8", "F16": "<f2"}


def load_gascn_checkpoint(path: Path):
    """(Config, state dict) of a gascn ``.safetensors`` checkpoint (read with numpy)."""
    raw = path.read_bytes()
    n = int.from_bytes(raw[:8], "little")
    header = json.loads(raw[8 : 8 + n])
    meta = header.pop("__metadata__", {})
    sd = {}
    for name, t in header.items():
        if t["dtype"] not in _ST_DTYPES:
            raise SystemExit(f"{path}: {name} has dtype {t['dtype']}, expected F32")
        lo, hi = t["data_offsets"]
        a = np.frombuffer(raw[8 + n + lo : 8 + n + hi], dtype=_ST_DTYPES[t["dtype"]])
        sd[name] = torch.from_numpy(a.reshape(t["shape"]).astype(np.float32))
    cfg_json = json.loads(meta["gascn.config"])
    fields = Config.__dataclass_fields__
    cfg = Config(**{k: tuple(v) if isinstance(v, list) else v
                    for k, v in cfg_json.items() if k in fields})
    return cfg, sd


def crosscheck(args) -> int:
    """Completes one normalised cloud with ``gascn-cli complete --raw`` and with the twin holding
    the same weights, in fp32 and bf16, the twin both mirroring the Rust op sequence (``leaky_relu``,
    ``split``) and in its idiomatic form (``leaky_relu``, ``concat``), and prints the largest
    coordinate differences. Exit 1 when the mirrored fp32 output differs by more than 1e-4."""
    global ACTIVATION, GLOBALS
    import tempfile

    cli = Path(args.rust_cli) if args.rust_cli else REPO / "target/release/gascn-cli"
    helptext = subprocess.run([str(cli), "complete", "--help"], capture_output=True,
                              text=True, timeout=60).stdout
    raw_flag = ["--raw"] if "--raw" in helptext else []
    cfg, sd = load_gascn_checkpoint(args.crosscheck)
    model = Twin(cfg, args.kd_workers).eval()
    model.load_state_dict(sd, strict=True)
    rng = np.random.default_rng(args.seed)
    if args.data:
        part, _, names = load_dataset(args.data, args.split, 1, args.points, 16, rng)
    else:
        part, _, names = random_dataset(1, args.points, 16, rng)
    # Re-normalise the resampled cloud, so that the CLI's own normalisation is the identity.
    p, _ = normalize(part[0], part[0])
    worst = 0.0
    saved = ACTIVATION, GLOBALS
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "partial.npy"
        np.save(src, p)
        for precision in ("fp32", "bf16"):
            fine_f, coarse_f = Path(tmp) / f"fine-{precision}.npy", Path(tmp) / f"c-{precision}.npy"
            subprocess.run([str(cli), "complete", str(src), "--model", str(args.crosscheck),
                            "--input-points", "0", "--device", "cpu", "--precision", precision,
                            "--threads", str(args.threads), "-o", str(fine_f),
                            "--coarse", str(coarse_f), *raw_flag],
                           check=True, capture_output=True, timeout=300)
            want_c, want_f = np.load(coarse_f), np.load(fine_f)
            for mode, (act, glob) in (("mirror", ("leaky_relu", "split")),
                                      ("idiomatic", ("leaky_relu", "concat"))):
                ACTIVATION, GLOBALS = act, glob
                with torch.inference_mode(), autocast_ctx(precision):
                    out = model(torch.from_numpy(p)[None])
                dc = float(np.abs(out["coarse"][0].numpy() - want_c).max())
                df = float(np.abs(out["fine"][0].numpy() - want_f).max())
                if precision == "fp32" and mode == "mirror":
                    worst = max(dc, df)
                print(f"crosscheck {precision} {mode:<9} (act {act}, globals {glob}; "
                      f"{names[0]}): max |twin - rust| coarse {dc:.3g}, fine {df:.3g}")
    ACTIVATION, GLOBALS = saved
    ok = worst <= 1e-4
    print("crosscheck: " + ("ok" if ok else f"mirrored fp32 differs by {worst:.3g}"))
    return 0 if ok else 1


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def main(argv=None) -> int:
    global ACTIVATION, GLOBALS, KNN_METHOD
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default=None,
                    help="cpu, paper or pcn (default cpu); for --check a comma list "
                         "(default all three)")
    ap.add_argument("--check", action="store_true",
                    help="print parameter counts and output shapes, compare with Rust, exit")
    ap.add_argument("--profile", action="store_true",
                    help="torch.profiler over a few training steps: top ops by self CPU time")
    ap.add_argument("--precision", default="fp32,bf16", help="comma list of fp32, bf16")
    ap.add_argument("--bench", default="train,infer1,infer8",
                    help="comma list of train, infer1, infer8")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--points", type=int, default=2048, help="partial points per cloud")
    ap.add_argument("--gt-points", type=int, default=16384, help="ground-truth points")
    ap.add_argument("--reps", type=int, default=10, help="timed training steps")
    ap.add_argument("--infer-reps", type=int, default=20, help="timed inference calls")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    ap.add_argument("--kd-workers", type=int, default=2, help="cKDTree.query workers")
    ap.add_argument("--knn", choices=["kdtree", "cdist"], default="kdtree",
                    help="how the kNN graphs are built (the loss always uses cKDTree)")
    ap.add_argument("--act", choices=["leaky_relu", "prelu"], default="leaky_relu",
                    help="LeakyReLU kernel: F.leaky_relu (what the Rust code calls), or PReLU "
                         "with a constant weight (what it called before session 16)")
    ap.add_argument("--globals", choices=["concat", "split"], default="concat",
                    help="[x ‖ global repeated per point] into a first layer: torch.cat of the "
                         "expanded globals, or Rust's split first layer (W_x·x + W_g·g)")
    ap.add_argument("--mirror", action="store_true",
                    help="mirror the Rust op sequence: --act leaky_relu --globals split "
                         "(bit-identical outputs)")
    ap.add_argument("--malloc", choices=["default", "reuse"], default="default",
                    help="glibc heap: as it comes (default), or reuse freed blocks like "
                         "gascn's memory::reuse_freed_memory (mmap and trim thresholds 1 GiB)")
    ap.add_argument("--adam", choices=["default", "foreach", "fused"], default="default",
                    help="torch.optim.Adam implementation (default: PyTorch's choice)")
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--alpha", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", type=Path, help="PCN-layout dataset directory (else synthetic)")
    ap.add_argument("--synthetic", choices=["sphere", "ellipsoid"], default="sphere",
                    help="without --data: bench_model.rs's sphere (default) or random "
                         "ellipsoids")
    ap.add_argument("--split", default="train")
    ap.add_argument("--weights", type=Path, metavar="CKPT",
                    help="start from the weights of a gascn .safetensors checkpoint (its "
                         "config replaces --preset's); default: seeded PyTorch init")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--top", type=int, default=15, help="--profile: rows to print")
    ap.add_argument("--profile-steps", type=int, default=3)
    ap.add_argument("--profile-shapes", action="store_true",
                    help="--profile: group by input shapes")
    ap.add_argument("--trace", help="--profile: chrome trace path ({precision} is replaced)")
    ap.add_argument("--crosscheck", type=Path, metavar="CKPT",
                    help="complete one cloud with gascn-cli and with the twin holding the "
                         "weights of this gascn .safetensors checkpoint; compare; exit")
    ap.add_argument("--rust-cli", help="gascn-cli binary for --check "
                                       "(default target/release/gascn-cli when present)")
    args = ap.parse_args(argv)

    if args.mirror:
        args.act, args.globals = "leaky_relu", "split"
    ACTIVATION = args.act
    GLOBALS = args.globals
    malloc_tuned = reuse_freed_memory() if args.malloc == "reuse" else False
    KNN_METHOD = args.knn
    torch.set_num_threads(args.threads)

    if args.crosscheck:
        return crosscheck(args)
    if args.check:
        names = args.preset.split(",") if args.preset else ["cpu", "paper", "pcn"]
        for n in names:
            if n not in PRESETS:
                ap.error(f"unknown preset {n!r}")
        return check(names, args)

    args.preset = args.preset or "cpu"
    if args.preset not in PRESETS:
        ap.error(f"unknown preset {args.preset!r}: cpu, paper or pcn")
    cfg = PRESETS[args.preset]
    args.weights_sd = None
    if args.weights:
        wcfg, args.weights_sd = load_gascn_checkpoint(args.weights)
        if wcfg != cfg:
            match = [n for n, c in PRESETS.items() if c == wcfg]
            print(f"note: {args.weights} is not preset {args.preset}; using its config"
                  + (f" (preset {match[0]})" if match else ""))
            args.preset = match[0] if match else "checkpoint"
            cfg = wcfg
    precisions = args.precision.split(",")
    benches = args.bench.split(",")
    for p in precisions:
        if p not in ("fp32", "bf16"):
            ap.error(f"unknown precision {p!r}")
    for b in benches:
        if b not in ("train", "infer1", "infer8"):
            ap.error(f"unknown bench {b!r}")

    rng = np.random.default_rng(args.seed)
    if args.data:
        part_np, gt_np, names = load_dataset(args.data, args.split, args.batch, args.points,
                                             args.gt_points, rng)
        source = f"{args.data} ({args.split}): " + ", ".join(names)
    elif args.synthetic == "sphere":
        part_np, gt_np, names = sphere_dataset(args.batch, args.points, args.gt_points, rng)
        source = "synthetic sphere (upper half as partial, as bench_model.rs)"
    else:
        part_np, gt_np, names = random_dataset(args.batch, args.points, args.gt_points, rng)
        source = "random ellipsoids (a cap as partial, normalised)"
    partial = torch.from_numpy(np.ascontiguousarray(part_np))
    gt = torch.from_numpy(np.ascontiguousarray(gt_np))

    meta = {
        "preset": args.preset,
        "parameters": sum(p.numel() for p in Twin(cfg).parameters()),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "kd_workers": args.kd_workers,
        "knn": args.knn,
        "activation": args.act,
        "globals": args.globals,
        "malloc": args.malloc + (" (accepted)" if malloc_tuned else ""),
        "adam": args.adam,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "cpu": platform.processor() or platform.machine(),
        "loadavg_before": os.getloadavg(),
        "batch": args.batch,
        "points": args.points,
        "gt_points": args.gt_points,
        "warmup": args.warmup,
        "data": source,
        "weights": str(args.weights) if args.weights else "seeded PyTorch init",
    }
    print(f"twin: preset {args.preset} ({meta['parameters']:,} parameters), torch "
          f"{torch.__version__}, {meta['threads']} threads, {meta['cpu_capability']}, "
          f"knn {args.knn}, act {args.act}, globals {args.globals}, malloc {args.malloc}, weights {meta['weights']}, data: {source[:80]}")

    busy0, own0, wall0 = cpu_busy_s(), own_cpu_s(), time.perf_counter()
    results = []
    profiles = {}
    if args.profile:
        for p in precisions:
            profiles[p] = profile_train(cfg, args, partial, gt, p)
    else:
        for p in precisions:
            for b in benches:
                if b == "train":
                    r = bench_train(cfg, args, partial, gt, p)
                else:
                    r = bench_infer(cfg, args, partial, p, 1 if b == "infer1" else args.batch)
                r.update({"bench": b, "precision": p,
                          "batch": args.batch if b != "infer1" else 1})
                results.append(r)
                extra = ""
                if "phases_median_ms" in r:
                    extra = "  (" + ", ".join(
                        f"{k} {v:.1f}" for k, v in r["phases_median_ms"].items()) + ")"
                print(f"  {b:<7} {p}: median {r['median_ms']:.1f} ms{extra}", flush=True)

        print(f"\n{'bench':<8} {'prec':<5} {'batch':>5} {'n':>4} {'median ms':>10} "
              f"{'p90 ms':>9} {'min ms':>9} {'samples/s':>10}")
        for r in results:
            print(f"{r['bench']:<8} {r['precision']:<5} {r['batch']:>5} {r['n']:>4} "
                  f"{r['median_ms']:10.1f} {r['p90_ms']:9.1f} {r['min_ms']:9.1f} "
                  f"{r['samples_per_s']:10.2f}")
        if any("phases_median_ms" in r for r in results):
            print("\ntraining step phases (median ms): "
                  + "; ".join(f"{r['precision']}: " + ", ".join(
                      f"{k} {v:.1f}" for k, v in r["phases_median_ms"].items())
                      for r in results if "phases_median_ms" in r))

    meta["loadavg_after"] = os.getloadavg()
    busy1, own1, wall1 = cpu_busy_s(), own_cpu_s(), time.perf_counter()
    meta["wall_s"] = wall1 - wall0
    meta["own_cpu_s"] = own1 - own0
    if busy0 is not None and busy1 is not None:
        # CPU time other processes used while this ran: a contamination gauge (should be ~0).
        meta["foreign_cpu_s"] = max(0.0, (busy1 - busy0) - (own1 - own0))
        share = meta["foreign_cpu_s"] / (meta["wall_s"] * (os.cpu_count() or 1))
        print(f"\nCPU: {meta['wall_s']:.1f} s wall, this process {meta['own_cpu_s']:.1f} s, "
              f"other processes {meta['foreign_cpu_s']:.1f} s ({100 * share:.1f} % of the "
              f"machine){'  WARNING: timings contaminated' if share > 0.05 else ''}")
    if args.json:
        doc = {"meta": meta, "results": results, "summary": summaries(meta, results, cfg)}
        if profiles:
            doc["profile"] = profiles
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
