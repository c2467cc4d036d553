//! PLY meshes: a `vertex` element with `x`, `y`, `z` and a `face` element with a list of
//! corner indices, in any of the three encodings.
//!
//! The header is parsed by the point-cloud reader's parser (`io/ply.rs`), which already refuses
//! counts that overflow and keeps every property's type; the records are decoded here, one
//! property at a time, so that lists (the faces) and skipped elements of any layout are handled
//! the same way in ASCII and binary. Before any element is read, the counts the header declares
//! are checked against the bytes (binary) or lines (ASCII) present, so no allocation follows an
//! unchecked number.

use std::io::Write;
use std::ops::Range;
use std::path::Path;

use super::{fan_triangulate, RawMesh, TriMesh};
use crate::error::{Error, Result};
use crate::io::ply::{parse_header, Element, Kind};
use crate::io::{clip, count_lines, show_line, split_line, PlyEncoding};

const FORMAT: &str = "PLY";

/// The face list property names in use: `vertex_indices` (the PLY paper, most tools) and
/// `vertex_index` (older exporters).
const FACE_LISTS: [&str; 2] = ["vertex_indices", "vertex_index"];

fn format_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::format(path, FORMAT, problem)
}

/// One decoded record: every property's values, flattened; `spans[p]` is property `p`'s range.
#[derive(Default)]
struct Record {
    values: Vec<f64>,
    spans: Vec<Range<usize>>,
}

impl Record {
    fn clear(&mut self) {
        self.values.clear();
        self.spans.clear();
    }

    fn get(&self, prop: usize) -> &[f64] {
        self.spans
            .get(prop)
            .and_then(|r| self.values.get(r.clone()))
            .unwrap_or(&[])
    }
}

/// Decodes records one after another from the payload.
trait Records {
    /// Decodes record `index` of element `e` into `rec`.
    fn read(&mut self, e: &Element, index: usize, rec: &mut Record) -> Result<()>;

    /// Steps over all records of `e` (an element the mesh does not use).
    fn skip(&mut self, e: &Element) -> Result<()>;
}

/// Binary payload, either byte order.
struct Binary<'a> {
    data: &'a [u8],
    pos: usize,
    big_endian: bool,
    path: &'a Path,
}

impl<'a> Binary<'a> {
    /// The next `n` bytes of record `index` of `e`, or a "truncated" error.
    fn take(&mut self, n: usize, e: &Element, index: usize) -> Result<&'a [u8]> {
        let data = self.data;
        let end = self.pos.checked_add(n).filter(|&end| end <= data.len());
        let Some(end) = end else {
            return Err(format_err(
                self.path,
                format!(
                    "truncated: `{}` element {index} of {} runs past the end of the data \
                     (byte {} of {})",
                    e.name,
                    e.count,
                    self.pos,
                    data.len()
                ),
            ));
        };
        let bytes = &data[self.pos..end];
        self.pos = end;
        Ok(bytes)
    }
}

impl Records for Binary<'_> {
    fn read(&mut self, e: &Element, index: usize, rec: &mut Record) -> Result<()> {
        rec.clear();
        let be = self.big_endian;
        for p in &e.props {
            let start = rec.values.len();
            match p.kind {
                Kind::Scalar(s) => {
                    let b = self.take(s.size(), e, index)?;
                    rec.values.push(s.decode(b, be));
                }
                Kind::List { count, item } => {
                    let n = count.decode(self.take(count.size(), e, index)?, be);
                    if n < 0.0 {
                        return Err(format_err(
                            self.path,
                            format!(
                                "`{}` element {index}: list `{}` has a negative length {n}",
                                e.name, p.name
                            ),
                        ));
                    }
                    // `take` checks the list against the bytes left before anything is pushed.
                    let len = (n as usize).saturating_mul(item.size());
                    let b = self.take(len, e, index)?;
                    rec.values
                        .extend(b.chunks_exact(item.size()).map(|c| item.decode(c, be)));
                }
            }
            rec.spans.push(start..rec.values.len());
        }
        Ok(())
    }

    fn skip(&mut self, e: &Element) -> Result<()> {
        if let Some(size) = e.fixed_size() {
            // Also covers an element without properties (size 0), whatever its count.
            let len = e.count.saturating_mul(size);
            self.take(len, e, 0)?;
            return Ok(());
        }
        // Each record takes at least one byte (a list's count), so this ends within
        // `data.len()` records whatever the count claims.
        let mut rec = Record::default();
        for i in 0..e.count {
            self.read(e, i, &mut rec)?;
        }
        Ok(())
    }
}

/// ASCII payload: one record per line.
struct Text<'a> {
    rest: &'a [u8],
    line_no: usize,
    path: &'a Path,
}

impl Text<'_> {
    fn err(&self, problem: impl std::fmt::Display) -> Error {
        format_err(self.path, format!("line {}: {problem}", self.line_no))
    }
}

fn parse_number(tok: &str) -> Option<f64> {
    tok.parse::<f64>().ok()
}

impl Records for Text<'_> {
    fn read(&mut self, e: &Element, index: usize, rec: &mut Record) -> Result<()> {
        rec.clear();
        if self.rest.is_empty() {
            return Err(format_err(
                self.path,
                format!(
                    "truncated: the data ends before `{}` element {index} of {}",
                    e.name, e.count
                ),
            ));
        }
        let (line, rest) = split_line(self.rest);
        self.rest = rest;
        self.line_no += 1;
        let text = std::str::from_utf8(line)
            .map_err(|_| self.err(format!("not text: {}", show_line(line))))?;
        let mut toks = text.split_ascii_whitespace();
        for p in &e.props {
            let start = rec.values.len();
            let mut next = |what: &str| -> Result<f64> {
                let tok = toks.next().ok_or_else(|| {
                    self.err(format!(
                        "`{}` element {index}: missing {what} (the line has too few values)",
                        e.name
                    ))
                })?;
                parse_number(tok)
                    .ok_or_else(|| self.err(format!("`{}` is not a number", clip(tok, 40))))
            };
            match p.kind {
                Kind::Scalar(_) => {
                    let v = next(&format!("property `{}`", p.name))?;
                    rec.values.push(v);
                }
                Kind::List { .. } => {
                    let n = next(&format!("the length of list `{}`", p.name))?;
                    if !(n >= 0.0 && n.fract() == 0.0) {
                        return Err(self.err(format!(
                            "list `{}` has length {n}, not a non-negative integer",
                            p.name
                        )));
                    }
                    // Each value must be on the line, so this loop is bounded by its length.
                    for _ in 0..n as usize {
                        let v = next(&format!("a value of list `{}`", p.name))?;
                        rec.values.push(v);
                    }
                }
            }
            rec.spans.push(start..rec.values.len());
        }
        if let Some(extra) = toks.next() {
            return Err(self.err(format!(
                "`{}` element {index} has more values than its properties (`{}`)",
                e.name,
                clip(extra, 40)
            )));
        }
        Ok(())
    }

    fn skip(&mut self, e: &Element) -> Result<()> {
        // Checked up front: the lines are there. Skipped records are not parsed.
        for i in 0..e.count {
            if self.rest.is_empty() {
                return Err(format_err(
                    self.path,
                    format!("truncated: the data ends in `{}` element {i}", e.name),
                ));
            }
            self.rest = split_line(self.rest).1;
            self.line_no += 1;
        }
        Ok(())
    }
}

/// Which properties of which elements the mesh is made of.
struct Layout {
    vertex: usize,
    face: usize,
    /// Property indices of `x`, `y`, `z` in the vertex element.
    xyz: [usize; 3],
    /// Property index of the corner list in the face element.
    corners: usize,
}

impl Layout {
    fn new(elements: &[Element], path: &Path) -> Result<Layout> {
        let find = |name: &str| elements.iter().position(|e| e.name == name);
        let vertex = find("vertex")
            .ok_or_else(|| format_err(path, "the header declares no `vertex` element"))?;
        let face = find("face").ok_or_else(|| {
            format_err(
                path,
                "the header declares no `face` element (a point cloud, not a mesh?)",
            )
        })?;
        let v = &elements[vertex];
        let mut xyz = [0; 3];
        for (slot, name) in xyz.iter_mut().zip(["x", "y", "z"]) {
            match v.props.iter().position(|p| p.name == name) {
                Some(i) if matches!(v.props[i].kind, Kind::Scalar(_)) => *slot = i,
                Some(_) => {
                    return Err(format_err(
                        path,
                        format!("vertex property `{name}` is a list, not a number"),
                    ))
                }
                None => {
                    return Err(format_err(
                        path,
                        format!("the vertex element has no `{name}` property"),
                    ))
                }
            }
        }
        let f = &elements[face];
        let corners = f
            .props
            .iter()
            .position(|p| FACE_LISTS.contains(&p.name.as_str()))
            .ok_or_else(|| {
                format_err(
                    path,
                    "the face element has no `vertex_indices` (or `vertex_index`) property",
                )
            })?;
        match f.props[corners].kind {
            Kind::List { item, .. } if !item.is_float() => {}
            Kind::List { .. } => {
                return Err(format_err(
                    path,
                    format!(
                        "face property `{}` holds floats, not integer indices",
                        f.props[corners].name
                    ),
                ))
            }
            Kind::Scalar(_) => {
                return Err(format_err(
                    path,
                    format!("face property `{}` is not a list", f.props[corners].name),
                ))
            }
        }
        Ok(Layout {
            vertex,
            face,
            xyz,
            corners,
        })
    }
}

/// Checks that the elements up to the last one the mesh needs can be present in the payload:
/// each binary record takes at least `min_size` bytes, each ASCII record a line.
fn check_counts(elements: &[Element], data: &[u8], ascii: bool, path: &Path) -> Result<()> {
    if ascii {
        let lines = count_lines(data);
        let need = elements
            .iter()
            .try_fold(0usize, |acc, e| acc.checked_add(e.count));
        if need.is_none_or(|n| n > lines) {
            return Err(format_err(
                path,
                format!(
                    "truncated: the header declares {} records ({}), but only {lines} lines of \
                     data follow",
                    need.map_or_else(|| "too many".to_owned(), |n| n.to_string()),
                    describe(elements)
                ),
            ));
        }
        return Ok(());
    }
    let need = elements.iter().try_fold(0usize, |acc, e| {
        e.count
            .checked_mul(e.min_size())
            .and_then(|n| acc.checked_add(n))
    });
    if need.is_none_or(|n| n > data.len()) {
        return Err(format_err(
            path,
            format!(
                "truncated: the header declares {}, which take at least {} bytes, but only {} \
                 bytes of data follow",
                describe(elements),
                need.map_or_else(|| "more than 2^64".to_owned(), |n| n.to_string()),
                data.len()
            ),
        ));
    }
    Ok(())
}

fn describe(elements: &[Element]) -> String {
    let parts: Vec<String> = elements
        .iter()
        .map(|e| format!("{} `{}`", e.count, e.name))
        .collect();
    clip(&parts.join(", "), 160)
}

/// Reads a PLY mesh.
pub(super) fn read(bytes: &[u8], path: &Path) -> Result<RawMesh> {
    let header = parse_header(bytes, path)?;
    let layout = Layout::new(&header.elements, path)?;
    let data = &bytes[header.data_start..];
    let last = layout.vertex.max(layout.face);
    let needed = &header.elements[..=last];
    let ascii = header.encoding == PlyEncoding::Ascii;
    check_counts(needed, data, ascii, path)?;
    let n_vertices = header.elements[layout.vertex].count;
    if n_vertices > u32::MAX as usize {
        return Err(Error::Unsupported {
            path: path.to_owned(),
            what: format!("{n_vertices} vertices (at most 2^32 - 1)"),
        });
    }
    match header.encoding {
        PlyEncoding::Ascii => read_elements(
            needed,
            &layout,
            Text {
                rest: data,
                line_no: header_lines(&bytes[..header.data_start]),
                path,
            },
            path,
        ),
        PlyEncoding::BinaryLittleEndian | PlyEncoding::BinaryBigEndian => read_elements(
            needed,
            &layout,
            Binary {
                data,
                pos: 0,
                big_endian: header.encoding == PlyEncoding::BinaryBigEndian,
                path,
            },
            path,
        ),
    }
}

/// The number of lines the header takes, so ASCII errors give the line of the file.
fn header_lines(header: &[u8]) -> usize {
    header.iter().filter(|&&b| b == b'\n').count()
}

fn read_elements(
    elements: &[Element],
    layout: &Layout,
    mut records: impl Records,
    path: &Path,
) -> Result<RawMesh> {
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    let n_vertices = elements[layout.vertex].count;
    for (i, e) in elements.iter().enumerate() {
        if i == layout.vertex {
            vertices = read_vertices(e, layout, &mut records)?;
        } else if i == layout.face {
            triangles = read_faces(e, layout, n_vertices, &mut records, path)?;
        } else {
            records.skip(e)?;
        }
    }
    Ok(RawMesh {
        vertices,
        triangles,
        vertex_lines: None,
    })
}

fn read_vertices(
    e: &Element,
    layout: &Layout,
    records: &mut impl Records,
) -> Result<Vec<[f32; 3]>> {
    // `check_counts` bounded `e.count` by the bytes or lines present.
    let mut vertices = Vec::with_capacity(e.count);
    let mut rec = Record::default();
    for i in 0..e.count {
        records.read(e, i, &mut rec)?;
        let c = layout
            .xyz
            .map(|p| rec.get(p).first().copied().unwrap_or(f64::NAN) as f32);
        vertices.push(c);
    }
    Ok(vertices)
}

fn read_faces(
    e: &Element,
    layout: &Layout,
    n_vertices: usize,
    records: &mut impl Records,
    path: &Path,
) -> Result<Vec<[u32; 3]>> {
    let mut triangles = Vec::with_capacity(e.count);
    let mut rec = Record::default();
    let mut corners = Vec::new();
    for i in 0..e.count {
        records.read(e, i, &mut rec)?;
        corners.clear();
        for &v in rec.get(layout.corners) {
            // `n_vertices` fits a u32 (checked in `read`), so any index below it does.
            if !(v >= 0.0 && v < n_vertices as f64) {
                return Err(format_err(
                    path,
                    format!(
                        "face {i}: vertex index {v} is out of range (the file has {n_vertices} \
                         vertices)"
                    ),
                ));
            }
            corners.push(v as u32);
        }
        fan_triangulate(&corners, &mut triangles);
    }
    Ok(triangles)
}

/// Writes `mesh` (validated by the caller) as binary little-endian PLY.
pub(super) fn write(w: &mut impl Write, mesh: &TriMesh, path: &Path) -> Result<()> {
    if mesh.vertices.len() > i32::MAX as usize {
        return Err(Error::invalid(
            "mesh",
            format!(
                "{} vertices cannot be indexed by PLY `int` indices",
                mesh.vertices.len()
            ),
        ));
    }
    let io = |e| Error::io(path, e);
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by gascn\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nelement face {}\n\
         property list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    w.write_all(header.as_bytes()).map_err(io)?;
    for v in &mesh.vertices {
        for c in v {
            w.write_all(&c.to_le_bytes()).map_err(io)?;
        }
    }
    for t in &mesh.triangles {
        w.write_all(&[3]).map_err(io)?;
        for &i in t {
            // In range of i32: checked above against the vertex count.
            w.write_all(&(i as i32).to_le_bytes()).map_err(io)?;
        }
    }
    Ok(())
}
