//! Stanford PLY: ASCII, binary little-endian and binary big-endian.
//!
//! The header is parsed here, not by `ply-rs`, because everything after it is sized by the
//! header's numbers and `ply-rs` trusts them: its grammar `unwrap()`s an element count that
//! overflows `u64`, and it loops `count` times even for an element without properties (a tiny
//! file claiming 10^12 elements spins until memory runs out). Our own header pass checks every
//! count against the bytes or lines actually present before any payload is read.
//!
//! Binary vertices are then decoded straight from the bytes using that layout: `ply-rs` builds
//! a map of `String` keys per vertex, about 20 ms for a 16k-vertex scan with normals and
//! colours, where the layout-driven decode takes under 1 ms. ASCII payloads are parsed by `ply-rs`
//! (through [`PropertyAccess`] into a fixed struct, not a map), and writing uses its `Writer`.
//! Elements after `vertex` (faces, edges) are never read: a mesh reads as its vertices. The mesh
//! reader (`crate::mesh`) reuses this header parser and reads the faces itself.

use std::io::Write;
use std::path::Path;

use ply_rs::parser::Parser;
use ply_rs::ply::{
    Addable, ElementDef, Encoding, Property, PropertyAccess, PropertyDef, PropertyType, ScalarType,
};
use ply_rs::writer::Writer;

use super::scalar::Scalar;
use super::{clip, show_line, split_line, PlyEncoding};
use crate::cloud::{Point3, Point3d, PointCloud};
use crate::error::{Error, Result};

const FORMAT: &str = "PLY";

impl Scalar {
    /// The type a header names, under its classic or sized name (`uchar` = `uint8`).
    fn from_name(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn to_ply_rs(self) -> ScalarType {
        match self {
            Scalar::I8 => ScalarType::Char,
            Scalar::U8 => ScalarType::UChar,
            Scalar::I16 => ScalarType::Short,
            Scalar::U16 => ScalarType::UShort,
            Scalar::I32 => ScalarType::Int,
            Scalar::U32 => ScalarType::UInt,
            Scalar::F32 => ScalarType::Float,
            Scalar::F64 => ScalarType::Double,
            // `from_name` is the only way a PLY header yields a Scalar, and it never yields
            // these: PLY has no 64-bit integer types.
            Scalar::I64 | Scalar::U64 => unreachable!("no 64-bit integers in PLY"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
pub(crate) struct Prop {
    pub(crate) name: String,
    pub(crate) kind: Kind,
}

#[derive(Debug, Clone)]
pub(crate) struct Element {
    pub(crate) name: String,
    pub(crate) count: usize,
    pub(crate) props: Vec<Prop>,
}

impl Element {
    /// Bytes one record takes when it has no lists; `None` otherwise.
    pub(crate) fn fixed_size(&self) -> Option<usize> {
        self.props.iter().try_fold(0usize, |acc, p| match p.kind {
            Kind::Scalar(s) => Some(acc + s.size()),
            Kind::List { .. } => None,
        })
    }

    /// The fewest bytes one record can take (every list empty).
    pub(crate) fn min_size(&self) -> usize {
        self.props
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => s.size(),
                Kind::List { count, .. } => count.size(),
            })
            .sum()
    }

    fn to_ply_rs(&self) -> ElementDef {
        let mut def = ElementDef::new(self.name.clone());
        def.count = self.count;
        for p in &self.props {
            let data_type = match p.kind {
                Kind::Scalar(s) => PropertyType::Scalar(s.to_ply_rs()),
                Kind::List { count, item } => {
                    PropertyType::List(count.to_ply_rs(), item.to_ply_rs())
                }
            };
            def.properties
                .add(PropertyDef::new(p.name.clone(), data_type));
        }
        def
    }
}

pub(crate) struct Header {
    pub(crate) encoding: PlyEncoding,
    pub(crate) elements: Vec<Element>,
    /// Byte offset of the payload.
    pub(crate) data_start: usize,
}

fn format_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::format(path, FORMAT, problem)
}

/// Parses a decimal count from a header, refusing what does not fit a `usize`.
fn parse_count(tok: &str, path: &Path, line_no: usize) -> Result<usize> {
    if tok.is_empty() || !tok.bytes().all(|b| b.is_ascii_digit()) {
        return Err(format_err(
            path,
            format!(
                "header line {line_no}: element count `{}` is not a non-negative integer",
                clip(tok, 40)
            ),
        ));
    }
    tok.parse::<usize>().map_err(|_| {
        format_err(
            path,
            format!(
                "header line {line_no}: element count `{}` is too large",
                clip(tok, 40)
            ),
        )
    })
}

/// Parses the header (shared with the mesh reader, `mesh/ply.rs`).
pub(crate) fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
    let (first, mut rest) = split_line(bytes);
    if first.trim_ascii_end() != b"ply" {
        return Err(format_err(
            path,
            "missing the `ply` magic line: not a PLY file",
        ));
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut line_no = 1;
    loop {
        if rest.is_empty() {
            return Err(format_err(path, "the header has no `end_header` line"));
        }
        let (line, next) = split_line(rest);
        rest = next;
        line_no += 1;
        // Comments are free text in whatever encoding the writer used: skip them unread.
        let keyword = line.trim_ascii_start();
        if [&b"comment"[..], b"obj_info"].iter().any(|k| {
            keyword
                .strip_prefix(*k)
                .is_some_and(|r| r.first().is_none_or(u8::is_ascii_whitespace))
        }) {
            continue;
        }
        let text = std::str::from_utf8(line).map_err(|_| {
            format_err(
                path,
                format!("header line {line_no} is not text: {}", show_line(line)),
            )
        })?;
        let mut toks = text.split_ascii_whitespace();
        let bad = |what: &str| {
            format_err(
                path,
                format!("header line {line_no}: {what}: `{}`", clip(text, 80)),
            )
        };
        match toks.next() {
            None => {}
            Some("format") => {
                let enc = match toks.next() {
                    Some("ascii") => PlyEncoding::Ascii,
                    Some("binary_little_endian") => PlyEncoding::BinaryLittleEndian,
                    Some("binary_big_endian") => PlyEncoding::BinaryBigEndian,
                    Some(other) => {
                        return Err(Error::Unsupported {
                            path: path.to_owned(),
                            what: format!("PLY encoding `{}`", clip(other, 40)),
                        })
                    }
                    None => return Err(bad("`format` without an encoding")),
                };
                if toks.next().is_none() {
                    return Err(bad("`format` without a version"));
                }
                if encoding.replace(enc).is_some() {
                    return Err(bad("a second `format` line"));
                }
            }
            Some("element") => {
                let (Some(name), Some(count), None) = (toks.next(), toks.next(), toks.next())
                else {
                    return Err(bad("expected `element NAME COUNT`"));
                };
                if elements.iter().any(|e| e.name == name) {
                    return Err(bad("a second element of the same name"));
                }
                let count = parse_count(count, path, line_no)?;
                elements.push(Element {
                    name: name.to_owned(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let toks: Vec<&str> = toks.collect();
                let ty = |name: &str| {
                    Scalar::from_name(name).ok_or_else(|| Error::Unsupported {
                        path: path.to_owned(),
                        what: format!(
                            "PLY property type `{}` (header line {line_no})",
                            clip(name, 40)
                        ),
                    })
                };
                let (kind, name) =
                    match toks.as_slice() {
                        ["list", count, item, name] => {
                            let count = ty(count)?;
                            if count.is_float() {
                                return Err(bad("a list's count must have an integer type"));
                            }
                            (
                                Kind::List {
                                    count,
                                    item: ty(item)?,
                                },
                                *name,
                            )
                        }
                        [t, name] => (Kind::Scalar(ty(t)?), *name),
                        _ => return Err(bad(
                            "expected `property TYPE NAME` or `property list COUNT_TYPE TYPE NAME`",
                        )),
                    };
                let Some(element) = elements.last_mut() else {
                    return Err(bad("a property before any element"));
                };
                if element.props.iter().any(|p| p.name == name) {
                    return Err(bad("a second property of the same name"));
                }
                element.props.push(Prop {
                    name: name.to_owned(),
                    kind,
                });
            }
            Some("end_header") => break,
            Some(_) => return Err(bad("unknown header keyword")),
        }
    }
    let encoding = encoding.ok_or_else(|| format_err(path, "the header has no `format` line"))?;
    Ok(Header {
        encoding,
        elements,
        data_start: bytes.len() - rest.len(),
    })
}

/// The attributes gascn reads from a vertex, as slots in a `[f64; 9]`.
const ROLES: [&str; 9] = ["x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"];

/// Where each role sits in the vertex element: the property index and its type.
struct Layout {
    slots: [Option<(usize, Scalar)>; 9],
    normals: bool,
    colors: bool,
}

impl Layout {
    fn new(vertex: &Element, path: &Path) -> Result<Layout> {
        let mut slots = [None; 9];
        for (slot, role) in slots.iter_mut().zip(ROLES) {
            if let Some(i) = vertex.props.iter().position(|p| p.name == role) {
                match vertex.props[i].kind {
                    Kind::Scalar(s) => *slot = Some((i, s)),
                    Kind::List { .. } if role.len() == 1 => {
                        return Err(format_err(
                            path,
                            format!("vertex property `{role}` is a list, not a number"),
                        ));
                    }
                    // A list-valued normal or colour is not ours to interpret: skip it.
                    Kind::List { .. } => {}
                }
            }
        }
        let missing: Vec<&str> = (0..3)
            .filter(|&r| slots[r].is_none())
            .map(|r| ROLES[r])
            .collect();
        if !missing.is_empty() {
            let have: Vec<&str> = vertex.props.iter().map(|p| p.name.as_str()).collect();
            return Err(format_err(
                path,
                format!(
                    "the vertex element has no {} propert{} (it has: {})",
                    missing
                        .iter()
                        .map(|m| format!("`{m}`"))
                        .collect::<Vec<_>>()
                        .join(", "),
                    if missing.len() == 1 { "y" } else { "ies" },
                    if have.is_empty() {
                        "none".to_owned()
                    } else {
                        clip(&have.join(", "), 120)
                    },
                ),
            ));
        }
        let normals = slots[3..6].iter().all(Option::is_some);
        let colors = slots[6..9].iter().all(Option::is_some);
        Ok(Layout {
            slots,
            normals,
            colors,
        })
    }

    /// The role of each property of the vertex element (`None`: skipped).
    fn roles(&self, n_props: usize) -> Vec<Option<usize>> {
        let mut roles = vec![None; n_props];
        for (role, slot) in self.slots.iter().enumerate() {
            let wanted = match role {
                0..3 => true,
                3..6 => self.normals,
                _ => self.colors,
            };
            if let (true, Some((i, _))) = (wanted, slot) {
                roles[*i] = Some(role);
            }
        }
        roles
    }
}

/// Turns a stored colour channel into 0..=255: integers are clamped, floats are taken as
/// 0..1 and scaled.
fn color_channel(v: f64, ty: Scalar) -> u8 {
    let v = if ty.is_float() {
        (v * 255.0).round()
    } else {
        v
    };
    // `as` saturates (and maps NaN to 0), which is the clamp we want.
    v.clamp(0.0, 255.0) as u8
}

/// Accumulates vertices as they are decoded.
struct Sink {
    cloud: PointCloud,
    color_types: [Scalar; 3],
    /// The exact positions, when x, y or z is stored as `double`.
    exact: Option<Vec<Point3d>>,
}

impl Sink {
    fn new(layout: &Layout, capacity: usize) -> Sink {
        let ty = |r: usize| layout.slots[r].map_or(Scalar::U8, |(_, t)| t);
        let double = (0..3).any(|r| ty(r) == Scalar::F64);
        Sink {
            cloud: PointCloud::with_capacity(capacity, layout.normals, layout.colors),
            color_types: [ty(6), ty(7), ty(8)],
            exact: double.then(|| Vec::with_capacity(capacity)),
        }
    }

    fn push(&mut self, v: &[f64; 9]) {
        if let Some(exact) = &mut self.exact {
            exact.push([v[0], v[1], v[2]]);
        }
        self.cloud
            .points
            .push([v[0] as f32, v[1] as f32, v[2] as f32]);
        if let Some(n) = &mut self.cloud.normals {
            n.push([v[3] as f32, v[4] as f32, v[5] as f32]);
        }
        if let Some(c) = &mut self.cloud.colors {
            let t = self.color_types;
            c.push([
                color_channel(v[6], t[0]),
                color_channel(v[7], t[1]),
                color_channel(v[8], t[2]),
            ]);
        }
    }

    fn finish(mut self) -> PointCloud {
        self.cloud.points_f64 = self.exact;
        self.cloud
    }
}

/// Reads a PLY file's vertices.
pub(crate) fn read(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    let header = parse_header(bytes, path)?;
    let Some(vi) = header.elements.iter().position(|e| e.name == "vertex") else {
        return Err(format_err(path, "the header declares no `vertex` element"));
    };
    let vertex = &header.elements[vi];
    let layout = Layout::new(vertex, path)?;
    if vertex.count == 0 {
        return Err(Error::EmptyCloud {
            what: path.display().to_string(),
        });
    }
    let data = &bytes[header.data_start..];
    let before = &header.elements[..vi];
    match header.encoding {
        PlyEncoding::Ascii => read_ascii(data, before, vertex, &layout, path),
        PlyEncoding::BinaryLittleEndian => read_binary(data, before, vertex, &layout, false, path),
        PlyEncoding::BinaryBigEndian => read_binary(data, before, vertex, &layout, true, path),
    }
}

fn truncated(path: &Path, element: &Element, len: usize) -> Error {
    format_err(
        path,
        format!(
            "truncated: the header declares {} `{}` elements, but the {len} bytes after the header \
             end before they do",
            element.count, element.name
        ),
    )
}

/// Reads the integer count of a list at `pos`; returns it and the position after it.
fn list_len(data: &[u8], pos: usize, ty: Scalar, be: bool) -> Option<(usize, usize)> {
    let end = pos.checked_add(ty.size())?;
    let v = ty.decode(data.get(pos..end)?, be);
    // A negative count is malformed; an integer type never exceeds u32 here.
    (v >= 0.0).then_some((v as usize, end))
}

/// Walks one record starting at `pos`, calling `visit(prop_index, type, bytes)` for each scalar
/// property; returns the position after the record, or `None` where the data ends first.
fn walk_record(
    data: &[u8],
    mut pos: usize,
    props: &[Prop],
    be: bool,
    mut visit: impl FnMut(usize, Scalar, &[u8]),
) -> Option<usize> {
    for (i, p) in props.iter().enumerate() {
        match p.kind {
            Kind::Scalar(s) => {
                let end = pos.checked_add(s.size())?;
                visit(i, s, data.get(pos..end)?);
                pos = end;
            }
            Kind::List { count, item } => {
                let (n, after) = list_len(data, pos, count, be)?;
                pos = after.checked_add(n.checked_mul(item.size())?)?;
                if pos > data.len() {
                    return None;
                }
            }
        }
    }
    Some(pos)
}

fn read_binary(
    data: &[u8],
    before: &[Element],
    vertex: &Element,
    layout: &Layout,
    be: bool,
    path: &Path,
) -> Result<PointCloud> {
    let mut pos = 0usize;
    for e in before {
        pos = match e.fixed_size() {
            Some(size) => e
                .count
                .checked_mul(size)
                .and_then(|n| pos.checked_add(n))
                .filter(|&end| end <= data.len())
                .ok_or_else(|| truncated(path, e, data.len()))?,
            None => {
                // Each record takes at least one byte (its first list's count), so this loop
                // ends within `data.len()` iterations whatever the count claims.
                let mut p = pos;
                for _ in 0..e.count {
                    p = walk_record(data, p, &e.props, be, |_, _, _| {})
                        .ok_or_else(|| truncated(path, e, data.len()))?;
                }
                p
            }
        };
    }
    let remaining = data.len() - pos;
    let min = vertex.min_size();
    let need = vertex.count.checked_mul(min);
    if need.is_none_or(|need| need > remaining) {
        return Err(format_err(
            path,
            format!(
                "truncated: the header declares {} vertices of {}{min} bytes, but only {remaining} bytes \
                 of vertex data follow",
                vertex.count,
                if vertex.fixed_size().is_some() { "" } else { "at least " },
            ),
        ));
    }
    let roles = layout.roles(vertex.props.len());
    let mut sink = Sink::new(layout, vertex.count);
    let mut v = [0f64; 9];
    if let Some(size) = vertex.fixed_size() {
        // The common case (scans, meshes): fixed-size records, decoded at precomputed offsets.
        let mut fields = Vec::new(); // (offset in the record, type, role)
        let mut offset = 0;
        for (p, role) in vertex.props.iter().zip(&roles) {
            if let (Kind::Scalar(s), Some(r)) = (p.kind, role) {
                fields.push((offset, s, *r));
            }
            if let Kind::Scalar(s) = p.kind {
                offset += s.size();
            }
        }
        // Checked above: count × size bytes are there.
        for record in data[pos..].chunks_exact(size).take(vertex.count) {
            for &(at, s, r) in &fields {
                v[r] = s.decode(&record[at..at + s.size()], be);
            }
            sink.push(&v);
        }
        return Ok(sink.finish());
    }
    for _ in 0..vertex.count {
        pos = walk_record(data, pos, &vertex.props, be, |i, s, b| {
            if let Some(r) = roles[i] {
                v[r] = s.decode(b, be);
            }
        })
        .ok_or_else(|| truncated(path, vertex, data.len()))?;
        sink.push(&v);
    }
    Ok(sink.finish())
}

/// An element `ply-rs` parses and we drop (elements before `vertex`).
struct Ignored;

impl PropertyAccess for Ignored {
    fn new() -> Self {
        Ignored
    }
}

/// One ASCII vertex as `ply-rs` hands its properties over.
struct AsciiVertex {
    v: [f64; 9],
}

impl PropertyAccess for AsciiVertex {
    fn new() -> Self {
        AsciiVertex { v: [0.0; 9] }
    }

    fn set_property(&mut self, name: String, property: Property) {
        let Some(role) = ROLES.iter().position(|r| *r == name) else {
            return;
        };
        self.v[role] = match property {
            Property::Char(x) => f64::from(x),
            Property::UChar(x) => f64::from(x),
            Property::Short(x) => f64::from(x),
            Property::UShort(x) => f64::from(x),
            Property::Int(x) => f64::from(x),
            Property::UInt(x) => f64::from(x),
            Property::Float(x) => f64::from(x),
            Property::Double(x) => x,
            _ => return,
        };
    }
}

fn ply_rs_err(path: &Path, element: &str, e: &std::io::Error) -> Error {
    let msg = if e.kind() == std::io::ErrorKind::InvalidData {
        "the data is not valid text".to_owned()
    } else {
        e.to_string().replace(['\n', '\t'], " ")
    };
    format_err(path, format!("in element `{element}`: {}", clip(&msg, 240)))
}

fn read_ascii(
    data: &[u8],
    before: &[Element],
    vertex: &Element,
    layout: &Layout,
    path: &Path,
) -> Result<PointCloud> {
    // `ply-rs` reads one line per element and would loop `count` times past the end of the data
    // (creating an element each time for one without properties): bound the counts first.
    let lines = super::count_lines(data);
    let total = before
        .iter()
        .try_fold(vertex.count, |acc, e| acc.checked_add(e.count));
    if total.is_none_or(|t| t > lines) {
        return Err(format_err(
            path,
            format!(
                "truncated: the header declares {} `vertex` elements{}, but only {lines} lines of data follow",
                vertex.count,
                if before.is_empty() { "" } else { " (after other elements)" },
            ),
        ));
    }
    let mut header = ply_rs::ply::Header::new();
    header.encoding = Encoding::Ascii;
    let mut reader = data;
    for e in before {
        Parser::<Ignored>::new()
            .read_payload_for_element(&mut reader, &e.to_ply_rs(), &header)
            .map_err(|err| ply_rs_err(path, &e.name, &err))?;
    }
    let vertices = Parser::<AsciiVertex>::new()
        .read_payload_for_element(&mut reader, &vertex.to_ply_rs(), &header)
        .map_err(|err| ply_rs_err(path, "vertex", &err))?;
    let mut sink = Sink::new(layout, vertices.len());
    for v in &vertices {
        sink.push(&v.v);
    }
    Ok(sink.finish())
}

/// One vertex as the `ply-rs` writer asks for it.
struct OutVertex {
    p: Point3,
    /// The float64 position, written as `double` x, y, z when the cloud has one.
    exact: Point3d,
    n: Point3,
    c: [u8; 3],
}

impl PropertyAccess for OutVertex {
    fn new() -> Self {
        OutVertex {
            p: [0.0; 3],
            exact: [0.0; 3],
            n: [0.0; 3],
            c: [0; 3],
        }
    }

    fn get_double(&self, name: &String) -> Option<f64> {
        Some(match name.as_str() {
            "x" => self.exact[0],
            "y" => self.exact[1],
            "z" => self.exact[2],
            _ => return None,
        })
    }

    fn get_float(&self, name: &String) -> Option<f32> {
        Some(match name.as_str() {
            "x" => self.p[0],
            "y" => self.p[1],
            "z" => self.p[2],
            "nx" => self.n[0],
            "ny" => self.n[1],
            "nz" => self.n[2],
            _ => return None,
        })
    }

    fn get_uchar(&self, name: &String) -> Option<u8> {
        Some(match name.as_str() {
            "red" => self.c[0],
            "green" => self.c[1],
            "blue" => self.c[2],
            _ => return None,
        })
    }
}

/// Writes `cloud` (already validated by the caller) as PLY.
pub(crate) fn write(
    w: &mut impl Write,
    cloud: &PointCloud,
    encoding: PlyEncoding,
    path: &Path,
) -> Result<()> {
    let io = |e| Error::io(path, e);
    let mut vertex = ElementDef::new("vertex".to_owned());
    vertex.count = cloud.len();
    let mut add = |name: &str, ty: ScalarType| {
        vertex
            .properties
            .add(PropertyDef::new(name.to_owned(), PropertyType::Scalar(ty)));
    };
    let position = if cloud.points_f64.is_some() {
        ScalarType::Double
    } else {
        ScalarType::Float
    };
    for name in ["x", "y", "z"] {
        add(name, position.clone());
    }
    if cloud.normals.is_some() {
        for name in ["nx", "ny", "nz"] {
            add(name, ScalarType::Float);
        }
    }
    if cloud.colors.is_some() {
        for name in ["red", "green", "blue"] {
            add(name, ScalarType::UChar);
        }
    }
    let mut header = ply_rs::ply::Header::new();
    header.encoding = match encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian => Encoding::BinaryBigEndian,
    };
    header.comments.push("written by gascn".to_owned());
    header.elements.add(vertex.clone());

    // Not `Writer::write_ply`: it needs the whole file as a map per vertex, and it
    // `unwrap()`s the final flush (a full disk would panic).
    let writer = Writer::<OutVertex>::new();
    writer.write_header(w, &header).map_err(io)?;
    for (i, &p) in cloud.points.iter().enumerate() {
        let v = OutVertex {
            p,
            exact: cloud.points_f64.as_ref().map_or([0.0; 3], |e| e[i]),
            n: cloud.normals.as_ref().map_or([0.0; 3], |n| n[i]),
            c: cloud.colors.as_ref().map_or([0; 3], |c| c[i]),
        };
        match encoding {
            PlyEncoding::Ascii => writer.write_ascii_element(w, &v, &vertex),
            PlyEncoding::BinaryLittleEndian => writer.write_little_endian_element(w, &v, &vertex),
            PlyEncoding::BinaryBigEndian => writer.write_big_endian_element(w, &v, &vertex),
        }
        .map_err(io)?;
    }
    Ok(())
}
