//! Triangle meshes: the [`TriMesh`] type, mesh files (OBJ, PLY with faces, OFF, STL) and
//! area-weighted surface sampling — the source of every ground-truth cloud and of the virtual
//! depth camera's renders.

use crate::cloud::{bounds, validate_finite, Point3};
use crate::error::{Error, Result};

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
        validate_finite(&vertices, "mesh vertices")?;
        let n = vertices.len();
        if let Some((i, t)) = triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&v| v as usize >= n))
        {
            return Err(Error::invalid(
                "triangles",
                format!("triangle {i} {t:?} indexes past the {n} vertices"),
            ));
        }
        Ok(TriMesh {
            vertices,
            triangles,
        })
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
