//! PCL's Point Cloud Data format, v0.7 (the PCN dataset's format): `DATA ascii`, `binary` and
//! `binary_compressed`.
//!
//! Fields `x y z` are required; `normal_x normal_y normal_z` and a packed `rgb`/`rgba` are read
//! when present; any other field is skipped by its `SIZE` × `COUNT`. `VIEWPOINT` is parsed but,
//! as in PCL and Open3D, not applied: points stay in the file's frame.
//!
//! Written files have PCN's header layout (`# .PCD v0.7` comment, `VERSION 0.7`, `F 4` fields
//! (x y z `F 8` for a float64 cloud, see [`PointCloud::points_f64`]), `WIDTH n`, `HEIGHT 1`, identity `VIEWPOINT`, `POINTS n`); colours go in PCL's packed-float
//! `rgb` field (`0x00RRGGBB` reinterpreted), written as that integer in ASCII as PCL does.

use std::io::Write;
use std::path::Path;

use super::scalar::Scalar;
use super::{clip, lzf, show_line, split_line, PcdEncoding};
use crate::cloud::PointCloud;
use crate::error::{Error, Result};

const FORMAT: &str = "PCD";

fn format_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::format(path, FORMAT, problem)
}

impl Scalar {
    /// The type a PCD header gives as a `TYPE` letter and a `SIZE`.
    fn new(ty: &str, size: usize) -> Option<Scalar> {
        Some(match (ty, size) {
            ("I", 1) => Scalar::I8,
            ("U", 1) => Scalar::U8,
            ("I", 2) => Scalar::I16,
            ("U", 2) => Scalar::U16,
            ("I", 4) => Scalar::I32,
            ("U", 4) => Scalar::U32,
            ("I", 8) => Scalar::I64,
            ("U", 8) => Scalar::U64,
            ("F", 4) => Scalar::F32,
            ("F", 8) => Scalar::F64,
            _ => return None,
        })
    }

    /// Parses one ASCII value of this type.
    fn parse(self, tok: &str) -> Option<f64> {
        match self {
            // Parsed at the stored precision: text → f64 → f32 could round twice.
            Scalar::F32 => tok.parse::<f32>().ok().map(f64::from),
            Scalar::F64 => tok.parse::<f64>().ok(),
            Scalar::I8 | Scalar::I16 | Scalar::I32 | Scalar::I64 => {
                tok.parse::<i64>().ok().map(|v| v as f64)
            }
            Scalar::U8 | Scalar::U16 | Scalar::U32 | Scalar::U64 => {
                tok.parse::<u64>().ok().map(|v| v as f64)
            }
        }
    }
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    ty: Scalar,
    count: usize,
    /// Byte offset inside a point record.
    offset: usize,
}

impl Field {
    fn bytes(&self) -> usize {
        self.ty.size() * self.count
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Data {
    Ascii,
    Binary,
    Compressed,
}

struct Header {
    fields: Vec<Field>,
    points: usize,
    point_size: usize,
    data: Data,
    data_start: usize,
}

/// What each wanted attribute reads from: field index.
struct Layout {
    xyz: [usize; 3],
    normals: Option<[usize; 3]>,
    rgb: Option<usize>,
}

fn parse_usize(tok: &str, what: &str, path: &Path) -> Result<usize> {
    if tok.is_empty() || !tok.bytes().all(|b| b.is_ascii_digit()) {
        return Err(format_err(
            path,
            format!("{what} `{}` is not a non-negative integer", clip(tok, 40)),
        ));
    }
    tok.parse::<usize>()
        .map_err(|_| format_err(path, format!("{what} `{}` is too large", clip(tok, 40))))
}

fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
    let mut rest = bytes;
    let mut names: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut types: Option<Vec<String>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let (mut width, mut height, mut points) = (None, None, None);
    let mut line_no = 0;
    let data = loop {
        if rest.is_empty() {
            return Err(format_err(
                path,
                if line_no == 0 {
                    "the file is empty"
                } else {
                    "the header has no `DATA` line"
                },
            ));
        }
        let (line, next) = split_line(rest);
        rest = next;
        line_no += 1;
        // Comments may be in any encoding: skip them unread.
        if line.trim_ascii_start().starts_with(b"#") {
            continue;
        }
        let Ok(text) = std::str::from_utf8(line) else {
            return Err(format_err(
                path,
                format!("header line {line_no} is not text: {}", show_line(line)),
            ));
        };
        let text = text.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let mut toks = text.split_ascii_whitespace();
        let key = toks.next().unwrap_or_default();
        let values: Vec<&str> = toks.collect();
        let once = |seen: bool| {
            if seen {
                Err(format_err(
                    path,
                    format!("header line {line_no}: a second `{key}` line"),
                ))
            } else {
                Ok(())
            }
        };
        let single = |what: &str| match values.as_slice() {
            [v] => parse_usize(v, &format!("header line {line_no}: {what}"), path),
            _ => Err(format_err(
                path,
                format!("header line {line_no}: expected `{key} N`"),
            )),
        };
        match key {
            "VERSION" => {}
            "FIELDS" => {
                once(names.is_some())?;
                names = Some(values.iter().map(|s| (*s).to_owned()).collect());
            }
            "SIZE" => {
                once(sizes.is_some())?;
                let v: Result<Vec<usize>> = values
                    .iter()
                    .map(|s| parse_usize(s, "SIZE", path))
                    .collect();
                sizes = Some(v?);
            }
            "TYPE" => {
                once(types.is_some())?;
                types = Some(values.iter().map(|s| (*s).to_owned()).collect());
            }
            "COUNT" => {
                once(counts.is_some())?;
                let v: Result<Vec<usize>> = values
                    .iter()
                    .map(|s| parse_usize(s, "COUNT", path))
                    .collect();
                counts = Some(v?);
            }
            "WIDTH" => {
                once(width.is_some())?;
                width = Some(single("WIDTH")?);
            }
            "HEIGHT" => {
                once(height.is_some())?;
                height = Some(single("HEIGHT")?);
            }
            "POINTS" => {
                once(points.is_some())?;
                points = Some(single("POINTS")?);
            }
            "VIEWPOINT" => {
                if values.len() != 7 || values.iter().any(|v| v.parse::<f64>().is_err()) {
                    return Err(format_err(
                        path,
                        format!("header line {line_no}: VIEWPOINT needs 7 numbers"),
                    ));
                }
            }
            "DATA" => {
                break match values.as_slice() {
                    ["ascii"] => Data::Ascii,
                    ["binary"] => Data::Binary,
                    ["binary_compressed"] => Data::Compressed,
                    [other] => {
                        return Err(Error::Unsupported {
                            path: path.to_owned(),
                            what: format!("PCD data encoding `DATA {}`", clip(other, 40)),
                        })
                    }
                    _ => {
                        return Err(format_err(
                            path,
                            format!("header line {line_no}: expected `DATA ENCODING`"),
                        ))
                    }
                };
            }
            _ if line_no == 1 => return Err(format_err(path, "not a PCD file (no PCD header)")),
            _ => {
                return Err(format_err(
                    path,
                    format!("header line {line_no}: unknown keyword `{}`", clip(key, 40)),
                ))
            }
        }
    };
    let names = names.ok_or_else(|| format_err(path, "the header has no FIELDS line"))?;
    let sizes = sizes.ok_or_else(|| format_err(path, "the header has no SIZE line"))?;
    let types = types.ok_or_else(|| format_err(path, "the header has no TYPE line"))?;
    let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
    if names.is_empty()
        || sizes.len() != names.len()
        || types.len() != names.len()
        || counts.len() != names.len()
    {
        return Err(format_err(
            path,
            format!(
                "FIELDS, SIZE, TYPE and COUNT must list the same number of fields (got {}, {}, {}, {})",
                names.len(),
                sizes.len(),
                types.len(),
                counts.len()
            ),
        ));
    }
    let mut fields = Vec::with_capacity(names.len());
    let mut offset = 0usize;
    for (i, name) in names.iter().enumerate() {
        let ty = Scalar::new(&types[i], sizes[i]).ok_or_else(|| Error::Unsupported {
            path: path.to_owned(),
            what: format!(
                "PCD field `{}` of TYPE {} SIZE {}",
                clip(name, 40),
                clip(&types[i], 8),
                sizes[i]
            ),
        })?;
        if name != "_" && fields.iter().any(|f: &Field| f.name == *name) {
            return Err(format_err(
                path,
                format!("field `{}` is listed twice", clip(name, 40)),
            ));
        }
        let field = Field {
            name: name.clone(),
            ty,
            count: counts[i],
            offset,
        };
        offset = offset
            .checked_add(ty.size().saturating_mul(field.count))
            .filter(|&o| o < usize::MAX)
            .ok_or_else(|| format_err(path, "the point record size overflows"))?;
        fields.push(field);
    }
    let width = width.ok_or_else(|| format_err(path, "the header has no WIDTH line"))?;
    let height = height.unwrap_or(1);
    let wh = width
        .checked_mul(height)
        .ok_or_else(|| format_err(path, format!("WIDTH {width} × HEIGHT {height} overflows")))?;
    let points = points.unwrap_or(wh);
    if points != wh {
        return Err(format_err(
            path,
            format!("POINTS {points} differs from WIDTH {width} × HEIGHT {height}"),
        ));
    }
    Ok(Header {
        fields,
        points,
        point_size: offset,
        data,
        data_start: bytes.len() - rest.len(),
    })
}

impl Layout {
    fn new(fields: &[Field], path: &Path) -> Result<Layout> {
        let find = |name: &str| fields.iter().position(|f| f.name == name);
        let single = |i: usize| -> Result<usize> {
            if fields[i].count == 1 {
                Ok(i)
            } else {
                Err(Error::Unsupported {
                    path: path.to_owned(),
                    what: format!(
                        "PCD field `{}` with COUNT {}",
                        fields[i].name, fields[i].count
                    ),
                })
            }
        };
        let mut xyz = [0; 3];
        let mut missing = Vec::new();
        for (slot, name) in xyz.iter_mut().zip(["x", "y", "z"]) {
            match find(name) {
                Some(i) => *slot = single(i)?,
                None => missing.push(format!("`{name}`")),
            }
        }
        if !missing.is_empty() {
            let have: Vec<&str> = fields.iter().map(|f| f.name.as_str()).collect();
            return Err(format_err(
                path,
                format!(
                    "no {} field (FIELDS {})",
                    missing.join(", "),
                    clip(&have.join(" "), 120)
                ),
            ));
        }
        let normals = match (find("normal_x"), find("normal_y"), find("normal_z")) {
            (Some(a), Some(b), Some(c)) => Some([single(a)?, single(b)?, single(c)?]),
            _ => None,
        };
        let rgb = match find("rgb").or_else(|| find("rgba")) {
            Some(i) => {
                let f = &fields[i];
                if f.count != 1 || f.ty.size() != 4 {
                    return Err(Error::Unsupported {
                        path: path.to_owned(),
                        what: format!(
                            "PCD colour field `{}` of SIZE {} COUNT {} (expected a packed SIZE 4 COUNT 1)",
                            f.name,
                            f.ty.size(),
                            f.count
                        ),
                    });
                }
                Some(i)
            }
            None => None,
        };
        Ok(Layout { xyz, normals, rgb })
    }
}

impl Layout {
    /// Whether x, y or z is stored as `F 8`: the cloud is then float64.
    fn double(&self, fields: &[Field]) -> bool {
        self.xyz.iter().any(|&i| fields[i].ty == Scalar::F64)
    }
}

/// `0x00RRGGBB` (or `0xAARRGGBB`) → `[r, g, b]`.
fn unpack_rgb(bits: u32) -> [u8; 3] {
    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
}

/// The raw 32 bits of a packed colour stored as `F 4`, `U 4` or `I 4`.
fn rgb_bits(b: &[u8]) -> u32 {
    u32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// Reads a PCD file.
pub(crate) fn read(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    let header = parse_header(bytes, path)?;
    let layout = Layout::new(&header.fields, path)?;
    if header.points == 0 {
        return Err(Error::EmptyCloud {
            what: path.display().to_string(),
        });
    }
    let data = &bytes[header.data_start..];
    match header.data {
        Data::Ascii => read_ascii(data, &header, &layout, path),
        Data::Binary => {
            let need = header.points.checked_mul(header.point_size);
            match need {
                Some(need) if need <= data.len() => {
                    Ok(read_records(&data[..need], &header, &layout, false))
                }
                _ => Err(truncated(path, &header, data.len())),
            }
        }
        Data::Compressed => {
            let data = decompress(data, &header, path)?;
            Ok(read_records(&data, &header, &layout, true))
        }
    }
}

fn truncated(path: &Path, header: &Header, have: usize) -> Error {
    format_err(
        path,
        format!(
            "truncated: the header declares {} points of {} bytes, but only {have} bytes of data follow",
            header.points, header.point_size
        ),
    )
}

/// Unpacks `DATA binary_compressed`: `u32` compressed size, `u32` uncompressed size, then LZF.
fn decompress(data: &[u8], header: &Header, path: &Path) -> Result<Vec<u8>> {
    let word = |at: usize| {
        data.get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    };
    let (Some(compressed), Some(uncompressed)) = (word(0), word(4)) else {
        return Err(format_err(
            path,
            "binary_compressed data is cut off before its size words",
        ));
    };
    let expected = header.points.checked_mul(header.point_size);
    if expected != Some(uncompressed) {
        return Err(format_err(
            path,
            format!(
                "binary_compressed data claims {uncompressed} bytes uncompressed, but {} points of {} bytes \
                 need {}",
                header.points,
                header.point_size,
                expected.map_or_else(|| "more than fits in memory".to_owned(), |e| e.to_string()),
            ),
        ));
    }
    let body = 8usize.checked_add(compressed).and_then(|end| data.get(8..end)).ok_or_else(|| {
        format_err(
            path,
            format!(
                "truncated: binary_compressed data claims {compressed} compressed bytes, only {} follow",
                data.len().saturating_sub(8)
            ),
        )
    })?;
    lzf::decompress(body, uncompressed)
        .map_err(|why| format_err(path, format!("corrupt binary_compressed data: {why}")))
}

/// Decodes `header.points` records from `data` (already checked to hold them): row-major
/// (`DATA binary`) or field-major (`DATA binary_compressed`, all of field 0, then field 1, ...).
fn read_records(data: &[u8], header: &Header, layout: &Layout, field_major: bool) -> PointCloud {
    let n = header.points;
    // Where point `i`'s value of field `f` starts.
    let at = |f: &Field, i: usize| {
        if field_major {
            f.offset * n + i * f.bytes()
        } else {
            i * header.point_size + f.offset
        }
    };
    let value = |fi: usize, i: usize| {
        let f = &header.fields[fi];
        let s = at(f, i);
        f.ty.decode(&data[s..s + f.ty.size()], false)
    };
    let mut sink = PointCloud::with_capacity(n, layout.normals.is_some(), layout.rgb.is_some());
    let mut exact = layout.double(&header.fields).then(|| Vec::with_capacity(n));
    for i in 0..n {
        let [x, y, z] = layout.xyz;
        let p = [value(x, i), value(y, i), value(z, i)];
        if let Some(e) = &mut exact {
            e.push(p);
        }
        sink.points.push(p.map(|c| c as f32));
        if let (Some(out), Some([a, b, c])) = (&mut sink.normals, layout.normals) {
            out.push([value(a, i) as f32, value(b, i) as f32, value(c, i) as f32]);
        }
        if let (Some(out), Some(fi)) = (&mut sink.colors, layout.rgb) {
            let s = at(&header.fields[fi], i);
            out.push(unpack_rgb(rgb_bits(&data[s..s + 4])));
        }
    }
    sink.points_f64 = exact;
    sink
}

fn read_ascii(data: &[u8], header: &Header, layout: &Layout, path: &Path) -> Result<PointCloud> {
    let lines = super::count_lines(data);
    if header.points > lines {
        return Err(format_err(
            path,
            format!(
                "truncated: the header declares {} points, but only {lines} lines of data follow",
                header.points
            ),
        ));
    }
    // Token index of each field's first value.
    let mut starts = Vec::with_capacity(header.fields.len());
    let mut tokens = 0usize;
    for f in &header.fields {
        starts.push(tokens);
        tokens = tokens.saturating_add(f.count);
    }
    let mut sink = PointCloud::with_capacity(
        header.points,
        layout.normals.is_some(),
        layout.rgb.is_some(),
    );
    let mut exact = layout
        .double(&header.fields)
        .then(|| Vec::with_capacity(header.points));
    let mut rest = data;
    let mut line_no = 0usize; // within the data
    let mut toks: Vec<&str> = Vec::with_capacity(tokens.min(1024));
    while sink.points.len() < header.points {
        if rest.is_empty() {
            return Err(format_err(
                path,
                format!(
                    "truncated: the header declares {} points, but the data has {}",
                    header.points,
                    sink.points.len()
                ),
            ));
        }
        let (line, next) = split_line(rest);
        rest = next;
        line_no += 1;
        let bad = |what: String| {
            format_err(
                path,
                format!("data line {line_no}: {what}: {}", show_line(line)),
            )
        };
        let text = std::str::from_utf8(line).map_err(|_| bad("not text".to_owned()))?;
        toks.clear();
        toks.extend(text.split_ascii_whitespace());
        if toks.is_empty() {
            continue;
        }
        if toks.len() != tokens {
            return Err(bad(format!(
                "{} values, but the fields need {tokens}",
                toks.len()
            )));
        }
        let value = |fi: usize| -> Result<f64> {
            let f = &header.fields[fi];
            let tok = toks[starts[fi]];
            f.ty.parse(tok).ok_or_else(|| {
                bad(format!(
                    "`{}` is not a {:?} value for field `{}`",
                    clip(tok, 30),
                    f.ty,
                    f.name
                ))
            })
        };
        let [x, y, z] = layout.xyz;
        let p = [value(x)?, value(y)?, value(z)?];
        if let Some(e) = &mut exact {
            e.push(p);
        }
        sink.points.push(p.map(|c| c as f32));
        if let (Some(out), Some([a, b, c])) = (&mut sink.normals, layout.normals) {
            out.push([value(a)? as f32, value(b)? as f32, value(c)? as f32]);
        }
        if let (Some(out), Some(fi)) = (&mut sink.colors, layout.rgb) {
            let tok = toks[starts[fi]];
            // PCL writes a packed colour as its integer bits even for `TYPE F`; other writers
            // print the float whose bits are the colour.
            let bits = match tok.parse::<u32>() {
                Ok(bits) => bits,
                Err(_) => match tok.parse::<f32>() {
                    Ok(v) if header.fields[fi].ty == Scalar::F32 => v.to_bits(),
                    _ => return Err(bad(format!("`{}` is not a packed colour", clip(tok, 30)))),
                },
            };
            out.push(unpack_rgb(bits));
        }
    }
    if let Some(extra) = split_nonblank(rest) {
        return Err(format_err(
            path,
            format!(
                "the header declares {} points, but more data lines follow: {}",
                header.points,
                show_line(extra)
            ),
        ));
    }
    sink.points_f64 = exact;
    Ok(sink)
}

/// The first non-blank line of `rest`, if any.
fn split_nonblank(mut rest: &[u8]) -> Option<&[u8]> {
    while !rest.is_empty() {
        let (line, next) = split_line(rest);
        if !line.trim_ascii().is_empty() {
            return Some(line);
        }
        rest = next;
    }
    None
}

/// Writes `cloud` (already validated by the caller) as a PCN-style PCD file; x y z are `F 8`
/// when the cloud has float64 positions, every other field `F 4`.
pub(crate) fn write(
    w: &mut impl Write,
    cloud: &PointCloud,
    encoding: PcdEncoding,
    path: &Path,
) -> Result<()> {
    let io = |e| Error::io(path, e);
    let n = cloud.len();
    let mut fields = vec!["x", "y", "z"];
    if cloud.normals.is_some() {
        fields.extend(["normal_x", "normal_y", "normal_z"]);
    }
    if cloud.colors.is_some() {
        fields.push("rgb");
    }
    let k = fields.len();
    let exact = cloud.points_f64.as_deref();
    // Bytes of field `f`.
    let size = |f: usize| if f < 3 && exact.is_some() { 8 } else { 4 };
    let sizes: Vec<String> = (0..k).map(|f| size(f).to_string()).collect();
    let repeat = |s: &str| vec![s; k].join(" ");
    let data = match encoding {
        PcdEncoding::Ascii => "ascii",
        PcdEncoding::Binary => "binary",
        PcdEncoding::BinaryCompressed => "binary_compressed",
    };
    write!(
        w,
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\n\
         WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n",
        fields.join(" "),
        sizes.join(" "),
        repeat("F"),
        repeat("1"),
    )
    .map_err(io)?;

    // Field `f` of point `i`, as stored.
    let value = |f: usize, i: usize| -> Value {
        match (f, &cloud.normals, exact) {
            (0..3, _, Some(e)) => Value::F64(e[i][f]),
            (0..3, _, None) => Value::F32(cloud.points[i][f]),
            (3..6, Some(nr), _) => Value::F32(nr[i][f - 3]),
            _ => Value::Rgb(packed_rgb(cloud.colors.as_ref().map_or([0; 3], |c| c[i]))),
        }
    };
    match encoding {
        PcdEncoding::Ascii => {
            let mut line = String::new();
            for i in 0..n {
                line.clear();
                for f in 0..k {
                    if f > 0 {
                        line.push(' ');
                    }
                    match value(f, i) {
                        Value::F64(v) => line.push_str(&v.to_string()),
                        Value::F32(v) => line.push_str(&v.to_string()),
                        // PCL writes a packed colour as its integer bits.
                        Value::Rgb(bits) => line.push_str(&bits.to_string()),
                    }
                }
                line.push('\n');
                w.write_all(line.as_bytes()).map_err(io)?;
            }
        }
        PcdEncoding::Binary => {
            let mut record = Vec::with_capacity(8 * k);
            for i in 0..n {
                record.clear();
                for f in 0..k {
                    value(f, i).extend_le(&mut record);
                }
                w.write_all(&record).map_err(io)?;
            }
        }
        PcdEncoding::BinaryCompressed => {
            let record: usize = (0..k).map(size).sum();
            let mut raw = Vec::with_capacity(record * n);
            for f in 0..k {
                for i in 0..n {
                    value(f, i).extend_le(&mut raw);
                }
            }
            let packed = lzf::compress(&raw);
            let size = |len: usize| {
                u32::try_from(len).map_err(|_| {
                    Error::invalid(
                        "cloud",
                        format!("{n} points are too many for a binary_compressed PCD (4 GiB)"),
                    )
                })
            };
            w.write_all(&size(packed.len())?.to_le_bytes())
                .map_err(io)?;
            w.write_all(&size(raw.len())?.to_le_bytes()).map_err(io)?;
            w.write_all(&packed).map_err(io)?;
        }
    }
    Ok(())
}

/// One stored value of a written PCD file.
enum Value {
    F64(f64),
    F32(f32),
    /// A packed colour (`F 4` holding the bits of `0x00RRGGBB`).
    Rgb(u32),
}

impl Value {
    fn extend_le(&self, out: &mut Vec<u8>) {
        match self {
            Value::F64(v) => out.extend_from_slice(&v.to_le_bytes()),
            Value::F32(v) => out.extend_from_slice(&v.to_le_bytes()),
            Value::Rgb(bits) => out.extend_from_slice(&bits.to_le_bytes()),
        }
    }
}

/// `[r, g, b]` → PCL's packed `0x00RRGGBB`.
fn packed_rgb([r, g, b]: [u8; 3]) -> u32 {
    u32::from(r) << 16 | u32::from(g) << 8 | u32::from(b)
}
