//! A bounded, deterministic mutation fuzzer for the point-cloud readers, for the stable
//! toolchain (cargo-fuzz's libFuzzer targets in `fuzz/` need nightly).
//!
//! The machinery (RNG, mutations, the loop, the environment knobs) is shared with the mesh
//! fuzzer in `common/mod.rs`.
//!
//! Seeds are the malformed corpus (`tests/data/malformed/`) plus valid files of every encoding.
//! Each iteration stacks one to three mutations (bit flips, truncation, byte insertion and
//! deletion, chunk duplication, edits of header numbers, swaps of header keywords) and asserts
//! that the reader returns, `Ok` or `Err`, without panicking.
//!
//! - `GASCN_FUZZ_ITERS=N`: iterations per reader (default 50 000, about a second in all).
//! - `GASCN_FUZZ_SEED=S`: a different RNG seed (default fixed, so CI runs are reproducible).
//! - `GASCN_FUZZ_SAVE=1`: save each panicking input as
//!   `tests/data/malformed/fuzz-found-<hash>.<ext>`, where the malformed-corpus test then keeps
//!   checking it (delete it there if, once fixed, it turns out to be a valid file).

mod common;

use common::{corpus_seeds, repo, Fuzz};
use gascn_core::io::{
    read_point_cloud_bytes, write_point_cloud_as, Format, PcdEncoding, PlyEncoding,
};
use gascn_core::PointCloud;

fn ext(format: Format) -> &'static str {
    match format {
        Format::Ply(_) => "ply",
        Format::Pcd(_) => "pcd",
        Format::Npy => "npy",
        Format::Xyz => "xyz",
    }
}

/// Valid files of every encoding the writers produce, plus hand-made layouts they do not.
fn valid_seeds(format: Format) -> Vec<Vec<u8>> {
    let dir = tempfile::tempdir().expect("tempdir");
    let encodings: Vec<Format> = match format {
        Format::Ply(_) => vec![
            PlyEncoding::Ascii,
            PlyEncoding::BinaryLittleEndian,
            PlyEncoding::BinaryBigEndian,
        ]
        .into_iter()
        .map(Format::Ply)
        .collect(),
        Format::Pcd(_) => vec![
            PcdEncoding::Ascii,
            PcdEncoding::Binary,
            PcdEncoding::BinaryCompressed,
        ]
        .into_iter()
        .map(Format::Pcd)
        .collect(),
        f => vec![f],
    };
    let n = 12;
    let points: Vec<[f32; 3]> = (0..n)
        .map(|i| [i as f32 * 0.5, 1.0 - i as f32, (i * i) as f32 * 0.01])
        .collect();
    let normals: Vec<[f32; 3]> = (0..n)
        .map(|i| [0.0, (i as f32).sin(), (i as f32).cos()])
        .collect();
    let colors: Vec<[u8; 3]> = (0..n).map(|i| [i as u8 * 20, 128, 255 - i as u8]).collect();
    let clouds = [
        PointCloud::from_points(points.clone()),
        PointCloud::new(points.clone(), Some(normals), Some(colors)).expect("lengths match"),
    ];
    let mut seeds = Vec::new();
    for f in encodings {
        for (k, cloud) in clouds.iter().enumerate() {
            let path = dir.path().join(format!("seed-{}-{k}.{}", f.name(), ext(f)));
            write_point_cloud_as(&path, cloud, f).expect("write seed");
            seeds.push(std::fs::read(&path).expect("read seed"));
        }
    }
    match format {
        Format::Ply(_) => {
            seeds.push(
                b"ply\nformat ascii 1.0\nelement cam 1\nproperty list uchar float k\nelement vertex 2\n\
                  property double x\nproperty int y\nproperty float z\nproperty float red\n\
                  property float green\nproperty float blue\nelement face 1\n\
                  property list uchar int vertex_indices\nend_header\n2 0.5 1\n1 2 3 0 0.5 1\n4 5 6 1 1 1\n3 0 1 1\n"
                    .to_vec(),
            );
            let mut b = b"ply\nformat binary_little_endian 1.0\nelement cam 1\nproperty list uchar short k\n\
                          element vertex 2\nproperty float x\nproperty float y\nproperty float z\n\
                          property list uchar int extra\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                .to_vec();
            b.extend([2, 1, 0, 2, 0]);
            for v in [1f32, 2.0, 3.0] {
                b.extend(v.to_le_bytes());
            }
            b.extend([1, 9, 0, 0, 0]);
            for v in [4f32, 5.0, 6.0] {
                b.extend(v.to_le_bytes());
            }
            b.push(0);
            b.extend([3, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0]);
            seeds.push(b);
        }
        Format::Pcd(_) => {
            let mut b = b"# .PCD v0.7\nVERSION .7\nFIELDS x y z _ rgb intensity\nSIZE 4 4 4 1 4 8\nTYPE F F F U U F\n\
                          COUNT 1 1 1 4 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA binary\n"
                .to_vec();
            b.extend(std::iter::repeat_n(7u8, 2 * 32));
            seeds.push(b);
        }
        Format::Npy => {
            // Fortran order and float64, as numpy writes them.
            let mut dict = "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }".to_owned();
            while !(10 + dict.len() + 1).is_multiple_of(64) {
                dict.push(' ');
            }
            dict.push('\n');
            let mut b = b"\x93NUMPY\x01\x00".to_vec();
            b.extend((dict.len() as u16).to_le_bytes());
            b.extend(dict.as_bytes());
            for v in [1f64, 2.0, 3.0, 4.0, 5.0, 6.0] {
                b.extend(v.to_le_bytes());
            }
            seeds.push(b);
        }
        Format::Xyz => seeds.push(b"# c\n1,2,3\n\n4 5 6 # x\n\t7 8 9\r\n".to_vec()),
    }
    seeds
}

/// Malformed-corpus files this reader is meant for (by extension).
fn corpus(format: Format) -> Vec<Vec<u8>> {
    corpus_seeds(&repo().join("tests/data/malformed"), |e| match format {
        Format::Xyz => matches!(e, "xyz" | "txt" | "pts"),
        f => e == ext(f),
    })
}

fn fuzz(format: Format, stream: u64) {
    Fuzz {
        label: ext(format),
        ext: ext(format),
        stream,
        valid: valid_seeds(format),
        corpus: corpus(format),
        extra_words: &[],
        save_dir: repo().join("tests/data/malformed"),
    }
    .run(
        |bytes, name| read_point_cloud_bytes(bytes, format, name),
        |cloud| {
            // A reader's Ok is a usable cloud.
            if cloud.is_empty() {
                return Err("no points".to_owned());
            }
            if !cloud.points.iter().flatten().all(|c| c.is_finite()) {
                return Err("a non-finite point".to_owned());
            }
            if cloud
                .normals
                .as_ref()
                .is_some_and(|n| n.len() != cloud.len())
            {
                return Err("normals of another length".to_owned());
            }
            if cloud
                .colors
                .as_ref()
                .is_some_and(|c| c.len() != cloud.len())
            {
                return Err("colours of another length".to_owned());
            }
            Ok(())
        },
    );
}

#[test]
fn fuzz_ply_reader() {
    fuzz(Format::Ply(PlyEncoding::BinaryLittleEndian), 1);
}

#[test]
fn fuzz_pcd_reader() {
    fuzz(Format::Pcd(PcdEncoding::Binary), 2);
}

#[test]
fn fuzz_npy_reader() {
    fuzz(Format::Npy, 3);
}

#[test]
fn fuzz_xyz_reader() {
    fuzz(Format::Xyz, 4);
}
