//! STL, ASCII and binary, through `stl_io`.
//!
//! `stl_io` reads triangle by triangle and never reserves memory from the binary header's
//! triangle count, so a count that lies ends in an "unexpected end of file" error rather than
//! an allocation; it merges corners with identical coordinates into shared vertices.

use std::borrow::Cow;
use std::io::{Cursor, Write};
use std::path::Path;

use super::{RawMesh, TriMesh};
use crate::error::{Error, Result};
use crate::io::clip;

const FORMAT: &str = "STL";

/// Size of a binary STL header (80 bytes of free text and a `u32` triangle count).
const BINARY_HEADER: usize = 84;
/// Size of one binary STL triangle record.
const BINARY_TRIANGLE: usize = 50;

fn format_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::format(path, FORMAT, problem)
}

/// Whether `bytes` has exactly the length a binary STL with its header's triangle count has.
fn is_exact_binary(bytes: &[u8]) -> bool {
    let Some(count) = bytes.get(80..84) else {
        return false;
    };
    let count = u32::from_le_bytes([count[0], count[1], count[2], count[3]]) as usize;
    count
        .checked_mul(BINARY_TRIANGLE)
        .and_then(|n| n.checked_add(BINARY_HEADER))
        == Some(bytes.len())
}

/// Reads an STL mesh.
pub(super) fn read(bytes: &[u8], path: &Path) -> Result<RawMesh> {
    if bytes.is_empty() {
        return Err(format_err(path, "the file is empty"));
    }
    // `stl_io` takes any file starting with `solid ` for ASCII, but some exporters write that
    // into a binary header too. A file whose length matches its binary triangle count exactly is
    // binary: hide the word from the probe (the 80 header bytes are free text, never read).
    let bytes: Cow<'_, [u8]> = if bytes.starts_with(b"solid") && is_exact_binary(bytes) {
        let mut owned = bytes.to_vec();
        owned[..5].copy_from_slice(b"SOLID");
        Cow::Owned(owned)
    } else {
        Cow::Borrowed(bytes)
    };
    let ascii = bytes.starts_with(b"solid ");
    let mut cursor = Cursor::new(bytes.as_ref());
    let mesh = stl_io::read_stl(&mut cursor).map_err(|e| {
        let kind = if ascii { "ASCII" } else { "binary" };
        let what = if e.kind() == std::io::ErrorKind::UnexpectedEof {
            "truncated: the data ends before the last triangle".to_owned()
        } else {
            clip(&e.to_string().replace(['\n', '\t'], " "), 200)
        };
        format_err(path, format!("{kind} STL: {what}"))
    })?;
    // `stl_io` numbers vertices by first appearance, so each index is below `vertices.len()`.
    if mesh.vertices.len() > u32::MAX as usize {
        return Err(Error::Unsupported {
            path: path.to_owned(),
            what: format!("{} vertices (at most 2^32 - 1)", mesh.vertices.len()),
        });
    }
    let vertices = mesh.vertices.iter().map(|v| v.0).collect();
    let triangles = mesh
        .faces
        .iter()
        .map(|f| f.vertices.map(|i| i as u32))
        .collect();
    Ok(RawMesh {
        vertices,
        triangles,
        vertex_lines: None,
    })
}

/// Writes `mesh` (validated by the caller) as binary STL with face normals.
pub(super) fn write(w: &mut impl Write, mesh: &TriMesh, path: &Path) -> Result<()> {
    if mesh.len() > u32::MAX as usize {
        return Err(Error::invalid(
            "mesh",
            format!("{} triangles do not fit binary STL's count", mesh.len()),
        ));
    }
    let triangles = (0..mesh.len()).map(|i| stl_io::Triangle {
        normal: stl_io::Normal::new(mesh.face_normal(i)),
        vertices: mesh.corners(i).map(stl_io::Vertex::new),
    });
    // `write_stl` wants an exact-size iterator: a range mapped is one.
    stl_io::write_stl(w, triangles).map_err(|e| Error::io(path, e))
}
