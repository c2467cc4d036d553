//! Triangle meshes: the [`TriMesh`] type, mesh files (OBJ, PLY with faces, OFF, STL) and
//! area-weighted surface sampling — the source of every ground-truth cloud and of the virtual
//! depth camera's renders.
//!
//! # Files
//!
//! [`read_mesh`] picks the reader from the extension ([`MeshFormat::from_path`]);
//! [`read_mesh_as`] forces one; [`read_mesh_bytes`] reads from memory (tests, fuzzing).
//! [`write_mesh`] / [`write_mesh_as`] write atomically (through [`crate::io::write_atomic`]).
//!
//! | format | reads | writes |
//! | --- | --- | --- |
//! | OBJ (`.obj`) | `v` and `f` lines via `tobj`: polygons, negative (relative) indices, `v/vt/vn` face tokens, any number of objects/groups (merged into one mesh; vertices renumbered in order of use, unused ones dropped); texture coordinates, normals, vertex colours and materials ignored | `v x y z` and `f a b c` text |
//! | PLY (`.ply`) | ASCII, binary little- and big-endian; a `vertex` element with scalar `x`, `y`, `z` (any numeric type; other properties skipped) and a `face` element with a list `vertex_indices` or `vertex_index` (any integer types); other elements skipped | binary little-endian, `float x, y, z`, `list uchar int vertex_indices` |
//! | OFF (`.off`) | ASCII `OFF` and its `C`/`N`/`ST` variants (extra per-vertex values and per-face colours skipped), `#` comments | `OFF` text |
//! | STL (`.stl`) | ASCII and binary via `stl_io` (identical corners merged into shared vertices) | binary, with face normals |
//!
//! Every reader fan-triangulates polygons, drops faces with fewer than three corners and
//! degenerate (zero-area) triangles ([`TriMesh::drop_degenerate`]), and fails with
//! [`Error::Format`] naming the file (and the line for text formats where it can) for truncated
//! data, counts larger than the file, out-of-range indices, malformed numbers, NaN/infinite
//! vertices and meshes left without a triangle. Header counts are checked against the bytes or
//! lines present before anything is allocated from them.
//!
//! # Sampling
//!
//! [`sample_surface`] draws points uniformly by area, with each point's face normal;
//! [`DEFAULT_SAMPLES`] is PCN's ground-truth size.
//!
//! ```
//! use gascn_core::mesh::{read_mesh, sample_surface, write_mesh, TriMesh};
//!
//! // A unit square in the z = 0 plane, as two triangles.
//! let square = TriMesh::new(
//!     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
//!     vec![[0, 1, 2], [0, 2, 3]],
//! )?;
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("square.ply");
//! write_mesh(&path, &square)?;
//! let back = read_mesh(&path)?;
//! assert_eq!(back, square);
//!
//! let cloud = sample_surface(&back, 1000, 42)?;
//! assert_eq!(cloud.len(), 1000);
//! assert!(cloud.points.iter().all(|p| p[2] == 0.0));
//! assert_eq!(cloud.normals.as_ref().map(|n| n[0]), Some([0.0, 0.0, 1.0]));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::path::Path;

use crate::cloud::{bounds, validate_finite, Point3};
use crate::error::{Error, Result};

mod obj;
mod off;
mod ply;
mod sample;
mod stl;

pub use sample::{sample_surface, DEFAULT_SAMPLES};

/// A mesh file format, chosen by extension or named explicitly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeshFormat {
    /// Wavefront OBJ (`.obj`), text.
    Obj,
    /// Stanford PLY (`.ply`) with a `face` element: ASCII or binary.
    Ply,
    /// Object File Format (`.off`), text.
    Off,
    /// Stereolithography (`.stl`): ASCII or binary.
    Stl,
}

impl MeshFormat {
    /// The format a path's extension names, case-insensitively: `.obj`, `.ply`, `.off`, `.stl`.
    ///
    /// # Errors
    /// [`Error::Unsupported`] naming the file when the extension is missing or unknown.
    ///
    /// ```
    /// use gascn_core::mesh::MeshFormat;
    /// use std::path::Path;
    ///
    /// assert_eq!(MeshFormat::from_path(Path::new("can.PLY")).unwrap(), MeshFormat::Ply);
    /// assert!(MeshFormat::from_path(Path::new("can.pcd")).is_err());
    /// ```
    pub fn from_path(path: &Path) -> Result<MeshFormat> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        let expected = "expected .obj, .ply, .off or .stl";
        match ext.as_deref() {
            Some("obj") => Ok(MeshFormat::Obj),
            Some("ply") => Ok(MeshFormat::Ply),
            Some("off") => Ok(MeshFormat::Off),
            Some("stl") => Ok(MeshFormat::Stl),
            Some(other) => Err(Error::Unsupported {
                path: path.to_owned(),
                what: format!("mesh file extension `.{other}` ({expected})"),
            }),
            None => Err(Error::Unsupported {
                path: path.to_owned(),
                what: format!("a mesh file without an extension ({expected})"),
            }),
        }
    }

    /// The format's lower-case name, which is also its extension: `obj`, `ply`, `off`, `stl`.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            MeshFormat::Obj => "obj",
            MeshFormat::Ply => "ply",
            MeshFormat::Off => "off",
            MeshFormat::Stl => "stl",
        }
    }

    /// The name used in [`Error::Format`] messages (`"OBJ"`, ...).
    fn label(self) -> &'static str {
        match self {
            MeshFormat::Obj => "OBJ",
            MeshFormat::Ply => "PLY",
            MeshFormat::Off => "OFF",
            MeshFormat::Stl => "STL",
        }
    }
}

impl std::fmt::Display for MeshFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Reads a triangle mesh, choosing the reader from the extension (see
/// [`MeshFormat::from_path`]). Polygons are fan-triangulated and degenerate triangles dropped.
///
/// # Errors
/// [`Error::Unsupported`] for an unknown extension; [`Error::Io`] when the file cannot be read;
/// [`Error::Format`] (naming the file and the problem) when its content is not a usable mesh,
/// including a mesh with no triangle left.
pub fn read_mesh(path: impl AsRef<Path>) -> Result<TriMesh> {
    let path = path.as_ref();
    read_mesh_as(path, MeshFormat::from_path(path)?)
}

/// Reads a triangle mesh in `format`, whatever the extension.
///
/// # Errors
/// As [`read_mesh`].
pub fn read_mesh_as(path: impl AsRef<Path>, format: MeshFormat) -> Result<TriMesh> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    read_mesh_bytes(&bytes, format, path)
}

/// Reads a triangle mesh from the bytes of a file in `format`; `name` is used only in error
/// messages.
///
/// # Errors
/// As [`read_mesh`], without the I/O.
pub fn read_mesh_bytes(bytes: &[u8], format: MeshFormat, name: &Path) -> Result<TriMesh> {
    let raw = match format {
        MeshFormat::Obj => obj::read(bytes, name)?,
        MeshFormat::Ply => ply::read(bytes, name)?,
        MeshFormat::Off => off::read(bytes, name)?,
        MeshFormat::Stl => stl::read(bytes, name)?,
    };
    finish(raw, format, name)
}

/// Writes `mesh` in the format its extension names (see [`MeshFormat::from_path`]), atomically.
///
/// # Errors
/// [`Error::Unsupported`] for an unknown extension; see [`write_mesh_as`].
pub fn write_mesh(path: impl AsRef<Path>, mesh: &TriMesh) -> Result<()> {
    let path = path.as_ref();
    write_mesh_as(path, mesh, MeshFormat::from_path(path)?)
}

/// Writes `mesh` in `format` (see the [module docs](self) for what each writes), atomically:
/// on any error the target is left as it was.
///
/// # Errors
/// [`Error::InvalidArgument`] when the mesh has no triangles, an index out of range or more
/// vertices than the format can index; [`Error::NonFinite`] for a NaN/infinite vertex;
/// [`Error::Io`] when the OS refuses the write.
pub fn write_mesh_as(path: impl AsRef<Path>, mesh: &TriMesh, format: MeshFormat) -> Result<()> {
    let path = path.as_ref();
    mesh.validate()?;
    if mesh.is_empty() {
        return Err(Error::invalid(
            "mesh",
            format!("no triangles to write to {}", path.display()),
        ));
    }
    crate::io::write_atomic(path, |w| match format {
        MeshFormat::Obj => obj::write(w, mesh, path),
        MeshFormat::Ply => ply::write(w, mesh, path),
        MeshFormat::Off => off::write(w, mesh, path),
        MeshFormat::Stl => stl::write(w, mesh, path),
    })
}

/// What a reader hands over before the checks every format shares: vertices (f32, possibly
/// non-finite) and triangles whose indices the reader has already checked against
/// `vertices.len()`.
struct RawMesh {
    vertices: Vec<Point3>,
    triangles: Vec<[u32; 3]>,
    /// For text formats, the 1-based line of each vertex, so a NaN can be reported where it is.
    vertex_lines: Option<Vec<usize>>,
}

/// The checks and clean-up every reader shares: finite vertices, valid indices, degenerate
/// triangles dropped, at least one triangle left.
fn finish(raw: RawMesh, format: MeshFormat, path: &Path) -> Result<TriMesh> {
    let fmt = format.label();
    if let Some(i) = raw
        .vertices
        .iter()
        .position(|v| !v.iter().all(|c| c.is_finite()))
    {
        let at = match raw.vertex_lines.as_ref().and_then(|l| l.get(i)) {
            Some(line) => format!("line {line}: "),
            None => String::new(),
        };
        return Err(Error::format(
            path,
            fmt,
            format!(
                "{at}vertex {i} has a non-finite coordinate {:?} (NaN or infinite, or too large \
                 for 32-bit floats)",
                raw.vertices[i]
            ),
        ));
    }
    let declared = raw.triangles.len();
    // The readers check indices as they decode; this is the backstop that keeps `TriMesh`'s
    // invariant whatever a reader missed, reported as a format error rather than an argument one.
    let mut mesh = TriMesh::new(raw.vertices, raw.triangles)
        .map_err(|e| Error::format(path, fmt, e.to_string()))?;
    mesh.drop_degenerate();
    if mesh.is_empty() {
        let why = if declared == 0 {
            "the file has no faces".to_owned()
        } else {
            format!("all {declared} triangles are degenerate (zero area)")
        };
        return Err(Error::format(
            path,
            fmt,
            format!("the mesh has no triangles: {why}"),
        ));
    }
    Ok(mesh)
}

/// Fan-triangulates the polygon `corners` (`[c0, c1, c2]`, `[c0, c2, c3]`, ...), appending to
/// `out`. Fewer than three corners add nothing: such a face has no area.
fn fan_triangulate(corners: &[u32], out: &mut Vec<[u32; 3]>) {
    if let Some((&first, rest)) = corners.split_first() {
        for pair in rest.windows(2) {
            out.push([first, pair[0], pair[1]]);
        }
    }
}

/// An indexed triangle mesh.
///
/// Invariants, kept by [`TriMesh::new`] and every reader: every index in `triangles` is
/// `< vertices.len()` and every vertex is finite. Degenerate (zero-area) triangles may exist
/// until [`TriMesh::drop_degenerate`] removes them; readers call it.
///
/// Units are whatever the source used (metres for YCB scans). Winding is counter-clockwise seen
/// from outside where the source is consistent; nothing here depends on it (face normals used
/// for sampling and for the camera's grazing-angle test are sign-agnostic where it matters).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TriMesh {
    /// Vertex positions, `[V, 3]`.
    pub vertices: Vec<Point3>,
    /// Triangles as vertex indices, `[F, 3]`.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// A mesh from vertices and triangles; fails when an index is out of range or a vertex
    /// is not finite.
    pub fn new(vertices: Vec<Point3>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        let mesh = TriMesh {
            vertices,
            triangles,
        };
        mesh.validate()?;
        Ok(mesh)
    }

    /// Checks the type's invariant (the fields are public, so a mesh built by hand may break
    /// it): every index in range, every vertex finite. Writers and [`sample_surface`] call it.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a NaN/infinite vertex; [`Error::InvalidArgument`]
    /// (`triangles`) for an index past the vertices.
    pub fn validate(&self) -> Result<()> {
        validate_finite(&self.vertices, "mesh vertices")?;
        let n = self.vertices.len();
        if let Some((i, t)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&v| v as usize >= n))
        {
            return Err(Error::invalid(
                "triangles",
                format!("triangle {i} {t:?} indexes past the {n} vertices"),
            ));
        }
        Ok(())
    }

    /// Number of triangles.
    #[must_use]
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// Whether the mesh has no triangles.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The three corners of triangle `i`.
    ///
    /// # Panics
    /// When `i >= self.len()` (the indices inside are valid by the type's invariant).
    #[must_use]
    pub fn corners(&self, i: usize) -> [Point3; 3] {
        let [a, b, c] = self.triangles[i];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Cross product `(b - a) × (c - a)` of triangle `i`, in f64: its direction is the face
    /// normal (right-hand rule on the winding), its length twice the area.
    #[must_use]
    pub fn face_cross(&self, i: usize) -> [f64; 3] {
        let [a, b, c] = self.corners(i);
        let u = [0, 1, 2].map(|d| f64::from(b[d]) - f64::from(a[d]));
        let v = [0, 1, 2].map(|d| f64::from(c[d]) - f64::from(a[d]));
        [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ]
    }

    /// Area of triangle `i` (square units of the vertices).
    #[must_use]
    pub fn face_area(&self, i: usize) -> f64 {
        let c = self.face_cross(i);
        0.5 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()
    }

    /// Unit normal of triangle `i` (right-hand rule on its winding); `[0, 0, 0]` when the
    /// triangle is degenerate.
    #[must_use]
    pub fn face_normal(&self, i: usize) -> Point3 {
        let c = self.face_cross(i);
        let len = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        if len > 0.0 && len.is_finite() {
            c.map(|x| (x / len) as f32)
        } else {
            [0.0; 3]
        }
    }

    /// Total surface area (square units of the vertices).
    #[must_use]
    pub fn area(&self) -> f64 {
        (0..self.len()).map(|i| self.face_area(i)).sum()
    }

    /// Axis-aligned bounds of the vertices, `None` for a mesh without vertices.
    #[must_use]
    pub fn bounds(&self) -> Option<(Point3, Point3)> {
        bounds(&self.vertices)
    }

    /// Removes triangles with zero area (repeated indices or collinear corners, tested in f64)
    /// and returns how many were removed.
    pub fn drop_degenerate(&mut self) -> usize {
        let before = self.triangles.len();
        let keep: Vec<bool> = (0..before)
            .map(|i| {
                let [a, b, c] = self.triangles[i];
                a != b && b != c && a != c && self.face_area(i) > 0.0
            })
            .collect();
        let mut it = keep.iter();
        self.triangles.retain(|_| *it.next().unwrap_or(&false));
        before - self.triangles.len()
    }

    /// Appends `other`'s vertices and triangles (re-indexed), e.g. to build an object from parts.
    pub fn append(&mut self, other: &TriMesh) {
        let offset = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|v| v + offset)));
    }

    /// Applies `f` to every vertex (any affine map: scale, rotate, translate).
    pub fn map_vertices(&mut self, f: impl Fn(Point3) -> Point3) {
        for v in &mut self.vertices {
            *v = f(*v);
        }
    }

    /// Reverses the winding of every triangle (flips face normals).
    pub fn flip(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }
}

#[cfg(test)]
mod tests;
