//! Wavefront OBJ through `tobj`: positions and faces only.
//!
//! The text is first reduced to what a surface needs — `v` lines cut to their position (and
//! `w`), `vt`/`vn`/`vp` and material lines blanked, line numbers kept — and then handed to
//! `tobj` (triangulating, single index, points and lines ignored). The reduction is not an
//! optimisation: `tobj` computes texture/normal offsets from face tokens without overflow checks
//! (`f 1/0/1` with texture coordinates present overflows), fails a whole file where only some
//! vertices carry colours, and would ask for the material libraries a file names. `tobj`'s
//! errors carry no position, so the line is found afterwards by [`locate`].

use std::io::Write;
use std::path::Path;

use super::{RawMesh, TriMesh};
use crate::error::{Error, Result};

const FORMAT: &str = "OBJ";

fn format_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::format(path, FORMAT, problem)
}

/// The reduced text (see the module docs), with as many lines as the input.
fn reduce(bytes: &[u8]) -> String {
    // Comments and names may be in any encoding; a mangled character elsewhere surfaces as a
    // parse error at its line.
    let text = String::from_utf8_lossy(bytes);
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let mut toks = line.split_ascii_whitespace();
        match toks.next() {
            Some("v") => {
                let rest: Vec<&str> = toks.collect();
                // `x y z` or `x y z w` go through; `x y z r g b` loses its colour.
                let keep = if rest.len() == 4 {
                    4
                } else {
                    rest.len().min(3)
                };
                out.push('v');
                for t in &rest[..keep] {
                    out.push(' ');
                    out.push_str(t);
                }
            }
            Some("f" | "o" | "g") => out.push_str(line),
            // Texture coordinates, normals, parameter-space vertices, materials, smoothing
            // groups, lines, points, comments: nothing a triangle surface is made of.
            _ => {}
        }
        out.push('\n');
    }
    out
}

/// Reads an OBJ mesh, merging every object and group into one mesh.
pub(super) fn read(bytes: &[u8], path: &Path) -> Result<RawMesh> {
    let text = reduce(bytes);
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _) = tobj::load_obj_buf(&mut text.as_bytes(), &options, |_| {
        // Unreachable: `reduce` removed every `mtllib` line.
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| {
        let at = locate(&text, &e).map_or_else(String::new, |n| format!("line {n}: "));
        format_err(path, format!("{at}{e}"))
    })?;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for model in &models {
        let mesh = &model.mesh;
        let offset = vertices.len();
        if offset + mesh.positions.len() / 3 > u32::MAX as usize {
            return Err(Error::Unsupported {
                path: path.to_owned(),
                what: "more than 2^32 - 1 vertices".to_owned(),
            });
        }
        vertices.extend(mesh.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
        let n = vertices.len();
        for t in mesh.indices.chunks_exact(3) {
            let t = [t[0], t[1], t[2]].map(|i| i as usize + offset);
            // `tobj` resolved the indices; this keeps a bug there from becoming a panic here.
            if t.iter().any(|&i| i >= n) {
                return Err(format_err(path, "a face index is out of range"));
            }
            triangles.push(t.map(|i| i as u32));
        }
    }
    if let Some(i) = vertices
        .iter()
        .position(|v| !v.iter().all(|c| c.is_finite()))
    {
        // `tobj` renumbers vertices in order of use: find the line of the first bad one.
        let at = first_non_finite_line(&text).map_or_else(String::new, |n| format!("line {n}: "));
        return Err(format_err(
            path,
            format!("{at}a vertex has a non-finite coordinate {:?}", vertices[i]),
        ));
    }
    Ok(RawMesh {
        vertices,
        triangles,
        vertex_lines: None,
    })
}

/// The 1-based line of the first `v` line with a non-finite coordinate (after `w` division).
fn first_non_finite_line(text: &str) -> Option<usize> {
    text.lines().enumerate().find_map(|(i, line)| {
        let rest = line.strip_prefix("v ")?;
        let nums: Vec<f32> = rest
            .split_ascii_whitespace()
            .filter_map(|t| t.parse().ok())
            .collect();
        let w = nums.get(3).copied().unwrap_or(1.0);
        nums.iter()
            .take(3)
            .any(|c| !(c / w).is_finite())
            .then_some(i + 1)
    })
}

/// Finds the line a `tobj` error is about, by re-checking the lines it concerns.
fn locate(text: &str, e: &tobj::LoadError) -> Option<usize> {
    use tobj::LoadError as E;
    let total: usize = text.lines().filter(|l| l.starts_with("v ")).count();
    let mut seen = 0usize;
    for (i, line) in text.lines().enumerate() {
        let mut toks = line.split_ascii_whitespace();
        let head = toks.next();
        let bad = match (head, e) {
            (Some("v"), E::PositionParseError | E::ScalingByZeroError) => {
                seen += 1;
                let nums: Vec<Option<f32>> = toks.map(|t| t.parse().ok()).collect();
                nums.len() < 3
                    || nums.iter().any(Option::is_none)
                    || nums.get(3) == Some(&Some(0.0))
            }
            (Some("v"), _) => {
                seen += 1;
                false
            }
            (Some("f"), E::FaceParseError) => toks.any(|t| !face_token_ok(t, seen)),
            (Some("f"), E::FaceVertexOutOfBounds | E::InvalidPolygon) => {
                let idx: Vec<Option<usize>> = toks.map(|t| index_of(t, seen)).collect();
                idx.len() < 3 || idx.iter().any(|v| v.is_none_or(|v| v >= total))
            }
            _ => false,
        };
        if bad {
            return Some(i + 1);
        }
    }
    None
}

/// The 0-based vertex a face token (`v`, `v/vt`, `v//vn`, `v/vt/vn`) names, resolving a
/// negative index against the `seen` vertices before it; `None` when it is malformed or 0.
fn index_of(tok: &str, seen: usize) -> Option<usize> {
    let v: isize = tok.split('/').next()?.parse().ok()?;
    match v {
        0 => None,
        v if v > 0 => Some(v as usize - 1),
        v => seen.checked_sub(v.unsigned_abs()),
    }
}

/// Whether a face token has OBJ's shape: `v`, `v/vt`, `v//vn` or `v/vt/vn`, with integer
/// parts and a valid vertex index (so `1/2/3/4` or `1/x` are caught, not only a bad `v`).
fn face_token_ok(tok: &str, seen: usize) -> bool {
    let parts: Vec<&str> = tok.split('/').collect();
    parts.len() <= 3
        && index_of(tok, seen).is_some()
        && parts[1..]
            .iter()
            .all(|p| p.is_empty() || p.parse::<isize>().is_ok())
}

/// Writes `mesh` (validated by the caller) as OBJ text (1-based indices).
pub(super) fn write(w: &mut impl Write, mesh: &TriMesh, path: &Path) -> Result<()> {
    let io = |e| Error::io(path, e);
    writeln!(w, "# written by gascn").map_err(io)?;
    // `{}` on f32 prints the shortest text that parses back to the same value.
    for [x, y, z] in &mesh.vertices {
        writeln!(w, "v {x} {y} {z}").map_err(io)?;
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| u64::from(i) + 1);
        writeln!(w, "f {a} {b} {c}").map_err(io)?;
    }
    Ok(())
}
