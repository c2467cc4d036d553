//! Plain text, one point per line: `x y z` or `x y z nx ny nz`, separated by whitespace or
//! commas. `#` starts a comment; blank lines are skipped. Every data line must have the same
//! number of columns as the first.
//!
//! Text has no type: the cloud is float64 ([`PointCloud::points_f64`]) when some coordinate is
//! written with more precision than float32 holds, i.e. its float32 value prints as a
//! different number (`512345.678` is float32 512345.6875, printed `512345.7`); a file of
//! float32 values as gascn (or any shortest-round-trip writer) prints them stays float32.

use std::io::Write;
use std::path::Path;

use super::{clip, show_line, split_line};
use crate::cloud::{Point3, Point3d, PointCloud};
use crate::error::{Error, Result};

const FORMAT: &str = "XYZ";

fn format_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::format(path, FORMAT, problem)
}

/// Reads an XYZ text file.
pub(crate) fn read(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    let mut rest = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    let mut points: Vec<Point3d> = Vec::new();
    let mut normals: Vec<Point3> = Vec::new();
    // Column count and line number of the first data line.
    let mut columns: Option<(usize, usize)> = None;
    let mut line_no = 0usize;
    let mut vals = [0f64; 6];
    let mut singles = [0f32; 6];
    let mut singles_all: Vec<Point3> = Vec::new();
    let mut f64_needed = false;
    while !rest.is_empty() {
        let (line, next) = split_line(rest);
        rest = next;
        line_no += 1;
        let bad =
            |what: String| format_err(path, format!("line {line_no}: {what}: {}", show_line(line)));
        let text = std::str::from_utf8(line).map_err(|_| bad("not valid UTF-8 text".to_owned()))?;
        let text = text.split_once('#').map_or(text, |(data, _)| data).trim();
        if text.is_empty() {
            continue;
        }
        let n = if text.contains(',') {
            parse_columns(text.split(',').map(str::trim), &mut vals, &mut singles)
        } else {
            parse_columns(text.split_ascii_whitespace(), &mut vals, &mut singles)
        }
        .map_err(bad)?;
        match columns {
            None if n == 3 || n == 6 => columns = Some((n, line_no)),
            None => {
                return Err(bad(format!(
                    "{n} columns; expected 3 (x y z) or 6 (x y z nx ny nz)"
                )))
            }
            Some((c, first)) if c != n => {
                return Err(bad(format!("{n} columns, but line {first} has {c}")));
            }
            Some(_) => {}
        }
        let p = [vals[0], vals[1], vals[2]];
        f64_needed = f64_needed || p.iter().any(|&v| needs_f64(v));
        points.push(p);
        singles_all.push([singles[0], singles[1], singles[2]]);
        if n == 6 {
            normals.push([singles[3], singles[4], singles[5]]);
        }
    }
    let has_normals = matches!(columns, Some((6, _)));
    let mut cloud = if f64_needed {
        PointCloud::from_points_f64(points)
    } else {
        // Parsed straight to f32: text → f64 → f32 could round twice.
        PointCloud::from_points(singles_all)
    };
    cloud.normals = has_normals.then_some(normals);
    Ok(cloud)
}

/// Whether float32 loses digits of `v` (a value read from text): its float32 value prints,
/// shortest, as a different number.
fn needs_f64(v: f64) -> bool {
    let single = v as f32;
    // Exactly representable values (integers, halves, ...) are the common fast case.
    if f64::from(single) == v {
        return false;
    }
    single.to_string().parse::<f64>().ok() != Some(v)
}

/// Parses the columns of one line into `vals` (the first six); returns how many there are.
fn parse_columns<'a>(
    tokens: impl Iterator<Item = &'a str>,
    vals: &mut [f64; 6],
    singles: &mut [f32; 6],
) -> Result<usize, String> {
    let mut n = 0usize;
    for tok in tokens {
        if tok.is_empty() {
            return Err("an empty column".to_owned());
        }
        if n < 6 {
            let not_a_number = |_| format!("`{}` is not a number", clip(tok, 30));
            vals[n] = tok.parse::<f64>().map_err(not_a_number)?;
            singles[n] = tok.parse::<f32>().map_err(not_a_number)?;
        }
        n += 1;
    }
    Ok(n)
}

/// Writes `cloud` (already validated by the caller): 3 columns, or 6 with normals; float64
/// positions when the cloud has them.
pub(crate) fn write(w: &mut impl Write, cloud: &PointCloud, path: &Path) -> Result<()> {
    let io = |e| Error::io(path, e);
    // `{}` prints the shortest text that parses back to the same f32 (or f64).
    let n = cloud.len();
    for i in 0..n {
        match &cloud.points_f64 {
            Some(exact) => {
                let p = exact[i];
                write!(w, "{} {} {}", p[0], p[1], p[2]).map_err(io)?;
            }
            None => {
                let p = cloud.points[i];
                write!(w, "{} {} {}", p[0], p[1], p[2]).map_err(io)?;
            }
        }
        if let Some(normals) = &cloud.normals {
            let v = normals[i];
            write!(w, " {} {} {}", v[0], v[1], v[2]).map_err(io)?;
        }
        writeln!(w).map_err(io)?;
    }
    Ok(())
}
