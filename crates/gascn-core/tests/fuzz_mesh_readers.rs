//! A bounded, deterministic mutation fuzzer for the mesh readers (OBJ, PLY, OFF, STL), for the
//! stable toolchain; the libFuzzer targets `fuzz/fuzz_targets/read_mesh_*.rs` need nightly.
//! The machinery (RNG, mutations, the loop) is shared with the point-cloud fuzzer in
//! `common/mod.rs`; the keyword mutation also draws mesh keywords (`OFF`, `facet normal`, `f`,
//! `vt`, `/`, ...).
//!
//! Seeds are valid meshes in every encoding (written by `write_mesh_as`, plus hand-made files
//! with quads, other index types, skipped elements and properties, ASCII and big-endian PLY,
//! ASCII STL) and the malformed mesh corpus (`tests/data/malformed_mesh/`) files of the
//! format's extension. Each input must come back `Ok` with a valid, non-empty mesh without
//! degenerate triangles, or `Err` with a message naming the file, and never panic.
//!
//! - `GASCN_FUZZ_ITERS=N`: iterations per reader (default 50 000).
//! - `GASCN_FUZZ_SEED=S`: a different RNG seed (default fixed, so CI runs are reproducible).
//! - `GASCN_FUZZ_SAVE=1`: save each panicking input as
//!   `tests/data/malformed_mesh/fuzz-found-<hash>.<ext>`, where `tests/malformed_mesh.rs` then
//!   requires an error naming it (delete it there if, once fixed, it turns out to be valid).

mod common;

use common::{corpus_seeds, repo, Fuzz};
use gascn_core::mesh::{read_mesh_bytes, write_mesh_as, MeshFormat, TriMesh};

/// Keywords of the mesh formats, drawn on top of `common::WORDS`.
const MESH_WORDS: &[&str] = &[
    "OFF",
    "COFF",
    "NOFF",
    "STCNOFF",
    "4OFF",
    "BINARY",
    "solid",
    "solid x\n",
    "facet normal",
    "facet normal 0 0 1\n",
    "outer loop",
    "vertex",
    "vertex 1 2 3\n",
    "endloop",
    "endfacet",
    "endsolid",
    "f",
    "v",
    "vt",
    "vn",
    "vp",
    "o",
    "g",
    "l",
    "p",
    "mtllib",
    "usemtl",
    "/",
    "//",
    "-1",
    "-9",
    "vertex_indices",
    "vertex_index",
    "list uint uint",
    "list char short",
    "element face",
];

/// The unit cube's corners.
const CUBE: [[f32; 3]; 8] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 0.0, 1.0],
    [1.0, 1.0, 1.0],
    [0.0, 1.0, 1.0],
];

/// The cube's faces as quads, counter-clockwise seen from outside.
const QUADS: [[u32; 4]; 6] = [
    [0, 3, 2, 1],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [1, 2, 6, 5],
    [2, 3, 7, 6],
    [3, 0, 4, 7],
];

fn cube() -> TriMesh {
    let triangles = QUADS
        .iter()
        .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
        .collect();
    TriMesh::new(CUBE.to_vec(), triangles).expect("a valid cube")
}

/// A skewed wedge (6 vertices, a pentagon split across quads and triangles) for variety.
fn wedge() -> TriMesh {
    TriMesh::new(
        vec![
            [-1.5, 0.25, 2.0],
            [3.0, -0.5, 1e-3],
            [0.5, 4.0, -2.25],
            [-1.5, 0.25, 7.0],
            [3.0, -0.5, 5.0],
            [0.5, 4.0, 4.75],
        ],
        vec![
            [0, 1, 2],
            [3, 5, 4],
            [0, 3, 4],
            [0, 4, 1],
            [1, 4, 5],
            [1, 5, 2],
        ],
    )
    .expect("a valid wedge")
}

/// What the writer produces for each test mesh.
fn written(format: MeshFormat) -> Vec<Vec<u8>> {
    let dir = tempfile::tempdir().expect("tempdir");
    [cube(), wedge()]
        .iter()
        .enumerate()
        .map(|(k, mesh)| {
            let path = dir.path().join(format!("seed-{k}.{format}"));
            write_mesh_as(&path, mesh, format).expect("write seed");
            std::fs::read(&path).expect("read seed")
        })
        .collect()
}

/// One PLY property value: a scalar of a type, or a list with count and item types.
enum Value {
    Scalar(&'static str, f64),
    List(&'static str, &'static str, Vec<f64>),
}

fn encode_scalar(ty: &str, v: f64, big_endian: bool, out: &mut Vec<u8>) {
    macro_rules! put {
        ($t:ty) => {{
            let x = v as $t;
            out.extend(if big_endian {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            })
        }};
    }
    match ty {
        "char" => put!(i8),
        "uchar" => put!(u8),
        "short" => put!(i16),
        "ushort" => put!(u16),
        "int" => put!(i32),
        "uint" => put!(u32),
        "float" => put!(f32),
        "double" => put!(f64),
        other => panic!("no PLY type {other}"),
    }
}

/// A PLY file from a header body (elements and properties) and its records, in `format`
/// (`ascii`, `binary_little_endian`, `binary_big_endian`).
fn ply(format: &str, header: &str, records: &[Vec<Value>]) -> Vec<u8> {
    let mut out = format!("ply\nformat {format} 1.0\ncomment hand-made seed\n{header}end_header\n")
        .into_bytes();
    let big_endian = format == "binary_big_endian";
    for rec in records {
        if format == "ascii" {
            let mut words = Vec::new();
            for v in rec {
                match v {
                    Value::Scalar(_, x) => words.push(x.to_string()),
                    Value::List(_, _, xs) => {
                        words.push(xs.len().to_string());
                        words.extend(xs.iter().map(f64::to_string));
                    }
                }
            }
            out.extend(words.join(" ").into_bytes());
            out.push(b'\n');
        } else {
            for v in rec {
                match v {
                    Value::Scalar(ty, x) => encode_scalar(ty, *x, big_endian, &mut out),
                    Value::List(count, item, xs) => {
                        encode_scalar(count, xs.len() as f64, big_endian, &mut out);
                        for &x in xs {
                            encode_scalar(item, x, big_endian, &mut out);
                        }
                    }
                }
            }
        }
    }
    out
}

/// Hand-made PLY meshes in all three encodings: the quad cube in the usual layout, and one with
/// a skipped element before the vertices, mixed coordinate types, extra vertex and face
/// properties and `vertex_index` lists of other integer types.
fn ply_seeds() -> Vec<Vec<u8>> {
    let usual = "element vertex 8\nproperty float x\nproperty float y\nproperty float z\n\
                 element face 6\nproperty list uchar int vertex_indices\n";
    let mut usual_records: Vec<Vec<Value>> = CUBE
        .iter()
        .map(|v| {
            v.iter()
                .map(|&c| Value::Scalar("float", c.into()))
                .collect()
        })
        .collect();
    usual_records.extend(QUADS.iter().map(|q| {
        vec![Value::List(
            "uchar",
            "int",
            q.iter().map(|&i| f64::from(i)).collect(),
        )]
    }));
    let odd = "element cam 1\nproperty list uchar float k\nproperty int id\n\
               element vertex 8\nproperty double x\nproperty uchar red\nproperty float y\n\
               property short z\nelement face 7\nproperty uchar flags\n\
               property list ushort uint vertex_index\nelement edge 1\nproperty int a\n";
    let mut odd_records = vec![vec![
        Value::List("uchar", "float", vec![0.5, 1.0]),
        Value::Scalar("int", 7.0),
    ]];
    odd_records.extend(CUBE.iter().map(|v| {
        vec![
            Value::Scalar("double", v[0].into()),
            Value::Scalar("uchar", 200.0),
            Value::Scalar("float", v[1].into()),
            Value::Scalar("short", v[2].into()),
        ]
    }));
    odd_records.extend(QUADS.iter().map(|q| {
        vec![
            Value::Scalar("uchar", 1.0),
            Value::List("ushort", "uint", q.iter().map(|&i| f64::from(i)).collect()),
        ]
    }));
    // A face with two corners: dropped.
    odd_records.push(vec![
        Value::Scalar("uchar", 0.0),
        Value::List("ushort", "uint", vec![0.0, 1.0]),
    ]);
    odd_records.push(vec![Value::Scalar("int", 3.0)]);
    let mut seeds = Vec::new();
    for format in ["ascii", "binary_little_endian", "binary_big_endian"] {
        seeds.push(ply(format, usual, &usual_records));
        seeds.push(ply(format, odd, &odd_records));
    }
    seeds
}

/// An ASCII STL of `mesh`'s triangles.
fn ascii_stl(mesh: &TriMesh) -> Vec<u8> {
    let mut s = String::from("solid seed\n");
    for i in 0..mesh.len() {
        let [nx, ny, nz] = mesh.face_normal(i);
        s.push_str(&format!("  facet normal {nx} {ny} {nz}\n    outer loop\n"));
        for [x, y, z] in mesh.corners(i) {
            s.push_str(&format!("      vertex {x:e} {y} {z}\n"));
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s.push_str("endsolid seed\n");
    s.into_bytes()
}

/// Valid files in every encoding the format has, as the writers produce them and as others do.
fn valid_seeds(format: MeshFormat) -> Vec<Vec<u8>> {
    let mut seeds = written(format);
    match format {
        MeshFormat::Obj => {
            let mut s = String::from("# hand-made: quads, v/vt/vn tokens, groups, w, colours\n");
            s.push_str("mtllib cube.mtl\no cube\n");
            for (k, [x, y, z]) in CUBE.iter().enumerate() {
                if k % 2 == 0 {
                    s.push_str(&format!("v {x} {y} {z}\n"));
                } else {
                    s.push_str(&format!("v {x} {y} {z} 0.5 0.25 1\n"));
                }
            }
            s.push_str("vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\nvp 0.5\ng bottom top\nusemtl red\ns 1\n");
            for (k, q) in QUADS.iter().enumerate() {
                let t: Vec<String> = q
                    .iter()
                    .map(|&i| match k % 4 {
                        0 => format!("{}", i + 1),
                        1 => format!("{}/{}", i + 1, i % 3 + 1),
                        2 => format!("{}//1", i + 1),
                        // Negative: relative to the 8 vertices read so far.
                        _ => format!("{}/{}/1", i as i64 - 8, i % 3 + 1),
                    })
                    .collect();
                s.push_str(&format!("f {}\n", t.join(" ")));
            }
            s.push_str("l 1 2\np 3\ng side\nv 2 2 2 2\nf -1 1 2\n");
            seeds.push(s.into_bytes());
        }
        MeshFormat::Ply => seeds.extend(ply_seeds()),
        MeshFormat::Off => {
            let mut s = String::from("COFF 8 7 0 # counts on the keyword line\n\n");
            for [x, y, z] in CUBE {
                s.push_str(&format!("{x} {y} {z} 255 0 0 255\n"));
            }
            for q in QUADS {
                s.push_str(&format!(
                    "4 {} {} {} {} 0.5 0.5 0.5\n",
                    q[0], q[1], q[2], q[3]
                ));
            }
            s.push_str("2 0 1 # no area\n");
            seeds.push(s.into_bytes());
            // No keyword; normals per vertex.
            let mut s = String::from("# a comment first\n8 2\n");
            for [x, y, z] in CUBE {
                s.push_str(&format!("{x} {y} {z}\t0 0 1\n"));
            }
            s.push_str("5 0 1 2 3 7\n3 4 5 6\r\n");
            seeds.push(s.into_bytes());
        }
        MeshFormat::Stl => {
            seeds.push(ascii_stl(&cube()));
            seeds.push(ascii_stl(&wedge()));
            // Binary, with `solid` opening the free-text header (some exporters do this).
            let mut b = seeds[0].clone();
            b[..6].copy_from_slice(b"solid ");
            seeds.push(b);
        }
    }
    seeds
}

/// A reader's `Ok` is a usable mesh: the type's invariant, at least one triangle, and no
/// degenerate triangle left.
fn check(mesh: &TriMesh) -> Result<(), String> {
    mesh.validate().map_err(|e| format!("invalid: {e}"))?;
    if mesh.is_empty() {
        return Err("no triangles".to_owned());
    }
    let mut copy = mesh.clone();
    match copy.drop_degenerate() {
        0 => Ok(()),
        n => Err(format!("{n} degenerate triangles")),
    }
}

fn fuzz(format: MeshFormat, stream: u64) {
    let dir = repo().join("tests/data/malformed_mesh");
    let label = format!("mesh {format}");
    Fuzz {
        label: &label,
        ext: format.name(),
        stream,
        valid: valid_seeds(format),
        corpus: corpus_seeds(&dir, |e| e == format.name()),
        extra_words: MESH_WORDS,
        save_dir: dir.clone(),
    }
    .run(|bytes, name| read_mesh_bytes(bytes, format, name), check);
}

#[test]
fn fuzz_obj_reader() {
    fuzz(MeshFormat::Obj, 11);
}

#[test]
fn fuzz_ply_mesh_reader() {
    fuzz(MeshFormat::Ply, 12);
}

#[test]
fn fuzz_off_reader() {
    fuzz(MeshFormat::Off, 13);
}

#[test]
fn fuzz_stl_reader() {
    fuzz(MeshFormat::Stl, 14);
}
