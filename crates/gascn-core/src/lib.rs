//! # gascn-core
//!
//! The engine of gascn, an implementation of GASCN (Graph Attention Shape Completion Network,
//! Huang, Yang, Platt, 3DV): from a partial point cloud to a complete, dense surface with a
//! normal per point.
//!
//! This crate holds everything a Rust robotics stack needs, with no CLI or Python concerns:
//!
//! - [`complete`]: [`Completer`] — a partial scan in, a dense completed cloud with normals out,
//!   in the scan's units and frame, with the bundled default model or any checkpoint.
//! - [`registration`]: point-to-point and point-to-plane ICP, and the paper's §6.3 study.
//! - [`eval`]: per-category CD-L1 / CD-L2 / F-score tables over a dataset split.
//! - [`knn`]: exact k-nearest-neighbour graphs (the paper's §3.1.1 graph build, with self-loops)
//!   and cross-cloud nearest-point queries, on kd-trees (`kiddo`) in parallel (`rayon`), plus a
//!   device path on libtorch tensors.
//! - [`chamfer`]: exact Chamfer distance (CD-L1, CD-L2) and F-score, the metrics every
//!   completion benchmark reports.
//! - [`grid`]: the adaptive-grid densification of §3.2.3 (meshgrid, σ-scaling, Rodrigues
//!   rotation of z onto the normal, translation) as a SIMD kernel and as tch ops.
//! - [`model`]: the network (GAT encoder, adaptive-grid decoder, PCN ablations), its presets
//!   and self-describing safetensors checkpoints.
//! - [`io`]: point-cloud files (PLY, PCD, NPY, XYZ) with typed errors that name the file.
//! - [`cloud`]: the [`PointCloud`] type and input validation.
//! - [`train`]: the training loop (Adam, atomic checkpoints, exact resume, JSONL log) and its
//!   objective (Eq. 16–17 Chamfer loss, α schedule).
//! - [`data`], [`camera`], [`mesh`], [`shapes`]: training data — PCN-layout datasets, a virtual
//!   depth camera with a sensor model, mesh files and sampling, procedural shapes.
//! - [`render`]: point-splat PNG pictures.
//! - [`memory`]: the heap settings that keep libtorch's large CPU temporaries cheap.
//!
//! Units: functions take whatever unit the caller's points are in (metres for scans); the
//! model works in a normalized frame. Shapes are written `[N, 3]` for one cloud.

#![warn(missing_docs)]

pub mod camera;
pub mod chamfer;
pub mod cloud;
pub mod complete;
pub mod data;
pub mod device;
pub mod error;
pub mod eval;
pub mod grid;
pub mod io;
pub mod knn;
pub mod memory;
pub mod mesh;
pub mod model;
pub mod registration;
pub mod render;
pub mod seed;
pub mod shapes;
mod shim;
pub mod subsample;
mod test_hook;
pub mod train;

pub use cloud::{Coords, Point3, Point3d, PointCloud};
pub use complete::{Completer, CompleterOptions, Completion};
pub use error::{Error, Result};
pub use mesh::TriMesh;

/// The README's Rust examples, compiled as doctests so they cannot drift from the API.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;
