//! NumPy `.npy`: a float32 or float64 array of shape `[N, 3]`, C or Fortran order. float64
//! arrays are kept exact ([`PointCloud::points_f64`]) and written back as float64.
//!
//! `npyz` reads the header and the data, but only after a strict pre-check here: `npyz`
//! allocates the header length the file claims (up to 4 GiB), computes the shape's product and
//! strides with overflow checks that panic, and parses the header with a recursive parser
//! (deep nesting would overflow the stack). The pre-check bounds the header length by the file,
//! parses the header dict numpy writes (`{'descr': '<f4', 'fortran_order': False, 'shape': (N,
//! 3), }`) with a small non-recursive scanner, and checks the data size against the file before
//! anything is allocated.

use std::io::Write;
use std::path::Path;

use npyz::WriterBuilder;

use super::clip;
use crate::cloud::{Point3, Point3d, PointCloud};
use crate::error::{Error, Result};

const FORMAT: &str = "NPY";
const MAGIC: &[u8] = b"\x93NUMPY";
/// numpy's own headers are ~128 bytes; anything near this is not an array we can read.
const MAX_HEADER: usize = 1 << 16;

fn format_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::format(path, FORMAT, problem)
}

/// The header dict's three keys.
struct Dict {
    descr: String,
    fortran_order: bool,
    shape: Vec<u64>,
}

#[derive(Debug, PartialEq)]
enum Token<'a> {
    Str(&'a str),
    Int(&'a str),
    Word(&'a str),
    Punct(u8),
}

/// Splits a header into tokens; `None` on a character outside the plain literal subset.
fn tokenize(text: &str) -> Option<Vec<Token<'_>>> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        match c {
            b' ' | b'\t' | b'\n' | b'\r' => i += 1,
            b'{' | b'}' | b'(' | b')' | b'[' | b']' | b':' | b',' => {
                out.push(Token::Punct(c));
                i += 1;
            }
            b'\'' | b'"' => {
                let end = i + 1 + b[i + 1..].iter().position(|&x| x == c)?;
                let s = &text[i + 1..end];
                if s.contains('\\') {
                    return None;
                }
                out.push(Token::Str(s));
                i = end + 1;
            }
            b'0'..=b'9' => {
                let end = i + b[i..]
                    .iter()
                    .position(|x| !x.is_ascii_digit())
                    .unwrap_or(b.len() - i);
                out.push(Token::Int(&text[i..end]));
                i = end;
            }
            b'A'..=b'Z' | b'a'..=b'z' | b'_' => {
                let end = i + b[i..]
                    .iter()
                    .position(|x| !(x.is_ascii_alphanumeric() || *x == b'_'))
                    .unwrap_or(b.len() - i);
                out.push(Token::Word(&text[i..end]));
                i = end;
            }
            _ => return None,
        }
    }
    Some(out)
}

/// Parses the header dict, accepting only what numpy writes for a plain array.
fn parse_dict(text: &str, path: &Path) -> Result<Dict> {
    let unsupported = |what: String| Error::Unsupported {
        path: path.to_owned(),
        what,
    };
    let bad = || {
        format_err(
            path,
            format!(
                "header is not a numpy array header: {}",
                clip(text.trim(), 120)
            ),
        )
    };
    let toks = tokenize(text).ok_or_else(bad)?;
    let mut it = toks.iter().peekable();
    if it.next() != Some(&Token::Punct(b'{')) {
        return Err(bad());
    }
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    loop {
        let key = match it.next() {
            Some(Token::Punct(b'}')) => break,
            Some(Token::Str(k)) => *k,
            _ => return Err(bad()),
        };
        if it.next() != Some(&Token::Punct(b':')) {
            return Err(bad());
        }
        match key {
            "descr" => match it.next() {
                Some(Token::Str(d)) => {
                    if descr.replace((*d).to_owned()).is_some() {
                        return Err(bad());
                    }
                }
                Some(Token::Punct(b'[')) => {
                    return Err(unsupported(
                        "a structured NPY dtype (expected float32 or float64)".to_owned(),
                    ))
                }
                _ => return Err(bad()),
            },
            "fortran_order" => {
                let v = match it.next() {
                    Some(Token::Word("True")) => true,
                    Some(Token::Word("False")) => false,
                    _ => return Err(bad()),
                };
                if fortran.replace(v).is_some() {
                    return Err(bad());
                }
            }
            "shape" => {
                if it.next() != Some(&Token::Punct(b'(')) {
                    return Err(bad());
                }
                let mut dims = Vec::new();
                loop {
                    match it.next() {
                        Some(Token::Punct(b')')) => break,
                        Some(Token::Int(n)) => {
                            let d = n.parse::<u64>().map_err(|_| {
                                format_err(
                                    path,
                                    format!("shape dimension {} is too large", clip(n, 30)),
                                )
                            })?;
                            dims.push(d);
                            match it.next() {
                                Some(Token::Punct(b',')) => {}
                                Some(Token::Punct(b')')) => break,
                                _ => return Err(bad()),
                            }
                        }
                        _ => return Err(bad()),
                    }
                }
                if shape.replace(dims).is_some() {
                    return Err(bad());
                }
            }
            _ => return Err(bad()),
        }
        match it.next() {
            Some(Token::Punct(b',')) => {}
            Some(Token::Punct(b'}')) => break,
            _ => return Err(bad()),
        }
    }
    if it.next().is_some() {
        return Err(bad());
    }
    match (descr, fortran, shape) {
        (Some(descr), Some(fortran_order), Some(shape)) => Ok(Dict {
            descr,
            fortran_order,
            shape,
        }),
        _ => Err(format_err(
            path,
            "header lacks one of 'descr', 'fortran_order', 'shape'",
        )),
    }
}

fn shape_text(shape: &[u64]) -> String {
    let dims: Vec<String> = shape.iter().map(u64::to_string).collect();
    format!("[{}]", dims.join(", "))
}

/// Reads an `[N, 3]` float array.
pub(crate) fn read(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    if bytes.is_empty() {
        return Err(format_err(path, "the file is empty"));
    }
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(format_err(
            path,
            "missing the \\x93NUMPY magic: not an NPY file",
        ));
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (header_len, header_start) = match major {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 => match bytes.get(8..12) {
            Some(b) => (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize, 12),
            None => return Err(format_err(path, "truncated in the header")),
        },
        _ => {
            return Err(Error::Unsupported {
                path: path.to_owned(),
                what: format!("NPY format version {major}.{minor}"),
            })
        }
    };
    let data_start = header_start + header_len.min(MAX_HEADER + 1);
    if header_len > MAX_HEADER || data_start > bytes.len() {
        return Err(format_err(
            path,
            format!(
                "the header claims {header_len} bytes, but the file has {} after the preamble",
                bytes.len() - header_start
            ),
        ));
    }
    let text = std::str::from_utf8(&bytes[header_start..data_start])
        .map_err(|_| format_err(path, "the header is not text"))?;
    let dict = parse_dict(text, path)?;

    let itemsize = match dict.descr.as_str() {
        "<f4" | ">f4" => 4,
        "<f8" | ">f8" => 8,
        other => {
            return Err(Error::Unsupported {
                path: path.to_owned(),
                what: format!(
                    "NPY dtype '{}' (expected float32 '<f4' or float64 '<f8')",
                    clip(other, 30)
                ),
            })
        }
    };
    let (n, 3) = (match dict.shape.as_slice() {
        [n, c] => (*n, *c),
        _ => (0, 0),
    }) else {
        return Err(Error::Unsupported {
            path: path.to_owned(),
            what: format!(
                "an NPY array of shape {} (expected [N, 3])",
                clip(&shape_text(&dict.shape), 60)
            ),
        });
    };
    let need = usize::try_from(n)
        .ok()
        .and_then(|n| n.checked_mul(3 * itemsize))
        .filter(|&need| need <= bytes.len() - data_start);
    let Some(_) = need else {
        return Err(format_err(
            path,
            format!(
                "truncated: shape [{n}, 3] of {}-byte floats needs more than the {} data bytes present",
                itemsize,
                bytes.len() - data_start
            ),
        ));
    };
    if n == 0 {
        return Err(Error::EmptyCloud {
            what: path.display().to_string(),
        });
    }

    // Everything `npyz` sizes from the header is now known to fit in the file.
    let npy_err = |e: std::io::Error| format_err(path, clip(&e.to_string(), 200));
    let file = npyz::NpyFile::new(bytes).map_err(npy_err)?;
    // Column-major (Fortran order) holds all x, then all y, then all z.
    let fortran = dict.fortran_order;
    let rows = |flat: &[f64]| -> Vec<Point3d> {
        let n = flat.len() / 3;
        if fortran {
            (0..n)
                .map(|i| [flat[i], flat[n + i], flat[2 * n + i]])
                .collect()
        } else {
            flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
        }
    };
    if itemsize == 8 {
        // float64 stays float64 (`points_f64`); `points` gets the rounded copy. Values beyond
        // f32's range round to infinity there and are rejected by the caller's validation.
        let flat = file.into_vec::<f64>().map_err(npy_err)?;
        return Ok(PointCloud::from_points_f64(rows(&flat)));
    }
    let flat = file.into_vec::<f32>().map_err(npy_err)?;
    let n = flat.len() / 3;
    let points: Vec<Point3> = if fortran {
        (0..n)
            .map(|i| [flat[i], flat[n + i], flat[2 * n + i]])
            .collect()
    } else {
        flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    };
    Ok(PointCloud::from_points(points))
}

/// Writes the points (already validated by the caller) as `[N, 3]`, C order: float64 when the
/// cloud has `points_f64`, else float32.
pub(crate) fn write(w: &mut impl Write, cloud: &PointCloud, path: &Path) -> Result<()> {
    let io = |e| Error::io(path, e);
    let shape = [cloud.len() as u64, 3];
    if let Some(exact) = &cloud.points_f64 {
        let mut writer = npyz::WriteOptions::<f64>::new()
            .default_dtype()
            .shape(&shape)
            .writer(w)
            .begin_nd()
            .map_err(io)?;
        writer.extend(exact.iter().flatten().copied()).map_err(io)?;
        return writer.finish().map_err(io);
    }
    let mut writer = npyz::WriteOptions::<f32>::new()
        .default_dtype()
        .shape(&shape)
        .writer(w)
        .begin_nd()
        .map_err(io)?;
    writer
        .extend(cloud.points.iter().flatten().copied())
        .map_err(io)?;
    writer.finish().map_err(io)
}
